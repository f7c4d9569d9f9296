//! The closed-form solver, the HSI table, the kd-tree and input validation.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly

mod common;

use common::{bumpy_surface, random_transform};
use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use slam_cloud::PointCloud;
use slam_icp::hsi::{hs_difference, hs_disk, hue_sat, rgb_to_hsi};
use slam_icp::neighbourhoods::Neighbourhoods;
use slam_icp::photometric::intensity_gradients;
use slam_icp::svd::align_pairs;
use slam_icp::{Error, KdTree3, Method, PrepareSettings, PreparedCloud, RegistrationSettings, register};

fn cost(t: &Isometry3<f64>, target: &[Point3<f64>], source: &[Point3<f64>]) -> f64 {
    target.iter().zip(source).map(|(p, q)| (p - t * q).norm_squared()).sum()
}

/// Best cost over many random rotations (translation optimal for each: centroid match).
fn brute_force_cost(target: &[Point3<f64>], source: &[Point3<f64>], seed: u64) -> f64 {
    let n = target.len() as f64;
    let cp = target.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n;
    let cq = source.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut best = f64::INFINITY;
    for _ in 0..20000 {
        let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        ));
        let t = Isometry3::from_parts((cp - q * cq).into(), q);
        best = best.min(cost(&t, target, source));
    }
    best
}

#[test]
fn svd_solver_matches_brute_force_and_guards_reflections() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    // General, planar (z = 0) and collinear configurations, noisy.
    for config in 0..3 {
        let truth = random_transform(0.8, 0.5, 20 + config);
        let source: Vec<Point3<f64>> = (0..30)
            .map(|i| match config {
                0 => Point3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)),
                1 => Point3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), 0.0),
                _ => Point3::new(i as f64 * 0.1, 0.0, 0.0),
            })
            .collect();
        let target: Vec<Point3<f64>> = source
            .iter()
            .map(|q| truth * q + Vector3::new(rng.random_range(-0.02..0.02), rng.random_range(-0.02..0.02), 0.0))
            .collect();
        let t = align_pairs(&target, &source).unwrap();
        let r = t.rotation.to_rotation_matrix();
        assert!((r.matrix().determinant() - 1.0).abs() < 1e-9, "config {config}: not a proper rotation");
        let ours = cost(&t, &target, &source);
        let brute = brute_force_cost(&target, &source, 30 + config);
        assert!(ours <= brute + 1e-9, "config {config}: cost {ours} > brute force {brute}");
    }
    // A planar configuration whose unguarded solution is a reflection: mirrored points.
    let source: Vec<Point3<f64>> = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, -2.0, 0.0]]
        .iter()
        .map(|a| Point3::from(*a))
        .collect();
    let target: Vec<Point3<f64>> = source.iter().map(|p| Point3::new(-p.x, p.y, p.z)).collect();
    let t = align_pairs(&target, &source).unwrap();
    let det = t.rotation.to_rotation_matrix().matrix().determinant();
    assert!((det - 1.0).abs() < 1e-9);
    let brute = brute_force_cost(&target, &source, 40);
    assert!(cost(&t, &target, &source) <= brute + 1e-9);
    // Noise-free recovery is exact.
    let truth = random_transform(2.0, 3.0, 41);
    let src: Vec<Point3<f64>> = (0..10).map(|i| Point3::new(i as f64, (i * i) as f64 * 0.1, (i % 3) as f64)).collect();
    let tgt: Vec<Point3<f64>> = src.iter().map(|q| truth * q).collect();
    let t = align_pairs(&tgt, &src).unwrap();
    let d = t.inverse() * truth;
    assert!(d.rotation.angle() < 1e-12 && d.translation.vector.norm() < 1e-12);
}

