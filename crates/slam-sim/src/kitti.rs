//! Writing a sequence to disk in the KITTI odometry layout (plus ground-truth disparity).

use std::fmt::Write as _;
use std::path::Path;

use slam_camera::pfm::{FloatImage, write_pfm};

use crate::error::{Error, Result};
use crate::sequence::Sequence;

/// Writes `seq` under `dir` (created if missing):
///
/// - `image_l/000000.png`, `image_r/000000.png`, ...: colour PNGs;
/// - `disp_l/000000.pfm`, ...: exact left disparity, pixels (NaN where nothing was hit);
/// - `calib.txt` (KITTI P0..P3), `rig.toml`;
/// - `poses.txt`: one row-major 3x4 `T_world_camera` per line, relative to the first pose;
/// - `times.txt`: one time stamp per line, seconds.
///
/// `progress(done, total)` is called after each frame (and once with 0 before the first).
pub fn write_kitti_layout(seq: &Sequence, dir: &Path, progress: &mut dyn FnMut(usize, usize)) -> Result<()> {
    let total = seq.len();
    let (image_l, image_r, disp_l) = (dir.join("image_l"), dir.join("image_r"), dir.join("disp_l"));
    for d in [dir, image_l.as_path(), image_r.as_path(), disp_l.as_path()] {
        std::fs::create_dir_all(d).map_err(|e| Error::io(d, e))?;
    }
    write_text(&dir.join("calib.txt"), &seq.rig().to_kitti_calib())?;
    write_text(&dir.join("rig.toml"), &seq.rig().to_toml_string())?;
    write_text(&dir.join("poses.txt"), &poses_text(seq))?;
    let mut times = String::new();
    for i in 0..total {
        let _ = writeln!(times, "{:.6e}", seq.timestamp_s(i));
    }
    write_text(&dir.join("times.txt"), &times)?;
    progress(0, total);
    for i in 0..total {
        let frame = seq.frame(i)?;
        let name = format!("{i:06}");
        for (img, folder) in [(&frame.left, &image_l), (&frame.right, &image_r)] {
            let path = folder.join(format!("{name}.png"));
            img.save(&path).map_err(|e| Error::ImageWrite { path: path.clone(), message: e.to_string() })?;
        }
        let disparity = FloatImage { width: frame.width(), height: frame.height(), data: frame.disparity_px };
        write_pfm(&disp_l.join(format!("{name}.pfm")), &disparity)?;
        progress(i + 1, total);
    }
    Ok(())
}

/// The `poses.txt` text: row-major 3x4 of each pose relative to the first, 12 numbers a line.
fn poses_text(seq: &Sequence) -> String {
    let mut out = String::new();
    #[allow(non_snake_case)]
    let T_first_world = seq.poses().first().map(|p| p.inverse()).unwrap_or_default();
    for pose in seq.poses() {
        let m = (T_first_world * pose).to_homogeneous();
        let values: Vec<String> =
            (0..3).flat_map(|r| (0..4).map(move |c| (r, c))).map(|(r, c)| format!("{:.12e}", m[(r, c)])).collect();
        let _ = writeln!(out, "{}", values.join(" "));
    }
    out
}

fn write_text(path: &Path, text: &str) -> Result<()> {
    std::fs::write(path, text).map_err(|e| Error::io(path, e))
}
