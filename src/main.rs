//! The `slam-rs` command-line tool.

mod commands;
mod output;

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
    /// Compare an estimated trajectory with ground truth: ATE, RPE, drift.
    Eval(commands::eval::EvalArgs),
    /// Describe a dataset folder, image pair, trajectory or cloud file.
    Info(commands::info::InfoArgs),
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Eval(args) => commands::eval::run(args),
        Command::Info(args) => commands::info::run(args),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
