//! Bad input gives one clear error naming the file, never a panic.

#![allow(clippy::unwrap_used)]

use slam_camera::{FrameImage, StereoFrame, open_folder, open_kitti};

fn write_png(path: &std::path::Path, w: u32, h: u32) {
    image::GrayImage::from_fn(w, h, |x, y| image::Luma([(x * 7 + y * 3) as u8])).save(path).unwrap();
}

#[test]
fn missing_folder_is_an_io_error_naming_it() {
    let err = open_kitti(std::path::Path::new("/nonexistent/seq")).unwrap_err().to_string();
    assert!(err.contains("/nonexistent/seq"), "{err}");
}

#[test]
fn images_of_different_sizes_are_rejected() {
    let left = FrameImage::Gray(image::GrayImage::new(10, 8));
    let right = FrameImage::Gray(image::GrayImage::new(10, 9));
    let err = StereoFrame::new(3, 0.0, left, right).unwrap_err().to_string();
    assert!(err.contains("frame 3") && err.contains("10x8") && err.contains("10x9"), "{err}");
}

#[test]
fn folder_with_missing_right_image_and_mismatched_sizes() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir_all(dir.path().join("left")).unwrap();
    std::fs::create_dir_all(dir.path().join("right")).unwrap();
    for i in 0..3 {
        write_png(&dir.path().join(format!("left/{i:06}.png")), 16, 12);
    }
    write_png(&dir.path().join("right/000000.png"), 16, 12);
    write_png(&dir.path().join("right/000002.png"), 16, 10);
    let rig = slam_camera::StereoRig::new(20.0, 20.0, 8.0, 6.0, 0.1, 16, 12).unwrap();
    std::fs::write(dir.path().join("rig.toml"), rig.to_toml_string()).unwrap();
    let seq = open_folder(dir.path(), None).unwrap();
    let frames: Vec<_> = seq.collect();
    assert_eq!(frames.len(), 3);
    assert!(frames[0].is_ok());
    let e1 = frames[1].as_ref().unwrap_err().to_string();
    assert!(e1.contains("000001.png") && e1.contains("right image is missing"), "{e1}");
    let e2 = frames[2].as_ref().unwrap_err().to_string();
    assert!(e2.contains("000002.png") && e2.contains("16x12") && e2.contains("16x10"), "{e2}");
}

#[test]
fn kitti_with_truncated_calib_or_bad_poses_names_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    for sub in ["image_0", "image_1"] {
        std::fs::create_dir_all(dir.path().join(sub)).unwrap();
        for i in 0..2 {
            write_png(&dir.path().join(format!("{sub}/{i:06}.png")), 16, 12);
        }
    }
    std::fs::write(dir.path().join("calib.txt"), "P0: 20 0 8 0 0 20 6 0 0 0 1 0\nP1: 20 0 8").unwrap();
    let err = open_kitti(dir.path()).unwrap_err().to_string();
    assert!(err.contains("calib.txt:2"), "{err}");
    let rig = slam_camera::StereoRig::new(20.0, 20.0, 8.0, 6.0, 0.1, 16, 12).unwrap();
    std::fs::write(dir.path().join("calib.txt"), rig.to_kitti_calib()).unwrap();
    std::fs::write(dir.path().join("poses.txt"), "1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 0 0 1 0 0 0 0 1 zero\n").unwrap();
    let err = open_kitti(dir.path()).unwrap_err().to_string();
    assert!(err.contains("poses.txt:2") && err.contains("'zero'"), "{err}");
    std::fs::write(dir.path().join("poses.txt"), "1 0 0 0 0 1 0 0 0 0 1 0\n").unwrap();
    let err = open_kitti(dir.path()).unwrap_err().to_string();
    assert!(err.contains("1 poses for 2 frames"), "{err}");
    std::fs::remove_file(dir.path().join("poses.txt")).unwrap();
    let seq = open_kitti(dir.path()).unwrap();
    assert_eq!(seq.len(), 2);
    assert!((seq.rig.baseline_m - 0.1).abs() < 1e-12);
}
