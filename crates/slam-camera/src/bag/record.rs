//! [`record_source`]: re-records any [`StereoSource`] as a ROS 2 bag.

use std::path::Path;

use super::writer::{BagWriter, BagWriterOptions};
use crate::error::Result;
use crate::source::StereoSource;

/// What [`record_source`] wrote.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RecordSummary {
    /// Stereo frames written.
    pub frames: usize,
    /// Messages written (images, camera infos, ground-truth poses).
    pub messages: usize,
}

/// Writes every frame of `source` to `out` at the source's timestamps:
/// `{prefix}/left/image_rect`, `{prefix}/right/image_rect` (`sensor_msgs/msg/Image`),
/// `{prefix}/left/camera_info`, `{prefix}/right/camera_info` (`sensor_msgs/msg/CameraInfo`
/// from the source's rig) and, for frames with ground truth, `{prefix}/ground_truth`
/// (`geometry_msgs/msg/PoseStamped` in frame `world`). Frame ids are `{name}_left` and
/// `{name}_right` with `name` the prefix without slashes (`camera` when empty).
/// `progress(done, total)` is called after each frame. A frame that fails to read aborts the
/// recording with its error; the bag written so far is still finished and readable.
pub fn record_source(
    source: &mut dyn StereoSource,
    out: &Path,
    topic_prefix: &str,
    progress: &mut dyn FnMut(usize, Option<usize>),
) -> Result<RecordSummary> {
    let prefix = topic_prefix.trim_end_matches('/');
    let name = prefix.trim_matches('/').replace('/', "_");
    let name = if name.is_empty() { "camera".to_string() } else { name };
    let (left_frame, right_frame) = (format!("{name}_left"), format!("{name}_right"));
    let rig = *source.rig();
    let total = source.frame_count();
    let mut writer = BagWriter::create_with(out, BagWriterOptions::default())?;
    let mut summary = RecordSummary::default();
    let mut failure = None;
    for item in &mut *source {
        let frame = match item {
            Ok(f) => f,
            Err(e) => {
                failure = Some(e);
                break;
            }
        };
        let t = frame.timestamp_s;
        let written = (|| -> Result<usize> {
            writer.write_image(&format!("{prefix}/left/image_rect"), t, &left_frame, &frame.left)?;
            writer.write_camera_info(&format!("{prefix}/left/camera_info"), t, &left_frame, &rig, false)?;
            writer.write_image(&format!("{prefix}/right/image_rect"), t, &right_frame, &frame.right)?;
            writer.write_camera_info(&format!("{prefix}/right/camera_info"), t, &right_frame, &rig, true)?;
            if let Some(pose) = &frame.ground_truth {
                writer.write_pose(&format!("{prefix}/ground_truth"), t, "world", pose)?;
                return Ok(5);
            }
            Ok(4)
        })();
        match written {
            Ok(n) => summary.messages += n,
            Err(e) => {
                failure = Some(e);
                break;
            }
        }
        summary.frames += 1;
        progress(summary.frames, total);
    }
    writer.finish()?;
    match failure {
        Some(e) => Err(e),
        None => Ok(summary),
    }
}
