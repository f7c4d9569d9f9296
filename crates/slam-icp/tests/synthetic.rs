//! Known-transform recovery, degeneracy and determinism on generated scenes.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests fail loudly

mod common;

use common::{bumpy_surface, painted_plane, planes, pose_error, random_transform};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use slam_icp::{
    Method, PrepareSettings, PreparedCloud, RegistrationSettings, Rejection, RobustKernel, register, register_clouds,
};

const METHODS: [Method; 4] =
    [Method::PointToPointSvd, Method::PointToPointGaussNewton, Method::PointToPlane, Method::Gicp];

fn fine_settings(method: Method) -> RegistrationSettings {
    RegistrationSettings {
        method,
        max_correspondence_m: 0.5,
        max_iterations: 100,
        rotation_eps_rad: 1e-8,
        translation_eps_m: 1e-8,
        ..RegistrationSettings::default()
    }
}

#[test]
fn every_method_recovers_random_rigid_transforms_noise_free() {
    let target_cloud = bumpy_surface(50, 1);
    let target = PreparedCloud::new(&target_cloud, &PrepareSettings::default()).unwrap();
    for seed in 0..3u64 {
        // The source is the target seen from a displaced frame: p_source = T^-1 p_target.
        let truth = random_transform(0.06, 0.04, 100 + seed);
        let mut source_cloud = target_cloud.clone();
        source_cloud.transform(&truth.inverse());
        let source = PreparedCloud::new(&source_cloud, &PrepareSettings::default()).unwrap();
        for method in METHODS {
            let reg = register(&source, &target, &Isometry3::identity(), &fine_settings(method)).unwrap();
            let (rot, trans) = pose_error(&reg.T_target_source, &truth);
            assert!(rot < 1e-4 && trans < 1e-4, "{method:?} seed {seed}: error {rot} rad {trans} m ({reg:?})");
            assert!(reg.converged, "{method:?} did not converge");
            assert!(!reg.degenerate && !reg.low_fitness, "{method:?} flagged: {reg:?}");
            assert!(reg.fitness > 0.99 && reg.rmse_m < 1e-4, "{method:?}: fitness {} rmse {}", reg.fitness, reg.rmse_m);
        }
    }
}

#[test]
fn robust_kernels_and_rejections_still_recover_the_transform() {
    let target_cloud = bumpy_surface(40, 2);
    let truth = random_transform(0.05, 0.03, 7);
    let mut source_cloud = target_cloud.clone();
    source_cloud.transform(&truth.inverse());
    let kernels = [
        RobustKernel::Huber(0.05),
        RobustKernel::Cauchy(0.05),
        RobustKernel::GemanMcClure(0.05),
        RobustKernel::Tukey(0.2),
    ];
    let prep = PrepareSettings::default();
    for kernel in kernels {
        for method in [Method::PointToPointGaussNewton, Method::PointToPlane, Method::Gicp] {
            let s = RegistrationSettings { kernel, ..fine_settings(method) };
            let reg = register_clouds(&source_cloud, &target_cloud, &Isometry3::identity(), &prep, &s).unwrap();
            let (rot, trans) = pose_error(&reg.T_target_source, &truth);
            assert!(rot < 1e-4 && trans < 1e-4, "{kernel:?} {method:?}: {rot} rad {trans} m");
        }
    }
    let rejections = [
        Rejection { colour_hs: true, ..Rejection::default() },
        Rejection { trimmed_fraction: Some(0.1), ..Rejection::default() },
        Rejection { normal_max_angle_rad: Some(0.5), ..Rejection::default() },
    ];
    for rejection in rejections {
        let s = RegistrationSettings { rejection, colour_weight_sigma: Some(0.2), ..fine_settings(Method::Gicp) };
        let reg = register_clouds(&source_cloud, &target_cloud, &Isometry3::identity(), &prep, &s).unwrap();
        let (rot, trans) = pose_error(&reg.T_target_source, &truth);
        assert!(rot < 1e-4 && trans < 1e-4, "{rejection:?}: {rot} rad {trans} m");
    }
    // The original method: SVD + HSI colour rejection, every 2nd point.
    let reg = register_clouds(
        &source_cloud,
        &target_cloud,
        &Isometry3::identity(),
        &prep,
        &RegistrationSettings {
            rotation_eps_rad: 1e-9,
            translation_eps_m: 1e-9,
            max_iterations: 200,
            ..RegistrationSettings::original(2)
        },
    )
    .unwrap();
    let (rot, trans) = pose_error(&reg.T_target_source, &truth);
    assert!(rot < 1e-4 && trans < 1e-4, "original: {rot} rad {trans} m");
}

