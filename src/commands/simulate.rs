//! `slam-rs simulate`: render a synthetic stereo sequence to disk in the KITTI layout.

use std::path::PathBuf;
use std::time::Instant;

use serde_json::json;
use slam_sim::{Preset, SimConfig};

/// Arguments of `slam-rs simulate`.
#[derive(Debug, clap::Args)]
pub struct SimulateArgs {
    /// Preset: lateral (2 m sideways), frontal (1.5 m forward), circle (two laps, 3 m
    /// diameter) or corridor.
    pub preset: String,
    /// Output folder (image_l/, image_r/, disp_l/, calib.txt, rig.toml, poses.txt, times.txt).
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub sim: SimArgs,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Synthetic-scene settings shared by `simulate` and `run sim:<preset>`.
#[derive(Debug, Clone, clap::Args)]
pub struct SimArgs {
    /// Image width (pixels).
    #[arg(long, default_value_t = 640)]
    pub width: u32,
    /// Image height (pixels).
    #[arg(long, default_value_t = 480)]
    pub height: u32,
    /// Number of frames (default: the preset's own).
    #[arg(long)]
    pub frames: Option<usize>,
    /// Image noise, standard deviation in grey levels.
    #[arg(long, default_value_t = 1.5)]
    pub noise: f64,
    /// Seed of scene, textures and noise.
    #[arg(long, default_value_t = 42)]
    pub seed: u64,
}

impl SimArgs {
    /// The simulator configuration.
    pub fn config(&self) -> SimConfig {
        SimConfig {
            width: self.width,
            height: self.height,
            frames: self.frames,
            noise_sigma: self.noise,
            seed: self.seed,
            ..SimConfig::default()
        }
    }
}

/// Runs `slam-rs simulate`.
pub fn run(args: SimulateArgs) -> anyhow::Result<()> {
    let preset = Preset::from_name(&args.preset)?;
    let seq = preset.sequence(&args.sim.config())?;
    let bar = crate::output::progress(seq.len() as u64, "rendering", args.json);
    let start = Instant::now();
    slam_sim::write_kitti_layout(&seq, &args.out, &mut |done, _total| bar.set_position(done as u64))?;
    bar.finish_and_clear();
    let secs = start.elapsed().as_secs_f64();
    let report = json!({
        "preset": preset.name(), "out": args.out, "frames": seq.len(), "width": seq.rig().width,
        "height": seq.rig().height, "path_length_m": seq.path_length_m(), "seconds": secs,
        "ms_per_frame": secs * 1e3 / seq.len().max(1) as f64, "rig": seq.rig(),
    });
    if args.json {
        return crate::output::print_json(&report);
    }
    println!(
        "{}: {} frames {}x{}, path {:.3} m, written to {} in {:.1} s ({:.0} ms/frame)",
        preset.name(),
        seq.len(),
        seq.rig().width,
        seq.rig().height,
        seq.path_length_m(),
        args.out.display(),
        secs,
        secs * 1e3 / seq.len().max(1) as f64
    );
    Ok(())
}
