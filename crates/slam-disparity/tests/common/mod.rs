//! Shared helpers of the integration tests.
#![allow(dead_code)]

use std::path::PathBuf;

use image::GrayImage;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The shared real-data folder, or `None` (with a printed reason) when absent; fails under CI=true.
pub fn data_dir() -> Option<PathBuf> {
    let dir = std::env::var_os("SLAM_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data")));
    if dir.join("middlebury").is_dir() {
        return Some(dir);
    }
    if std::env::var("CI").is_ok_and(|v| v == "true") {
        panic!("CI=true but the shared data folder {} is missing; set SLAM_DATA", dir.display());
    }
    eprintln!("skipping: shared data folder {} not found (set SLAM_DATA)", dir.display());
    None
}

/// Uniform random grey image.
pub fn random_image(w: u32, h: u32, seed: u64) -> GrayImage {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    GrayImage::from_fn(w, h, |_, _| image::Luma([rng.random::<u8>()]))
}
