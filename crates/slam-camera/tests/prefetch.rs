//! The read-ahead adapter yields exactly what its source yields, in order.

#![allow(clippy::unwrap_used)]

use slam_camera::{Prefetched, StereoSource, open_folder, open_kitti, require_data};

fn write_png(path: &std::path::Path, w: u32, h: u32, seed: u32) {
    image::GrayImage::from_fn(w, h, |x, y| image::Luma([(x * 7 + y * 3 + seed * 11) as u8])).save(path).unwrap();
}

#[test]
fn prefetched_folder_gives_the_same_frames_and_errors_in_order() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir_all(dir.path().join("left")).unwrap();
    std::fs::create_dir_all(dir.path().join("right")).unwrap();
    for i in 0..6 {
        write_png(&dir.path().join(format!("left/{i:06}.png")), 16, 12, i);
        if i != 3 {
            write_png(&dir.path().join(format!("right/{i:06}.png")), 16, 12, i + 100);
        }
    }
    let rig = slam_camera::StereoRig::new(20.0, 20.0, 8.0, 6.0, 0.1, 16, 12).unwrap();
    std::fs::write(dir.path().join("rig.toml"), rig.to_toml_string()).unwrap();
    let direct: Vec<_> = open_folder(dir.path(), None).unwrap().collect();
    for depth in [1, 2, 8] {
        let source = Prefetched::new(Box::new(open_folder(dir.path(), None).unwrap()), depth).unwrap();
        assert_eq!(source.rig(), &rig);
        assert_eq!(source.frame_count(), Some(6));
        let ahead: Vec<_> = source.collect();
        assert_eq!(ahead.len(), direct.len());
        for (a, d) in ahead.iter().zip(&direct) {
            match (a, d) {
                (Ok(a), Ok(d)) => {
                    assert_eq!(a.index, d.index);
                    assert_eq!(a.left, d.left);
                    assert_eq!(a.right, d.right);
                }
                (Err(a), Err(d)) => assert_eq!(a.to_string(), d.to_string()),
                _ => panic!("prefetched {a:?} vs direct {d:?}"),
            }
        }
    }
}

#[test]
fn dropping_a_prefetched_source_early_stops_its_reader() {
    let dir = require_data!("kitti/straight_51");
    let kitti = open_kitti(&dir).unwrap();
    let truth = kitti.ground_truth().map(<[_]>::to_vec);
    let mut source = Prefetched::new(Box::new(kitti), Prefetched::DEFAULT_DEPTH).unwrap();
    assert_eq!(source.ground_truth().map(<[_]>::to_vec), truth);
    let first = source.next().unwrap().unwrap();
    assert_eq!(first.index, 0);
    // The reader is blocked on a full queue here; dropping must not hang.
    drop(source);
}
