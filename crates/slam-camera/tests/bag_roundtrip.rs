//! Writing bags and reading them back: KITTI re-recorded, every compression, split rosbag2
//! folders, files cut short at many offsets, and random corruption (never a panic).

#![allow(clippy::unwrap_used)]

use std::path::Path;

use image::{GrayImage, Luma, Rgb, RgbImage};
use slam_camera::bag::{
    BagCompression, BagOptions, BagStereoSource, BagWriter, BagWriterOptions, bag_info, record_source,
};
use slam_camera::{FrameImage, StereoRig, StereoSource, open_kitti, require_data};

fn rig(w: u32, h: u32) -> StereoRig {
    StereoRig::new(400.0, 401.0, w as f64 / 2.0, h as f64 / 2.0, 0.25, w, h).unwrap()
}

/// Deterministic synthetic stereo pair `i` (grey or colour).
fn synthetic(i: usize, w: u32, h: u32, colour: bool) -> (FrameImage, FrameImage) {
    let px = |x: u32, y: u32, s: usize| ((x * 7 + y * 13 + s as u32 * 29) % 251) as u8;
    if colour {
        let l = RgbImage::from_fn(w, h, |x, y| Rgb([px(x, y, i), px(y, x, i), px(x + y, 3, i)]));
        let r = RgbImage::from_fn(w, h, |x, y| Rgb([px(x + 1, y, i), px(y, x + 1, i), px(x + y + 1, 3, i)]));
        (FrameImage::Rgb(l), FrameImage::Rgb(r))
    } else {
        let l = GrayImage::from_fn(w, h, |x, y| Luma([px(x, y, i)]));
        let r = GrayImage::from_fn(w, h, |x, y| Luma([px(x + 2, y, i)]));
        (FrameImage::Gray(l), FrameImage::Gray(r))
    }
}

/// Writes `n` synthetic frames at 20 Hz starting at 5 s.
fn write_synthetic(path: &Path, n: usize, colour: bool, options: BagWriterOptions) -> Vec<(FrameImage, FrameImage)> {
    let (w, h) = (32, 24);
    let mut writer = BagWriter::create_with(path, options).unwrap();
    let mut frames = Vec::new();
    for i in 0..n {
        let t = 5.0 + 0.05 * i as f64;
        let (l, r) = synthetic(i, w, h, colour);
        writer.write_image("/cam/left/image_raw", t, "left", &l).unwrap();
        writer.write_camera_info("/cam/left/camera_info", t, "left", &rig(w, h), false).unwrap();
        writer.write_image("/cam/right/image_raw", t, "right", &r).unwrap();
        writer.write_camera_info("/cam/right/camera_info", t, "right", &rig(w, h), true).unwrap();
        frames.push((l, r));
    }
    writer.finish().unwrap();
    frames
}

#[test]
fn kitti_clip_recorded_and_read_back_is_identical() {
    let dir = require_data!("kitti/straight_51");
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("kitti.mcap");
    let mut source = open_kitti(&dir).unwrap().truncate(0, 3);
    let mut calls = Vec::new();
    let summary = record_source(&mut source, &out, "/kitti", &mut |done, total| calls.push((done, total))).unwrap();
    assert_eq!(summary.frames, 3);
    assert_eq!(calls, [(1, Some(3)), (2, Some(3)), (3, Some(3))]);
    let truth = open_kitti(&dir).unwrap().truncate(0, 3);
    let mut back = BagStereoSource::open(&out).unwrap();
    let (a, b) = (*back.rig(), *truth.rig());
    assert_eq!((a.fx, a.fy, a.cx, a.cy, a.width, a.height), (b.fx, b.fy, b.cx, b.cy, b.width, b.height));
    assert!((a.baseline_m - b.baseline_m).abs() < 1e-12);
    assert_eq!(back.topics().left, "/kitti/left/image_rect");
    let frames: Vec<_> = back.by_ref().collect::<Result<_, _>>().unwrap();
    assert_eq!(frames.len(), 3);
    for (f, g) in frames.iter().zip(truth) {
        let g = g.unwrap();
        assert!(f.left == g.left && f.right == g.right && f.index == g.index);
        assert!((f.timestamp_s - g.timestamp_s).abs() < 1e-9);
    }
    // Ground-truth poses ride along as PoseStamped.
    let info = bag_info(&out).unwrap();
    let gt = info.topics.iter().find(|t| t.name == "/kitti/ground_truth").unwrap();
    assert_eq!((gt.message_type.as_str(), gt.message_count), ("geometry_msgs/msg/PoseStamped", 3));
}

