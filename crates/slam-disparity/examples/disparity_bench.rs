//! Times the matcher on one stereo pair and prints one JSON line; optionally scores it against ground truth
//! and writes the disparity as PFM / false-colour PNG.
//!
//! ```text
//! disparity_bench --left L.png --right R.png [--gt GT.png --gt-scale 4] [--threads 1] [--iters 20]
//!   [--num-disparities 64] [--min-disparity 0] [--window 9] [--raw] [--prefilter-cap 31]
//!   [--texture 10] [--uniqueness 15] [--lr 1.0|off] [--speckle-size 100] [--speckle-diff 2.0]
//!   [--subpixel none|parabola|equiangular|intensity] [--step 1] [--path scalar|sse2|avx2|avx512|neon] [--pfm out.pfm] [--png out.png]
//! ```

use std::path::PathBuf;
use std::time::Instant;

use slam_disparity::{Matcher, MatcherParams, Prefilter, SimdPath, SpeckleFilter, Subpixel};

fn peak_rss_kib() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1).and_then(|v| v.parse().ok()))
        })
        .unwrap_or(0)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let get = |name: &str| args.iter().position(|a| a == name).and_then(|i| args.get(i + 1)).cloned();
    let num = |name: &str, default: f64| -> Result<f64, Box<dyn std::error::Error>> {
        Ok(match get(name) {
            Some(v) => v.parse::<f64>().map_err(|e| format!("{name} {v}: {e}"))?,
            None => default,
        })
    };
    let left_path = PathBuf::from(get("--left").ok_or("--left is required")?);
    let right_path = PathBuf::from(get("--right").ok_or("--right is required")?);
    let mut params = if args.iter().any(|a| a == "--raw") {
        MatcherParams::raw(num("--window", 9.0)? as u32, num("--num-disparities", 64.0)? as u32)
    } else {
        let d = MatcherParams::default();
        MatcherParams {
            prefilter: Prefilter::XSobel { cap: num("--prefilter-cap", 31.0)? as u8 },
            texture_threshold: num("--texture", f64::from(d.texture_threshold))? as u32,
            uniqueness_ratio: num("--uniqueness", f64::from(d.uniqueness_ratio))? as u32,
            lr_check_px: match get("--lr").as_deref() {
                Some("off") => None,
                Some(v) => Some(v.parse()?),
                None => d.lr_check_px,
            },
            speckle: match num("--speckle-size", 100.0)? as u32 {
                0 => None,
                s => Some(SpeckleFilter { max_size: s, max_diff_px: num("--speckle-diff", 2.0)? as f32 }),
            },
            subpixel: match get("--subpixel").as_deref() {
                Some("none") => Subpixel::None,
                Some("parabola") => Subpixel::Parabola,
                Some("intensity") => Subpixel::Intensity,
                _ => Subpixel::Equiangular,
            },
            ..d
        }
    };
    params.window_size = num("--window", 9.0)? as u32;
    params.num_disparities = num("--num-disparities", 64.0)? as u32;
    params.min_disparity = num("--min-disparity", 0.0)? as i32;
    params.output_step = num("--step", 1.0)? as u32;
    let threads = num("--threads", 1.0)? as usize;
    let iters = (num("--iters", 20.0)? as usize).max(1);

    let left = slam_camera::image_io::load_frame_image(&left_path)?;
    let right = slam_camera::image_io::load_frame_image(&right_path)?;
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build()?;
    let mut matcher = Matcher::new(params)?;
    if let Some(name) = get("--path") {
        let path = match name.as_str() {
            "scalar" => SimdPath::Scalar,
            "sse2" => SimdPath::Sse2,
            "avx2" => SimdPath::Avx2,
            "avx512" => SimdPath::Avx512,
            "neon" => SimdPath::Neon,
            other => return Err(format!("--path {other}: expected scalar, sse2, avx2, avx512 or neon").into()),
        };
        if !path.is_available() {
            return Err(format!("--path {name} is not available on this CPU").into());
        }
        matcher = matcher.with_path(path);
    }
    let mut disp = slam_disparity::DisparityImage::new_invalid(0, 0);
    let mut times_ms = Vec::with_capacity(iters);
    pool.install(|| -> Result<(), slam_disparity::Error> {
        matcher.compute_into(&left, &right, &mut disp)?; // warm-up: buffers, caches
        for _ in 0..iters {
            let t = Instant::now();
            matcher.compute_into(&left, &right, &mut disp)?;
            times_ms.push(t.elapsed().as_secs_f64() * 1e3);
        }
        Ok(())
    })?;
    times_ms.sort_by(f64::total_cmp);
    let median_ms = times_ms[times_ms.len() / 2];
    let min_ms = times_ms[0];

    let mut json = format!(
        "{{\"width\":{},\"height\":{},\"threads\":{threads},\"path\":\"{:?}\",\"u16_costs\":{},\"ms_per_frame\":{median_ms:.3},\"min_ms\":{min_ms:.3},\"density_all\":{:.3}",
        disp.width,
        disp.height,
        matcher.path(),
        matcher.uses_u16_costs(),
        100.0 * disp.density()
    );
    if let Some(gt) = get("--gt") {
        let truth = slam_disparity::load_scaled_disparity(&PathBuf::from(gt), num("--gt-scale", 1.0)? as f32)?;
        let m = slam_disparity::evaluate(&disp, &truth, None)?;
        json += &format!(
            ",\"bad_2\":{:.3},\"bad_2_all\":{:.3},\"density\":{:.3},\"bad_1\":{:.3},\"avg_abs_error_px\":{:.4}",
            m.bad_2, m.bad_2_all, m.density, m.bad_1, m.avg_abs_error_px
        );
    }
    if let Some(p) = get("--pfm") {
        slam_disparity::write_disparity_pfm(&PathBuf::from(p), &disp)?;
    }
    if let Some(p) = get("--png") {
        slam_disparity::colorize(&disp, (params.max_disparity().max(1)) as f32).save(p)?;
    }
    json += &format!(",\"peak_rss_kib\":{}}}", peak_rss_kib());
    println!("{json}");
    Ok(())
}
