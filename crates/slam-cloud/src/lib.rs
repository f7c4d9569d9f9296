//! Coloured point clouds: construction from disparity or depth, sampling, filtering, normals
//! and file formats.

pub mod aabb;
pub mod eigen3;
pub mod error;
pub mod from_image;
pub mod io;
mod knn_admit;
pub mod knn_tree;
pub mod neighbours;
pub mod normals;
pub mod outliers;
pub mod point_cloud;
pub mod sampling;
pub mod speckle;
pub mod voxel;

pub use aabb::Aabb;
pub use error::{Error, Result};
pub use from_image::{DepthToCloud, DisparityToCloud, ImageToCloud, PinholeIntrinsics, from_depth, from_disparity};
pub use knn_tree::{KnnBuffer, KnnTree};
pub use neighbours::{Neighbour, NeighbourIndex};
pub use normals::{estimate_covariances, estimate_covariances_with, estimate_normals, estimate_normals_with};
pub use outliers::{
    radius_outlier_indices, remove_radius_outliers, remove_statistical_outliers, statistical_outlier_indices,
};
pub use point_cloud::{PointCloud, PointRef};
pub use sampling::{random_indices, random_sample, uniform_indices, uniform_sample};
pub use speckle::{SpeckleFilter, remove_disparity_speckles, speckle_keep_mask};
pub use voxel::{VoxelMode, occupied_voxel_count, voxel_centroids, voxel_downsample, voxel_downsample_on_grid};
