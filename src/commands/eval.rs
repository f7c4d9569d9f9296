//! `slam-rs eval`: trajectory accuracy against ground truth.

use std::path::PathBuf;

use anyhow::{Context, bail};
use serde_json::json;
use slam_camera::Trajectory;
use slam_map::metrics::{Alignment, EvalSettings, TrajectoryMetrics, evaluate};

/// Arguments of `slam-rs eval`.
#[derive(Debug, clap::Args)]
pub struct EvalArgs {
    /// Ground-truth trajectory (TUM or KITTI, detected from the column count).
    #[arg(long)]
    pub gt: PathBuf,
    /// Estimated trajectory (TUM or KITTI), one pose per ground-truth pose.
    #[arg(long)]
    pub est: PathBuf,
    /// Alignment before the absolute trajectory error.
    #[arg(long, value_enum, default_value = "se3")]
    pub align: AlignArg,
    /// Drift sub-sequence lengths in metres, comma separated (default: 10%..100% of the path).
    #[arg(long, value_delimiter = ',')]
    pub lengths: Option<Vec<f64>>,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Alignment choices on the command line.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum AlignArg {
    /// No alignment (both in the same world frame).
    None,
    /// Rigid alignment (Umeyama).
    Se3,
    /// Similarity alignment (Umeyama with scale).
    Sim3,
}

impl From<AlignArg> for Alignment {
    fn from(a: AlignArg) -> Self {
        match a {
            AlignArg::None => Alignment::None,
            AlignArg::Se3 => Alignment::Se3,
            AlignArg::Sim3 => Alignment::Sim3,
        }
    }
}

/// Runs `slam-rs eval`.
pub fn run(args: EvalArgs) -> anyhow::Result<()> {
    let gt = Trajectory::read(&args.gt).context("reading the ground truth")?;
    let est = Trajectory::read(&args.est).context("reading the estimate")?;
    if gt.len() != est.len() {
        bail!(
            "{} has {} poses but {} has {}: one estimate per ground-truth pose is needed",
            args.gt.display(),
            gt.len(),
            args.est.display(),
            est.len()
        );
    }
    let settings =
        EvalSettings { alignment: args.align.into(), drift_lengths_m: args.lengths.clone(), ..EvalSettings::default() };
    let metrics = evaluate(&est.poses, &gt.poses, &settings)?;
    if args.json {
        return crate::output::print_json(&json!({"gt": args.gt, "est": args.est, "metrics": metrics}));
    }
    print_metrics(&metrics);
    Ok(())
}

/// Prints the headline metrics a person reads first.
pub fn print_metrics(m: &TrajectoryMetrics) {
    println!("frames                 {}", m.frames);
    println!("path length (gt / est) {:.3} m / {:.3} m", m.path_length_gt_m, m.path_length_estimate_m);
    println!(
        "ATE RMSE ({:?})        {:.4} m (max {:.4} m)",
        m.ate.alignment, m.ate.translation_m.rmse, m.ate.translation_m.max
    );
    println!(
        "RPE per {} frame(s)     {:.4} m, {:.4} deg (RMSE)",
        m.rpe_step_frames, m.rpe_per_frames.translation.rmse, m.rpe_per_frames.rotation_deg.rmse
    );
    println!(
        "drift                  {:.3} %, {:.4} deg/m over {} segments",
        m.drift.translation_pct, m.drift.rotation_deg_per_m, m.drift.segments
    );
    println!(
        "final pose error       {:.4} m ({:.2} % of the path), {:.4} deg",
        m.final_pose.translation_m, m.final_pose.translation_pct_of_path, m.final_pose.rotation_deg
    );
}
