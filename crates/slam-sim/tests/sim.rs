//! End-to-end checks of the renderer against its own geometry and of the presets' paths.
#![allow(clippy::unwrap_used)] // test helpers outside #[test] functions

use nalgebra::{Point3, Vector3};
use slam_camera::{StereoRig, StereoSource};
use slam_sim::{Preset, Sequence, SimConfig, right_camera_pose, shade_pixel};

fn small(frames: Option<usize>, noise_sigma: f64) -> SimConfig {
    SimConfig { width: 160, height: 120, frames, noise_sigma, occlusion_mask: true, ..SimConfig::default() }
}

#[test]
fn same_seed_same_bytes_other_seed_other_bytes() {
    let cfg = small(Some(4), 2.0);
    let a = Preset::Lateral.sequence(&cfg).unwrap().frame(2).unwrap();
    let b = Preset::Lateral.sequence(&cfg).unwrap().frame(2).unwrap();
    assert_eq!(a.left, b.left);
    assert_eq!(a.right, b.right);
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&a.disparity_px), bits(&b.disparity_px));
    assert_eq!(a.occluded_in_right, b.occluded_in_right);
    let c = Preset::Lateral.sequence(&SimConfig { seed: 7, ..cfg.clone() }).unwrap().frame(2).unwrap();
    assert_ne!(a.left, c.left, "another seed must give another scene");
    // Random access: frame 2 does not depend on what was rendered before; noise differs per frame.
    let seq = Preset::Lateral.sequence(&cfg).unwrap();
    let _ = seq.frame(3).unwrap();
    assert_eq!(seq.frame(2).unwrap().left, a.left);
    assert_ne!(seq.frame(1).unwrap().left, a.left);
}

/// Every sampled pixel's (u, v, d), back-projected and moved by the pose, lies on a scene
/// surface; the right camera's ray through (u - d, v) meets the same point and colour unless
/// the occlusion mask says something is in front, in which case that ray stops earlier.
fn check_geometry(seq: &Sequence, index: usize) {
    let rig: StereoRig = *seq.rig();
    let frame = seq.frame(index).unwrap();
    let mask = frame.occluded_in_right.clone().unwrap();
    let pose = frame.T_world_camera;
    let right_pose = right_camera_pose(&rig, &pose);
    let scene = seq.scene();
    let (mut checked, mut visible, mut occluded) = (0, 0, 0);
    for v in (0..rig.height).step_by(5) {
        for u in (0..rig.width).step_by(5) {
            let i = (v * rig.width + u) as usize;
            let d = f64::from(frame.disparity_px[i]);
            if !d.is_finite() {
                continue;
            }
            checked += 1;
            let p_cam = rig.back_project(f64::from(u), f64::from(v), d).unwrap();
            assert!((p_cam.z - f64::from(frame.depth_m[i])).abs() < 1e-5 * p_cam.z);
            let p_world = pose * p_cam;
            let nearest = (0..scene.objects().len())
                .map(|k| scene.distance_to_surface(k, &p_world).unwrap())
                .fold(f64::INFINITY, f64::min);
            assert!(nearest < 1e-4, "{} frame {index} pixel ({u},{v}): {nearest} m off any surface", seq.name());
            // Noise-free rendering: the image holds exactly what the pixel sees.
            let (left_hit, left_rgb) = shade_pixel(scene, &rig, &pose, f64::from(u), f64::from(v)).unwrap();
            assert_eq!(frame.left.get_pixel(u, v).0, left_rgb);
            let Some((hit, right_rgb)) = shade_pixel(scene, &rig, &right_pose, f64::from(u) - d, f64::from(v)) else {
                panic!("right ray through ({}, {v}) hits nothing", f64::from(u) - d);
            };
            if mask[i] {
                occluded += 1;
                assert!(hit.t < p_cam.z * (1.0 - 1e-5), "occluded pixel ({u},{v}) but the right ray reaches it");
            } else {
                visible += 1;
                assert!((hit.point_world - p_world).norm() < 1e-4, "({u},{v}): right ray misses the point");
                if hit.object != left_hit.object {
                    // Where two objects meet, the point lies on both: then colours may differ.
                    let on_left_object = scene.distance_to_surface(left_hit.object, &hit.point_world).unwrap();
                    assert!(on_left_object < 1e-4, "({u},{v}): another object, {on_left_object} m away");
                    continue;
                }
                for k in 0..3 {
                    let diff = (i32::from(left_rgb[k]) - i32::from(right_rgb[k])).abs();
                    assert!(diff <= 1, "({u},{v}) colour {left_rgb:?} left vs {right_rgb:?} right");
                }
            }
        }
    }
    assert!(checked > 600 && visible > occluded, "{checked} checked, {visible} visible, {occluded} occluded");
}

