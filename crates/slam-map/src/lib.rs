//! Mapping stage of slam-rs: trajectory metrics, pose graph, voxel map, navigation queries
//! and exports. Poses are camera-to-world `nalgebra::Isometry3<f64>` ([`slam_camera::Pose`]).

pub mod error;
pub mod local_map;
pub mod metrics;
pub mod navigation;
pub mod occupancy;
pub mod odometry;
pub mod pose_graph;
pub mod se3;
pub mod voxel_key;
pub mod voxel_map;

pub use error::{Error, Result};
pub use local_map::{LocalMap, LocalMapSettings};
pub use metrics::{Alignment, EvalSettings, TrajectoryMetrics, evaluate};
pub use navigation::{NavigationMap, RangeCamera, RobotShape};
pub use occupancy::{CellState, OccupancyGrid, OccupancySettings};
pub use pose_graph::{OptimizationReport, PoseEdge, PoseGraph, PoseGraphSettings};
pub use voxel_map::{ExportFilter, VoxelMap, VoxelMapSettings};
