//! Per-point covariances and normals from the k nearest neighbours (PCA), in parallel.

use nalgebra::{Matrix3, Point3, Vector3};

use crate::eigen3::{smallest_symmetric_eigenvalue, symmetric_eigenvector};
use crate::error::{Error, Result};
use crate::neighbours::{Neighbour, NeighbourIndex};
use crate::point_cloud::PointCloud;

/// Fewest neighbours (the point included) that define a plane.
const MIN_NEIGHBOURS: usize = 3;

/// Mean and covariance (divided by the count, metres squared) of the neighbours; `None` below
/// three. One pass, accumulated relative to the first neighbour so f32 sums stay exact enough
/// far from the origin.
pub fn neighbourhood_stats(positions: &[Point3<f32>], nbrs: &[Neighbour]) -> Option<(Vector3<f64>, Matrix3<f64>)> {
    if nbrs.len() < MIN_NEIGHBOURS {
        return None;
    }
    let origin = positions.get(nbrs.first()?.index)?.coords;
    let (mut s1, mut s2) = ([0.0f32; 3], [0.0f32; 6]);
    let mut n = 0usize;
    for p in nbrs.iter().filter_map(|nb| positions.get(nb.index)) {
        let d = [p.x - origin.x, p.y - origin.y, p.z - origin.z];
        s1[0] += d[0];
        s1[1] += d[1];
        s1[2] += d[2];
        s2[0] += d[0] * d[0];
        s2[1] += d[0] * d[1];
        s2[2] += d[0] * d[2];
        s2[3] += d[1] * d[1];
        s2[4] += d[1] * d[2];
        s2[5] += d[2] * d[2];
        n += 1;
    }
    if n < MIN_NEIGHBOURS {
        return None;
    }
    let inv = 1.0 / n as f64;
    let m = Vector3::new(f64::from(s1[0]) * inv, f64::from(s1[1]) * inv, f64::from(s1[2]) * inv);
    let c = |i: usize, a: usize, b: usize| f64::from(s2[i]) * inv - m[a] * m[b];
    let (xx, xy, xz, yy, yz, zz) = (c(0, 0, 0), c(1, 0, 1), c(2, 0, 2), c(3, 1, 1), c(4, 1, 2), c(5, 2, 2));
    let cov = Matrix3::new(xx, xy, xz, xy, yy, yz, xz, yz, zz);
    Some((m + origin.cast::<f64>(), cov))
}

fn check_k(cloud: &PointCloud, k: usize, what: &str) -> Result<()> {
    cloud.validate()?;
    if k < MIN_NEIGHBOURS {
        return Err(Error::invalid(format!(
            "{what}: k = {k}, need at least {MIN_NEIGHBOURS} neighbours (10-30 is typical)"
        )));
    }
    if cloud.is_empty() {
        return Err(Error::EmptyCloud { what: what.into() });
    }
    Ok(())
}

/// Sets `cloud.covariances` to the covariance of each point's `k` nearest neighbours (the
/// point included), metres squared, normalised by the neighbour count (no regularisation:
/// registration applies its own). Non-finite points and neighbourhoods with fewer than three
/// points get a zero matrix.
pub fn estimate_covariances(cloud: &mut PointCloud, k: usize) -> Result<()> {
    check_k(cloud, k, "estimate_covariances")?;
    let index = NeighbourIndex::build(&cloud.positions)?;
    estimate_covariances_with(cloud, &index, k)
}

/// [`estimate_covariances`] with a prebuilt index over `cloud.positions`.
pub fn estimate_covariances_with(cloud: &mut PointCloud, index: &NeighbourIndex, k: usize) -> Result<()> {
    check_k(cloud, k, "estimate_covariances")?;
    let positions = &cloud.positions;
    let covs = index.map_all(k, Matrix3::zeros(), |_, nbrs| {
        neighbourhood_stats(positions, nbrs).map_or(Matrix3::zeros(), |(_, c)| c.cast::<f32>())
    });
    cloud.covariances = Some(covs);
    Ok(())
}

/// Sets `cloud.normals` to the unit normal of each point's `k`-neighbourhood: the eigenvector
/// of the smallest covariance eigenvalue, flipped to face `viewpoint` (sensor origin for a
/// camera cloud: `Point3::origin()`). Non-finite points and neighbourhoods with fewer than
/// three points get a zero normal.
pub fn estimate_normals(cloud: &mut PointCloud, k: usize, viewpoint: Point3<f32>) -> Result<()> {
    check_k(cloud, k, "estimate_normals")?;
    let index = NeighbourIndex::build(&cloud.positions)?;
    estimate_normals_with(cloud, &index, k, viewpoint)
}

