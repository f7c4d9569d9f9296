//! `slam-rs run`: the whole system — stereo frames in, trajectory, map and reports out.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion};
use serde_json::json;
use slam_camera::{Pose, Prefetched, StereoSource, Trajectory};
use slam_icp::Method;
use slam_map::metrics::{EvalSettings, evaluate};
use slam_map::occupancy::{CellState, OccupancyGrid, OccupancySettings};
use slam_map::odometry::{FrameReport, MotionPrior, OdometrySettings, StereoOdometry};
use slam_map::voxel_map::ExportFilter;

use super::disparity::SubpixelArg;
use super::input::{InputArgs, open_source};

/// Arguments of `slam-rs run`.
#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// A KITTI folder, a stereo folder (left/ right/ + rig), a ROS 2 bag (.mcap or rosbag2
    /// folder) or a synthetic preset `sim:lateral|frontal|circle|corridor`.
    pub input: String,
    /// Output folder: trajectory.txt (TUM), trajectory_kitti.txt, map.ply, occupancy.png/.yaml,
    /// report.json, overview.png.
    #[arg(long)]
    pub out: PathBuf,
    /// Registration metric: gicp, plane, point (Gauss-Newton) or svd (the original method).
    #[arg(long, value_enum, default_value = "gicp")]
    pub method: super::register::MethodArg,
    /// Registration voxel, metres (default: median depth of the first frame / 60).
    #[arg(long)]
    pub voxel: Option<f32>,
    /// Farthest depth used, metres (default: fx * baseline / 15, i.e. disparity >= 15 px).
    #[arg(long)]
    pub max_depth: Option<f32>,
    /// Disparity noise, pixels: GICP covariances grow along each viewing ray by the depth
    /// error it causes (0: plain plane covariances).
    #[arg(long, default_value_t = OdometrySettings::default().disparity_sigma_px)]
    pub disparity_sigma: f64,
    /// Huber kernel of the frame-to-map registration, in registration voxels, used when
    /// --huber-spread is 0 (0: plain least squares, whatever --huber-spread says); the
    /// registration converges without it first, then refines with it.
    #[arg(long, default_value_t = 0.5)]
    pub huber: f64,
    /// Huber threshold of the frame-to-map registration as a multiple of each iteration's RMS
    /// pair distance, so that it follows the scene's noise (0: the fixed --huber scale).
    #[arg(long, default_value_t = OdometrySettings::default().kernel_spread)]
    pub huber_spread: f64,
    /// Weight of the constant-velocity prediction of the camera position in each frame's
    /// registration, a fraction of the pairs' mean translation information per axis: holds the
    /// directions the scene leaves loose to the motion model (0: the prediction only starts the
    /// search; an --odometry prior always only starts it).
    #[arg(long, default_value_t = OdometrySettings::default().prediction_translation_weight)]
    pub prediction_translation_weight: f64,
    /// The same for the predicted orientation (0: turns are left to the scene).
    #[arg(long, default_value_t = OdometrySettings::default().prediction_rotation_weight)]
    pub prediction_rotation_weight: f64,
    /// Weight of the photometric term of GICP and point-to-plane: the frame's intensities are
    /// matched against the local map's intensity gradients along its surfaces, which holds the
    /// motion along textured walls and floors (0: geometry only).
    #[arg(long, default_value_t = OdometrySettings::default().photometric_weight)]
    pub photometric: f64,
    /// Huber threshold of the photometric term, a multiple of the intensity residuals' spread
    /// (0: plain least squares).
    #[arg(long, default_value_t = OdometrySettings::default().photometric_huber)]
    pub photometric_huber: f64,
    /// Added to every disparity before back-projection, pixels (a rig's disparity offset or a
    /// matcher's measured bias): depth = fx * baseline / (disparity + offset).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub disparity_offset: f64,
    /// Soft depth limit: registration points between (1 - t) and (1 + t) times the depth limit
    /// are thinned out linearly instead of cut at it, so that a wall at the limit does not
    /// stall the motion estimate (0: a hard cut).
    #[arg(long, default_value_t = OdometrySettings::default().depth_taper)]
    pub depth_taper: f32,
    /// Also start a keyframe when fewer than this fraction of the frame's points overlap the
    /// local map (0: keyframes by motion only, every 8 voxels or 10 degrees).
    #[arg(long, default_value_t = OdometrySettings::default().keyframe_min_overlap)]
    pub keyframe_overlap: f64,
    /// Disparities searched (default: fx * baseline / 3 m rounded up to 16, 64..=128).
    #[arg(long)]
    pub num_disparities: Option<u32>,
    /// Subpixel fit of the matched disparities: of the unfiltered intensities around the
    /// prefiltered winner (intensity), or of the prefiltered costs (equiangular, parabola).
    #[arg(long, value_enum, default_value_t = SubpixelArg::Intensity)]
    pub subpixel: SubpixelArg,
    /// Disable loop closure and pose-graph optimisation (pure odometry).
    #[arg(long)]
    pub no_loop_closure: bool,
    /// Ground-truth trajectory (TUM or KITTI) to evaluate against; default: the input's own.
    #[arg(long)]
    pub gt: Option<PathBuf>,
    /// External odometry of the camera (wheel odometry, an IMU; TUM or KITTI trajectory in the
    /// camera frame): each frame is predicted by its motion since the previous frame instead of
    /// by constant velocity, and a failed registration keeps that motion. KITTI files are
    /// matched by frame index, TUM files by time stamp (interpolated); frames outside the file
    /// fall back to constant velocity.
    #[arg(long)]
    pub odometry: Option<PathBuf>,
    /// Read each frame's disparity from this folder instead of matching the pair:
    /// `NNNNNN.pfm` by frame index (left view, pixels; inf, NaN or <= 0 invalid), or where there
    /// is none `NNNNNN.png` (16-bit grey, value / 256, 0 invalid: the KITTI convention), as a
    /// stereo camera's own matcher or another algorithm wrote it; `slam-rs simulate` writes the
    /// exact ones to `disp_l/`. A frame without its file is skipped with a warning.
    #[arg(long)]
    pub disparity_dir: Option<PathBuf>,
    /// Also write every frame's cloud as registered (camera frame, before downsampling) to
    /// this folder as `NNNNNN.ply`, e.g. to run another odometry on the same clouds.
    #[arg(long)]
    pub export_clouds: Option<PathBuf>,
    /// Also write the run as a ROS 2 bag (TF, poses, path, map cloud, occupancy grid, images).
    #[arg(long)]
    pub mcap: Option<PathBuf>,
    #[command(flatten)]
    pub input_args: InputArgs,
    /// Print one JSON object (the report summary) instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Files written every this many frames, so an interrupted run leaves valid outputs.
