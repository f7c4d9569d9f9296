//! Axis-aligned bounding boxes.

use nalgebra::{Point3, Vector3};

/// An axis-aligned box, metres; `min <= max` on every axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    /// Lower corner.
    pub min: Point3<f32>,
    /// Upper corner.
    pub max: Point3<f32>,
}

impl Aabb {
    /// The box of the finite points; `None` when there is none.
    pub fn from_points(points: &[Point3<f32>]) -> Option<Self> {
        let mut finite = points.iter().filter(|p| p.coords.iter().all(|v| v.is_finite()));
        let first = *finite.next()?;
        let (mut min, mut max) = (first, first);
        for p in finite {
            min = min.inf(p);
            max = max.sup(p);
        }
        Some(Self { min, max })
    }

    /// Edge lengths, metres.
    pub fn extent(&self) -> Vector3<f32> {
        self.max - self.min
    }

    /// Centre point.
    pub fn center(&self) -> Point3<f32> {
        nalgebra::center(&self.min, &self.max)
    }

    /// Whether `p` lies inside or on the box.
    pub fn contains(&self, p: &Point3<f32>) -> bool {
        (0..3).all(|i| p[i] >= self.min[i] && p[i] <= self.max[i])
    }
}