/// [`estimate_normals`] with a prebuilt index over `cloud.positions`.
pub fn estimate_normals_with(
    cloud: &mut PointCloud,
    index: &NeighbourIndex,
    k: usize,
    viewpoint: Point3<f32>,
) -> Result<()> {
    check_k(cloud, k, "estimate_normals")?;
    let positions = &cloud.positions;
    let normals = index.map_all(k, Vector3::zeros(), |i, nbrs| {
        let Some((_, cov)) = neighbourhood_stats(positions, nbrs) else { return Vector3::zeros() };
        let lambda = smallest_symmetric_eigenvalue(&cov);
        let n = symmetric_eigenvector(&cov, lambda).cast::<f32>();
        let to_view = positions.get(i).map_or(Vector3::zeros(), |p| viewpoint - p);
        if n.dot(&to_view) < 0.0 { -n } else { n }
    });
    cloud.normals = Some(normals);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;

    fn angle_deg(a: &Vector3<f32>, b: &Vector3<f32>) -> f32 {
        a.normalize().dot(&b.normalize()).clamp(-1.0, 1.0).acos().to_degrees()
    }

    #[test]
    fn tilted_plane_normals_within_one_degree_facing_viewpoint() {
        let rot = Rotation3::from_euler_angles(0.3f32, -0.5, 0.2);
        let truth = rot * Vector3::z();
        let mut positions = Vec::new();
        for i in 0..60 {
            for j in 0..60 {
                // Irregular grid so neighbourhoods are not symmetric.
                let u = i as f32 * 0.02 + ((j * 7) % 5) as f32 * 0.002;
                let v = j as f32 * 0.02 + ((i * 3) % 7) as f32 * 0.002;
                positions.push(Point3::from(rot * Vector3::new(u, v, 0.0)) + Vector3::new(0.0, 0.0, 2.0));
            }
        }
        let mut cloud = PointCloud::from_positions(positions);
        // Viewpoint on the side opposite to +truth: normals must point to -truth.
        let viewpoint = Point3::new(0.6, 0.6, 2.0) - truth * 5.0;
        estimate_normals(&mut cloud, 12, viewpoint).unwrap();
        for (p, n) in cloud.positions.iter().zip(cloud.normals.as_ref().unwrap()) {
            assert!((n.norm() - 1.0).abs() < 1e-5);
            assert!(angle_deg(n, &-truth) < 1.0, "{n:?} vs {:?}", -truth);
            assert!(n.dot(&(viewpoint - p)) > 0.0);
        }
    }

    #[test]
    fn sphere_normals_radial_and_facing_an_inside_viewpoint() {
        // Fibonacci sphere seen from its centre: every normal must point radially inwards.
        let n = 20_000;
        let golden = std::f32::consts::PI * (3.0 - 5f32.sqrt());
        let centre = Point3::new(1.0, -2.0, 3.0);
        let positions: Vec<Point3<f32>> = (0..n)
            .map(|i| {
                let y = 1.0 - 2.0 * (i as f32 + 0.5) / n as f32;
                let r = (1.0 - y * y).sqrt();
                let t = golden * i as f32;
                centre + Vector3::new(r * t.cos(), y, r * t.sin())
            })
            .collect();
        let mut cloud = PointCloud::from_positions(positions);
        let viewpoint = centre;
        estimate_normals(&mut cloud, 10, viewpoint).unwrap();
        for (p, nrm) in cloud.positions.iter().zip(cloud.normals.as_ref().unwrap()) {
            let inward = centre - p;
            assert!(angle_deg(nrm, &inward) < 1.0, "{nrm:?} vs {inward:?}");
        }
    }

    #[test]
    fn covariances_of_a_line_and_errors() {
        let positions: Vec<Point3<f32>> = (0..100).map(|i| Point3::new(i as f32 * 0.1, 0.0, 0.0)).collect();
        let mut cloud = PointCloud::from_positions(positions);
        cloud.positions.push(Point3::new(f32::NAN, 0.0, 0.0));
        estimate_covariances(&mut cloud, 5).unwrap();
        let covs = cloud.covariances.as_ref().unwrap();
        // Interior point 50: neighbours 48..=52, offsets -0.2..0.2 -> variance 0.02 along x only.
        let c = covs[50];
        assert!((c[(0, 0)] - 0.02).abs() < 1e-6 && c[(1, 1)].abs() < 1e-9 && c[(0, 1)].abs() < 1e-9, "{c}");
        assert_eq!(covs[100], Matrix3::zeros());
        assert!(estimate_covariances(&mut cloud, 2).is_err());
        assert!(matches!(
            estimate_normals(&mut PointCloud::default(), 10, Point3::origin()),
            Err(Error::EmptyCloud { .. })
        ));
    }
}
