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

/// Lattice cells per period of the noise (along each axis).
const PERIOD: usize = 1024;
const MASK: usize = PERIOD - 1;

/// A seeded value-noise lattice: a permutation table and three random values per entry.
///
/// The lattice repeats every 1024 cells; layers and octaves sample it at different offsets.
pub struct Lattice {
    perm: Box<[u16; 2 * PERIOD]>,
    values: Box<[[f32; 3]; PERIOD]>,
}

impl std::fmt::Debug for Lattice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Lattice { .. }")
    }
}

impl Lattice {
    /// A lattice shuffled and filled from `seed` (ChaCha8, so the same on every platform).
    pub fn new(seed: u64) -> Self {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut order: Vec<u16> = (0..PERIOD as u16).collect();
        for i in (1..PERIOD).rev() {
            order.swap(i, rng.random_range(0..=i));
        }
        let mut perm = Box::new([0u16; 2 * PERIOD]);
        for (i, p) in perm.iter_mut().enumerate() {
            *p = order[i & MASK];
        }
        let mut values = Box::new([[0f32; 3]; PERIOD]);
        for v in values.iter_mut() {
            *v = [rng.random::<f32>(), rng.random::<f32>(), rng.random::<f32>()];
        }
        Self { perm, values }
    }

    #[inline]
    fn p(&self, i: usize) -> usize {
        usize::from(self.perm[i & (2 * PERIOD - 1)])
    }

    /// The values of lattice corner (ix, iy, iz).
    pub fn corner(&self, ix: i64, iy: i64, iz: i64) -> [f64; 3] {
        let (x, y, z) = ((ix as usize) & MASK, (iy as usize) & MASK, (iz as usize) & MASK);
        self.values[self.p(self.p(self.p(x) + y) + z) & MASK].map(f64::from)
    }

    /// Trilinear interpolation (quintic fade) of the first `N` corner values around `p`.
    #[inline]
    fn interpolate<const N: usize>(&self, p: [f64; 3]) -> [f64; N] {
        let (ix, iy, iz) = (floor_i64(p[0]), floor_i64(p[1]), floor_i64(p[2]));
        let (tx, ty, tz) = (fade(p[0] - ix as f64), fade(p[1] - iy as f64), fade(p[2] - iz as f64));
        let (x, y, z) = ((ix as usize) & MASK, (iy as usize) & MASK, (iz as usize) & MASK);
        let (px0, px1) = (self.p(x), self.p(x + 1));
        let (p00, p01, p10, p11) = (self.p(px0 + y), self.p(px0 + y + 1), self.p(px1 + y), self.p(px1 + y + 1));
        let v = |pxy: usize, dz: usize| self.values[self.p(pxy + z + dz) & MASK];
        let (c000, c100, c010, c110) = (v(p00, 0), v(p10, 0), v(p01, 0), v(p11, 0));
        let (c001, c101, c011, c111) = (v(p00, 1), v(p10, 1), v(p01, 1), v(p11, 1));
        let mut out = [0.0; N];
        for (k, o) in out.iter_mut().enumerate() {
            let g = |c: [f32; 3]| f64::from(c[k % 3]);
            let x00 = lerp(g(c000), g(c100), tx);
            let x10 = lerp(g(c010), g(c110), tx);
            let x01 = lerp(g(c001), g(c101), tx);
            let x11 = lerp(g(c011), g(c111), tx);
            *o = lerp(lerp(x00, x10, ty), lerp(x01, x11, ty), tz);
        }
        out
    }

    /// Smooth value noise in [0, 1] with one lattice cell per unit of `p`.
    pub fn value_noise(&self, p: [f64; 3]) -> f64 {
        self.interpolate::<1>(p)[0]
    }

    /// Three independent smooth value noises in [0, 1] on the same lattice.
    pub fn value_noise3(&self, p: [f64; 3]) -> [f64; 3] {
        self.interpolate::<3>(p)
    }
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
/// out (their mean 0.5 takes their place); `layer` offsets the lattice so that several
/// patterns drawn from one lattice are unrelated. Result in [0, 1].
pub fn fbm(lattice: &Lattice, p: [f64; 3], spacing_m: f64, octaves: u32, footprint_m: f64, layer: f64) -> f64 {
    let mut sum = 0.0;
    let mut norm = 0.0;
    let mut amp = 1.0;
    let mut spacing = spacing_m;
    for k in 0..octaves {
        let w = octave_weight(spacing, footprint_m);
        let f = 1.0 / spacing;
        let v = if w > 0.0 {
            // Offset every layer and octave so that they sample unrelated parts of the lattice.
            let off = layer + 97.31 * f64::from(k);
            lattice.value_noise([p[0] * f + off, p[1] * f - 0.7 * off, p[2] * f + 0.3 * off])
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
        let lattice = Lattice::new(7);
        // At lattice points the noise equals the corner value; the lattice repeats every 1024 cells.
        assert_eq!(lattice.value_noise([3.0, -2.0, 5.0]), lattice.corner(3, -2, 5)[0]);
        assert_eq!(lattice.value_noise3([-3.0, 2.0, -5.0]), lattice.corner(-3, 2, -5));
        assert_eq!(lattice.corner(-3, 2, -5), lattice.corner(1021, 1026, 1019));
        // Continuity across a cell boundary.
        let a = lattice.value_noise([3.999_999_9, 0.3, 0.7]);
        let b = lattice.value_noise([4.000_000_1, 0.3, 0.7]);
        assert!((a - b).abs() < 1e-6, "{a} vs {b}");
        let c = lattice.value_noise3([-0.999_999_9, 0.3, 0.7]);
        let d = lattice.value_noise3([-1.000_000_1, 0.3, 0.7]);
        assert!(c.iter().zip(d).all(|(x, y)| (x - y).abs() < 1e-6 && (0.0..=1.0).contains(x)));
        // Another seed, another lattice.
        assert_ne!(Lattice::new(8).corner(3, -2, 5), lattice.corner(3, -2, 5));
    }

    #[test]
    fn fine_octaves_fade_out_when_unresolved() {
        // A footprint larger than every octave spacing leaves the mean.
        assert_eq!(fbm(&Lattice::new(3), [0.3, 0.2, 0.1], 0.01, 4, 1.0, 0.0), 0.5);
        assert_eq!(octave_weight(0.03, 0.01), 1.0);
        assert_eq!(octave_weight(0.015, 0.01), 0.0);
    }
}
