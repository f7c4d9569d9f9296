//! `slam-rs disparity`: one rectified pair to a disparity image.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, bail};
use serde_json::json;
use slam_camera::image_io::load_frame_image;
use slam_disparity::{Matcher, MatcherParams, Subpixel};

/// Arguments of `slam-rs disparity`.
#[derive(Debug, clap::Args)]
pub struct DisparityArgs {
    /// Left (reference) image.
    pub left: PathBuf,
    /// Right image.
    pub right: PathBuf,
    /// False-colour PNG of the disparity (invalid pixels black).
    #[arg(long)]
    pub out: PathBuf,
    /// Raw disparity in pixels as PFM (invalid = +inf, Middlebury style).
    #[arg(long)]
    pub pfm: Option<PathBuf>,
    /// Rig file (rig.toml or KITTI calib.txt): reports the depth range seen.
    #[arg(long)]
    pub rig: Option<PathBuf>,
    /// Ground-truth disparity (PFM, or PNG/PGM scaled by --gt-scale) to score against.
    #[arg(long)]
    pub eval: Option<PathBuf>,
    /// Scale of integer ground truth (default 16 for .pgm, 4 for .png).
    #[arg(long)]
    pub gt_scale: Option<f32>,
    #[command(flatten)]
    pub matcher: MatcherArgs,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Block-matching settings on the command line (defaults are `MatcherParams::default()`).
#[derive(Debug, Clone, clap::Args)]
pub struct MatcherArgs {
    /// Matching window side, odd, 3..=31 (pixels).
    #[arg(long, default_value_t = 9)]
    pub window: u32,
    /// Smallest disparity searched (pixels).
    #[arg(long, default_value_t = 0)]
    pub min_disparity: i32,
    /// Number of disparities searched.
    #[arg(long, default_value_t = 64)]
    pub num_disparities: u32,
    /// Uniqueness ratio, percent (0 disables).
    #[arg(long, default_value_t = 15)]
    pub uniqueness: u32,
    /// Texture threshold (0 disables).
    #[arg(long, default_value_t = 10)]
    pub texture: u32,
    /// Left-right consistency tolerance in pixels (negative disables).
    #[arg(long, default_value_t = 1.0)]
    pub lr_check: f32,
    /// Compute only every k-th row and column (the other pixels are invalid): ~k^2 less work.
    #[arg(long, default_value_t = 1)]
    pub output_step: u32,
    /// Subpixel fit: of the prefiltered costs (equiangular, parabola), or of the unfiltered
    /// intensities' SAD around the winner (intensity, what `slam-rs run` uses), or none.
    #[arg(long, value_enum, default_value_t = SubpixelArg::Equiangular)]
    pub subpixel: SubpixelArg,
    /// Raw SAD: no prefilter, no validation, integer disparities.
    #[arg(long)]
    pub raw: bool,
}

/// `--subpixel` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum SubpixelArg {
    /// Integer disparities.
    None,
    /// Parabola through the prefiltered costs.
    Parabola,
    /// Equiangular fit of the prefiltered costs.
    Equiangular,
    /// Equiangular fit of the unfiltered intensities' SAD.
    Intensity,
}

impl From<SubpixelArg> for Subpixel {
    fn from(arg: SubpixelArg) -> Self {
        match arg {
            SubpixelArg::None => Subpixel::None,
            SubpixelArg::Parabola => Subpixel::Parabola,
            SubpixelArg::Equiangular => Subpixel::Equiangular,
            SubpixelArg::Intensity => Subpixel::Intensity,
        }
    }
}

impl MatcherArgs {
    /// The matcher parameters these arguments describe.
    pub fn params(&self) -> MatcherParams {
        if self.raw {
            return MatcherParams {
                min_disparity: self.min_disparity,
                output_step: self.output_step,
                ..MatcherParams::raw(self.window, self.num_disparities)
            };
        }
        MatcherParams {
            window_size: self.window,
            min_disparity: self.min_disparity,
            num_disparities: self.num_disparities,
            uniqueness_ratio: self.uniqueness,
            texture_threshold: self.texture,
            lr_check_px: (self.lr_check >= 0.0).then_some(self.lr_check),
            subpixel: self.subpixel.into(),
            output_step: self.output_step,
            ..MatcherParams::default()
        }
    }
}

/// Runs `slam-rs disparity`.
pub fn run(args: DisparityArgs) -> anyhow::Result<()> {
    let left = load_frame_image(&args.left)?;
    let right = load_frame_image(&args.right)?;
    if (left.width(), left.height()) != (right.width(), right.height()) {
        bail!(
            "{} is {}x{} but {} is {}x{}: a rectified pair has equal sizes",
            args.left.display(),
            left.width(),
            left.height(),
            args.right.display(),
            right.width(),
            right.height()
        );
    }
    let params = args.matcher.params();
    let mut matcher = Matcher::new(params)?;
    let start = Instant::now();
    let disparity = matcher.compute(&left, &right)?;
    let ms = start.elapsed().as_secs_f64() * 1e3;
    let max_d = params.max_disparity().max(1) as f32;
    slam_disparity::colorize(&disparity, max_d)
        .save(&args.out)
        .with_context(|| format!("writing {}", args.out.display()))?;
    if let Some(pfm) = &args.pfm {
        slam_disparity::write_disparity_pfm(pfm, &disparity)?;
    }
    let mut report = json!({
        "left": args.left, "right": args.right, "width": disparity.width, "height": disparity.height,
        "ms": ms, "simd": format!("{:?}", matcher.path()), "density_pct": disparity.density() * 100.0,
        "out": args.out, "pfm": args.pfm,
    });
    if let Some(rig_path) = &args.rig {
        let rig = slam_camera::folder::rig_from_file(rig_path, disparity.width, disparity.height)?;
        let (lo, hi) = disparity
            .data_px
            .iter()
            .filter(|d| d.is_finite() && **d > 0.0)
            .fold((f32::INFINITY, 0f32), |(lo, hi), &d| (lo.min(d), hi.max(d)));
        report["depth_range_m"] =
            json!([rig.depth_from_disparity(f64::from(hi)), rig.depth_from_disparity(f64::from(lo))]);
    }
    if let Some(gt_path) = &args.eval {
        let gt = slam_camera::middlebury::load_ground_truth(gt_path, args.gt_scale, disparity.width, disparity.height)?;
        let m = slam_disparity::evaluate(&disparity, &gt, None)?;
        report["metrics"] = json!({
            "bad_0_5_pct": m.bad_0_5, "bad_1_pct": m.bad_1, "bad_2_pct": m.bad_2, "bad_4_pct": m.bad_4,
            "bad_2_all_pct": m.bad_2_all, "density_pct": m.density, "avg_abs_error_px": m.avg_abs_error_px,
            "evaluated_px": m.evaluated_px,
        });
    }
    if args.json {
        return crate::output::print_json(&report);
    }
    println!(
        "{}x{} in {ms:.2} ms ({:?}), {:.1}% valid -> {}",
        disparity.width,
        disparity.height,
        matcher.path(),
        disparity.density() * 100.0,
        args.out.display()
    );
    if let Some(m) = report.get("metrics") {
        println!(
            "bad-2.0 {:.2}% (est-only), {:.2}% (bad + missing), density {:.1}%, avg error {:.3} px",
            m["bad_2_pct"].as_f64().unwrap_or(f64::NAN),
            m["bad_2_all_pct"].as_f64().unwrap_or(f64::NAN),
            m["density_pct"].as_f64().unwrap_or(f64::NAN),
            m["avg_abs_error_px"].as_f64().unwrap_or(f64::NAN)
        );
    }
    Ok(())
}