#[test]
fn hsi_table_matches_the_textbook_formula() {
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    for k in 0..200_000 {
        let rgb: [u8; 3] = if k < 8 {
            [
                [0, 0, 0],
                [255, 255, 255],
                [255, 0, 0],
                [0, 255, 0],
                [0, 0, 255],
                [128, 128, 128],
                [255, 255, 0],
                [0, 255, 255],
            ][k]
        } else {
            [rng.random(), rng.random(), rng.random()]
        };
        // Textbook formula written out independently here.
        let (r, g, b) = (rgb[0] as f64, rgb[1] as f64, rgb[2] as f64);
        let sum = r + g + b;
        let s_ref = if sum == 0.0 { 0.0 } else { 1.0 - 3.0 * r.min(g).min(b) / sum };
        let den = ((r - g).powi(2) + (r - b) * (g - b)).sqrt();
        let h_ref = if den == 0.0 {
            0.0
        } else {
            let theta = ((0.5 * ((r - g) + (r - b))) / den).clamp(-1.0, 1.0).acos().to_degrees();
            if b > g { 360.0 - theta } else { theta }
        };
        let (h, s, i) = rgb_to_hsi(rgb);
        assert!((i - sum / 765.0).abs() < 1e-12);
        assert!((s - s_ref).abs() < 1e-9 && (h - h_ref).abs() < 1e-6, "{rgb:?}: {h} {s} vs {h_ref} {s_ref}");
        let q = hue_sat(rgb);
        let dh = ((q.hue_q as f64 * 360.0 / 256.0) - h_ref).rem_euclid(360.0);
        let dh = dh.min(360.0 - dh);
        assert!(dh <= 360.0 / 512.0 + 1e-9, "{rgb:?}: hue {} vs {h_ref}", q.hue_q);
        assert!((q.sat_q as f64 / 255.0 - s_ref).abs() <= 0.5 / 255.0 + 1e-9, "{rgb:?}: sat");
    }
    // HS difference: red vs cyan are opposite on the disk (distance 2), grey is the centre.
    let d = hs_difference(hs_disk([255, 0, 0]), hs_disk([0, 255, 255]));
    assert!((d - 2.0).abs() < 0.02, "{d}");
    assert!(hs_difference(hs_disk([255, 0, 0]), hs_disk([128, 128, 128])) > 0.99);
    assert!(hs_difference(hs_disk([10, 10, 10]), hs_disk([200, 200, 200])) < 1e-6);
}

#[test]
fn kd_tree_nearest_matches_brute_force() {
    let cloud = bumpy_surface(30, 7);
    let tree = KdTree3::build(&cloud.positions).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let mut nbrs = Vec::new();
    for _ in 0..200 {
        let q = [rng.random_range(-1.2..1.2), rng.random_range(-1.2..1.2), rng.random_range(-0.5..0.5)];
        let qp = Point3::new(q[0], q[1], q[2]);
        let mut d: Vec<(f32, usize)> =
            cloud.positions.iter().enumerate().map(|(i, p)| ((p - qp).norm_squared(), i)).collect();
        d.sort_by(|a, b| a.0.total_cmp(&b.0));
        let (idx, d2) = tree.nearest(&q);
        assert!((d2 - d[0].0).abs() < 1e-6, "squared distance");
        assert_eq!(idx as usize, d[0].1);
        tree.nearest_k(&q, 5, &mut nbrs);
        let want: Vec<u32> = d.iter().take(5).map(|x| x.1 as u32).collect();
        assert_eq!(nbrs, want);
    }
}

#[test]
fn neighbour_lists_give_the_exact_nearest_or_defer_to_their_tree() {
    let cloud = bumpy_surface(50, 9);
    let points = &cloud.positions;
    let (_, lists) = slam_icp::covariance::knn_covariances_and_neighbourhoods(points, 10, true);
    let lists = lists.expect("lists for k = 10");
    let mut rng = ChaCha8Rng::seed_from_u64(10);
    let (mut near_answered, mut near_asked) = (0, 0);
    for round in 0..2000 {
        // Queries near a point (as aligned samples are) and far from every point, from hints
        // near and far.
        let at = rng.random_range(0..points.len());
        let spread = if round % 4 == 3 { 0.5 } else { 0.01 };
        let jitter = Vector3::new(
            rng.random_range(-spread..spread),
            rng.random_range(-spread..spread),
            rng.random_range(-spread..spread),
        );
        let q = points[at] + jitter;
        let hint = if round % 2 == 0 { at } else { rng.random_range(0..points.len()) } as u32;
        let query = [q.x, q.y, q.z];
        let brute = points
            .iter()
            .enumerate()
            .map(|(i, p)| (slam_icp::neighbourhoods::distance_sq(&query, p), i))
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .unwrap();
        let start = (hint, slam_icp::neighbourhoods::distance_sq(&query, &points[hint as usize]));
        if let Some((idx, d2)) = lists.nearest_from(points, &query, start) {
            assert_eq!(d2, brute.0, "round {round}: the distance of the nearest point");
            assert_eq!(idx as usize, brute.1, "round {round}: the nearest point");
            near_answered += usize::from(spread < 0.1 && hint as usize == at);
        }
        near_asked += usize::from(spread < 0.1 && hint as usize == at);
        // With the tree behind the lists every query is answered, exactly.
        let (idx, d2) = lists.nearest(points, &query, start).expect("lists with their tree answer every query");
        assert_eq!((d2, idx as usize), brute, "round {round}: the nearest point through lists and tree");
    }
    // Not vacuous: queries near their hint's point are answered without the tree.
    assert!(near_answered * 10 > near_asked * 9, "{near_answered} of {near_asked} near queries answered");
}

