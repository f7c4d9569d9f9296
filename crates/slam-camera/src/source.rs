//! The trait every frame source implements.

use crate::Pose;
use crate::error::Result;
use crate::frame::StereoFrame;
use crate::rig::StereoRig;

/// A sequence of rectified stereo frames with its calibration.
///
/// Sources are iterators of `Result<StereoFrame>`: a frame that fails to decode is an `Err`
/// item and iteration may continue with the next one. A new source (USB camera, bag file)
/// implements this trait and nothing else changes downstream.
pub trait StereoSource: Iterator<Item = Result<StereoFrame>> + Send {
    /// Calibration of the rig that recorded the frames.
    fn rig(&self) -> &StereoRig;

    /// Number of frames, when known in advance (files yes, live cameras no).
    fn frame_count(&self) -> Option<usize>;

    /// Ground-truth camera-to-world poses of the left camera, one per frame, when known.
    fn ground_truth(&self) -> Option<&[Pose]> {
        None
    }

    /// A short human-readable description (layout and location).
    fn describe(&self) -> String;
}
