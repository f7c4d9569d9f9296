//! Stereo acquisition for slam-rs: the [`StereoRig`] calibration, the [`StereoFrame`] a source
//! yields, the [`StereoSource`] trait and its implementations (KITTI odometry layout, folders
//! of left/right pairs, Middlebury pairs), plus trajectory and PFM files.
//!
//! Poses throughout slam-rs are `nalgebra::Isometry3<f64>`, camera-to-world
//! (`T_world_camera`), camera axes x right, y down, z forward.

pub mod bag;
pub mod error;
pub mod folder;
pub mod frame;
pub mod image_io;
pub mod image_sequence;
pub mod kitti;
pub mod middlebury;
pub mod pfm;
pub mod prefetch;
pub mod rig;
pub mod shared_data;
pub mod source;
pub mod trajectory;

pub use error::{Error, Result};
pub use folder::open_folder;
pub use frame::{FrameImage, StereoFrame};
pub use image_sequence::ImageSequence;
pub use kitti::open_kitti;
pub use middlebury::MiddleburyPair;
pub use prefetch::Prefetched;
pub use rig::StereoRig;
pub use source::StereoSource;
pub use trajectory::{Trajectory, TrajectoryFormat};

/// A camera pose: camera-to-world rigid transform (`T_world_camera`).
pub type Pose = nalgebra::Isometry3<f64>;
