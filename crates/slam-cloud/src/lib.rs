//! Coloured point clouds: construction from disparity or depth, sampling, filtering, normals
//! and file formats.

pub mod aabb;
pub mod error;
pub mod point_cloud;
pub mod voxel;

pub use aabb::Aabb;
pub use error::{Error, Result};
pub use point_cloud::{PointCloud, PointRef};
pub use voxel::{VoxelMode, voxel_downsample};
