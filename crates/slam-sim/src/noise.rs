//! Hash-based 3D value noise: a pure function of a point and a seed, so every view of a
//! surface point sees the same value (what stereo matching relies on).

/// Mixes a 64-bit value into a well-distributed hash (the SplitMix64 finaliser).
#[inline]
pub fn mix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Hash of an integer lattice point and a seed.
#[inline]
pub fn hash3(ix: i64, iy: i64, iz: i64, seed: u64) -> u64 {
    let mut h = mix64(seed ^ (ix as u64).wrapping_mul(0xA24B_AED4_963E_E407));
    h = mix64(h ^ (iy as u64).wrapping_mul(0x9FB2_1C65_1E98_DF25));
    mix64(h ^ (iz as u64).wrapping_mul(0xD6E8_FEB8_6659_FD93))
}

/// A hash mapped to [0, 1).
#[inline]
pub fn unit(h: u64) -> f64 {
    (h >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// `floor` as an integer, without a libm call.
#[inline]
fn floor_i64(x: f64) -> i64 {
    let i = x as i64;
    i - i64::from((i as f64) > x)
}

#[inline]
fn fade(t: f64) -> f64 {
    t * t * t * (t * (t * 6.0 - 15.0) + 10.0)
}

#[inline]
fn lerp(a: f64, b: f64, t: f64) -> f64 {
    a + (b - a) * t
}

/// A light finaliser for combining pre-hashed axis coordinates.
#[inline]
fn fmix(mut h: u64) -> u64 {
    h ^= h >> 32;
    h = h.wrapping_mul(0xD6E8_FEB8_6659_FD93);
    h ^ (h >> 29)
}

/// The hash of lattice corner (ix, iy, iz): per-axis hashes combined by a light finaliser.
#[inline]
fn corner_hash(hx: u64, hy: u64, hz: u64) -> u64 {
    fmix(hx ^ hy.rotate_left(21) ^ hz.rotate_left(42))
}

#[inline]
fn axis_hash(i: i64, seed: u64, salt: u64) -> u64 {
    mix64(seed ^ salt ^ (i as u64).wrapping_mul(0xA24B_AED4_963E_E407))
}

/// The value of value-noise lattice corner (ix, iy, iz), in [0, 1).
pub fn lattice_value(ix: i64, iy: i64, iz: i64, seed: u64) -> f64 {
    unit(corner_hash(axis_hash(ix, seed, 0), axis_hash(iy, seed, 1 << 62), axis_hash(iz, seed, 1 << 63)))
}

/// Trilinear interpolation (with quintic fade) of the 8 corner hashes around `p`, each mapped
/// to `N` values in [0, 1) by `split`.
#[inline]
fn interpolate<const N: usize>(p: [f64; 3], seed: u64, split: impl Fn(u64) -> [f64; N]) -> [f64; N] {
    let (ix, iy, iz) = (floor_i64(p[0]), floor_i64(p[1]), floor_i64(p[2]));
    let (tx, ty, tz) = (fade(p[0] - ix as f64), fade(p[1] - iy as f64), fade(p[2] - iz as f64));
    let hx = [axis_hash(ix, seed, 0), axis_hash(ix + 1, seed, 0)];
    let hy = [axis_hash(iy, seed, 1 << 62), axis_hash(iy + 1, seed, 1 << 62)];
    let hz = [axis_hash(iz, seed, 1 << 63), axis_hash(iz + 1, seed, 1 << 63)];
    let c = |a: usize, b: usize, d: usize| split(corner_hash(hx[a], hy[b], hz[d]));
    let (c000, c100, c010, c110) = (c(0, 0, 0), c(1, 0, 0), c(0, 1, 0), c(1, 1, 0));
    let (c001, c101, c011, c111) = (c(0, 0, 1), c(1, 0, 1), c(0, 1, 1), c(1, 1, 1));
    let mut out = [0.0; N];
    for (k, o) in out.iter_mut().enumerate() {
        let x00 = lerp(c000[k], c100[k], tx);
        let x10 = lerp(c010[k], c110[k], tx);
        let x01 = lerp(c001[k], c101[k], tx);
        let x11 = lerp(c011[k], c111[k], tx);
        *o = lerp(lerp(x00, x10, ty), lerp(x01, x11, ty), tz);
    }
    out
}

/// Smooth value noise in [0, 1] with one lattice cell per unit of `p`.
pub fn value_noise(p: [f64; 3], seed: u64) -> f64 {
    interpolate(p, seed, |h| [unit(h)])[0]
}

/// Three independent smooth value noises in [0, 1] on the same lattice (21 hash bits each).
pub fn value_noise3(p: [f64; 3], seed: u64) -> [f64; 3] {
    const SCALE: f64 = 1.0 / (1u64 << 21) as f64;
    interpolate(p, seed, |h| {
        [(h & 0x1F_FFFF) as f64 * SCALE, ((h >> 21) & 0x1F_FFFF) as f64 * SCALE, ((h >> 42) & 0x1F_FFFF) as f64 * SCALE]
    })
}

/// Weight of a noise octave whose lattice spacing is `spacing_m` when one pixel covers
/// `footprint_m` of the surface: 1 when the cell spans at least 3 pixels, fading to 0 at 1.5
/// pixels, so that detail finer than the pixel grid does not alias.
#[inline]
pub fn octave_weight(spacing_m: f64, footprint_m: f64) -> f64 {
    let cells_px = spacing_m / footprint_m.max(1e-9);
    ((cells_px - 1.5) / 1.5).clamp(0.0, 1.0)
}

/// Fractal sum of `octaves` value-noise octaves, the first with lattice spacing `spacing_m`,
/// each next one half as coarse and half as strong; octaves too fine for `footprint_m` fade
/// out (their mean 0.5 takes their place). Result in [0, 1].
pub fn fbm(p: [f64; 3], spacing_m: f64, octaves: u32, footprint_m: f64, seed: u64) -> f64 {
    let mut sum = 0.0;
    let mut norm = 0.0;
    let mut amp = 1.0;
    let mut spacing = spacing_m;
    for k in 0..octaves {
        let w = octave_weight(spacing, footprint_m);
        let f = 1.0 / spacing;
        let v = if w > 0.0 {
            // Offset every octave so lattice corners of different octaves do not coincide.
            let off = 17.31 * f64::from(k);
            value_noise([p[0] * f + off, p[1] * f - off, p[2] * f + 0.5 * off], seed.wrapping_add(u64::from(k)))
        } else {
            0.5
        };
        sum += amp * (0.5 + w * (v - 0.5));
        norm += amp;
        amp *= 0.5;
        spacing *= 0.5;
    }
    sum / norm
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn value_noise_is_continuous_and_hits_lattice_values() {
        let seed = 7;
        // At lattice points the noise equals the hashed corner value.
        let v = value_noise([3.0, -2.0, 5.0], seed);
        assert_eq!(v, lattice_value(3, -2, 5, seed));
        assert_eq!(value_noise([-3.0, 2.0, -5.0], seed), lattice_value(-3, 2, -5, seed));
        // Continuity across a cell boundary.
        let a = value_noise([3.999_999_9, 0.3, 0.7], seed);
        let b = value_noise([4.000_000_1, 0.3, 0.7], seed);
        assert!((a - b).abs() < 1e-6, "{a} vs {b}");
        let c = value_noise3([-0.999_999_9, 0.3, 0.7], seed);
        let d = value_noise3([-1.000_000_1, 0.3, 0.7], seed);
        assert!(c.iter().zip(d).all(|(x, y)| (x - y).abs() < 1e-6 && (0.0..=1.0).contains(x)));
    }

    #[test]
    fn fine_octaves_fade_out_when_unresolved() {
        // A footprint larger than every octave spacing leaves the mean.
        assert_eq!(fbm([0.3, 0.2, 0.1], 0.01, 4, 1.0, 3), 0.5);
        assert_eq!(octave_weight(0.03, 0.01), 1.0);
        assert_eq!(octave_weight(0.015, 0.01), 0.0);
    }
}
