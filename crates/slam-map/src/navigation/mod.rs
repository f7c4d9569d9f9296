//! Navigation queries on the map with parry3d: robot-shape collision at a pose and ray casts
//! (range images). The map's occupied voxels become one parry [`Voxels`] shape; conversion
//! from nalgebra (f64) to parry's glam types (f32) happens here, at the boundary.

use nalgebra::{Isometry3, Point3, Vector3};
use parry3d::math::{IVector, Pose as ParryPose, Rot3, Vector as ParryVector};
use parry3d::query::{Ray, RayCast, intersection_test};
use parry3d::shape::{Capsule, Cuboid, Cylinder, Shape, Voxels};
use rayon::prelude::*;
use serde::Serialize;

use crate::error::{Error, Result};
use crate::voxel_key::{VoxelKey, voxel_key};

/// A robot's collision shape in its body frame (camera axes: x right, y down, z forward;
/// cylinders and capsules stand along y, i.e. upright).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub enum RobotShape {
    /// A box with the given half extents along x, y, z, metres.
    Cuboid {
        /// Half extents, metres.
        half_extents_m: [f32; 3],
    },
    /// An upright cylinder.
    Cylinder {
        /// Half height along y, metres.
        half_height_m: f32,
        /// Radius, metres.
        radius_m: f32,
    },
    /// An upright capsule (cylinder with hemispherical caps).
    Capsule {
        /// Half height of the inner segment along y, metres.
        half_height_m: f32,
        /// Radius, metres.
        radius_m: f32,
    },
}

impl RobotShape {
    fn to_parry(self) -> Result<Box<dyn Shape>> {
        let positive = |v: f32| v.is_finite() && v > 0.0;
        Ok(match self {
            Self::Cuboid { half_extents_m: h } if h.iter().all(|v| positive(*v)) => {
                Box::new(Cuboid::new(ParryVector::new(h[0], h[1], h[2])))
            }
            Self::Cylinder { half_height_m, radius_m } if positive(half_height_m) && positive(radius_m) => {
                Box::new(Cylinder::new(half_height_m, radius_m))
            }
            Self::Capsule { half_height_m, radius_m } if positive(half_height_m) && positive(radius_m) => {
                Box::new(Capsule::new_y(half_height_m, radius_m))
            }
            other => {
                return Err(Error::setting(
                    "robot shape",
                    format!("dimensions must be positive metres, got {other:?}"),
                ));
            }
        })
    }
}

/// Converts a nalgebra pose to parry's f32 glam pose.
pub fn to_parry_pose(pose: &Isometry3<f64>) -> ParryPose {
    let t = pose.translation.vector;
    let q = pose.rotation.quaternion();
    let rot = Rot3::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32).normalize();
    ParryPose::from_parts(ParryVector::new(t.x as f32, t.y as f32, t.z as f32), rot)
}

/// A pinhole for [`NavigationMap::range_image`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RangeCamera {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Focal length x, pixels.
    pub fx: f64,
    /// Focal length y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
    /// Longest range reported, metres.
    pub max_range_m: f32,
}

/// Occupied voxels of the map as a parry shape, queried in the world frame.
pub struct NavigationMap {
    voxels: Voxels,
    voxel_m: f32,
}

impl std::fmt::Debug for NavigationMap {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("NavigationMap").field("voxel_m", &self.voxel_m).finish_non_exhaustive()
    }
}

impl NavigationMap {
    /// Builds from occupied voxel keys (e.g. [`crate::VoxelMap::occupied_keys`]) of size `voxel_m`.
    pub fn from_keys(keys: &[VoxelKey], voxel_m: f32) -> Result<Self> {
        if !(voxel_m.is_finite() && voxel_m > 0.0) {
            return Err(Error::setting("voxel_m", format!("must be a positive length in metres, got {voxel_m}")));
        }
        let coords: Vec<IVector> = keys.iter().map(|k| IVector::new(k[0], k[1], k[2])).collect();
        Ok(Self { voxels: Voxels::new(ParryVector::splat(voxel_m), &coords), voxel_m })
    }

    /// Builds from world points: every voxel holding a finite point is occupied.
    pub fn from_points(points: &[Point3<f32>], voxel_m: f32) -> Result<Self> {
        if !(voxel_m.is_finite() && voxel_m > 0.0) {
            return Err(Error::setting("voxel_m", format!("must be a positive length in metres, got {voxel_m}")));
        }
        let inv = 1.0 / voxel_m;
        let mut keys: Vec<VoxelKey> = points
            .iter()
            .filter(|p| p.x.is_finite() && p.y.is_finite() && p.z.is_finite())
            .map(|p| voxel_key(p, inv))
            .collect();
        keys.sort_unstable();
        keys.dedup();
        Self::from_keys(&keys, voxel_m)
    }

    /// Voxel edge length, metres.
    pub fn voxel_m(&self) -> f32 {
        self.voxel_m
    }

    /// Whether `shape` placed at body-to-world pose `T_world_body` overlaps an occupied voxel.
    #[allow(non_snake_case)]
    pub fn in_collision(&self, shape: &RobotShape, T_world_body: &Isometry3<f64>) -> Result<bool> {
        let parry_shape = shape.to_parry()?;
        let hit =
            intersection_test(&ParryPose::IDENTITY, &self.voxels, &to_parry_pose(T_world_body), parry_shape.as_ref())
                .map_err(|e| Error::Solver { what: "collision query", message: format!("{e:?}") })?;
        Ok(hit.intersecting)
    }

    /// Distance along a world ray to the first occupied voxel face, metres (`None` = no hit
    /// within `max_range_m`). `direction` need not be unit length.
    pub fn cast_ray(&self, origin: &Point3<f64>, direction: &Vector3<f64>, max_range_m: f32) -> Option<f32> {
        let n = direction.norm();
        if !(n.is_finite() && n > 0.0) {
            return None;
        }
        let d = direction / n;
        let ray = Ray::new(
            ParryVector::new(origin.x as f32, origin.y as f32, origin.z as f32),
            ParryVector::new(d.x as f32, d.y as f32, d.z as f32),
        );
        self.voxels.cast_local_ray(&ray, max_range_m, true)
    }

    /// A range image (distance along each pixel ray, metres; NaN = no hit) seen by a pinhole
    /// camera at camera-to-world pose `T_world_camera`; row-major, top row first.
    #[allow(non_snake_case)]
    pub fn range_image(&self, camera: &RangeCamera, T_world_camera: &Isometry3<f64>) -> Result<Vec<f32>> {
        if camera.width == 0 || camera.height == 0 || !(camera.fx > 0.0 && camera.fy > 0.0) {
            return Err(Error::setting("range camera", "size and focal lengths must be positive"));
        }
        let origin = Point3::from(T_world_camera.translation.vector);
        let mut out = vec![f32::NAN; camera.width as usize * camera.height as usize];
        out.par_chunks_mut(camera.width as usize).enumerate().for_each(|(v, row)| {
            for (u, px) in row.iter_mut().enumerate() {
                let d_cam = Vector3::new((u as f64 - camera.cx) / camera.fx, (v as f64 - camera.cy) / camera.fy, 1.0);
                if let Some(t) = self.cast_ray(&origin, &(T_world_camera.rotation * d_cam), camera.max_range_m) {
                    *px = t;
                }
            }
        });
        Ok(out)
    }
}

#[cfg(test)]
mod tests;