#[test]
fn a_kernel_at_the_residual_spread_follows_the_scale_of_the_clouds() {
    // A noisy source with a fifth of its points displaced: the same pair in metres and in
    // decimetres (every coordinate x10) must register to the same rotation and a 10x
    // translation when the Huber kernel sits at a multiple of the pairs' RMS distance; a kernel
    // fixed in metres cuts the two at different points of their residual distributions.
    use rand::{Rng, SeedableRng};
    let target_cloud = bumpy_surface(40, 5);
    let truth = random_transform(0.05, 0.03, 11);
    let mut source_cloud = target_cloud.clone();
    source_cloud.transform(&truth.inverse());
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    for (i, p) in source_cloud.positions.iter_mut().enumerate() {
        let lift = if i % 5 == 0 { 0.05 } else { 0.0 };
        p.z += rng.random_range(-0.004..0.004) + lift;
    }
    let scaled = |cloud: &slam_cloud::PointCloud, f: f32| {
        let mut c = cloud.clone();
        c.positions.iter_mut().for_each(|p| p.coords *= f);
        c
    };
    let prep = PrepareSettings::default();
    let run = |kernel: RobustKernel, spread: f64, f: f64| {
        let s = RegistrationSettings {
            kernel,
            kernel_spread: spread,
            max_correspondence_m: 0.5 * f,
            translation_eps_m: 1e-9 * f,
            ..fine_settings(Method::PointToPlane)
        };
        let src = scaled(&source_cloud, f as f32);
        let tgt = scaled(&target_cloud, f as f32);
        register_clouds(&src, &tgt, &Isometry3::identity(), &prep, &s).unwrap().T_target_source
    };
    let difference = |a: &Isometry3<f64>, b: &Isometry3<f64>| {
        let b = Isometry3::from_parts(Translation3::from(b.translation.vector / 10.0), b.rotation);
        pose_error(a, &b)
    };
    let (rot, trans) = difference(&run(RobustKernel::Huber(1.0), 0.6, 1.0), &run(RobustKernel::Huber(1.0), 0.6, 10.0));
    assert!(rot < 1e-6 && trans < 1e-6, "spread kernel: {rot} rad, {trans} m apart");
    let (rot_fixed, _) =
        difference(&run(RobustKernel::Huber(0.01), 0.0, 1.0), &run(RobustKernel::Huber(0.01), 0.0, 10.0));
    assert!(rot_fixed > 100.0 * rot.max(1e-9), "fixed kernel: only {rot_fixed} rad apart");
    // And it recovers the motion: the displaced fifth barely pulls it.
    let plain = pose_error(&run(RobustKernel::None, 0.0, 1.0), &truth);
    let robust = pose_error(&run(RobustKernel::Huber(1.0), 0.6, 1.0), &truth);
    eprintln!("plain {plain:?}, spread kernel {robust:?}, fixed kernels {rot_fixed} rad apart");
    assert!(robust.1 < 0.5 * plain.1, "spread kernel {robust:?} against plain {plain:?}");
}

#[test]
fn a_plane_and_a_corridor_are_reported_degenerate() {
    for corridor in [false, true] {
        let cloud = planes(40, corridor, 3);
        let truth = random_transform(0.0, 0.02, 4);
        let mut source = cloud.clone();
        source.transform(&truth.inverse());
        for method in METHODS {
            let reg = register_clouds(
                &source,
                &cloud,
                &Isometry3::identity(),
                &PrepareSettings::default(),
                &fine_settings(method),
            )
            .unwrap();
            assert!(reg.degenerate, "corridor={corridor} {method:?}: ratio {} not degenerate", reg.condition_ratio);
        }
    }
    // And the bumpy surface is not.
    let cloud = bumpy_surface(40, 5);
    let reg = register_clouds(
        &cloud,
        &cloud,
        &Isometry3::identity(),
        &PrepareSettings::default(),
        &fine_settings(Method::Gicp),
    )
    .unwrap();
    assert!(!reg.degenerate, "ratio {}", reg.condition_ratio);
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let target_cloud = bumpy_surface(60, 9);
    let truth = random_transform(0.05, 0.05, 10);
    let mut source_cloud = target_cloud.clone();
    source_cloud.transform(&truth.inverse());
    // The four methods, then the two surface methods with the photometric term (the bumpy
    // surface is coloured).
    let photometric = [(Method::PointToPlane, 100.0), (Method::Gicp, 100.0)];
    for (method, photometric_weight) in METHODS.map(|m| (m, 0.0)).into_iter().chain(photometric) {
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| {
                let s = RegistrationSettings { max_iterations: 5, photometric_weight, ..fine_settings(method) };
                let prep = PrepareSettings { voxel_m: Some(0.03), photometric: true, ..PrepareSettings::default() };
                register_clouds(&source_cloud, &target_cloud, &Isometry3::identity(), &prep, &s).unwrap()
            })
        };
        let a = run(1);
        let b = run(2);
        let (rot, trans) = pose_error(&a.T_target_source, &b.T_target_source);
        assert!(
            rot < 1e-9 && trans < 1e-9,
            "{method:?} photometric {photometric_weight}: 1 vs 2 threads differ by {rot} rad {trans} m"
        );
        assert_eq!(a.inlier_count, b.inlier_count);
        assert_eq!(a.iterations, b.iterations);
    }
}