#[test]
fn disparity_reprojects_onto_surfaces_and_right_view_agrees() {
    for preset in Preset::ALL {
        let seq = preset.sequence(&small(Some(9), 0.0)).unwrap();
        check_geometry(&seq, 0);
        check_geometry(&seq, 5);
    }
}

#[test]
fn right_image_matches_left_at_ground_truth_disparity() {
    // On the actual images: left(u, v) vs right(round(u - d), v) is far closer than a wrong shift.
    let seq = Preset::Lateral.sequence(&SimConfig { width: 320, height: 240, ..small(Some(2), 0.0) }).unwrap();
    let f = seq.frame(0).unwrap();
    let mask = f.occluded_in_right.clone().unwrap();
    let (w, h) = (f.width(), f.height());
    let mut err = [0.0f64; 2];
    let mut n = 0usize;
    for v in 0..h {
        for u in 0..w {
            let i = (v * w + u) as usize;
            let d = f64::from(f.disparity_px[i]);
            let ur = (f64::from(u) - d).round();
            if !d.is_finite() || mask[i] || ur < 4.0 || ur >= f64::from(w) - 4.0 {
                continue;
            }
            let l = f.left.get_pixel(u, v).0;
            for (e, shift) in err.iter_mut().zip([0.0, 3.0]) {
                let r = f.right.get_pixel((ur + shift) as u32, v).0;
                *e += (0..3).map(|k| (f64::from(l[k]) - f64::from(r[k])).abs()).sum::<f64>() / 3.0;
            }
            n += 1;
        }
    }
    let (right, wrong) = (err[0] / n as f64, err[1] / n as f64);
    assert!(n > 50_000 && right < 0.4 * wrong && right < 10.0, "mean abs diff {right} at d vs {wrong} at d+3 over {n}");
}

#[test]
fn preset_paths_have_the_stated_lengths() {
    let cfg = small(None, 0.0);
    let lateral = Preset::Lateral.sequence(&cfg).unwrap();
    assert_eq!(lateral.len(), 76);
    assert!((lateral.path_length_m() - 2.0).abs() < 1e-9);
    let last = lateral.poses()[75];
    assert!((last.translation.vector - Vector3::new(2.0, 0.0, 0.0)).norm() < 1e-12);
    assert!(last.rotation.angle() < 1e-12);

    let frontal = Preset::Frontal.sequence(&cfg).unwrap();
    assert_eq!(frontal.len(), 60);
    assert!((frontal.path_length_m() - 1.5).abs() < 1e-9);
    assert!((frontal.poses()[59].translation.vector - Vector3::new(0.0, 0.0, 1.5)).norm() < 1e-12);

    let circle = Preset::Circle.sequence(&cfg).unwrap();
    let poses = circle.poses();
    assert_eq!(poses.len(), 181);
    assert!(poses[0].translation.vector.norm() < 1e-15 && poses[0].rotation.angle() < 1e-15, "first pose is identity");
    for lap_end in [90, 180] {
        let delta = poses[0].inverse() * poses[lap_end];
        assert!(delta.translation.vector.norm() < 1e-9 && delta.rotation.angle() < 1e-9, "lap end {lap_end}");
    }
    // Diameter 3 m: the widest pair of camera centres; the centre of the circle is 1.5 m behind.
    let centre = Point3::new(0.0, 0.0, -1.5);
    let widest = poses.iter().map(|p| (p.translation.vector - poses[0].translation.vector).norm()).fold(0.0, f64::max);
    assert!((widest - 3.0).abs() < 1e-3, "{widest}");
    for p in poses {
        assert!(((Point3::from(p.translation.vector) - centre).norm() - 1.5).abs() < 1e-9);
        // Looking outward: the optical axis points away from the centre.
        let axis = p.rotation * Vector3::z();
        let radial = (Point3::from(p.translation.vector) - centre).normalize();
        assert!(axis.dot(&radial) > 1.0 - 1e-9);
    }
    // Two laps of 180 chords of 4 degrees each.
    let chords = 180.0 * 2.0 * 1.5 * (2.0f64.to_radians()).sin();
    assert!((circle.path_length_m() - chords).abs() < 1e-9);
    assert!((circle.path_length_m() - 2.0 * std::f64::consts::PI * 3.0).abs() < 0.01);
    let step = (poses[0].inverse() * poses[1]).rotation.angle().to_degrees();
    assert!((step - 4.0).abs() < 1e-9, "{step}");

    let corridor = Preset::Corridor.sequence(&cfg).unwrap();
    assert_eq!(corridor.len(), 101);
    assert!((corridor.path_length_m() - 5.0).abs() < 1e-9);

    // Frame count override keeps the path.
    let short = Preset::Lateral.sequence(&small(Some(5), 0.0)).unwrap();
    assert_eq!(short.len(), 5);
    assert!((short.path_length_m() - 2.0).abs() < 1e-9);
    assert!(Preset::Lateral.sequence(&small(Some(0), 0.0)).is_err());
}

