//! Image loading and saving with errors that name the file.

use std::path::Path;

use crate::error::{Error, Result};
use crate::frame::FrameImage;

/// Decodes an 8-bit grey or colour image (PNG, PPM/PGM, JPEG).
pub fn load_frame_image(path: &Path) -> Result<FrameImage> {
    if !path.is_file() {
        return Err(Error::io(path, std::io::Error::new(std::io::ErrorKind::NotFound, "no such file")));
    }
    let img = image::open(path).map_err(|source| Error::Image { path: path.to_path_buf(), source })?;
    Ok(FrameImage::from_dynamic(img))
}

/// Decodes any image into a `DynamicImage` (16-bit depth PNGs keep their bits).
pub fn load_dynamic(path: &Path) -> Result<image::DynamicImage> {
    if !path.is_file() {
        return Err(Error::io(path, std::io::Error::new(std::io::ErrorKind::NotFound, "no such file")));
    }
    image::open(path).map_err(|source| Error::Image { path: path.to_path_buf(), source })
}

/// Saves a frame image as PNG (or whatever the extension says).
pub fn save_frame_image(img: &FrameImage, path: &Path) -> Result<()> {
    let res = match img {
        FrameImage::Gray(g) => g.save(path),
        FrameImage::Rgb(c) => c.save(path),
    };
    res.map_err(|e| Error::ImageWrite { path: path.to_path_buf(), message: e.to_string() })
}
