//! RGB -> HSI colour conversion through a shared lookup table of all 2^24 RGB values.
//!
//! Only hue and saturation are kept (intensity is ignored by the colour rejection, which
//! makes it robust to exposure changes). Hue is quantised to a `u8` (256 steps over 360
//! degrees, wrapping), saturation to a `u8` (0..=255 for 0..=1), so the table takes 32 MiB
//! and is built once, in parallel, on first use ([`std::sync::OnceLock`]).
//!
//! **HS difference** of two colours: the Euclidean distance of their points in the HS disk,
//! with hue as the angle and saturation as the radius: `|(S1 cos H1, S1 sin H1) - (S2 cos H2,
//! S2 sin H2)|`, in `[0, 2]`. It is continuous at the hue wrap-around and makes hue matter
//! less for unsaturated (greyish) colours whose hue is unreliable.

use std::sync::OnceLock;

/// Quantised hue (`0..=255` for `[0, 360)` degrees) and saturation (`0..=255` for `[0, 1]`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HueSat {
    /// Hue, 256 steps over a full turn.
    pub hue_q: u8,
    /// Saturation, 255 = fully saturated.
    pub sat_q: u8,
}

impl HueSat {
    /// Hue in radians, `[0, 2 pi)`.
    pub fn hue_rad(self) -> f32 {
        self.hue_q as f32 * (std::f32::consts::TAU / 256.0)
    }
    /// Saturation in `[0, 1]`.
    pub fn saturation(self) -> f32 {
        self.sat_q as f32 / 255.0
    }
    /// The point in the HS disk, `(S cos H, S sin H)`.
    pub fn disk(self) -> [f32; 2] {
        let (sin, cos) = self.hue_rad().sin_cos();
        let s = self.saturation();
        [s * cos, s * sin]
    }
}

/// Hue (degrees, `[0, 360)`), saturation and intensity (both `[0, 1]`) by the textbook
/// formula: `H = acos(((R-G)+(R-B))/2 / sqrt((R-G)^2+(R-B)(G-B)))`, reflected to `360 - H`
/// when `B > G`; `S = 1 - 3 min(R,G,B)/(R+G+B)`; `I = (R+G+B)/3`. Grey has hue 0, black has
/// saturation 0.
pub fn rgb_to_hsi(rgb: [u8; 3]) -> (f64, f64, f64) {
    let r = rgb[0] as f64 / 255.0;
    let g = rgb[1] as f64 / 255.0;
    let b = rgb[2] as f64 / 255.0;
    let sum = r + g + b;
    let intensity = sum / 3.0;
    let saturation = if sum <= 0.0 { 0.0 } else { 1.0 - 3.0 * r.min(g).min(b) / sum };
    let num = 0.5 * ((r - g) + (r - b));
    let den = ((r - g) * (r - g) + (r - b) * (g - b)).sqrt();
    let hue = if den <= 1e-12 {
        0.0
    } else {
        let theta = (num / den).clamp(-1.0, 1.0).acos().to_degrees();
        if b > g { 360.0 - theta } else { theta }
    };
    (hue, saturation, intensity)
}

fn quantise(rgb: [u8; 3]) -> HueSat {
    let (h, s, _) = rgb_to_hsi(rgb);
    let hue_q = ((h / 360.0 * 256.0).round() as i64).rem_euclid(256) as u8;
    let sat_q = (s * 255.0).round().clamp(0.0, 255.0) as u8;
    HueSat { hue_q, sat_q }
}

fn table() -> &'static [HueSat] {
    static TABLE: OnceLock<Vec<HueSat>> = OnceLock::new();
    TABLE.get_or_init(|| {
        // Plain scoped threads, not rayon: the first call often comes from inside a rayon
        // job, and rayon workers blocked on this OnceLock could never run rayon sub-tasks of
        // the initialiser (a deadlock).
        let mut t = vec![HueSat { hue_q: 0, sat_q: 0 }; 1 << 24];
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get()).clamp(1, 16);
        let per_thread = (256usize).div_ceil(threads) << 16;
        std::thread::scope(|scope| {
            for (part, block) in t.chunks_mut(per_thread).enumerate() {
                scope.spawn(move || {
                    for (i, out) in block.iter_mut().enumerate() {
                        let index = part * per_thread + i;
                        *out = quantise([(index >> 16) as u8, (index >> 8) as u8, index as u8]);
                    }
                });
            }
        });
        t
    })
}

/// Hue and saturation of an RGB colour through the shared table (built on first call).
pub fn hue_sat(rgb: [u8; 3]) -> HueSat {
    let index = ((rgb[0] as usize) << 16) | ((rgb[1] as usize) << 8) | rgb[2] as usize;
    // The table has exactly 2^24 entries, so every 24-bit index is in range.
    table().get(index).copied().unwrap_or(HueSat { hue_q: 0, sat_q: 0 })
}

/// HS-disk point of an RGB colour (see the module docs).
pub fn hs_disk(rgb: [u8; 3]) -> [f32; 2] {
    hue_sat(rgb).disk()
}

/// HS difference of two HS-disk points (Euclidean distance in the disk, `[0, 2]`).
#[inline]
pub fn hs_difference(a: [f32; 2], b: [f32; 2]) -> f32 {
    let dx = a[0] - b[0];
    let dy = a[1] - b[1];
    (dx * dx + dy * dy).sqrt()
}