#[test]
fn first_and_last_frames_are_textured_at_working_depths() {
    for (preset, index) in Preset::ALL.into_iter().flat_map(|p| [(p, 0), (p, 2)]) {
        let seq = preset.sequence(&small(Some(3), 0.0)).unwrap();
        let f = seq.frame(index).unwrap();
        assert!(f.textured_fraction() > 0.9, "{preset} {index}: textured fraction {}", f.textured_fraction());
        // Depth 1-8.6 m is 7-60 px of disparity on the default 640 px rig.
        let in_range = f.depth_m.iter().filter(|z| (1.0..=8.6).contains(*z)).count() as f64 / f.depth_m.len() as f64;
        let need = if preset == Preset::Corridor { 0.85 } else { 0.97 };
        assert!(in_range > need, "{preset} {index}: {in_range} of the pixels at 1-8.6 m");
        let near = f.depth_m.iter().filter(|z| **z < 0.9).count();
        assert_eq!(near, 0, "{preset} {index}: something closer than 0.9 m");
    }
}

#[test]
fn source_yields_every_frame_with_ground_truth() {
    let seq = Preset::Frontal.sequence(&small(Some(3), 1.0)).unwrap();
    let poses = seq.poses().to_vec();
    let src = seq.into_source();
    assert_eq!(src.frame_count(), Some(3));
    assert_eq!(src.ground_truth().map(<[_]>::len), Some(3));
    assert!(src.describe().contains("frontal"));
    let rig = *src.rig();
    let frames: Vec<_> = src.collect::<Result<_, _>>().unwrap();
    assert_eq!(frames.len(), 3);
    for (i, f) in frames.iter().enumerate() {
        assert_eq!(f.index, i);
        assert!(f.left.is_colour() && f.width() == rig.width && f.height() == rig.height);
        assert_eq!(f.ground_truth, Some(poses[i]));
        assert!((f.timestamp_s - 0.1 * i as f64).abs() < 1e-12);
    }
}

#[test]
fn errors_say_what_is_wrong() {
    let err = Preset::from_name("spiral").unwrap_err().to_string();
    assert!(err.contains("spiral") && err.contains("lateral, frontal, circle, corridor"), "{err}");
    assert_eq!(Preset::from_name("Circle").unwrap(), Preset::Circle);
    let zero = SimConfig { width: 0, ..SimConfig::default() };
    assert!(matches!(Preset::Lateral.sequence(&zero), Err(slam_sim::Error::ZeroImageSize { width: 0, .. })));
    let seq = Preset::Lateral.sequence(&small(Some(2), 0.0)).unwrap();
    let err = seq.frame(2).unwrap_err();
    assert!(matches!(err, slam_sim::Error::FrameIndex { index: 2, len: 2 }), "{err}");
}

