//! Clouds from disparity and depth images: planes made by hand, real RGB-D frames with poses.
#![allow(clippy::unwrap_used)] // test helpers outside #[test] functions

mod common;

use image::{ImageBuffer, Luma};
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use slam_camera::{FrameImage, StereoRig};
use slam_cloud::{DisparityToCloud, NeighbourIndex, PinholeIntrinsics, from_depth, from_disparity};
use slam_disparity::DisparityImage;

fn rig() -> StereoRig {
    StereoRig::new(500.0, 505.0, 319.5, 239.5, 0.12, 640, 480).unwrap()
}

/// Disparity of the plane n . X = c seen from the left camera, per pixel (independent of the
/// code under test: ray-plane intersection, then d = fx*b/z).
fn plane_disparity(rig: &StereoRig, n: Vector3<f64>, c: f64) -> DisparityImage {
    let mut data = Vec::with_capacity(640 * 480);
    for v in 0..rig.height {
        for u in 0..rig.width {
            let ray = Vector3::new((f64::from(u) - rig.cx) / rig.fx, (f64::from(v) - rig.cy) / rig.fy, 1.0);
            let z = c / n.dot(&ray);
            data.push(if z > 0.0 { (rig.focal_baseline() / z) as f32 } else { f32::NAN });
        }
    }
    DisparityImage { width: rig.width, height: rig.height, data_px: data }
}

#[test]
fn fronto_parallel_and_slanted_planes_are_reconstructed_on_the_plane() {
    let rig = rig();
    for (n, c) in [(Vector3::z(), 4.0), (Vector3::new(0.3, -0.2, 1.0).normalize(), 3.0)] {
        let disp = plane_disparity(&rig, n, c);
        let cloud = from_disparity(&disp, &rig, None, &DisparityToCloud::default()).unwrap();
        assert_eq!(cloud.len(), 640 * 480);
        let pixels = cloud.pixels.as_ref().unwrap();
        // Bands of rows are converted in parallel: the points still come in row-major order.
        assert!(pixels.windows(2).all(|w| w[0] < w[1]));
        for (p, &px) in cloud.positions.iter().zip(pixels) {
            let q = p.cast::<f64>();
            assert!((n.dot(&q.coords) - c).abs() < 1e-4 * c, "off the plane: {p:?}");
            // And on the pixel's ray: it projects back to its pixel.
            let uv = rig.project(&q).unwrap();
            let (u, v) = (f64::from(px % 640), f64::from(px / 640));
            assert!((uv.x - u).abs() < 1e-3 && (uv.y - v).abs() < 1e-3);
        }
    }
}

#[test]
fn options_depth_range_stride_step_mask_and_invalid_pixels() {
    let rig = rig();
    let mut disp = plane_disparity(&rig, Vector3::z(), 4.0); // d = 60/4 = 15 px everywhere
    disp.data_px[0] = f32::NAN;
    disp.data_px[1] = -3.0;
    disp.data_px[2] = f32::INFINITY;
    disp.data_px[3] = 0.0;
    disp.data_px[4] = 60.0; // 1 m
    let all = from_disparity(&disp, &rig, None, &DisparityToCloud::default()).unwrap();
    assert_eq!(all.len(), 640 * 480 - 4);
    assert!(all.positions.iter().all(|p| p.coords.iter().all(|v| v.is_finite())));
    let near = DisparityToCloud { min_depth_m: 2.0, ..Default::default() };
    assert_eq!(from_disparity(&disp, &rig, None, &near).unwrap().len(), 640 * 480 - 5);
    let far = DisparityToCloud { max_depth_m: 2.0, ..Default::default() };
    assert_eq!(from_disparity(&disp, &rig, None, &far).unwrap().pixels, Some(vec![4]));
    let strided = DisparityToCloud { stride: 7, ..Default::default() };
    let s = from_disparity(&disp, &rig, None, &strided).unwrap();
    assert_eq!(s.len(), (640usize * 480 - 4).div_ceil(7));
    assert_eq!(s.pixels.as_ref().unwrap()[..2], [4, 11]);
    let stepped = DisparityToCloud { pixel_step: 4, ..Default::default() };
    let s = from_disparity(&disp, &rig, None, &stepped).unwrap();
    assert_eq!(s.len(), 160 * 120 - 1, "of the damaged pixels only 0 and 4 are on the grid, and 4 is valid");
    assert!(s.pixels.unwrap().iter().all(|p| (p % 640) % 4 == 0 && (p / 640) % 4 == 0));
    let mask: Vec<bool> = (0..640 * 480).map(|i| i % 640 < 100).collect();
    let masked = DisparityToCloud { mask: Some(&mask), ..Default::default() };
    assert_eq!(from_disparity(&disp, &rig, None, &masked).unwrap().len(), 100 * 480 - 4);
    // Bad inputs.
    let short = vec![true; 10];
    assert!(from_disparity(&disp, &rig, None, &DisparityToCloud { mask: Some(&short), ..Default::default() }).is_err());
    assert!(from_disparity(&disp, &rig, None, &DisparityToCloud { stride: 0, ..Default::default() }).is_err());
    assert!(from_disparity(&disp, &rig.with_size(320, 240), None, &DisparityToCloud::default()).is_err());
}

