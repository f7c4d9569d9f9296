//! `slam-rs record`: re-record any stereo source as a ROS 2 bag (MCAP).

use std::path::PathBuf;

use serde_json::json;

use super::input::{InputArgs, open_source};

/// Arguments of `slam-rs record`.
#[derive(Debug, clap::Args)]
pub struct RecordArgs {
    /// The input: a KITTI folder, a stereo folder, a bag or sim:<preset>.
    pub input: String,
    /// The bag to write (MCAP, ROS 2 CDR messages, zstd chunks, with summary).
    pub out: PathBuf,
    /// Topic prefix: images go to PREFIX/left/image_rect, camera info to PREFIX/left/camera_info, ...
    #[arg(long, default_value = "/stereo")]
    pub prefix: String,
    #[command(flatten)]
    pub input_args: InputArgs,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Runs `slam-rs record`.
pub fn run(args: RecordArgs) -> anyhow::Result<()> {
    let mut source = open_source(&args.input, &args.input_args)?;
    let bar = crate::output::progress(source.frame_count().unwrap_or(0) as u64, "recording", args.json);
    let summary = slam_camera::bag::record_source(source.as_mut(), &args.out, &args.prefix, &mut |done, _| {
        bar.set_position(done as u64)
    })?;
    bar.finish_and_clear();
    if args.json {
        let report =
            json!({"input": args.input, "out": args.out, "frames": summary.frames, "messages": summary.messages});
        return crate::output::print_json(&report);
    }
    println!(
        "recorded {} frames ({} messages) of {} into {}",
        summary.frames,
        summary.messages,
        args.input,
        args.out.display()
    );
    Ok(())
}