#[test]
fn kitti_layout_round_trip() {
    let seq = Preset::Circle.sequence(&small(Some(3), 1.0)).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("circle");
    let mut calls = Vec::new();
    slam_sim::write_kitti_layout(&seq, &out, &mut |done, total| calls.push((done, total))).unwrap();
    assert_eq!(calls.last(), Some(&(3, 3)));
    for i in 0..3 {
        for sub in ["image_l", "image_r"] {
            let img = image::open(out.join(sub).join(format!("{i:06}.png"))).unwrap().to_rgb8();
            assert_eq!(img.dimensions(), (160, 120));
        }
        let disp = slam_camera::pfm::read_pfm(&out.join("disp_l").join(format!("{i:06}.pfm"))).unwrap();
        let frame = seq.frame(i).unwrap();
        assert_eq!(frame.disparity_px.len(), disp.data.len());
        assert!(frame.disparity_px.iter().zip(&disp.data).all(|(a, b)| a.to_bits() == b.to_bits()));
        if i == 0 {
            assert_eq!(image::open(out.join("image_l/000000.png")).unwrap().to_rgb8(), frame.left);
        }
    }
    let text = std::fs::read_to_string(out.join("poses.txt")).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 3);
    for (line, pose) in lines.iter().zip(seq.poses()) {
        let v: Vec<f64> = line.split_whitespace().map(|t| t.parse().unwrap()).collect();
        assert_eq!(v.len(), 12);
        let m = pose.to_homogeneous();
        for r in 0..3 {
            for c in 0..4 {
                assert!((v[r * 4 + c] - m[(r, c)]).abs() < 1e-11, "row {r} col {c}");
            }
        }
    }
    let first: Vec<f64> = lines[0].split_whitespace().map(|t| t.parse().unwrap()).collect();
    assert_eq!(first, vec![1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
    let rig = StereoRig::from_kitti_calib(&out.join("calib.txt"), 160, 120).unwrap();
    let want = seq.rig();
    for (a, b) in
        [(rig.fx, want.fx), (rig.fy, want.fy), (rig.cx, want.cx), (rig.cy, want.cy), (rig.baseline_m, want.baseline_m)]
    {
        assert!((a - b).abs() < 1e-9 * b.abs().max(1.0), "{a} vs {b}");
    }
    assert_eq!(StereoRig::from_toml_file(&out.join("rig.toml")).unwrap(), *want);
    let times = std::fs::read_to_string(out.join("times.txt")).unwrap();
    let t: Vec<f64> = times.lines().map(|l| l.trim().parse().unwrap()).collect();
    assert_eq!(t.len(), 3);
    assert!((t[2] - 0.2).abs() < 1e-9);
}

#[test]
fn image_noise_has_the_requested_sigma() {
    let clean = Preset::Circle.sequence(&small(Some(2), 0.0)).unwrap().frame(1).unwrap();
    let noisy = Preset::Circle.sequence(&small(Some(2), 4.0)).unwrap().frame(1).unwrap();
    assert_eq!(clean.disparity_px.len(), noisy.disparity_px.len());
    for (a, b) in [(&clean.left, &noisy.left), (&clean.right, &noisy.right)] {
        let diffs: Vec<f64> = a
            .as_raw()
            .iter()
            .zip(b.as_raw())
            .filter(|(x, _)| (12..=243).contains(*x))
            .map(|(x, y)| f64::from(*y) - f64::from(*x))
            .collect();
        let mean = diffs.iter().sum::<f64>() / diffs.len() as f64;
        let sd = (diffs.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / diffs.len() as f64).sqrt();
        // Rounding to 8 bits adds 1/12 grey level^2 of variance.
        assert!(mean.abs() < 0.1 && (sd - (16.0f64 + 1.0 / 12.0).sqrt()).abs() < 0.1, "mean {mean} sd {sd}");
    }
    assert_ne!(noisy.left, noisy.right.clone(), "views get their own noise");
}
