//! [`BagWriter`]: ROS 2 messages (CDR, `ros2msg` schemas) into a chunked, indexed MCAP file
//! that rosbag2, Foxglove and the MCAP tools read (profile `ros2`, summary and chunk indexes).

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use nalgebra::Isometry3;

use super::encode::{self, OccupancyGridData};
use super::messages::RosTime;
use super::schemas;
use crate::error::{Error, Result};
use crate::frame::FrameImage;
use crate::rig::StereoRig;

/// Chunk compression of a written bag.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum BagCompression {
    /// zstd (rosbag2's choice).
    #[default]
    Zstd,
    /// lz4 (faster, larger).
    Lz4,
    /// Uncompressed chunks.
    None,
}

/// Settings of a [`BagWriter`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BagWriterOptions {
    /// Chunk compression.
    pub compression: BagCompression,
    /// Target uncompressed chunk size, bytes (a chunk closes once it is exceeded).
    pub chunk_size_bytes: u64,
}

impl Default for BagWriterOptions {
    fn default() -> Self {
        Self { compression: BagCompression::Zstd, chunk_size_bytes: 4 * 1024 * 1024 }
    }
}

/// Writes ROS 2 messages to an MCAP file; call [`BagWriter::finish`] to write the summary.
pub struct BagWriter {
    path: PathBuf,
    writer: Option<mcap::Writer<BufWriter<File>>>,
    schema_ids: HashMap<&'static str, u16>,
    channels: HashMap<String, (u16, &'static str)>,
    sequences: HashMap<u16, u32>,
}

impl std::fmt::Debug for BagWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BagWriter").field("path", &self.path).finish_non_exhaustive()
    }
}

/// A [`Pose`](crate::Pose)-like transform's stamp in nanoseconds for MCAP log times.
fn log_time(stamp: RosTime) -> u64 {
    stamp.as_nanos_u64()
}

impl BagWriter {
    /// Creates (truncates) `path` with default options (zstd, 4 MiB chunks).
    pub fn create(path: &Path) -> Result<Self> {
        Self::create_with(path, BagWriterOptions::default())
    }

    /// Creates (truncates) `path`.
    pub fn create_with(path: &Path, options: BagWriterOptions) -> Result<Self> {
        let file = File::create(path).map_err(|e| Error::io(path, e))?;
        let compression = match options.compression {
            BagCompression::Zstd => Some(mcap::Compression::Zstd),
            BagCompression::Lz4 => Some(mcap::Compression::Lz4),
            BagCompression::None => None,
        };
        let writer = mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!("slam-rs/", env!("CARGO_PKG_VERSION")))
            .compression(compression)
            .chunk_size(Some(options.chunk_size_bytes.max(1)))
            .create(BufWriter::new(file))
            .map_err(|e| mcap_error(path, "", e))?;
        Ok(Self {
            path: path.to_path_buf(),
            writer: Some(writer),
            schema_ids: HashMap::new(),
            channels: HashMap::new(),
            sequences: HashMap::new(),
        })
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn channel(&mut self, topic: &str, type_name: &'static str) -> Result<u16> {
        if let Some(&(id, ty)) = self.channels.get(topic) {
            if ty != type_name {
                return Err(Error::Bag {
                    path: self.path.clone(),
                    topic: topic.to_string(),
                    index: 0,
                    message: format!("topic already carries {ty}, cannot also write {type_name}"),
                });
            }
            return Ok(id);
        }
        let path = self.path.clone();
        let writer = self.writer.as_mut().ok_or_else(|| finished(&path))?;
        let schema_id = match self.schema_ids.get(type_name) {
            Some(&id) => id,
            None => {
                let text = schemas::definition(type_name).unwrap_or_default();
                let id = writer
                    .add_schema(type_name, "ros2msg", text.as_bytes())
                    .map_err(|e| mcap_error(&path, topic, e))?;
                self.schema_ids.insert(type_name, id);
                id
            }
        };
        let id =
            writer.add_channel(schema_id, topic, "cdr", &BTreeMap::new()).map_err(|e| mcap_error(&path, topic, e))?;
        self.channels.insert(topic.to_string(), (id, type_name));
        Ok(id)
    }