#[test]
fn colours_come_from_the_left_image() {
    let rig = rig().with_size(4, 3);
    let disp = DisparityImage { width: 4, height: 3, data_px: vec![10.0; 12] };
    let rgb = image::RgbImage::from_fn(4, 3, |x, y| image::Rgb([x as u8 * 10, y as u8 * 20, 7]));
    let cloud = from_disparity(&disp, &rig, Some(&FrameImage::Rgb(rgb.clone())), &DisparityToCloud::default()).unwrap();
    for (c, &px) in cloud.colors.as_ref().unwrap().iter().zip(cloud.pixels.as_ref().unwrap()) {
        assert_eq!(*c, rgb.get_pixel(px % 4, px / 4).0);
    }
    let grey = image::GrayImage::from_fn(4, 3, |x, y| image::Luma([(x + 4 * y) as u8]));
    let cloud = from_disparity(&disp, &rig, Some(&FrameImage::Gray(grey)), &DisparityToCloud::default()).unwrap();
    assert_eq!(cloud.colors.unwrap()[5], [5, 5, 5]);
    let wrong = FrameImage::Gray(image::GrayImage::new(3, 3));
    assert!(from_disparity(&disp, &rig, Some(&wrong), &DisparityToCloud::default()).is_err());
}

#[test]
fn depth_image_plane_with_negative_fy() {
    let k = PinholeIntrinsics { fx: 481.2, fy: -480.0, cx: 319.5, cy: 239.5 };
    let mut depth = ImageBuffer::<Luma<u16>, Vec<u16>>::from_pixel(640, 480, Luma([10_000])); // 2 m at 5000/m
    depth.put_pixel(10, 10, Luma([0]));
    let cloud = from_depth(&depth, 5000.0, &k, None, &DisparityToCloud::default()).unwrap();
    assert_eq!(cloud.len(), 640 * 480 - 1);
    for (p, &px) in cloud.positions.iter().zip(cloud.pixels.as_ref().unwrap()) {
        let (u, v) = (f64::from(px % 640), f64::from(px / 640));
        assert_eq!(p.z, 2.0);
        // Negative fy: rows below the principal point get negative y.
        let want_y = (v - 239.5) * 2.0 / -480.0;
        assert!((f64::from(p.y) - want_y).abs() < 1e-5 && (f64::from(p.x) - (u - 319.5) * 2.0 / 481.2).abs() < 1e-5);
    }
}

fn read_pose(text: &str) -> Isometry3<f64> {
    let v: Vec<f64> = text.split_whitespace().map(|t| t.parse().unwrap()).collect();
    let q = UnitQuaternion::from_quaternion(Quaternion::new(v[6], v[3], v[4], v[5]));
    Isometry3::from_parts(Translation3::new(v[0], v[1], v[2]), q)
}

/// Median distance from the points of `a` to their nearest neighbour in `b`.
fn median_nn(a: &slam_cloud::PointCloud, b: &slam_cloud::PointCloud) -> f32 {
    let index = NeighbourIndex::build(&b.positions).unwrap();
    let mut d: Vec<f32> = a.positions.iter().step_by(7).map(|p| index.knn(p, 1)[0].distance_sq_m2.sqrt()).collect();
    d.sort_by(f32::total_cmp);
    d[d.len() / 2]
}

/// Two overlapping frames with ground-truth poses: their clouds must coincide in the world frame, and
/// the sign convention of fy must matter (flipping it breaks the overlap).
fn check_rgbd_pair(
    dir: &std::path::Path,
    files: [(&str, &str); 2],
    poses: [Isometry3<f64>; 2],
    k: PinholeIntrinsics,
    scale: f32,
) {
    let mut clouds = Vec::new();
    for flip in [false, true] {
        let kk = if flip { PinholeIntrinsics { fy: -k.fy, ..k } } else { k };
        let mut pair = Vec::new();
        for ((dep, col), pose) in files.iter().zip(&poses) {
            let depth = image::open(dir.join(dep)).unwrap().into_luma16();
            let colour = image::open(dir.join(col)).unwrap().into_rgb8();
            let opts = DisparityToCloud { max_depth_m: 4.0, pixel_step: 2, ..Default::default() };
            let mut cloud = from_depth(&depth, scale, &kk, Some(&colour), &opts).unwrap();
            let valid = depth
                .enumerate_pixels()
                .filter(|(x, y, p)| x % 2 == 0 && y % 2 == 0 && p.0[0] > 0 && f32::from(p.0[0]) / scale <= 4.0)
                .count();
            assert_eq!(cloud.len(), valid, "one point per valid depth pixel");
            cloud.transform(pose);
            pair.push(cloud);
        }
        clouds.push(median_nn(&pair[1], &pair[0]));
    }
    eprintln!("{}: median NN distance {:.4} m (fy flipped: {:.4} m)", dir.display(), clouds[0], clouds[1]);
    assert!(clouds[0] < 0.015, "frames do not overlap: {} m", clouds[0]);
    assert!(clouds[1] > 2.0 * clouds[0], "the fy sign made no difference");
}

#[test]
fn real_rgbd_frames_overlap_in_the_world_frame() {
    let Some(data) = common::data_dir() else { return };
    let icl = data.join("rgbd/icl_nuim_5");
    let poses: Vec<Isometry3<f64>> =
        std::fs::read_to_string(icl.join("pose.txt")).unwrap().lines().map(read_pose).collect();
    let k = PinholeIntrinsics { fx: 481.2, fy: -480.0, cx: 319.5, cy: 239.5 };
    check_rgbd_pair(
        &icl,
        [("depth/1.png", "color/1.png"), ("depth/5.png", "color/5.png")],
        [poses[0], poses[4]],
        k,
        5000.0,
    );
    let tum = data.join("rgbd/tum_fr1_xyz_pair");
    let pose = |f: &str| read_pose(&std::fs::read_to_string(tum.join(f)).unwrap());
    let k = PinholeIntrinsics { fx: 517.3, fy: 516.5, cx: 318.6, cy: 255.3 };
    check_rgbd_pair(
        &tum,
        [("dep_prev.png", "img_prev.png"), ("dep_curr.png", "img_curr.png")],
        [pose("pose_prev.txt"), pose("pose_curr.txt")],
        k,
        5000.0,
    );
}
