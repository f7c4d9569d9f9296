//! `slam-rs cloud`: a coloured point cloud from a stereo pair (disparity in one go) or from a
//! depth image, optionally downsampled and filtered.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, bail};
use serde_json::json;
use slam_camera::image_io::{load_dynamic, load_frame_image};
use slam_cloud::{DepthToCloud, DisparityToCloud, PinholeIntrinsics, PointCloud, VoxelMode};
use slam_disparity::Matcher;

use super::disparity::MatcherArgs;

/// Arguments of `slam-rs cloud`.
#[derive(Debug, clap::Args)]
pub struct CloudArgs {
    /// Left (reference) image of a rectified pair.
    #[arg(required_unless_present = "depth")]
    pub left: Option<PathBuf>,
    /// Right image of the pair.
    #[arg(required_unless_present = "depth")]
    pub right: Option<PathBuf>,
    /// Rig file of the pair (rig.toml or KITTI calib.txt).
    #[arg(long, required_unless_present = "depth")]
    pub rig: Option<PathBuf>,
    /// A 16-bit depth image instead of a pair (TUM/ICL-NUIM style; 0 = missing).
    #[arg(long, conflicts_with_all = ["left", "right", "rig"])]
    pub depth: Option<PathBuf>,
    /// Colour image registered to --depth.
    #[arg(long, requires = "depth")]
    pub rgb: Option<PathBuf>,
    /// Intrinsics of --depth: fx,fy,cx,cy (pixels; fy may be negative).
    #[arg(long, value_delimiter = ',', requires = "depth")]
    pub intrinsics: Option<Vec<f64>>,
    /// Depth units per metre of --depth (5000 for TUM and ICL-NUIM, 1000 for many sensors).
    #[arg(long, default_value_t = 5000.0)]
    pub depth_scale: f32,
    /// Nearest depth kept, metres.
    #[arg(long, default_value_t = 0.1)]
    pub min_depth: f32,
    /// Farthest depth kept, metres (default: all).
    #[arg(long)]
    pub max_depth: Option<f32>,
    /// Voxel-grid downsampling (centroids), metres.
    #[arg(long)]
    pub voxel: Option<f32>,
    /// Outlier filter: `statistical` (k = 20, 2 sigma) or `radius` (8 neighbours within 3 voxels
    /// or 5 cm).
    #[arg(long, value_enum)]
    pub filter: Option<FilterArg>,
    /// Output cloud (.ply binary, .pcd binary, .xyz text).
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub matcher: MatcherArgs,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Outlier filters on the command line.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum FilterArg {
    /// Mean k-NN distance beyond mean + 2 standard deviations.
    Statistical,
    /// Too few neighbours within a radius.
    Radius,
}

/// Runs `slam-rs cloud`.
pub fn run(args: CloudArgs) -> anyhow::Result<()> {
    let start = Instant::now();
    let max_depth_m = args.max_depth.unwrap_or(f32::INFINITY);
    let raw = match &args.depth {
        Some(depth_path) => {
            let depth = load_dynamic(depth_path)?.to_luma16();
            let Some(k) = args.intrinsics.as_deref().filter(|k| k.len() == 4) else {
                bail!("--depth needs --intrinsics fx,fy,cx,cy (four numbers)");
            };
            let intrinsics = PinholeIntrinsics { fx: k[0], fy: k[1], cx: k[2], cy: k[3] };
            let colour = match &args.rgb {
                Some(p) => Some(load_frame_image(p)?.to_rgb().into_owned()),
                None => None,
            };
            let opts = DepthToCloud { min_depth_m: args.min_depth, max_depth_m, ..DepthToCloud::default() };
            slam_cloud::from_depth(&depth, args.depth_scale, &intrinsics, colour.as_ref(), &opts)?
        }
        None => {
            let (Some(l), Some(r), Some(rig_path)) = (&args.left, &args.right, &args.rig) else {
                bail!("give LEFT RIGHT --rig RIG, or --depth D --intrinsics fx,fy,cx,cy");
            };
            let left = load_frame_image(l)?;
            let right = load_frame_image(r)?;
            let rig = slam_camera::folder::rig_from_file(rig_path, left.width(), left.height())?;
            let disparity = Matcher::new(args.matcher.params())?.compute(&left, &right)?;
            let opts = DisparityToCloud { min_depth_m: args.min_depth, max_depth_m, ..DisparityToCloud::default() };
            slam_cloud::from_disparity(&disparity, &rig, Some(&left), &opts)?
        }
    };
    let raw_points = raw.len();
    let mut cloud: PointCloud = match args.voxel {
        Some(v) => slam_cloud::voxel_downsample(&raw, v, VoxelMode::Centroid)?,
        None => raw,
    };
    cloud.pixels = None;
    let before_filter = cloud.len();
    cloud = match args.filter {
        Some(FilterArg::Statistical) => slam_cloud::remove_statistical_outliers(&cloud, 20, 2.0)?,
        Some(FilterArg::Radius) => {
            let radius = args.voxel.map_or(0.05, |v| 3.0 * v);
            slam_cloud::remove_radius_outliers(&cloud, radius, 8)?
        }
        None => cloud,
    };
    slam_cloud::io::write_cloud(&args.out, &cloud).with_context(|| format!("writing {}", args.out.display()))?;
    let ms = start.elapsed().as_secs_f64() * 1e3;
    let report = json!({
        "out": args.out, "points": cloud.len(), "points_before_sampling": raw_points,
        "removed_as_outliers": before_filter - cloud.len(), "colour": cloud.colors.is_some(), "ms": ms,
        "bounds": cloud.aabb().map(|b| json!({"min": [b.min.x, b.min.y, b.min.z], "max": [b.max.x, b.max.y, b.max.z]})),
    });
    if args.json {
        return crate::output::print_json(&report);
    }
    println!(
        "{} points ({} back-projected, {} outliers removed) -> {} in {ms:.1} ms",
        cloud.len(),
        raw_points,
        before_filter - cloud.len(),
        args.out.display()
    );
    Ok(())
}
