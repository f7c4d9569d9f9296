//! Procedural colour textures: a pure function of the point on the surface (in the object's
//! own frame), so the left and right views of a point agree and stereo matching works.
//!
//! Each [`Material`] layers large soft blotches of two colours, scattered accent spots, a
//! multi-octave brightness pattern from 12 cm down to below a centimetre, slow hue drift and
//! a fine grain. Octaves finer than the pixel footprint fade out instead of aliasing.

use rand::Rng;

use std::sync::Arc;

use crate::noise::{Lattice, fbm, hash3, octave_weight, unit};

/// An RGB colour, each channel in [0, 1].
pub type Rgb = [f64; 3];

/// A procedural surface texture.
#[derive(Debug, Clone)]
pub struct Material {
    /// Dominant colour.
    pub base: Rgb,
    /// Colour of the large blotches.
    pub secondary: Rgb,
    /// Colour of the scattered spots.
    pub accent: Rgb,
    /// Typical size of the large blotches, metres (spots are about a third of it).
    pub blotch_m: f64,
    /// Seed of this surface's noise.
    seed: u64,
    /// The noise lattice drawn from `seed`.
    lattice: Arc<Lattice>,
}

impl PartialEq for Material {
    fn eq(&self, other: &Self) -> bool {
        // The lattice is a function of the seed.
        (self.base, self.secondary, self.accent, self.blotch_m, self.seed)
            == (other.base, other.secondary, other.accent, other.blotch_m, other.seed)
    }
}

const BRIGHTNESS_SPACING_M: f64 = 0.12;
const BRIGHTNESS_OCTAVES: u32 = 5;
const GRAIN_SPACING_M: f64 = 0.006;
const HUE_SPACING_M: f64 = 0.35;

impl Material {
    /// A random material: three colours of distinct hue, moderate saturation and brightness,
    /// blotches of 0.3-0.9 m.
    pub fn random(rng: &mut impl Rng) -> Self {
        let hue: f64 = rng.random_range(0.0..1.0);
        let hue2 = hue + rng.random_range(0.15..0.45);
        let hue3 = hue + rng.random_range(0.5..0.8);
        let mut pick = |h: f64| -> Rgb {
            let s = rng.random_range(0.25..0.75);
            let v = rng.random_range(0.35..0.85);
            hsv_to_rgb(h.rem_euclid(1.0), s, v)
        };
        let base = pick(hue);
        let secondary = pick(hue2);
        let accent = pick(hue3);
        let blotch_m = rng.random_range(0.3..0.9);
        Self::new(base, secondary, accent, blotch_m, rng.next_u64())
    }

    /// A material of the given colours, blotch size (metres, clamped to at least 1 cm) and
    /// noise seed.
    pub fn new(base: Rgb, secondary: Rgb, accent: Rgb, blotch_m: f64, seed: u64) -> Self {
        let blotch_m = if blotch_m.is_finite() { blotch_m.max(0.01) } else { 0.5 };
        Self { base, secondary, accent, blotch_m, seed, lattice: Arc::new(Lattice::new(seed)) }
    }