#[test]
fn every_compression_and_colour_round_trips() {
    let tmp = tempfile::tempdir().unwrap();
    for (k, compression) in [BagCompression::Zstd, BagCompression::Lz4, BagCompression::None].into_iter().enumerate() {
        for colour in [false, true] {
            let path = tmp.path().join(format!("c{k}_{colour}.mcap"));
            // Small chunks: frames span several chunks.
            let written = write_synthetic(&path, 7, colour, BagWriterOptions { compression, chunk_size_bytes: 3000 });
            let mut source = BagStereoSource::open(&path).unwrap();
            assert_eq!(*source.rig(), rig(32, 24));
            assert_eq!(source.frame_count(), Some(7));
            assert!((source.pair_tolerance_s() - 0.025).abs() < 1e-9, "half of the 50 ms interval");
            let frames: Vec<_> = source.by_ref().collect::<Result<_, _>>().unwrap();
            assert_eq!(frames.len(), 7, "{compression:?}");
            for (i, (f, (l, r))) in frames.iter().zip(&written).enumerate() {
                assert!(f.left == *l && f.right == *r, "{compression:?} colour={colour} frame {i}");
                assert!((f.timestamp_s - (5.0 + 0.05 * i as f64)).abs() < 1e-9);
            }
            assert!(source.warnings().is_empty());
        }
    }
}

#[test]
fn rosbag2_folder_with_split_files_reads_in_listed_order() {
    let tmp = tempfile::tempdir().unwrap();
    let bag = tmp.path().join("bag");
    std::fs::create_dir(&bag).unwrap();
    let (w, h) = (32, 24);
    let mut expected = Vec::new();
    for part in 0..2 {
        let mut writer = BagWriter::create(&bag.join(format!("bag_{part}.mcap"))).unwrap();
        for i in 0..3 {
            let n = part * 3 + i;
            let (l, r) = synthetic(n, w, h, false);
            let t = n as f64 * 0.1;
            writer.write_image("/stereo/image_l", t, "l", &l).unwrap();
            writer.write_image("/stereo/image_r", t, "r", &r).unwrap();
            expected.push(l);
        }
        writer.finish().unwrap();
    }
    // No camera info in these files: a rig override is required, and the error says so.
    let err = BagStereoSource::open(&bag).unwrap_err().to_string();
    assert!(err.contains("camera_info") && err.contains("rig override"), "{err}");
    std::fs::write(
        bag.join("metadata.yaml"),
        "rosbag2_bagfile_information:\n  relative_file_paths:\n  - bag_0.mcap\n  - bag_1.mcap\n  storage_identifier: mcap\n",
    )
    .unwrap();
    let options = BagOptions { rig_override: Some(rig(w, h)), ..BagOptions::default() };
    let mut source = BagStereoSource::open_with(&bag, &options).unwrap();
    assert_eq!(source.files().len(), 2);
    let lefts: Vec<FrameImage> = source.by_ref().map(|f| f.unwrap().left).collect();
    assert_eq!(lefts, expected);
    let info = bag_info(&bag.join("metadata.yaml")).unwrap();
    assert_eq!(info.message_count, 12);
    assert_eq!(info.stereo_pair.topics.unwrap().right, "/stereo/image_r");
}

/// Where each message of a written bag ends, from the `mcap` crate's own summary reader:
/// with one message per chunk, chunk `k` ends at `chunk_start_offset + chunk_length`.
fn chunk_ends(bytes: &[u8]) -> Vec<(u64, u16, u64)> {
    let summary = mcap::Summary::read(bytes).unwrap().unwrap();
    let mut out: Vec<(u64, u16, u64)> = summary
        .chunk_indexes
        .iter()
        .filter_map(|c| {
            let channel = *c.message_index_offsets.keys().next()?;
            Some((c.message_start_time, channel, c.chunk_start_offset + c.chunk_length))
        })
        .collect();
    out.sort_by_key(|x| x.2);
    out
}

