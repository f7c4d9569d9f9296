//! slam-sim: deterministic synthetic stereo sequences with exact ground truth.
//!
//! Textured boxes and cylinders ([`Scene`]) are ray cast with parry3d into rectified stereo
//! pairs ([`SimFrame`]) with exact disparity, depth and camera poses. The built-in [`Preset`]s
//! replicate the lateral, frontal and circular experiments of the original stereo-ICP work,
//! plus a corridor; [`SimSource`] feeds them to the pipeline as a `StereoSource` and
//! [`write_kitti_layout`] stores them on disk.
//!
//! Poses are `nalgebra::Isometry3<f64>` camera-to-world (`T_world_camera`), camera axes x
//! right, y down, z forward; the world frame is the first camera's frame.

pub mod error;
pub mod kitti;
pub mod noise;
pub mod presets;
pub mod render;
pub mod scene;
pub mod sequence;
pub mod texture;

pub use error::{Error, Result};
pub use kitti::write_kitti_layout;
pub use presets::{Preset, SimConfig, circle, corridor, frontal, lateral};
pub use render::{SimFrame, pixel_ray, right_camera_pose, shade_pixel};
pub use scene::{Hit, Scene, SceneObject, ShapeKind};
pub use sequence::{RenderSettings, Sequence, SimSource};
pub use texture::Material;
