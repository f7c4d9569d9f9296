//! Coloured point clouds: construction from disparity or depth, sampling, filtering, normals
//! and file formats.

pub mod aabb;
pub mod eigen3;
pub mod error;
pub mod io;
pub mod neighbours;
pub mod normals;
pub mod point_cloud;
pub mod voxel;

pub use aabb::Aabb;
pub use error::{Error, Result};
pub use neighbours::{Neighbour, NeighbourIndex};
pub use normals::{estimate_covariances, estimate_covariances_with, estimate_normals, estimate_normals_with};
pub use point_cloud::{PointCloud, PointRef};
pub use voxel::{VoxelMode, voxel_downsample};
