//! The disparity image every matcher produces and every downstream stage consumes.

/// A dense disparity map of the left (reference) image, in pixels.
///
/// Invalid pixels (no match, rejected by validation, occluded) hold `f32::NAN`: test with
/// [`DisparityImage::is_valid`] or `value.is_finite()`, never with `==`.
#[derive(Debug, Clone, PartialEq)]
pub struct DisparityImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height` disparities in pixels, row-major, top row first; NaN = invalid.
    pub data_px: Vec<f32>,
}

impl DisparityImage {
    /// The value that marks an invalid pixel.
    pub const INVALID: f32 = f32::NAN;

    /// An all-invalid image.
    pub fn new_invalid(width: u32, height: u32) -> Self {
        Self { width, height, data_px: vec![Self::INVALID; width as usize * height as usize] }
    }

    /// Disparity at (x, y), `None` when out of range or invalid.
    pub fn get(&self, x: u32, y: u32) -> Option<f32> {
        if x >= self.width || y >= self.height {
            return None;
        }
        let v = self.data_px[y as usize * self.width as usize + x as usize];
        v.is_finite().then_some(v)
    }

    /// Whether a stored value denotes a valid disparity.
    pub fn is_valid(value: f32) -> bool {
        value.is_finite()
    }

    /// One flag per pixel, `true` where the disparity is valid.
    pub fn valid_mask(&self) -> Vec<bool> {
        self.data_px.iter().map(|v| v.is_finite()).collect()
    }

    /// Fraction of valid pixels, 0..=1.
    pub fn density(&self) -> f64 {
        if self.data_px.is_empty() {
            return 0.0;
        }
        self.data_px.iter().filter(|v| v.is_finite()).count() as f64 / self.data_px.len() as f64
    }
}
