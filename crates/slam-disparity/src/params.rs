//! Matcher settings and their validation.

use crate::error::{Error, Result};

/// How both images are normalised before matching.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Prefilter {
    /// Match raw intensities.
    None,
    /// Horizontal 3x3 Sobel response clipped to `[-cap, cap]` and shifted to `[0, 2 cap]`: robust to
    /// brightness offsets between the cameras.
    XSobel {
        /// Clip level, 1..=63 (grey levels).
        cap: u8,
    },
    /// Intensity minus its 9x9 mean, clipped to `[-cap, cap]` and shifted to `[0, 2 cap]`.
    NormalizedResponse {
        /// Clip level, 1..=63 (grey levels).
        cap: u8,
    },
}

impl Prefilter {
    /// The largest absolute difference two prefiltered pixels can have.
    pub fn max_pixel_difference(&self) -> u32 {
        match *self {
            Self::None => 255,
            Self::XSobel { cap } | Self::NormalizedResponse { cap } => 2 * u32::from(cap),
        }
    }
}

/// Subpixel refinement of the winning integer disparity from its two neighbours' costs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Subpixel {
    /// Integer disparities only.
    None,
    /// Fit a parabola through the three costs.
    Parabola,
    /// Fit two lines of equal and opposite slope (suits the V-shaped SAD curve).
    Equiangular,
    /// The equiangular fit on the SAD of the unfiltered intensities at the prefiltered winner
    /// and its neighbours (the winner may move by one to a lower intensity SAD): the prefilter
    /// picks and validates, the intensities place. A fifth less scatter on `slam-sim` frames,
    /// for three or four window sums per valid pixel (`benches/disparity_floor.py`).
    Intensity,
}

impl Subpixel {
    /// Short lower-case name (`none`, `parabola`, `equiangular`, `intensity`).
    pub fn name(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Parabola => "parabola",
            Self::Equiangular => "equiangular",
            Self::Intensity => "intensity",
        }
    }
}

/// Removal of small connected regions of similar disparity (speckles).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpeckleFilter {
    /// Regions of at most this many pixels are invalidated (pixels).
    pub max_size: u32,
    /// Neighbours whose disparities differ by at most this much belong to one region (pixels of disparity).
    pub max_diff_px: f32,
}

/// Block-matching settings. `Default` suits Middlebury and KITTI (window 9, 64 disparities, full validation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MatcherParams {
    /// Side of the square matching window in pixels: odd, 3..=31.
    pub window_size: u32,
    /// Smallest disparity searched in pixels (may be negative).
    pub min_disparity: i32,
    /// Number of disparities searched (any count >= 1): `[min_disparity, min_disparity + num_disparities)`.
    pub num_disparities: u32,
    /// Normalisation of both images before matching.
    pub prefilter: Prefilter,
    /// Windows whose summed clipped x-Sobel magnitude (grey levels) is below this are invalid; 0 disables.
    pub texture_threshold: u32,
    /// A match is rejected when a disparity more than 1 px away costs less than
    /// `best * 100 / (100 - uniqueness_ratio)` (percent, 0..=99); 0 disables.
    pub uniqueness_ratio: u32,
    /// Left-right consistency: reject when the right view's disparity at the matched pixel differs by more
    /// than this (pixels); `None` disables.
    pub lr_check_px: Option<f32>,
    /// Speckle removal; `None` disables.
    pub speckle: Option<SpeckleFilter>,
    /// Subpixel refinement.
    pub subpixel: Subpixel,
    /// Compute disparities only at pixels whose row and column are multiples of this (1 = every
    /// pixel); the others are left invalid. A pipeline that samples its cloud every k-th pixel
    /// needs no more, and the winner search and validation shrink by about k squared. With k > 1
    /// fewer left pixels compete for each right pixel (a weaker left-right check) and speckle
    /// regions are measured on the k-spaced grid (`max_size` in pixels of that grid).
    pub output_step: u32,
    /// Also keep every pixel's best SAD ([`crate::Matcher::last_cost`]); off, the matcher
    /// writes the disparity only.
    pub keep_cost: bool,
    /// Also keep the right view's disparities ([`crate::Matcher::last_right_disparity`], with
    /// the left-right check on); off, the check still runs, but its right map is not written out.
    pub keep_right_view: bool,
}

impl Default for MatcherParams {
    fn default() -> Self {
        Self {
            window_size: 9,
            min_disparity: 0,
            num_disparities: 64,
            prefilter: Prefilter::XSobel { cap: 31 },
            texture_threshold: 10,
            uniqueness_ratio: 12,
            lr_check_px: Some(1.0),
            speckle: Some(SpeckleFilter { max_size: 100, max_diff_px: 2.0 }),
            subpixel: Subpixel::Equiangular,
            output_step: 1,
            keep_cost: false,
            keep_right_view: false,
        }
    }
}

impl MatcherParams {
    /// Raw SAD: no prefilter, no validation, integer disparities.
    pub fn raw(window_size: u32, num_disparities: u32) -> Self {
        Self {
            window_size,
            num_disparities,
            prefilter: Prefilter::None,
            texture_threshold: 0,
            uniqueness_ratio: 0,
            lr_check_px: None,
            speckle: None,
            subpixel: Subpixel::None,
            ..Self::default()
        }
    }

    /// Largest disparity searched (pixels).
    pub fn max_disparity(&self) -> i32 {
        self.min_disparity.saturating_add(self.num_disparities as i32).saturating_sub(1)
    }

    /// Checks every field; the matcher calls this before use.
    pub fn validate(&self) -> Result<()> {
        let bad = |name, value: String, expected| Err(Error::InvalidParameter { name, value, expected });
        if self.window_size < 3 || self.window_size > 31 || self.window_size.is_multiple_of(2) {
            return bad("window_size", self.window_size.to_string(), "an odd number in 3..=31");
        }
        if self.num_disparities == 0 || self.num_disparities > 4096 {
            return bad("num_disparities", self.num_disparities.to_string(), "1..=4096");
        }
        if self.min_disparity.abs() > 1 << 20 {
            return bad("min_disparity", self.min_disparity.to_string(), "|min_disparity| <= 2^20");
        }
        match self.prefilter {
            Prefilter::XSobel { cap } | Prefilter::NormalizedResponse { cap } if cap == 0 || cap > 63 => {
                return bad("prefilter.cap", cap.to_string(), "1..=63");
            }
            _ => {}
        }
        if self.uniqueness_ratio > 99 {
            return bad("uniqueness_ratio", self.uniqueness_ratio.to_string(), "0..=99 percent");
        }
        if let Some(t) = self.lr_check_px
            && !(t.is_finite() && t >= 0.0)
        {
            return bad("lr_check_px", t.to_string(), "a finite tolerance >= 0 px, or None");
        }
        if self.output_step == 0 || self.output_step > 16 {
            return bad("output_step", self.output_step.to_string(), "1..=16 pixels");
        }
        if let Some(s) = self.speckle
            && !(s.max_diff_px.is_finite() && s.max_diff_px >= 0.0)
        {
            return bad("speckle.max_diff_px", s.max_diff_px.to_string(), "a finite value >= 0 px");
        }
        Ok(())
    }
}
