//! Bad bags give errors that name the topic and message index (and never panic).

#![allow(clippy::unwrap_used)]

use std::path::Path;

use image::{GrayImage, Luma};
use slam_camera::bag::cdr::CdrWriter;
use slam_camera::bag::schemas::IMAGE;
use slam_camera::bag::{BagOptions, BagStereoSource, BagWriter, bag_info};
use slam_camera::{Error, FrameImage, StereoRig};

fn gray(w: u32, h: u32) -> FrameImage {
    FrameImage::Gray(GrayImage::from_fn(w, h, |x, y| Luma([(x ^ y) as u8])))
}

fn rig() -> StereoRig {
    StereoRig::new(100.0, 100.0, 4.0, 3.0, 0.1, 8, 6).unwrap()
}

/// An Image message with an arbitrary encoding string (the writer only writes mono8/rgb8).
fn raw_image(t: f64, encoding: &str, w: u32, h: u32, step: u32, data: &[u8]) -> Vec<u8> {
    let mut c = CdrWriter::new();
    c.i32(t as i32).u32(((t.fract()) * 1e9).round() as u32).string("cam");
    c.u32(h).u32(w).string(encoding).u8(0).u32(step).bytes(data);
    c.finish()
}

fn write_bag(path: &Path, frames: usize, mut right_image: impl FnMut(usize, &mut BagWriter, f64)) {
    let mut writer = BagWriter::create(path).unwrap();
    for i in 0..frames {
        let t = 1.0 + 0.1 * i as f64;
        writer.write_image("/s/left/image", t, "l", &gray(8, 6)).unwrap();
        writer.write_camera_info("/s/left/camera_info", t, "l", &rig(), false).unwrap();
        right_image(i, &mut writer, t);
        writer.write_camera_info("/s/right/camera_info", t, "r", &rig(), true).unwrap();
    }
    writer.finish().unwrap();
}

fn bag_error(e: &Error) -> (&str, usize, &str) {
    match e {
        Error::Bag { topic, index, message, .. } => (topic.as_str(), *index, message.as_str()),
        other => panic!("expected a Bag error, got {other}"),
    }
}

#[test]
fn unknown_encoding_names_topic_and_message_index() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("yuv.mcap");
    write_bag(&path, 3, |i, w, t| {
        let msg =
            if i == 1 { raw_image(t, "yuv422", 8, 6, 16, &[0; 96]) } else { raw_image(t, "mono8", 8, 6, 8, &[9; 48]) };
        w.write_cdr("/s/right/image", IMAGE, t, &msg).unwrap();
    });
    let results: Vec<_> = BagStereoSource::open(&path).unwrap().collect();
    assert_eq!(results.len(), 3, "the bad frame is an Err item, the others still come");
    assert!(results[0].is_ok() && results[2].is_ok());
    let err = results[1].as_ref().unwrap_err();
    let (topic, index, message) = bag_error(err);
    assert_eq!((topic, index), ("/s/right/image", 1));
    assert!(message.contains("unknown image encoding 'yuv422'"), "{message}");
    let text = err.to_string();
    assert!(text.contains("/s/right/image") && text.contains("message 1"), "{text}");
}

#[test]
fn left_right_size_mismatch_names_topic_and_index() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("mismatch.mcap");
    write_bag(&path, 2, |i, w, t| {
        let img = if i == 0 { gray(8, 6) } else { gray(10, 6) };
        w.write_image("/s/right/image", t, "r", &img).unwrap();
    });
    let results: Vec<_> = BagStereoSource::open(&path).unwrap().collect();
    assert!(results[0].is_ok());
    let (topic, index, message) = bag_error(results[1].as_ref().unwrap_err());
    assert_eq!((topic, index), ("/s/right/image", 1));
    assert!(message.contains("10x6") && message.contains("8x6"), "{message}");
}

#[test]
fn missing_camera_info_is_one_clear_error_and_a_rig_override_fixes_it() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("noinfo.mcap");
    let mut writer = BagWriter::create(&path).unwrap();
    for i in 0..2 {
        writer.write_image("/left/image", i as f64, "l", &gray(8, 6)).unwrap();
        writer.write_image("/right/image", i as f64, "r", &gray(8, 6)).unwrap();
    }
    writer.finish().unwrap();
    let err = BagStereoSource::open(&path).unwrap_err();
    let (topic, _, message) = bag_error(&err);
    assert_eq!(topic, "/left/image");
    assert!(message.contains("no camera_info") && message.contains("rig override"), "{message}");
    let options = BagOptions { rig_override: Some(rig()), ..BagOptions::default() };
    let frames: Vec<_> = BagStereoSource::open_with(&path, &options).unwrap().collect::<Result<_, _>>().unwrap();
    assert_eq!(frames.len(), 2);
    // A rig for another image size is caught per frame, naming the topic.
    let small = StereoRig { width: 4, ..rig() };
    let options = BagOptions { rig_override: Some(small), ..BagOptions::default() };
    let first = BagStereoSource::open_with(&path, &options).unwrap().next().unwrap().unwrap_err();
    assert_eq!(bag_error(&first).0, "/left/image");
}

#[test]
fn garbage_messages_and_unrelated_bags_are_errors() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("garbage.mcap");
    write_bag(&path, 2, |i, w, t| {
        // Message 0 is not even CDR; message 1 claims more pixels than it holds.
        let msg = if i == 0 { vec![7u8; 3] } else { raw_image(t, "mono8", 8, 6, 8, &[1; 20]) };
        w.write_cdr("/s/right/image", IMAGE, t, &msg).unwrap();
    });
    let results: Vec<_> = BagStereoSource::open(&path).unwrap().collect();
    let (topic, index, _) = bag_error(results[0].as_ref().unwrap_err());
    assert_eq!((topic, index), ("/s/right/image", 0));
    assert_eq!(results.len(), 2);
    let (topic, index, message) = bag_error(results[1].as_ref().unwrap_err());
    assert_eq!((topic, index), ("/s/right/image", 1));
    assert!(message.contains("needs 48 bytes"), "{message}");
    // The rosbag2 fixtures have no images: the error lists what is there.
    if let Ok(talker) = slam_camera::shared_data::locate("mcap/ros2_talker.mcap") {
        let err = BagStereoSource::open(&talker).unwrap_err().to_string();
        assert!(err.contains("no image topics") && err.contains("/rosout"), "{err}");
    }
    std::fs::write(tmp.path().join("not.mcap"), b"hello world, not a bag").unwrap();
    assert!(BagStereoSource::open(&tmp.path().join("not.mcap")).is_err());
    assert!(bag_info(&tmp.path().join("missing.mcap")).is_err());
}
