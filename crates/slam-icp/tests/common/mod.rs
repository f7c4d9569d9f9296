//! Synthetic scenes shared by the integration tests.
#![allow(dead_code)]

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use slam_cloud::PointCloud;

/// A bumpy, non-degenerate surface patch (2 m x 2 m) with colours that vary with position.
pub fn bumpy_surface(n_side: usize, seed: u64) -> PointCloud {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut positions = Vec::with_capacity(n_side * n_side);
    let mut colors = Vec::with_capacity(n_side * n_side);
    for i in 0..n_side {
        for j in 0..n_side {
            let x = -1.0 + 2.0 * (i as f32 + rng.random_range(-0.3..0.3)) / n_side as f32;
            let y = -1.0 + 2.0 * (j as f32 + rng.random_range(-0.3..0.3)) / n_side as f32;
            let z = 0.3 * (2.0 * x).sin() * (3.0 * y).cos() + 0.2 * x * x - 0.15 * y;
            positions.push(Point3::new(x, y, z));
            let r = (128.0 + 120.0 * (3.0 * x).sin()) as u8;
            let g = (128.0 + 120.0 * (2.0 * y).cos()) as u8;
            let b = (128.0 + 100.0 * (4.0 * z).sin()) as u8;
            colors.push([r, g, b]);
        }
    }
    PointCloud { positions, colors: Some(colors), ..PointCloud::default() }
}

/// Points on the plane z = 0 (1 m extent), or on two parallel planes z = 0 and z = 1 when
/// `corridor` (walls of a corridor along x and y).
pub fn planes(n_side: usize, corridor: bool, seed: u64) -> PointCloud {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut positions = Vec::new();
    let layers: &[f32] = if corridor { &[0.0, 1.0] } else { &[0.0] };
    for &z in layers {
        for _ in 0..n_side * n_side {
            positions.push(Point3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), z));
        }
    }
    PointCloud::from_positions(positions)
}

/// A seeded random rigid transform with rotation angle `angle_rad` about a random axis and
/// translation of length `translation_m` in a random direction.
pub fn random_transform(angle_rad: f64, translation_m: f64, seed: u64) -> Isometry3<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut unit = || {
        let v = Vector3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
        v.normalize()
    };
    let axis = unit();
    let dir = unit();
    Isometry3::from_parts(Translation3::from(dir * translation_m), UnitQuaternion::from_scaled_axis(axis * angle_rad))
}

/// Rotation angle (rad) and translation norm (m) of `a^-1 b`.
pub fn pose_error(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    let d = a.inverse() * b;
    (d.rotation.angle(), d.translation.vector.norm())
}

/// The shared data folder (SLAM_DATA or the default next to the workspace), or `None`
/// with a printed reason when absent (and a panic when CI=true).
pub fn data_dir() -> Option<std::path::PathBuf> {
    let dir = std::env::var("SLAM_DATA")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|_| std::path::PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data")));
    if dir.is_dir() {
        Some(dir)
    } else if std::env::var("CI").is_ok_and(|v| v == "true") {
        panic!("shared data folder {} is missing (CI=true requires it)", dir.display());
    } else {
        eprintln!("skipping: shared data folder {} not found (set SLAM_DATA)", dir.display());
        None
    }
}

/// Intensity painted on the plane z = 0 of [`painted_plane`]: smooth blobs about 0.2 m across.
pub fn paint(x: f32, y: f32) -> f32 {
    use std::f32::consts::TAU;
    0.5 + 0.2 * (TAU * x / 0.5).sin() * (TAU * y / 0.4).cos() + 0.1 * (TAU * (x + y) / 0.3).sin()
}

/// `n` random points on the plane z = 0 ([-1, 1] squared) after `T_cloud_plane`, grey with the
/// intensity [`paint`] of their position on the plane: a flat, textured wall seen from the
/// cloud's frame.
#[allow(non_snake_case)]
pub fn painted_plane(n: usize, T_cloud_plane: &Isometry3<f64>, seed: u64) -> PointCloud {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let t: Isometry3<f32> = nalgebra::convert(*T_cloud_plane);
    let mut positions = Vec::with_capacity(n);
    let mut colors = Vec::with_capacity(n);
    for _ in 0..n {
        let (x, y) = (rng.random_range(-1.0f32..1.0), rng.random_range(-1.0f32..1.0));
        positions.push(t * Point3::new(x, y, 0.0));
        let grey = (paint(x, y) * 255.0).round().clamp(0.0, 255.0) as u8;
        colors.push([grey; 3]);
    }
    PointCloud { positions, colors: Some(colors), ..PointCloud::default() }
}
