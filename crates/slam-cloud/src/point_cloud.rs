//! The point cloud type shared by the cloud, registration and mapping stages.

use nalgebra::{Isometry3, Matrix3, Point3, Vector3};

use crate::aabb::Aabb;
use crate::error::{Error, Result};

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
    /// Per-point source pixel index `v * width + u` when the cloud came from an image
    /// (disparity or depth); lets filters work in image space.
    pub pixels: Option<Vec<u32>>,
}

/// One point with borrowed attributes, as [`PointCloud::iter`] yields it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointRef<'a> {
    /// Position, metres.
    pub position: &'a Point3<f32>,
    /// Colour, when the cloud has colours.
    pub color: Option<&'a [u8; 3]>,
    /// Unit normal, when the cloud has normals.
    pub normal: Option<&'a Vector3<f32>>,
    /// Covariance, when the cloud has covariances.
    pub covariance: Option<&'a Matrix3<f32>>,
    /// Source pixel index, when the cloud has pixels.
    pub pixel: Option<u32>,
}

/// Picks entries of an optional attribute by index (indices already checked).
fn pick<T: Copy>(attr: &Option<Vec<T>>, indices: &[usize]) -> Option<Vec<T>> {
    attr.as_ref().map(|v| indices.iter().filter_map(|&i| v.get(i).copied()).collect())
}

/// Keeps entries of an optional attribute where `keep` is true.
fn keep_where<T: Copy>(attr: &mut Option<Vec<T>>, keep: &[bool]) {
    if let Some(v) = attr {
        let mut flags = keep.iter();
        v.retain(|_| flags.next().copied().unwrap_or(false));
    }
}