const CHECKPOINT_FRAMES: usize = 10;

/// Writes `text` to `path` atomically (temporary file + rename).
fn write_atomic(path: &Path, text: &str) -> anyhow::Result<()> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, text).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))
}

fn write_trajectories(dir: &Path, traj: &Trajectory) -> anyhow::Result<()> {
    write_atomic(&dir.join("trajectory.txt"), &traj.to_tum_string())?;
    write_atomic(&dir.join("trajectory_kitti.txt"), &traj.to_kitti_string())
}

/// Runs `slam-rs run`.
pub fn run(args: RunArgs) -> anyhow::Result<()> {
    // Frames are read and decoded on a thread of their own, ahead of the odometry.
    let mut source = Prefetched::new(open_source(&args.input, &args.input_args)?, Prefetched::DEFAULT_DEPTH)?;
    let rig = *source.rig();
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let ground_truth: Option<Vec<Pose>> = match &args.gt {
        Some(p) => Some(Trajectory::read(p)?.poses),
        None => source.ground_truth().map(<[Pose]>::to_vec),
    };
    let auto_disp = ((rig.focal_baseline() / 3.0 / 16.0).ceil() * 16.0).clamp(64.0, 128.0) as u32;
    let mut settings = OdometrySettings {
        method: args.method.into(),
        voxel_m: args.voxel,
        max_depth_m: args.max_depth,
        disparity_sigma_px: args.disparity_sigma,
        disparity_offset_px: args.disparity_offset,
        kernel: if args.huber > 0.0 { slam_icp::RobustKernel::Huber(args.huber) } else { slam_icp::RobustKernel::None },
        kernel_spread: args.huber_spread,
        prediction_translation_weight: args.prediction_translation_weight,
        prediction_rotation_weight: args.prediction_rotation_weight,
        loop_closure: !args.no_loop_closure,
        depth_taper: args.depth_taper,
        photometric_weight: args.photometric,
        photometric_huber: args.photometric_huber,
        keyframe_min_overlap: args.keyframe_overlap,
        ..OdometrySettings::default()
    };
    settings.matcher.num_disparities = args.num_disparities.unwrap_or(auto_disp);
    settings.matcher.subpixel = args.subpixel.into();
    let mut odometry = StereoOdometry::new(rig, settings.clone())?;
    let mut motion_prior = args.odometry.as_deref().map(MotionPrior::read).transpose()?;
    let total = source.frame_count();
    let bar = crate::output::progress(total.unwrap_or(0) as u64, "frames", args.json);
    let mut reports: Vec<FrameReport> = Vec::new();
    let mut skipped: Vec<String> = Vec::new();
    let mut bag = match &args.mcap {
        Some(path) => Some(slam_camera::bag::BagWriter::create(path)?),
        None => None,
    };
    if let Some(dir) = &args.export_clouds {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let start = Instant::now();
    // One frame of look-ahead: its disparity is computed while the current frame registers.
    let mut frames = source.by_ref().peekable();
    while let Some(item) = frames.next() {
        let frame = match item {
            Ok(f) => f,
            Err(e) => {
                bar.suspend(|| eprintln!("warning: skipping a frame: {e}"));
                skipped.push(e.to_string());
                continue;
            }
        };
        let prior = motion_prior.as_mut().and_then(|p| p.next_motion(&frame));
        let report = match &args.disparity_dir {
            Some(dir) => {
                let disparity = match slam_disparity::read_indexed_disparity(dir, frame.index) {
                    Ok(disparity) => disparity,
                    Err(e) => {
                        bar.suspend(|| eprintln!("warning: skipping frame {}: {e}", frame.index));
                        skipped.push(e.to_string());
                        continue;
                    }
                };
                odometry.process_with_disparity(&frame, &disparity, prior.as_ref())
            }
            None => {
                let next = frames.peek().and_then(|n| n.as_ref().ok());
                odometry.process_with_lookahead(&frame, prior.as_ref(), next)
            }
        }
        .with_context(|| format!("frame {}", frame.index))?;
        if let Some(dir) = &args.export_clouds {
            slam_cloud::io::write_cloud(&dir.join(format!("{:06}.ply", frame.index)), odometry.last_cloud())?;
        }
        if let Some(bag) = bag.as_mut() {
            let (t, pose) = (frame.timestamp_s, &report.T_world_camera);
            bag.write_tf("/tf", t, "world", "camera", pose)?;
            bag.write_pose("/slam/pose", t, "world", pose)?;
            bag.write_image("/camera/left/image_rect", t, "camera", &frame.left)?;
            bag.write_camera_info("/camera/left/camera_info", t, "camera", &rig, false)?;
        }
        reports.push(report);
        bar.inc(1);
        if reports.len().is_multiple_of(CHECKPOINT_FRAMES) {
            let traj = Trajectory { timestamps_s: odometry.timestamps(), poses: odometry.trajectory() };
            write_trajectories(&args.out, &traj)?;
        }
    }
    bar.finish_and_clear();
    let wall_s = start.elapsed().as_secs_f64();
    if reports.is_empty() {
        anyhow::bail!("{}: no frame could be processed ({} skipped)", args.input, skipped.len());
    }
    let traj = Trajectory { timestamps_s: odometry.timestamps(), poses: odometry.trajectory() };
    write_trajectories(&args.out, &traj)?;

    // Map, occupancy grid, overview.
    let map_start = Instant::now();
    let (voxel_map, map_cloud) = odometry.build_map(&ExportFilter::default())?;
    let map_path = args.out.join("map.ply");
    slam_cloud::io::write_cloud(&map_path, &map_cloud)?;
    let occupancy = OccupancyGrid::build(&map_cloud.positions, &traj.poses, &occupancy_settings(odometry.voxel_m()))?;
    occupancy.write_ros_map(&args.out, "occupancy")?;
    let gt_rel: Option<Vec<Pose>> = ground_truth.as_ref().map(|gt| {
        let idx: Vec<usize> = reports.iter().map(|r| r.index).collect();
        let first = idx.first().and_then(|&i| gt.get(i)).map(|p| p.inverse()).unwrap_or_else(Pose::identity);
        idx.iter().filter_map(|&i| gt.get(i)).map(|p| first * p).collect()
    });
    let band = occupancy_settings(odometry.voxel_m());
    crate::overview::write_overview(
        &args.out.join("overview.png"),
        &map_cloud,
        (band.min_y_m as f32, band.max_y_m as f32),
        &traj.poses,
        gt_rel.as_deref(),
    )?;
    let map_ms = map_start.elapsed().as_secs_f64() * 1e3;

    let metrics = match &gt_rel {
        Some(gt) if gt.len() == traj.poses.len() && gt.len() >= 2 => {
            Some(evaluate(&traj.poses, gt, &EvalSettings::default())?)
        }
        Some(gt) => {
            eprintln!("warning: ground truth has {} poses for {} frames: not evaluated", gt.len(), traj.poses.len());
            None
        }
        None => None,
    };
    if let Some(bag) = bag {
        finish_bag(bag, &traj, &map_cloud, &occupancy)?;
    }

    let n = reports.len() as f64;
    let mean = |f: fn(&FrameReport) -> f64| reports.iter().map(f).sum::<f64>() / n;
    let summary = json!({
        "input": args.input, "out": args.out, "frames": reports.len(), "skipped_frames": skipped,
        "method": Method::from(args.method).name(), "voxel_m": odometry.voxel_m(),
        "num_disparities": settings.matcher.num_disparities,
        // Where the disparities came from: null when matched here.
        "disparity_dir": args.disparity_dir,
        "settings": settings.recorded(),
        "wall_s": wall_s, "frames_per_s": n / wall_s,
        "mean_ms": {
            "disparity": mean(|r| r.timings.disparity_ms), "cloud": mean(|r| r.timings.cloud_ms),
            "registration": mean(|r| r.timings.registration_ms),
            "local_map_wait": mean(|r| r.timings.local_map_wait_ms), "map": mean(|r| r.timings.map_ms),
            "total": mean(|r| r.timings.total_ms),
        },
        "final_map_ms": map_ms,
        "keyframes": odometry.keyframes().len(), "loop_closures": odometry.loop_closures(),
        "failed_registrations": reports.iter().filter(|r| r.flags.registration_failed).count(),
        "motion_prior_frames": reports.iter().filter(|r| r.flags.motion_prior).count(),
        "not_converged_frames": reports.iter().filter(|r| r.flags.not_converged).count(),
        "map_points": map_cloud.len(), "map_voxels": voxel_map.voxel_count(), "map_memory_bytes": voxel_map.memory_bytes(),
        "metrics": metrics,
    });
    let mut full = summary.clone();
    full["rig"] = json!(rig);
    full["per_frame"] = json!(reports);
    let report_path = args.out.join("report.json");
    let mut f = std::fs::File::create(&report_path).with_context(|| format!("writing {}", report_path.display()))?;
    f.write_all(serde_json::to_string_pretty(&full)?.as_bytes())?;
    if args.json {
        return crate::output::print_json(&summary);
    }
    println!(
        "{} frames in {:.1} s ({:.1} frames/s): disparity {:.1} ms, cloud {:.1} ms, registration {:.1} ms \
         ({:.1} of it waiting for the local map), map {:.1} ms per frame",
        reports.len(),
        wall_s,
        n / wall_s,
        mean(|r| r.timings.disparity_ms),
        mean(|r| r.timings.cloud_ms),
        mean(|r| r.timings.registration_ms),
        mean(|r| r.timings.local_map_wait_ms),
        mean(|r| r.timings.map_ms)
    );
    if let Some(preset) = args.input.strip_prefix("sim:") {
        println!(
            "  (the frames were rendered on the fly, on the same cores: the stage times include that contention; \
             `slam-rs simulate {preset} --out DIR` with the same options, then `slam-rs run DIR`, times the pipeline alone)"
        );
    }
    println!(
        "{} keyframes, {} loop closures, {} failed registrations; map {} points ({:.1} MiB)",
        odometry.keyframes().len(),
        odometry.loop_closures().len(),
        summary["failed_registrations"],
        map_cloud.len(),
        voxel_map.memory_bytes() as f64 / (1024.0 * 1024.0)
    );
    if let Some(m) = &metrics {
        super::eval::print_metrics(m);
    }
    println!("outputs in {}", args.out.display());
    Ok(())
}

/// An occupancy grid at about 2.5 voxels per cell in the band from 1.5 m above to 0.3 m below
/// the camera (y is down).
fn occupancy_settings(voxel_m: Option<f32>) -> OccupancySettings {
    let v = f64::from(voxel_m.unwrap_or(0.1));
    OccupancySettings { resolution_m: (2.5 * v).max(0.05), min_y_m: -1.5, max_y_m: 0.3, ..OccupancySettings::default() }
}

/// The rotation taking the grid's x-y plane onto the world's x-z plane (grid z up = world -y).
fn grid_to_world() -> UnitQuaternion<f64> {
    let m = Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0);
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m))
}

