//! One rectified stereo frame, grey or colour.

use image::{GrayImage, RgbImage};

use crate::Pose;
use crate::error::{Error, Result};

/// An 8-bit image as a source delivers it: grey (KITTI odometry) or RGB.
#[derive(Debug, Clone, PartialEq)]
pub enum FrameImage {
    /// 8-bit luminance.
    Gray(GrayImage),
    /// 8-bit RGB.
    Rgb(RgbImage),
}

impl FrameImage {
    /// Image width in pixels.
    pub fn width(&self) -> u32 {
        match self {
            Self::Gray(g) => g.width(),
            Self::Rgb(c) => c.width(),
        }
    }

    /// Image height in pixels.
    pub fn height(&self) -> u32 {
        match self {
            Self::Gray(g) => g.height(),
            Self::Rgb(c) => c.height(),
        }
    }

    /// Whether the image carries colour.
    pub fn is_colour(&self) -> bool {
        matches!(self, Self::Rgb(_))
    }

    /// Luma (ITU-R BT.601, integer, as `image` computes it); borrows when already grey.
    pub fn to_gray(&self) -> std::borrow::Cow<'_, GrayImage> {
        match self {
            Self::Gray(g) => std::borrow::Cow::Borrowed(g),
            Self::Rgb(c) => std::borrow::Cow::Owned(image::imageops::grayscale(c)),
        }
    }

    /// RGB; grey images are replicated into three channels.
    pub fn to_rgb(&self) -> std::borrow::Cow<'_, RgbImage> {
        match self {
            Self::Rgb(c) => std::borrow::Cow::Borrowed(c),
            Self::Gray(g) => std::borrow::Cow::Owned(image::DynamicImage::ImageLuma8(g.clone()).to_rgb8()),
        }
    }

    /// The colour of pixel (x, y); grey is replicated. Out-of-range coordinates give `None`.
    pub fn rgb_at(&self, x: u32, y: u32) -> Option<[u8; 3]> {
        if x >= self.width() || y >= self.height() {
            return None;
        }
        Some(match self {
            Self::Gray(g) => {
                let v = g.get_pixel(x, y).0[0];
                [v, v, v]
            }
            Self::Rgb(c) => c.get_pixel(x, y).0,
        })
    }

    /// Converts any decoded image: grey stays grey, everything else becomes RGB.
    pub fn from_dynamic(img: image::DynamicImage) -> Self {
        match img {
            image::DynamicImage::ImageLuma8(g) => Self::Gray(g),
            image::DynamicImage::ImageLuma16(_) | image::DynamicImage::ImageLumaA8(_) => Self::Gray(img.to_luma8()),
            other => Self::Rgb(other.to_rgb8()),
        }
    }
}

/// A rectified stereo pair with its place in the sequence.
#[derive(Debug, Clone)]
pub struct StereoFrame {
    /// 0-based index within the source.
    pub index: usize,
    /// Capture time, seconds (sequence-relative when the source has no clock).
    pub timestamp_s: f64,
    /// Left (reference) image.
    pub left: FrameImage,
    /// Right image.
    pub right: FrameImage,
    /// Ground-truth camera-to-world pose of the left camera, when the source knows it.
    pub ground_truth: Option<Pose>,
}

impl StereoFrame {
    /// Builds a frame, checking that both images have the same non-zero size.
    pub fn new(index: usize, timestamp_s: f64, left: FrameImage, right: FrameImage) -> Result<Self> {
        if left.width() != right.width() || left.height() != right.height() {
            return Err(Error::SizeMismatch {
                what: format!("frame {index} left/right"),
                left_w: left.width(),
                left_h: left.height(),
                right_w: right.width(),
                right_h: right.height(),
            });
        }
        if left.width() == 0 || left.height() == 0 {
            return Err(Error::InvalidRig(format!("frame {index} has an empty image")));
        }
        Ok(Self { index, timestamp_s, left, right, ground_truth: None })
    }

    /// Image width in pixels.
    pub fn width(&self) -> u32 {
        self.left.width()
    }

    /// Image height in pixels.
    pub fn height(&self) -> u32 {
        self.left.height()
    }
}