#[test]
fn files_cut_short_yield_the_complete_frames_before_the_cut() {
    let tmp = tempfile::tempdir().unwrap();
    for compression in [BagCompression::None, BagCompression::Zstd] {
        let full = tmp.path().join("full.mcap");
        // chunk_size 1: every message closes its own chunk.
        let written = write_synthetic(&full, 5, false, BagWriterOptions { compression, chunk_size_bytes: 1 });
        let bytes = std::fs::read(&full).unwrap();
        let ends = chunk_ends(&bytes);
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        let channel_of = |topic: &str| *summary.channels.iter().find(|c| c.1.topic == topic).unwrap().0;
        let (left, right, right_info) = (
            channel_of("/cam/left/image_raw"),
            channel_of("/cam/right/image_raw"),
            channel_of("/cam/right/camera_info"),
        );
        let cut_path = tmp.path().join("cut.mcap");
        let step = (bytes.len() / 37).max(1);
        let mut seen_counts = std::collections::BTreeSet::new();
        for cut in (20..bytes.len()).step_by(step).chain([ends[6].2 as usize, ends[9].2 as usize + 5]) {
            std::fs::write(&cut_path, &bytes[..cut]).unwrap();
            let complete = |ch: u16, t: u64| ends.iter().any(|e| e.0 == t && e.1 == ch && e.2 as usize <= cut);
            let stamps: Vec<u64> = (0..5).map(|i| 5_000_000_000 + 50_000_000 * i).collect();
            let pairs = stamps.iter().take_while(|&&t| complete(left, t) && complete(right, t)).count();
            let rig_known = complete(right_info, stamps[0]);
            match BagStereoSource::open(&cut_path) {
                Ok(mut source) => {
                    assert!(rig_known, "{compression:?} cut {cut}: opened without camera info");
                    let frames: Vec<_> = source.by_ref().collect::<Result<_, _>>().unwrap();
                    assert_eq!(frames.len(), pairs, "{compression:?} cut at {cut} of {}", bytes.len());
                    seen_counts.insert(pairs);
                    for (f, (l, r)) in frames.iter().zip(&written) {
                        assert!(f.left == *l && f.right == *r);
                    }
                    assert!(!source.warnings().is_empty(), "{compression:?} cut {cut}: no warning");
                }
                Err(e) => assert!(!rig_known || pairs == 0, "{compression:?} cut {cut}: {e}"),
            }
        }
        assert!(seen_counts.len() >= 4, "{compression:?}: cuts should give 1..5 frames, saw {seen_counts:?}");
    }
}

#[test]
fn the_independently_written_kitti_bag_cut_short_yields_a_prefix() {
    let bag = require_data!("mcap/kitti_straight_5_stereo.mcap");
    let bytes = std::fs::read(&bag).unwrap();
    let all: Vec<_> = BagStereoSource::open(&bag).unwrap().collect::<Result<Vec<_>, _>>().unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let cut_path = tmp.path().join("cut.mcap");
    let mut previous = 0;
    for k in 1..=8 {
        let cut = bytes.len() * k / 8 - 7;
        std::fs::write(&cut_path, &bytes[..cut]).unwrap();
        let Ok(mut source) = BagStereoSource::open(&cut_path) else {
            assert!(k <= 2, "a cut at {cut} of {} leaves camera info and images", bytes.len());
            continue;
        };
        let frames: Vec<_> = source.by_ref().collect::<Result<_, _>>().unwrap();
        assert!(frames.len() >= previous, "more data never gives fewer frames");
        previous = frames.len();
        for (f, g) in frames.iter().zip(&all) {
            assert!(f.left == g.left && f.right == g.right);
        }
        assert!(!source.warnings().is_empty());
    }
    // Each image is ~454 kB of a ~4.5 MB file: the cut at 7/8 keeps at least 4 frames.
    assert!(previous >= 4, "{previous}");
}

/// xorshift64*: a tiny deterministic generator for the corruption loop.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
}

#[test]
fn random_corruption_and_truncation_never_panic() {
    let tmp = tempfile::tempdir().unwrap();
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    let damaged = tmp.path().join("damaged.mcap");
    for compression in [BagCompression::None, BagCompression::Zstd, BagCompression::Lz4] {
        let clean = tmp.path().join("clean.mcap");
        write_synthetic(&clean, 3, true, BagWriterOptions { compression, chunk_size_bytes: 4000 });
        let bytes = std::fs::read(&clean).unwrap();
        let mut outcomes = [0usize; 2];
        for round in 0..150 {
            let mut b = bytes.clone();
            if round % 3 == 2 {
                b.truncate(rng.next() as usize % b.len());
            }
            for _ in 0..1 + rng.next() % 6 {
                let at = rng.next() as usize % b.len().max(1);
                if let Some(v) = b.get_mut(at) {
                    *v ^= 1 << (rng.next() % 8);
                }
            }
            std::fs::write(&damaged, &b).unwrap();
            let _ = bag_info(&damaged);
            match BagStereoSource::open(&damaged) {
                Ok(source) => {
                    outcomes[0] += 1;
                    for item in source.take(50) {
                        let _ = item.map(|f| f.width());
                    }
                }
                Err(e) => {
                    outcomes[1] += 1;
                    assert!(!e.to_string().is_empty());
                }
            }
        }
        assert!(outcomes[0] > 0, "{compression:?}: some damaged files still open ({outcomes:?})");
    }
}
