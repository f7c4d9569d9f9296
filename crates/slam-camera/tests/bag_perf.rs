//! Timing of reading stereo frames from bags (ignored: run in release).
//!
//! `cargo test --release -p slam-camera --test bag_perf -- --ignored --nocapture`

#![allow(clippy::unwrap_used)]

use std::path::Path;
use std::time::Instant;

use slam_camera::bag::{BagCompression, BagStereoSource, BagWriter, BagWriterOptions};
use slam_camera::{StereoSource, open_kitti, require_data};

/// Median and minimum time per stereo frame (read, decode, pair) over `rounds` passes.
fn time_per_frame(path: &Path, rounds: usize) -> (f64, f64, usize) {
    let mut per_frame = Vec::with_capacity(rounds);
    let mut frames = 0;
    for _ in 0..rounds {
        let mut source = BagStereoSource::open(path).unwrap();
        let start = Instant::now();
        frames = 0;
        for f in source.by_ref() {
            std::hint::black_box(f.unwrap());
            frames += 1;
        }
        per_frame.push(start.elapsed().as_secs_f64() / frames.max(1) as f64);
    }
    per_frame.sort_by(f64::total_cmp);
    (per_frame[rounds / 2] * 1e3, per_frame[0] * 1e3, frames)
}

#[test]
#[ignore = "timing: run in release with --ignored --nocapture"]
fn kitti_sized_mono8_pairs_decode_in_under_a_millisecond() {
    let bag = require_data!("mcap/kitti_straight_5_stereo.mcap");
    let (median, min, n) = time_per_frame(&bag, 40);
    println!(
        "rosbags KITTI bag (uncompressed chunks), {n} frames 1226x370 mono8: median {median:.3} ms/pair, min {min:.3}"
    );
    let kitti = open_kitti(&require_data!("kitti/straight_51")).unwrap().truncate(0, 10);
    let rig = *kitti.rig();
    let frames: Vec<_> = kitti.map(|f| f.unwrap()).collect();
    let tmp = tempfile::tempdir().unwrap();
    for compression in [BagCompression::None, BagCompression::Lz4, BagCompression::Zstd] {
        let path = tmp.path().join(format!("{compression:?}.mcap"));
        let mut w = BagWriter::create_with(&path, BagWriterOptions { compression, ..Default::default() }).unwrap();
        for f in &frames {
            let t = f.timestamp_s;
            w.write_image("/l/image", t, "l", &f.left).unwrap();
            w.write_camera_info("/l/camera_info", t, "l", &rig, false).unwrap();
            w.write_image("/r/image", t, "r", &f.right).unwrap();
            w.write_camera_info("/r/camera_info", t, "r", &rig, true).unwrap();
        }
        w.finish().unwrap();
        let (median, min, n) = time_per_frame(&path, 20);
        let size = std::fs::metadata(&path).unwrap().len();
        println!("BagWriter {compression:?} ({size} bytes), {n} frames: median {median:.3} ms/pair, min {min:.3}");
        if matches!(compression, BagCompression::None) {
            assert!(median < 1.0, "uncompressed mono8 pair took {median} ms");
        }
    }
}
