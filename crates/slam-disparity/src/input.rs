//! What the matcher accepts: 8-bit grey or RGB images in several containers.

use image::{GrayImage, RgbImage};
use slam_camera::FrameImage;

use crate::error::{Error, Result};

/// A borrowed 8-bit grey image: `height` rows of `width` bytes, `stride` bytes apart.
#[derive(Debug, Clone, Copy)]
pub struct GrayView<'a> {
    /// Pixel bytes; row `y` starts at `y * stride`.
    pub data: &'a [u8],
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Bytes from one row start to the next (>= width).
    pub stride: usize,
}

impl<'a> GrayView<'a> {
    /// A checked view.
    pub fn new(data: &'a [u8], width: u32, height: u32, stride: usize) -> Result<Self> {
        let view = Self { data, width, height, stride };
        view.check()?;
        Ok(view)
    }

    /// Checks that the slice holds every row.
    pub fn check(&self) -> Result<()> {
        let needed = if self.height == 0 { 0 } else { (self.height as usize - 1) * self.stride + self.width as usize };
        if self.stride < self.width as usize || self.data.len() < needed {
            return Err(Error::BadView {
                width: self.width,
                height: self.height,
                stride: self.stride,
                needed,
                len: self.data.len(),
            });
        }
        Ok(())
    }

    /// Row `y` (`width` bytes); empty when out of range.
    pub fn row(&self, y: usize) -> &'a [u8] {
        let start = y * self.stride;
        self.data.get(start..start + self.width as usize).unwrap_or(&[])
    }
}

/// Integer BT.601 luma, `(77 r + 150 g + 29 b + 128) >> 8`.
pub fn luma(rgb: [u8; 3]) -> u8 {
    ((77 * u32::from(rgb[0]) + 150 * u32::from(rgb[1]) + 29 * u32::from(rgb[2]) + 128) >> 8) as u8
}

/// An image the matcher can read. RGB inputs are matched on their luma ([`luma`]).
pub trait StereoInput {
    /// Width in pixels.
    fn width(&self) -> u32;
    /// Height in pixels.
    fn height(&self) -> u32;
    /// A grey view: borrowed when the image is grey, else converted into `scratch` (reused across calls).
    fn gray_view<'a>(&'a self, scratch: &'a mut Vec<u8>) -> Result<GrayView<'a>>;
}

fn rgb_to_scratch<'a>(rgb: &RgbImage, scratch: &'a mut Vec<u8>) -> GrayView<'a> {
    scratch.clear();
    scratch.extend(rgb.as_raw().chunks_exact(3).map(|p| luma([p[0], p[1], p[2]])));
    GrayView { data: scratch, width: rgb.width(), height: rgb.height(), stride: rgb.width() as usize }
}

impl StereoInput for GrayImage {
    fn width(&self) -> u32 {
        GrayImage::width(self)
    }
    fn height(&self) -> u32 {
        GrayImage::height(self)
    }
    fn gray_view<'a>(&'a self, _scratch: &'a mut Vec<u8>) -> Result<GrayView<'a>> {
        GrayView::new(self.as_raw(), GrayImage::width(self), GrayImage::height(self), GrayImage::width(self) as usize)
    }
}

impl StereoInput for RgbImage {
    fn width(&self) -> u32 {
        RgbImage::width(self)
    }
    fn height(&self) -> u32 {
        RgbImage::height(self)
    }
    fn gray_view<'a>(&'a self, scratch: &'a mut Vec<u8>) -> Result<GrayView<'a>> {
        let view = rgb_to_scratch(self, scratch);
        view.check()?;
        Ok(view)
    }
}

impl StereoInput for FrameImage {
    fn width(&self) -> u32 {
        FrameImage::width(self)
    }
    fn height(&self) -> u32 {
        FrameImage::height(self)
    }
    fn gray_view<'a>(&'a self, scratch: &'a mut Vec<u8>) -> Result<GrayView<'a>> {
        match self {
            FrameImage::Gray(g) => g.gray_view(scratch),
            FrameImage::Rgb(c) => c.gray_view(scratch),
        }
    }
}

impl StereoInput for GrayView<'_> {
    fn width(&self) -> u32 {
        self.width
    }
    fn height(&self) -> u32 {
        self.height
    }
    fn gray_view<'a>(&'a self, _scratch: &'a mut Vec<u8>) -> Result<GrayView<'a>> {
        self.check()?;
        Ok(*self)
    }
}
