//! Matcher throughput: 640x480 / 64 disparities and KITTI-size 1226x370 / 128 disparities, raw SAD and full
#![allow(missing_docs)] // criterion_group! generates undocumented items
//! validation, on 1 thread and on all threads. Uses the KITTI frame from SLAM_DATA when present, else a
//! synthetic random-texture pair.

use std::hint::black_box;
use std::path::PathBuf;

use criterion::{Criterion, criterion_group, criterion_main};
use image::GrayImage;
use slam_disparity::{Matcher, MatcherParams};

/// Random texture and a copy shifted by `d` pixels.
fn synthetic(w: u32, h: u32, d: u32) -> (GrayImage, GrayImage) {
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 24) as u8
    };
    let tex = GrayImage::from_fn(w + d, h, |_, _| image::Luma([next()]));
    let left = GrayImage::from_fn(w, h, |x, y| *tex.get_pixel(x, y));
    let right = GrayImage::from_fn(w, h, |x, y| *tex.get_pixel(x + d, y));
    (left, right)
}

fn kitti_or_synthetic() -> (GrayImage, GrayImage, &'static str) {
    let dir = std::env::var_os("SLAM_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data")))
        .join("kitti/straight_51");
    let load = |side: &str| image::open(dir.join(side).join("000000.png")).ok().map(|i| i.to_luma8());
    match (load("image_l"), load("image_r")) {
        (Some(l), Some(r)) => (l, r, "kitti"),
        _ => {
            let (l, r) = synthetic(1226, 370, 20);
            (l, r, "synthetic")
        }
    }
}

fn bench(c: &mut Criterion) {
    let (l640, r640) = synthetic(640, 480, 17);
    let (lk, rk, kind) = kitti_or_synthetic();
    let all = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    let cases = [
        ("640x480_d64_raw", &l640, &r640, MatcherParams::raw(9, 64)),
        ("640x480_d64_full", &l640, &r640, MatcherParams::default()),
        ("1226x370_d128_full", &lk, &rk, MatcherParams { num_disparities: 128, ..MatcherParams::default() }),
    ];
    let mut group = c.benchmark_group("matcher");
    group.sample_size(20);
    for (name, l, r, params) in cases {
        for threads in [1, all] {
            let pool = match rayon::ThreadPoolBuilder::new().num_threads(threads).build() {
                Ok(p) => p,
                Err(_) => continue,
            };
            let Ok(mut m) = Matcher::new(params) else { continue };
            let mut out = slam_disparity::DisparityImage::new_invalid(0, 0);
            let id = format!("{name}_{kind}_{threads}t");
            group.bench_function(id.as_str(), |b| {
                pool.install(|| b.iter(|| black_box(m.compute_into(l, r, &mut out).is_ok())));
            });
        }
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