/// Concatenates an optional attribute when both sides have it, drops it otherwise.
fn concat_attr<T: Copy>(a: &mut Option<Vec<T>>, b: &Option<Vec<T>>) {
    match (a.as_mut(), b) {
        (Some(av), Some(bv)) => av.extend_from_slice(bv),
        _ => *a = None,
    }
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

    /// Checks that every present attribute has one entry per point.
    pub fn validate(&self) -> Result<()> {
        let n = self.len();
        let check = |what: &str, found: Option<usize>| match found {
            Some(found) if found != n => Err(Error::AttributeLength { what: what.to_string(), expected: n, found }),
            _ => Ok(()),
        };
        check("colors", self.colors.as_ref().map(Vec::len))?;
        check("normals", self.normals.as_ref().map(Vec::len))?;
        check("covariances", self.covariances.as_ref().map(Vec::len))?;
        check("pixels", self.pixels.as_ref().map(Vec::len))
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

    /// A transformed copy (see [`PointCloud::transform`]).
    pub fn transformed(&self, t: &Isometry3<f64>) -> Self {
        let mut out = self.clone();
        out.transform(t);
        out
    }

    /// A new cloud of the points at `indices` (in that order, repeats allowed), all attributes carried.
    ///
    /// Fails with [`Error::InvalidParameter`] when an index is out of range.
    pub fn select(&self, indices: &[usize]) -> Result<Self> {
        self.validate()?;
        if let Some(&bad) = indices.iter().find(|&&i| i >= self.len()) {
            return Err(Error::invalid(format!(
                "select: index {bad} out of range for a cloud of {} points",
                self.len()
            )));
        }
        Ok(Self {
            positions: indices.iter().filter_map(|&i| self.positions.get(i).copied()).collect(),
            colors: pick(&self.colors, indices),
            normals: pick(&self.normals, indices),
            covariances: pick(&self.covariances, indices),
            pixels: pick(&self.pixels, indices),
        })
    }

    /// Keeps the points whose flag in `keep` is true (one flag per point), in place.
    pub fn retain_mask(&mut self, keep: &[bool]) -> Result<()> {
        self.validate()?;
        if keep.len() != self.len() {
            return Err(Error::AttributeLength { what: "keep mask".into(), expected: self.len(), found: keep.len() });
        }
        self.apply_mask(keep);
        Ok(())
    }

    /// Keeps entries flagged in `keep` in every array (entries beyond the mask are dropped).
    fn apply_mask(&mut self, keep: &[bool]) {
        let mut flags = keep.iter();
        self.positions.retain(|_| flags.next().copied().unwrap_or(false));
        keep_where(&mut self.colors, keep);
        keep_where(&mut self.normals, keep);
        keep_where(&mut self.covariances, keep);
        keep_where(&mut self.pixels, keep);
    }

    /// Whether point `i` and its float attributes are all finite (false when out of range).
    pub fn is_finite_at(&self, i: usize) -> bool {
        let pos = self.positions.get(i).is_some_and(|p| p.coords.iter().all(|v| v.is_finite()));
        let nrm = self.normals.as_ref().is_none_or(|n| n.get(i).is_some_and(|v| v.iter().all(|x| x.is_finite())));
        let cov = self.covariances.as_ref().is_none_or(|c| c.get(i).is_some_and(|m| m.iter().all(|x| x.is_finite())));
        pos && nrm && cov
    }

    /// Drops points whose position, normal or covariance holds NaN or infinity; returns how many were dropped.
    pub fn retain_finite(&mut self) -> usize {
        let keep: Vec<bool> = (0..self.len()).map(|i| self.is_finite_at(i)).collect();
        let dropped = keep.iter().filter(|k| !**k).count();
        if dropped > 0 {
            self.apply_mask(&keep);
        }
        dropped
    }

    /// Appends `other` to this cloud.
    ///
    /// Attribute rule: an attribute survives only when **both** clouds have it; otherwise it
    /// is dropped from the result (never padded with made-up values). An empty `self` takes
    /// `other`'s attributes as they are.
    pub fn merge(&mut self, other: &PointCloud) -> Result<()> {
        self.validate()?;
        other.validate()?;
        if self.is_empty() {
            *self = other.clone();
            return Ok(());
        }
        if other.is_empty() {
            return Ok(());
        }
        self.positions.extend_from_slice(&other.positions);
        concat_attr(&mut self.colors, &other.colors);
        concat_attr(&mut self.normals, &other.normals);
        concat_attr(&mut self.covariances, &other.covariances);
        concat_attr(&mut self.pixels, &other.pixels);
        Ok(())
    }

    /// Concatenation of several clouds under the attribute rule of [`PointCloud::merge`].
    pub fn concat(clouds: &[PointCloud]) -> Result<Self> {
        let mut out = Self::default();
        for c in clouds {
            out.merge(c)?;
        }
        Ok(out)
    }

    /// Axis-aligned bounding box of the finite positions; `None` when there are none.
    pub fn aabb(&self) -> Option<Aabb> {
        Aabb::from_points(&self.positions)
    }

    /// Iterates over points with their attributes.
    pub fn iter(&self) -> impl Iterator<Item = PointRef<'_>> + '_ {
        self.positions.iter().enumerate().map(move |(i, position)| PointRef {
            position,
            color: self.colors.as_ref().and_then(|v| v.get(i)),
            normal: self.normals.as_ref().and_then(|v| v.get(i)),
            covariance: self.covariances.as_ref().and_then(|v| v.get(i)),
            pixel: self.pixels.as_ref().and_then(|v| v.get(i).copied()),
        })
    }

    /// Positions as plain `[x, y, z]` arrays (a copy), e.g. for building a k-d tree.
    pub fn positions_as_arrays(&self) -> Vec<[f32; 3]> {
        self.positions.iter().map(|p| [p.x, p.y, p.z]).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cloud3() -> PointCloud {
        PointCloud {
            positions: vec![Point3::new(0.0, 0.0, 0.0), Point3::new(1.0, 2.0, 3.0), Point3::new(-1.0, 5.0, 0.5)],
            colors: Some(vec![[1, 2, 3], [4, 5, 6], [7, 8, 9]]),
            normals: Some(vec![Vector3::z(); 3]),
            covariances: None,
            pixels: Some(vec![10, 11, 12]),
        }
    }

    #[test]
    fn select_and_mask_carry_attributes() {
        let c = cloud3();
        let s = c.select(&[2, 0]).unwrap();
        assert_eq!(s.positions, vec![c.positions[2], c.positions[0]]);
        assert_eq!(s.colors, Some(vec![[7, 8, 9], [1, 2, 3]]));
        assert_eq!(s.pixels, Some(vec![12, 10]));
        assert!(c.select(&[3]).is_err());
        let mut m = c.clone();
        m.retain_mask(&[true, false, true]).unwrap();
        assert_eq!(m, c.select(&[0, 2]).unwrap());
        assert!(matches!(m.retain_mask(&[true]), Err(Error::AttributeLength { expected: 2, found: 1, .. })));
    }

    #[test]
    fn retain_finite_drops_nan_and_inf() {
        let mut c = cloud3();
        c.positions[1].y = f32::NAN;
        c.normals.as_mut().unwrap()[2].x = f32::INFINITY;
        assert_eq!(c.retain_finite(), 2);
        assert_eq!(c.len(), 1);
        assert_eq!(c.colors, Some(vec![[1, 2, 3]]));
        c.validate().unwrap();
    }

    #[test]
    fn merge_keeps_only_shared_attributes() {
        let mut a = cloud3();
        let mut b = cloud3();
        b.colors = None;
        a.merge(&b).unwrap();
        assert_eq!(a.len(), 6);
        assert!(a.colors.is_none(), "colours only on one side are dropped");
        assert_eq!(a.normals.as_ref().map(Vec::len), Some(6));
        a.validate().unwrap();
        let bad = PointCloud { colors: Some(vec![[0, 0, 0]]), ..cloud3() };
        assert!(matches!(a.merge(&bad), Err(Error::AttributeLength { .. })));
    }

    #[test]
    fn aabb_and_iter() {
        let c = cloud3();
        let b = c.aabb().unwrap();
        assert_eq!(b.min, Point3::new(-1.0, 0.0, 0.0));
        assert_eq!(b.max, Point3::new(1.0, 5.0, 3.0));
        let colours: Vec<[u8; 3]> = c.iter().filter_map(|p| p.color.copied()).collect();
        assert_eq!(colours, c.colors.clone().unwrap());
        assert!(PointCloud::default().aabb().is_none());
    }
}
