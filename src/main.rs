//! The `slam-rs` command-line tool.

mod commands;
mod output;
mod overview;

use clap::{Parser, Subcommand};

/// Stereo visual SLAM: stereo frames in, a trajectory and a 3D map out.
#[derive(Debug, Parser)]
#[command(name = "slam-rs", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run stereo SLAM on a dataset, bag or synthetic preset: trajectory, map and reports.
    Run(commands::run::RunArgs),
    /// Render a synthetic stereo sequence (KITTI layout with poses.txt and calib.txt).
    Simulate(commands::simulate::SimulateArgs),
    /// Compare an estimated trajectory with ground truth: ATE, RPE, drift.
    Eval(commands::eval::EvalArgs),
    /// Disparity of one rectified pair (false-colour PNG, optional PFM and metrics).
    Disparity(commands::disparity::DisparityArgs),
    /// A coloured point cloud from a stereo pair or a depth image (PLY, PCD or XYZ).
    Cloud(commands::cloud::CloudArgs),
    /// Align one point cloud onto another (ICP, point-to-plane, GICP).
    Register(commands::register::RegisterArgs),
    /// Re-record any stereo source as a ROS 2 bag (MCAP) that Foxglove and ROS tools open.
    Record(commands::record::RecordArgs),
    /// Describe a dataset folder, image pair, trajectory or cloud file.
    Info(commands::info::InfoArgs),
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run(args) => commands::run::run(args),
        Command::Simulate(args) => commands::simulate::run(args),
        Command::Eval(args) => commands::eval::run(args),
        Command::Info(args) => commands::info::run(args),
        Command::Disparity(args) => commands::disparity::run(args),
        Command::Register(args) => commands::register::run(args),
        Command::Cloud(args) => commands::cloud::run(args),
        Command::Record(args) => commands::record::run(args),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {}", error_chain(&err));
            std::process::ExitCode::FAILURE
        }
    }
}

/// The error and its causes on one line, leaving out causes whose text the message before
/// already ends with (library errors often print their source themselves).
fn error_chain(err: &anyhow::Error) -> String {
    let mut message = String::new();
    for cause in err.chain() {
        let text = cause.to_string();
        if message.ends_with(&text) {
            continue;
        }
        if !message.is_empty() {
            message.push_str(": ");
        }
        message.push_str(&text);
    }
    message
}