/// Writes the optimised path, the map and the occupancy grid, and closes the bag.
fn finish_bag(
    mut bag: slam_camera::bag::BagWriter,
    traj: &Trajectory,
    map: &slam_cloud::PointCloud,
    grid: &OccupancyGrid,
) -> anyhow::Result<()> {
    use slam_camera::bag::OccupancyGridData;
    let stamped: Vec<(f64, Isometry3<f64>)> =
        traj.timestamps_s.iter().copied().zip(traj.poses.iter().copied()).collect();
    let end = traj.timestamps_s.last().copied().unwrap_or(0.0);
    bag.write_path("/slam/path", end, "world", &stamped)?;
    bag.write_point_cloud("/slam/map", end, "world", &map.positions_as_arrays(), map.colors.as_deref())?;
    let cells: Vec<i8> = grid
        .cells
        .iter()
        .map(|c| match c {
            CellState::Unknown => -1,
            CellState::Free => 0,
            CellState::Occupied => 100,
        })
        .collect();
    let origin = Isometry3::from_parts(Translation3::new(grid.origin_x_m, 0.0, grid.origin_z_m), grid_to_world());
    let data = OccupancyGridData {
        width: grid.width,
        height: grid.height,
        resolution_m: grid.resolution_m as f32,
        origin,
        cells: &cells,
    };
    bag.write_occupancy_grid("/slam/occupancy", end, "world", &data)?;
    bag.finish()?;
    Ok(())
}
