//! slam-rs: stereo frames in, a trajectory and a 3D map out.
//!
//! This facade re-exports the stage crates, upstream to downstream:
//! [`camera`] -> [`disparity`] -> [`cloud`] -> [`icp`] -> [`map`], with [`sim`] beside them.

pub use slam_camera as camera;
pub use slam_cloud as cloud;
pub use slam_disparity as disparity;
pub use slam_icp as icp;
pub use slam_map as map;
pub use slam_sim as sim;