#[test]
fn a_pyramid_widens_the_basin() {
    let target_cloud = bumpy_surface(80, 11);
    let truth = random_transform(0.15, 0.15, 12);
    let mut source_cloud = target_cloud.clone();
    source_cloud.transform(&truth.inverse());
    let prep = PrepareSettings { voxel_m: Some(0.02), pyramid_factors: vec![4.0, 2.0], ..PrepareSettings::default() };
    let source = PreparedCloud::new(&source_cloud, &prep).unwrap();
    let target = PreparedCloud::new(&target_cloud, &prep).unwrap();
    assert_eq!(source.levels().len(), 3);
    let s = RegistrationSettings { use_pyramid: true, max_correspondence_m: 0.1, ..RegistrationSettings::default() };
    let reg = register(&source, &target, &Isometry3::identity(), &s).unwrap();
    let (rot, trans) = pose_error(&reg.T_target_source, &truth);
    // Voxel centroids differ between the clouds, so the bound is a fraction of a voxel.
    assert!(rot < 5e-3 && trans < 5e-3, "pyramid: {rot} rad {trans} m");
}

#[test]
fn one_off_registration_prepares_only_what_the_source_is_read_for() {
    let target_cloud = bumpy_surface(40, 5);
    let truth = random_transform(0.05, 0.03, 11);
    let mut source_cloud = target_cloud.clone();
    source_cloud.transform(&truth.inverse());
    let prep = PrepareSettings::default();
    let target = PreparedCloud::new(&target_cloud, &prep).unwrap();
    let full_source = PreparedCloud::new(&source_cloud, &prep).unwrap();
    for method in METHODS {
        let s = fine_settings(method);
        let lean = prep.for_source_of(&s);
        // Point-to-plane reads the target's normals only; GICP both clouds' covariances.
        assert!(!lean.normals && !lean.colour && !lean.target_search, "{method:?}: {lean:?}");
        assert_eq!(lean.covariances, method == Method::Gicp, "{method:?}");
        let one_off = register_clouds(&source_cloud, &target_cloud, &Isometry3::identity(), &prep, &s).unwrap();
        let reused = register(&full_source, &target, &Isometry3::identity(), &s).unwrap();
        assert_eq!(
            one_off.T_target_source, reused.T_target_source,
            "{method:?}: the skipped attributes changed the pose"
        );
        assert_eq!(one_off.iterations, reused.iterations, "{method:?}");
    }
    // Rejections and weights that read the source keep what they read.
    let s = RegistrationSettings {
        rejection: Rejection { colour_hs: true, normal_max_angle_rad: Some(0.5), ..Rejection::default() },
        ..fine_settings(Method::PointToPlane)
    };
    let lean = prep.for_source_of(&s);
    assert!(lean.normals && lean.colour && !lean.covariances, "{lean:?}");
    let weighted = RegistrationSettings { colour_weight_sigma: Some(0.2), ..fine_settings(Method::Gicp) };
    assert!(prep.for_source_of(&weighted).colour);
}

#[test]
fn the_photometric_term_holds_a_slide_along_a_textured_plane() {
    // A flat painted wall shifted 5 cm and turned 2 deg within its own plane: the geometry
    // cannot see the slide, the intensity gradients along the wall can.
    let truth = Isometry3::from_parts(
        Translation3::new(0.04, -0.03, 0.0),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 2f64.to_radians()),
    );
    let target_cloud = painted_plane(20_000, &Isometry3::identity(), 1);
    let source_cloud = painted_plane(20_000, &truth.inverse(), 2);
    let prep = PrepareSettings { voxel_m: Some(0.03), photometric: true, ..PrepareSettings::default() };
    let target = PreparedCloud::new(&target_cloud, &prep).unwrap();
    let source = PreparedCloud::new(&source_cloud, &prep).unwrap();
    for method in [Method::PointToPlane, Method::Gicp] {
        let geometric = fine_settings(method);
        let photometric = RegistrationSettings { photometric_weight: 100.0, ..geometric.clone() };
        let errors = [geometric, photometric].map(|s| {
            let reg = register(&source, &target, &Isometry3::identity(), &s).unwrap();
            pose_error(&reg.T_target_source, &truth)
        });
        let [(rot_g, trans_g), (rot_p, trans_p)] = errors;
        eprintln!(
            "{method:?}: geometry only {:.3} deg {:.1} mm, photometric {:.3} deg {:.2} mm",
            rot_g.to_degrees(),
            trans_g * 1e3,
            rot_p.to_degrees(),
            trans_p * 1e3
        );
        assert!(trans_g > 0.01, "{method:?}: the geometry alone should not find the slide ({trans_g} m)");
        assert!(rot_p.to_degrees() < 0.02 && trans_p < 0.001, "{method:?}: {rot_p} rad {trans_p} m");
    }
}
