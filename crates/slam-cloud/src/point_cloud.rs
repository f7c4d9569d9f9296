//! The point cloud type shared by the cloud, registration and mapping stages.

use nalgebra::{Isometry3, Matrix3, Point3, Vector3};

/// A point cloud in structure-of-arrays layout.
///
/// `positions` is always present (metres); the optional attributes, when present, have
/// exactly one entry per position. `Point3<f32>` is `#[repr(C)]` `[f32; 3]`, so the
/// positions can be handed to numpy or other libraries as one contiguous `N x 3` buffer.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PointCloud {
    /// Point positions, metres.
    pub positions: Vec<Point3<f32>>,
    /// Per-point RGB colour.
    pub colors: Option<Vec<[u8; 3]>>,
    /// Per-point unit normals.
    pub normals: Option<Vec<Vector3<f32>>>,
    /// Per-point 3x3 covariance (GICP-style), metres squared.
    pub covariances: Option<Vec<Matrix3<f32>>>,
}

impl PointCloud {
    /// A cloud of bare positions.
    pub fn from_positions(positions: Vec<Point3<f32>>) -> Self {
        Self { positions, ..Self::default() }
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.positions.len()
    }

    /// Whether the cloud has no points.
    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    /// Applies a rigid transform to positions, normals and covariances in place.
    pub fn transform(&mut self, t: &Isometry3<f64>) {
        let t32: Isometry3<f32> = nalgebra::convert(*t);
        for p in &mut self.positions {
            *p = t32 * *p;
        }
        let r = t32.rotation.to_rotation_matrix();
        if let Some(normals) = &mut self.normals {
            for n in normals {
                *n = r * *n;
            }
        }
        if let Some(covs) = &mut self.covariances {
            for c in covs {
                *c = r.matrix() * *c * r.matrix().transpose();
            }
        }
    }
}
