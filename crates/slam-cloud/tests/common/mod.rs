//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::PathBuf;

use nalgebra::{Point3, Vector3};
use slam_cloud::PointCloud;

/// The shared real-data folder, or `None` (with a printed reason) when it is absent and CI is not set.
pub fn data_dir() -> Option<PathBuf> {
    let dir = std::env::var_os("SLAM_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data")));
    if dir.is_dir() {
        return Some(dir);
    }
    if std::env::var("CI").is_ok_and(|v| v == "true") {
        panic!("CI=true but the shared data folder {} is missing; set SLAM_DATA", dir.display());
    }
    eprintln!("skipping: shared data folder {} not found (set SLAM_DATA)", dir.display());
    None
}

/// A cloud with awkward floats (subnormal-ish, large, negative zero, many digits), colours and normals.
pub fn awkward_cloud(n: usize) -> PointCloud {
    let positions = (0..n)
        .map(|i| {
            let t = i as f32;
            Point3::new((t * 0.1234567).sin() * 1e3, 1.0 / (t + 3.0), if i % 7 == 0 { -0.0 } else { t * 1e-7 + 1e-30 })
        })
        .collect();
    let colors = Some((0..n).map(|i| [(i * 37 % 256) as u8, (i * 91 % 256) as u8, (255 - i % 256) as u8]).collect());
    let normals =
        Some((0..n).map(|i| Vector3::new((i as f32).cos(), (i as f32 * 0.3).sin(), 0.25).normalize()).collect());
    PointCloud { positions, colors, normals, ..Default::default() }
}

/// Bitwise equality of positions, colours and normals (so -0.0 vs 0.0 differences fail).
pub fn assert_bitwise_eq(a: &PointCloud, b: &PointCloud) {
    assert_eq!(a.len(), b.len());
    let bits = |p: &[Point3<f32>]| {
        p.iter().flat_map(|q| q.coords.iter().map(|v| v.to_bits()).collect::<Vec<_>>()).collect::<Vec<_>>()
    };
    assert_eq!(bits(&a.positions), bits(&b.positions), "positions differ");
    assert_eq!(a.colors, b.colors, "colours differ");
    let nbits = |n: &Option<Vec<Vector3<f32>>>| {
        n.as_ref().map(|v| v.iter().flat_map(|q| q.iter().map(|x| x.to_bits()).collect::<Vec<_>>()).collect::<Vec<_>>())
    };
    assert_eq!(nbits(&a.normals), nbits(&b.normals), "normals differ");
}