#[test]
fn bad_input_gives_typed_errors() {
    let prep = PrepareSettings::default();
    let empty = PointCloud::default();
    assert!(matches!(PreparedCloud::new(&empty, &prep), Err(Error::EmptyCloud { .. })));
    let tiny = PointCloud::from_positions(vec![Point3::new(0.0, 0.0, 0.0), Point3::new(1.0, 0.0, 0.0)]);
    assert!(matches!(PreparedCloud::new(&tiny, &prep), Err(Error::TooFewPoints { needed: 6, found: 2, .. })));
    let nan = PointCloud::from_positions(vec![Point3::new(f32::NAN, 0.0, 0.0); 100]);
    assert!(matches!(PreparedCloud::new(&nan, &prep), Err(Error::NonFinite { count: 100, .. })));
    let same = PointCloud::from_positions(vec![Point3::new(1.0, 2.0, 3.0); 100]);
    assert!(matches!(PreparedCloud::new(&same, &prep), Err(Error::CoincidentPoints { .. })));
    let mut mismatched = bumpy_surface(10, 1);
    mismatched.colors.as_mut().unwrap().pop();
    assert!(matches!(
        PreparedCloud::new(&mismatched, &prep),
        Err(Error::AttributeLength { attribute: "colors", expected: 100, found: 99, .. })
    ));
    // Partially invalid input: the NaN points are dropped.
    let mut some_nan = bumpy_surface(10, 1);
    some_nan.positions[3] = Point3::new(0.0, f32::INFINITY, 0.0);
    assert_eq!(PreparedCloud::new(&some_nan, &prep).unwrap().len(), 99);
    // GICP without covariances, colour rejection without colours, bad settings.
    let bare = PreparedCloud::new(
        &bumpy_surface(10, 1),
        &PrepareSettings { covariances: false, normals: false, colour: false, ..prep.clone() },
    )
    .unwrap();
    let id = Isometry3::identity();
    let gicp = RegistrationSettings::default().with_method(Method::Gicp);
    assert!(matches!(
        register(&bare, &bare, &id, &gicp),
        Err(Error::MissingAttribute { attribute: "covariances", .. })
    ));
    let plane = RegistrationSettings::default().with_method(Method::PointToPlane);
    assert!(matches!(register(&bare, &bare, &id, &plane), Err(Error::MissingAttribute { attribute: "normals", .. })));
    let original = RegistrationSettings::original(1);
    assert!(matches!(register(&bare, &bare, &id, &original), Err(Error::MissingAttribute { attribute: "colors", .. })));
    let bad = RegistrationSettings { sampling_stride: 0, ..RegistrationSettings::default() };
    assert!(matches!(register(&bare, &bare, &id, &bad), Err(Error::InvalidSettings(_))));
    let bad = RegistrationSettings { max_correspondence_m: -1.0, ..RegistrationSettings::default() };
    assert!(matches!(register(&bare, &bare, &id, &bad), Err(Error::InvalidSettings(_))));
    let bad = RegistrationSettings { anderson_depth: 6, ..RegistrationSettings::default() };
    assert!(matches!(register(&bare, &bare, &id, &bad), Err(Error::InvalidSettings(m)) if m.contains("anderson")));
    let bad_voxel = PrepareSettings { voxel_m: Some(0.0), ..prep };
    assert!(matches!(PreparedCloud::new(&bumpy_surface(10, 1), &bad_voxel), Err(Error::InvalidSettings(_))));
    // Non-convergence is a flag, not an error: one iteration from far away.
    let p = PreparedCloud::new(&bumpy_surface(20, 1), &PrepareSettings::default()).unwrap();
    let one = RegistrationSettings { max_iterations: 1, ..RegistrationSettings::default() };
    let reg = register(&p, &p, &random_transform(0.2, 0.2, 3), &one).unwrap();
    assert!(!reg.converged);
}

