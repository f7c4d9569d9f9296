//! Render time per frame of every preset at 640x480, and optionally a PNG of each first frame.
//!
//! `cargo run --release -p slam-sim --example render_timing [FRAMES] [OUT_DIR]`

use std::time::Instant;

use slam_sim::{Preset, SimConfig};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let frames: usize = args.next().map(|a| a.parse()).transpose()?.unwrap_or(5);
    let out_dir = args.next().map(std::path::PathBuf::from);
    let config = SimConfig::default();
    println!("rayon threads: {}", rayon::current_num_threads());
    for preset in Preset::ALL {
        let seq = preset.sequence(&config)?;
        let step = (seq.len() / frames.max(1)).max(1);
        let indices: Vec<usize> = (0..seq.len()).step_by(step).take(frames).collect();
        let start = Instant::now();
        let mut textured = 0.0;
        let mut disparity_range = (f32::INFINITY, 0.0f32);
        for &i in &indices {
            let f = seq.frame(i)?;
            textured += f.textured_fraction();
            for d in f.disparity_px.iter().filter(|d| d.is_finite()) {
                disparity_range = (disparity_range.0.min(*d), disparity_range.1.max(*d));
            }
            if i == 0
                && let Some(dir) = &out_dir
            {
                std::fs::create_dir_all(dir)?;
                f.left.save(dir.join(format!("{}_left.png", preset.name())))?;
                f.right.save(dir.join(format!("{}_right.png", preset.name())))?;
            }
        }
        let ms = start.elapsed().as_secs_f64() * 1e3 / indices.len() as f64;
        println!(
            "{:<9} {:>4} frames  {:7.1} ms/frame (stereo pair + ground truth, 640x480)  textured {:.3}  disparity {:.1}-{:.1} px",
            preset.name(),
            indices.len(),
            ms,
            textured / indices.len() as f64,
            disparity_range.0,
            disparity_range.1
        );
    }
    Ok(())
}