    /// Seed of this surface's noise.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// Colour of the surface point `p` (object frame, metres) seen with one pixel covering
    /// `footprint_m` metres of the surface.
    pub fn colour_at(&self, p: [f64; 3], footprint_m: f64) -> Rgb {
        let seed = self.seed;
        // Large blotches: base vs secondary, soft edges.
        let lattice = &*self.lattice;
        let b = fbm(lattice, p, self.blotch_m, 3, footprint_m, 0.0);
        let t = smoothstep(0.40, 0.60, b);
        let mut c = mix(self.base, self.secondary, t);
        // Spots: at most one sphere per lattice cell; a surface cuts it in a disc.
        let cell = self.blotch_m / 3.0;
        let q = [p[0] / cell, p[1] / cell, p[2] / cell];
        let (ix, iy, iz) = (q[0].floor() as i64, q[1].floor() as i64, q[2].floor() as i64);
        let h = hash3(ix, iy, iz, seed ^ 0x5EED_0000_0000_0001);
        if unit(h) < 0.6 {
            let jitter = |k: u64| 0.25 + 0.5 * unit(crate::noise::mix64(h ^ k));
            let centre =
                [(ix as f64 + jitter(1)) * cell, (iy as f64 + jitter(2)) * cell, (iz as f64 + jitter(3)) * cell];
            let radius = cell * (0.1 + 0.15 * unit(crate::noise::mix64(h ^ 4)));
            let dist = ((p[0] - centre[0]).powi(2) + (p[1] - centre[1]).powi(2) + (p[2] - centre[2]).powi(2)).sqrt();
            let edge = footprint_m.max(1e-4);
            let inside = 1.0 - smoothstep(radius - edge, radius + edge, dist);
            if inside > 0.0 {
                let tint = 0.7 + 0.6 * unit(crate::noise::mix64(h ^ 5));
                let spot = [self.accent[0] * tint, self.accent[1] * tint, self.accent[2] * tint];
                c = mix(c, spot, inside);
            }
        }
        // Multi-octave brightness pattern, the main texture for block matching.
        let d = fbm(lattice, p, BRIGHTNESS_SPACING_M, BRIGHTNESS_OCTAVES, footprint_m, 311.7);
        let gain = (1.0 + 2.4 * (d - 0.5)).clamp(0.3, 1.7);
        // Slow hue drift per channel.
        let h = 1.0 / HUE_SPACING_M;
        let drift = lattice.value_noise3([p[0] * h + 577.3, p[1] * h - 401.1, p[2] * h + 233.9]);
        let mut out = [0.0; 3];
        for k in 0..3 {
            out[k] = c[k] * gain * (0.85 + 0.3 * drift[k]);
        }
        // Fine grain, grey, faded out where unresolved.
        let w = octave_weight(GRAIN_SPACING_M, footprint_m);
        if w > 0.0 {
            let g = 1.0 / GRAIN_SPACING_M;
            let g = lattice.value_noise([p[0] * g - 719.3, p[1] * g + 853.1, p[2] * g - 131.7]);
            let grain = 0.14 * w * (g - 0.5);
            for o in &mut out {
                *o += grain;
            }
        }
        out.map(|v| v.clamp(0.0, 1.0))
    }
}

/// HSV (all in [0, 1]) to RGB.
pub fn hsv_to_rgb(h: f64, s: f64, v: f64) -> Rgb {
    let h6 = (h.rem_euclid(1.0)) * 6.0;
    let sector = h6.floor();
    let f = h6 - sector;
    let (p, q, t) = (v * (1.0 - s), v * (1.0 - s * f), v * (1.0 - s * (1.0 - f)));
    match sector as u32 {
        0 => [v, t, p],
        1 => [q, v, p],
        2 => [p, v, t],
        3 => [p, q, v],
        4 => [t, p, v],
        _ => [v, p, q],
    }
}

fn smoothstep(e0: f64, e1: f64, x: f64) -> f64 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

fn mix(a: Rgb, b: Rgb, t: f64) -> Rgb {
    [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t, a[2] + (b[2] - a[2]) * t]
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn hsv_primaries() {
        assert_eq!(hsv_to_rgb(0.0, 1.0, 1.0), [1.0, 0.0, 0.0]);
        assert_eq!(hsv_to_rgb(1.0 / 3.0, 1.0, 1.0), [0.0, 1.0, 0.0]);
        assert_eq!(hsv_to_rgb(0.5, 0.0, 0.5), [0.5, 0.5, 0.5]);
    }

    #[test]
    fn texture_has_contrast_at_block_matching_scale() {
        // Along a 10 cm line on a surface seen at 2 m (4 mm per pixel), neighbouring 11-pixel
        // windows must differ: the luminance standard deviation over the line is not tiny.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let m = Material::random(&mut rng);
        let footprint = 0.004;
        let lum: Vec<f64> = (0..25)
            .map(|i| {
                let c = m.colour_at([0.3 + footprint * i as f64, 0.2, 1.0], footprint);
                0.299 * c[0] + 0.587 * c[1] + 0.114 * c[2]
            })
            .collect();
        let mean = lum.iter().sum::<f64>() / lum.len() as f64;
        let sd = (lum.iter().map(|l| (l - mean).powi(2)).sum::<f64>() / lum.len() as f64).sqrt();
        assert!(sd > 0.01, "luminance sd {sd} over 25 px");
        // Same point, same colour.
        assert_eq!(m.colour_at([0.1, 0.2, 0.3], 0.01), m.colour_at([0.1, 0.2, 0.3], 0.01));
    }
}