#[test]
fn intensity_gradients_are_the_surface_part_of_a_linear_ramp() {
    // Points on a tilted plane, intensity linear in space: each point's gradient must be the
    // ramp's projection onto the plane (exact up to rounding, whatever the point layout).
    let normal = Vector3::new(0.3f32, -0.2, 1.0).normalize();
    let (u, v) = (normal.cross(&Vector3::x()).normalize(), normal.cross(&Vector3::y()).normalize());
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let points: Vec<Point3<f32>> = (0..2000)
        .map(|_| Point3::from(u * rng.random_range(-1.0f32..1.0) + v * rng.random_range(-1.0f32..1.0)))
        .collect();
    let ramp = Vector3::new(0.4f32, -0.25, 0.3);
    let intensities: Vec<f32> = points.iter().map(|p| 0.5 + ramp.dot(&p.coords)).collect();
    let hoods = Neighbourhoods::of(&points, 10).unwrap();
    let normals = vec![normal; points.len()];
    let gradients = intensity_gradients(&points, &normals, &intensities, &hoods);
    let expected = ramp - normal * normal.dot(&ramp);
    for g in &gradients {
        assert!((g - expected).norm() < 1e-3 * expected.norm(), "{g:?} vs {expected:?}");
        assert!(g.dot(&normal).abs() < 1e-5);
    }
    // Prepared with `photometric`, a target carries intensities and gradients, a source of a
    // one-off registration only intensities, and nothing when its cloud has no colours.
    let cloud = PointCloud {
        colors: Some(intensities.iter().map(|i| [(i * 255.0).clamp(0.0, 255.0) as u8; 3]).collect()),
        ..PointCloud::from_positions(points.clone())
    };
    let prep = PrepareSettings { photometric: true, ..PrepareSettings::default() };
    let target = PreparedCloud::new(&cloud, &prep).unwrap();
    assert!(target.finest().intensity.is_some() && target.finest().intensity_gradients.is_some());
    let settings = RegistrationSettings { photometric_weight: 1.0, ..RegistrationSettings::default() };
    let source = PreparedCloud::new(&cloud, &prep.for_source_of(&settings)).unwrap();
    assert!(source.finest().intensity.is_some() && source.finest().intensity_gradients.is_none());
    let point_to_point = settings.clone().with_method(Method::PointToPointSvd);
    assert!(PreparedCloud::new(&cloud, &prep.for_source_of(&point_to_point)).unwrap().finest().intensity.is_none());
    let bare = PreparedCloud::new(&PointCloud::from_positions(points), &prep).unwrap();
    assert!(bare.finest().intensity.is_none() && bare.finest().intensity_gradients.is_none());
    // Registering without what the term reads is a typed error, as is a bad weight.
    let geometric = PreparedCloud::new(&cloud, &PrepareSettings::default()).unwrap();
    let mut without_lists =
        PreparedCloud::new(&cloud, &PrepareSettings { target_search: false, ..prep.clone() }).unwrap();
    without_lists.build_trees().unwrap();
    for (s, t) in [(&bare, &target), (&source, &geometric), (&source, &without_lists), (&target, &bare)] {
        assert!(matches!(register(s, t, &Isometry3::identity(), &settings), Err(Error::MissingAttribute { .. })));
    }
    for bad in [-1.0, f64::NAN, f64::INFINITY] {
        for s in [
            RegistrationSettings { photometric_weight: bad, ..settings.clone() },
            RegistrationSettings { photometric_huber: bad, ..settings.clone() },
        ] {
            assert!(matches!(register(&source, &target, &Isometry3::identity(), &s), Err(Error::InvalidSettings(_))));
        }
    }
}
