//! Speckle removal: small connected regions of similar disparity are invalidated.

/// Reusable buffers of [`filter_speckles`].
#[derive(Debug, Default, Clone)]
pub struct SpeckleScratch {
    visited: Vec<bool>,
    stack: Vec<u32>,
    region: Vec<u32>,
}

/// Invalidates (sets to NaN) every 4-connected region of at most `max_size` pixels, where neighbours belong
/// to one region when both are valid and their disparities differ by at most `max_diff_px`.
pub fn filter_speckles(
    disparity_px: &mut [f32],
    width: usize,
    height: usize,
    max_size: u32,
    max_diff_px: f32,
    scratch: &mut SpeckleScratch,
) {
    let n = width * height;
    if max_size == 0 || disparity_px.len() < n {
        return;
    }
    scratch.visited.clear();
    scratch.visited.resize(n, false);
    for seed in 0..n {
        if scratch.visited[seed] || !disparity_px[seed].is_finite() {
            continue;
        }
        scratch.visited[seed] = true;
        scratch.stack.clear();
        scratch.region.clear();
        scratch.stack.push(seed as u32);
        while let Some(p) = scratch.stack.pop() {
            let p = p as usize;
            scratch.region.push(p as u32);
            let d = disparity_px[p];
            let (x, y) = (p % width, p / width);
            let mut visit = |q: usize| {
                let dq = disparity_px[q];
                if !scratch.visited[q] && dq.is_finite() && (dq - d).abs() <= max_diff_px {
                    scratch.visited[q] = true;
                    scratch.stack.push(q as u32);
                }
            };
            if x > 0 {
                visit(p - 1);
            }
            if x + 1 < width {
                visit(p + 1);
            }
            if y > 0 {
                visit(p - width);
            }
            if y + 1 < height {
                visit(p + width);
            }
        }
        if scratch.region.len() <= max_size as usize {
            for &p in &scratch.region {
                disparity_px[p as usize] = f32::NAN;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn small_islands_go_large_regions_stay() {
        // 6x4: a 2-pixel island of 9.0 inside a region of 2.0; a lone 5.0 pixel.
        let mut d = vec![2.0f32; 24];
        d[7] = 9.0;
        d[8] = 9.0;
        d[22] = 5.0;
        let mut s = SpeckleScratch::default();
        filter_speckles(&mut d, 6, 4, 2, 1.0, &mut s);
        assert!(d[7].is_nan() && d[8].is_nan() && d[22].is_nan());
        assert_eq!(d.iter().filter(|v| v.is_finite()).count(), 21);
        // A tolerance that joins them keeps everything.
        let mut d2 = vec![2.0f32; 24];
        d2[7] = 2.5;
        filter_speckles(&mut d2, 6, 4, 2, 1.0, &mut s);
        assert!(d2.iter().all(|v| v.is_finite()));
    }
}
