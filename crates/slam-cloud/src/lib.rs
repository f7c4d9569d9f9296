//! Coloured point clouds: construction from disparity or depth, sampling, filtering, normals
//! and file formats.

pub mod point_cloud;

pub use point_cloud::PointCloud;