    /// Writes one serialised message of a known type (one of [`schemas`]' constants).
    fn write_message(&mut self, topic: &str, type_name: &'static str, stamp: RosTime, data: &[u8]) -> Result<()> {
        let channel_id = self.channel(topic, type_name)?;
        let sequence = self.sequences.entry(channel_id).or_insert(0);
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: *sequence,
            log_time: log_time(stamp),
            publish_time: log_time(stamp),
        };
        *sequence = sequence.wrapping_add(1);
        let path = self.path.clone();
        let writer = self.writer.as_mut().ok_or_else(|| finished(&path))?;
        writer.write_to_known_channel(&header, data).map_err(|e| mcap_error(&path, topic, e))
    }

    /// Writes an already serialised CDR message of `type_name` (one of the [`schemas`]
    /// constants, whose definitions are stored; other names get an empty schema text).
    pub fn write_cdr(&mut self, topic: &str, type_name: &'static str, stamp_s: f64, cdr: &[u8]) -> Result<()> {
        self.write_message(topic, type_name, RosTime::from_secs_f64(stamp_s), cdr)
    }

    /// `sensor_msgs/msg/Image` (`mono8` or `rgb8`).
    pub fn write_image(&mut self, topic: &str, stamp_s: f64, frame_id: &str, image: &FrameImage) -> Result<()> {
        let stamp = RosTime::from_secs_f64(stamp_s);
        self.write_message(topic, schemas::IMAGE, stamp, &encode::image(stamp, frame_id, image))
    }

    /// `sensor_msgs/msg/CameraInfo` of the left or right camera of `rig`.
    pub fn write_camera_info(
        &mut self,
        topic: &str,
        stamp_s: f64,
        frame_id: &str,
        rig: &StereoRig,
        right: bool,
    ) -> Result<()> {
        let stamp = RosTime::from_secs_f64(stamp_s);
        self.write_message(topic, schemas::CAMERA_INFO, stamp, &encode::camera_info(stamp, frame_id, rig, right))
    }

    /// `tf2_msgs/msg/TFMessage` with the transform `parent_frame -> child_frame`
    /// (`T_parent_child`, e.g. world -> camera = the camera pose).
    pub fn write_tf(
        &mut self,
        topic: &str,
        stamp_s: f64,
        parent_frame: &str,
        child_frame: &str,
        t_parent_child: &Isometry3<f64>,
    ) -> Result<()> {
        let stamp = RosTime::from_secs_f64(stamp_s);
        let msg = encode::tf_message(stamp, parent_frame, child_frame, t_parent_child);
        self.write_message(topic, schemas::TF_MESSAGE, stamp, &msg)
    }

    /// `geometry_msgs/msg/PoseStamped`.
    pub fn write_pose(&mut self, topic: &str, stamp_s: f64, frame_id: &str, pose: &Isometry3<f64>) -> Result<()> {
        let stamp = RosTime::from_secs_f64(stamp_s);
        self.write_message(topic, schemas::POSE_STAMPED_TYPE, stamp, &encode::pose_stamped(stamp, frame_id, pose))
    }

    /// `nav_msgs/msg/Path` of `(stamp_s, pose)` pairs in `frame_id`.
    pub fn write_path(
        &mut self,
        topic: &str,
        stamp_s: f64,
        frame_id: &str,
        poses: &[(f64, Isometry3<f64>)],
    ) -> Result<()> {
        let stamp = RosTime::from_secs_f64(stamp_s);
        let stamped: Vec<(RosTime, Isometry3<f64>)> =
            poses.iter().map(|(t, p)| (RosTime::from_secs_f64(*t), *p)).collect();
        self.write_message(topic, schemas::PATH, stamp, &encode::path(stamp, frame_id, &stamped))
    }

    /// `sensor_msgs/msg/PointCloud2` with float32 xyz and, when `colours` is given (one per
    /// point), a packed float32 `rgb` field.
    pub fn write_point_cloud(
        &mut self,
        topic: &str,
        stamp_s: f64,
        frame_id: &str,
        points: &[[f32; 3]],
        colours: Option<&[[u8; 3]]>,
    ) -> Result<()> {
        if let Some(c) = colours
            && c.len() != points.len()
        {
            return Err(Error::Bag {
                path: self.path.clone(),
                topic: topic.to_string(),
                index: 0,
                message: format!("{} colours for {} points", c.len(), points.len()),
            });
        }
        let stamp = RosTime::from_secs_f64(stamp_s);
        self.write_message(topic, schemas::POINT_CLOUD2, stamp, &encode::point_cloud2(stamp, frame_id, points, colours))
    }

    /// `nav_msgs/msg/OccupancyGrid`.
    pub fn write_occupancy_grid(
        &mut self,
        topic: &str,
        stamp_s: f64,
        frame_id: &str,
        grid: &OccupancyGridData<'_>,
    ) -> Result<()> {
        let expected = grid.width as usize * grid.height as usize;
        if grid.cells.len() != expected {
            return Err(Error::Bag {
                path: self.path.clone(),
                topic: topic.to_string(),
                index: 0,
                message: format!("{} cells for a {}x{} grid", grid.cells.len(), grid.width, grid.height),
            });
        }
        let stamp = RosTime::from_secs_f64(stamp_s);
        self.write_message(topic, schemas::OCCUPANCY_GRID, stamp, &encode::occupancy_grid(stamp, frame_id, grid))
    }

    /// Closes the last chunk and writes the summary (statistics, chunk indexes), footer and magic.
    pub fn finish(mut self) -> Result<()> {
        let path = self.path.clone();
        let mut writer = self.writer.take().ok_or_else(|| finished(&path))?;
        writer.finish().map_err(|e| mcap_error(&path, "", e))?;
        let mut inner = writer.into_inner();
        std::io::Write::flush(&mut inner).map_err(|e| Error::io(&path, e))
    }
}

fn finished(path: &Path) -> Error {
    Error::layout(path, "bag writer already finished")
}

fn mcap_error(path: &Path, topic: &str, e: mcap::McapError) -> Error {
    Error::Bag {
        path: path.to_path_buf(),
        topic: topic.to_string(),
        index: 0,
        message: format!("cannot write MCAP: {e}"),
    }
}
