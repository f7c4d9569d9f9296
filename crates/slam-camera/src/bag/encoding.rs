//! Pixel encodings of `sensor_msgs/msg/Image` (and compressed images) to [`FrameImage`].
//!
//! Understood: `mono8` (alias `8UC1`), `rgb8`, `bgr8`, `rgba8`, `bgra8` (alpha dropped),
//! `mono16` (alias `16UC1`, reduced to 8 bits by keeping the high byte, `v >> 8`: no
//! rescaling, so a 12-bit sensor stored in 16 bits comes out dark), and the four 8-bit Bayer
//! mosaics `bayer_rggb8`, `bayer_bggr8`, `bayer_gbrg8`, `bayer_grbg8`, demosaiced bilinearly
//! (each missing colour is the mean of the same-colour neighbours in the 3x3 window). The row
//! stride `step` is honoured. Compressed images (JPEG, PNG) are decoded with the `image` crate.

use image::{GrayImage, RgbImage};

use crate::frame::FrameImage;

/// The pixel encodings [`decode_raw_image`] accepts (for error messages and docs).
pub const SUPPORTED_ENCODINGS: &str =
    "mono8, rgb8, bgr8, rgba8, bgra8, mono16, bayer_rggb8, bayer_bggr8, bayer_gbrg8, bayer_grbg8";

/// Colour of a Bayer site.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Site {
    R = 0,
    G = 1,
    B = 2,
}

/// The 2x2 Bayer tile, row-major: (0,0), (1,0), (0,1), (1,1).
fn bayer_tile(encoding: &str) -> Option<[Site; 4]> {
    use Site::*;
    Some(match encoding {
        "bayer_rggb8" => [R, G, G, B],
        "bayer_bggr8" => [B, G, G, R],
        "bayer_gbrg8" => [G, B, R, G],
        "bayer_grbg8" => [G, R, B, G],
        _ => return None,
    })
}

/// Bytes per pixel of an encoding, `None` when unknown.
fn bytes_per_pixel(encoding: &str) -> Option<usize> {
    Some(match encoding {
        "mono8" | "8UC1" => 1,
        "rgb8" | "bgr8" => 3,
        "rgba8" | "bgra8" => 4,
        "mono16" | "16UC1" => 2,
        e if bayer_tile(e).is_some() => 1,
        _ => return None,
    })
}

/// Decodes raw pixel bytes (`step` bytes per row) into an 8-bit grey or RGB image.
///
/// Errors (as text; the caller adds topic and message index) for unknown encodings, a `step`
/// shorter than a row, or too little data.
pub fn decode_raw_image(
    encoding: &str,
    width: u32,
    height: u32,
    step: u32,
    is_bigendian: bool,
    data: &[u8],
) -> Result<FrameImage, String> {
    let bpp = bytes_per_pixel(encoding)
        .ok_or_else(|| format!("unknown image encoding '{encoding}' (supported: {SUPPORTED_ENCODINGS})"))?;
    if width == 0 || height == 0 {
        return Err(format!("empty image {width}x{height}"));
    }
    let (w, h, step) = (width as usize, height as usize, step as usize);
    let row_bytes = w.checked_mul(bpp).ok_or("image width overflows")?;
    if step < row_bytes {
        return Err(format!("step {step} is shorter than a row of {w} {encoding} pixels ({row_bytes} bytes)"));
    }
    let needed = step.checked_mul(h - 1).and_then(|v| v.checked_add(row_bytes)).ok_or("image size overflows")?;
    if data.len() < needed {
        return Err(format!(
            "{w}x{h} {encoding} with step {step} needs {needed} bytes, message holds {} (truncated?)",
            data.len()
        ));
    }
    let rows = || (0..h).filter_map(move |y| data.get(y * step..y * step + row_bytes));
    let gray = |buf: Vec<u8>| GrayImage::from_raw(width, height, buf).map(FrameImage::Gray);
    let rgb = |buf: Vec<u8>| RgbImage::from_raw(width, height, buf).map(FrameImage::Rgb);
    let image = match encoding {
        "mono8" | "8UC1" => {
            if step == row_bytes {
                gray(data.get(..needed).unwrap_or_default().to_vec())
            } else {
                let mut buf = Vec::with_capacity(w * h);
                rows().for_each(|r| buf.extend_from_slice(r));
                gray(buf)
            }
        }
        "rgb8" => {
            let mut buf = Vec::with_capacity(w * h * 3);
            rows().for_each(|r| buf.extend_from_slice(r));
            rgb(buf)
        }
        "bgr8" | "rgba8" | "bgra8" => {
            let swap = encoding.starts_with("bgr");
            let mut buf = Vec::with_capacity(w * h * 3);
            for row in rows() {
                for px in row.chunks_exact(bpp) {
                    if let [a, b, c, ..] = *px {
                        buf.extend_from_slice(&if swap { [c, b, a] } else { [a, b, c] });
                    }
                }
            }
            rgb(buf)
        }
        "mono16" | "16UC1" => {
            let high = usize::from(!is_bigendian);
            let mut buf = Vec::with_capacity(w * h);
            for row in rows() {
                buf.extend(row.chunks_exact(2).map(|px| px.get(high).copied().unwrap_or(0)));
            }
            gray(buf)
        }
        bayer => {
            let tile = bayer_tile(bayer).ok_or_else(|| format!("unknown image encoding '{bayer}'"))?;
            let mut mosaic = Vec::with_capacity(w * h);
            rows().for_each(|r| mosaic.extend_from_slice(r));
            rgb(demosaic_bilinear(&mosaic, w, h, tile))
        }
    };
    image.ok_or_else(|| format!("{w}x{h} {encoding}: pixel buffer has the wrong size"))
}

/// Bilinear demosaic of a `w` x `h` mosaic with the given 2x2 tile; returns RGB bytes.
fn demosaic_bilinear(mosaic: &[u8], w: usize, h: usize, tile: [Site; 4]) -> Vec<u8> {
    let site = |x: usize, y: usize| tile[(y & 1) * 2 + (x & 1)] as usize;
    let mut out = vec![0u8; w * h * 3];
    for y in 0..h {
        for x in 0..w {
            let mut sum = [0u32; 3];
            let mut count = [0u32; 3];
            let own = site(x, y);
            for ny in y.saturating_sub(1)..(y + 2).min(h) {
                for nx in x.saturating_sub(1)..(x + 2).min(w) {
                    let c = site(nx, ny);
                    if c == own && (nx, ny) != (x, y) {
                        continue; // the pixel's own colour is taken from the pixel alone
                    }
                    sum[c] += u32::from(mosaic.get(ny * w + nx).copied().unwrap_or(0));
                    count[c] += 1;
                }
            }
            let base = (y * w + x) * 3;
            for c in 0..3 {
                let v = (sum[c] + count[c] / 2).checked_div(count[c]).unwrap_or(0);
                if let Some(slot) = out.get_mut(base + c) {
                    *slot = v.min(255) as u8;
                }
            }
        }
    }
    out
}

/// Decodes a `CompressedImage` payload; `format` (`jpeg`, `png`, `rgb8; jpeg compressed bgr8`,
/// ...) picks the decoder, falling back to the file's magic bytes.
pub fn decode_compressed_image(format: &str, data: &[u8]) -> Result<FrameImage, String> {
    let lower = format.to_ascii_lowercase();
    let guessed = if lower.contains("png") {
        Some(image::ImageFormat::Png)
    } else if lower.contains("jpeg") || lower.contains("jpg") {
        Some(image::ImageFormat::Jpeg)
    } else {
        image::guess_format(data).ok()
    };
    let fmt = guessed.ok_or_else(|| format!("unknown compressed image format '{format}' (supported: jpeg, png)"))?;
    let img = image::load_from_memory_with_format(data, fmt)
        .map_err(|e| format!("cannot decode {format} compressed image: {e}"))?;
    Ok(FrameImage::from_dynamic(img))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Mosaics an RGB function with the given tile (the inverse of the demosaic on smooth data).
    fn mosaic(w: usize, h: usize, tile: [Site; 4], f: impl Fn(usize, usize) -> [u8; 3]) -> Vec<u8> {
        let mut m = Vec::new();
        for y in 0..h {
            for x in 0..w {
                m.push(f(x, y)[tile[(y & 1) * 2 + (x & 1)] as usize]);
            }
        }
        m
    }

    #[test]
    fn bayer_patterns_reproduce_flat_colour_and_linear_ramps() {
        for enc in ["bayer_rggb8", "bayer_bggr8", "bayer_gbrg8", "bayer_grbg8"] {
            let tile = bayer_tile(enc).unwrap();
            let flat = mosaic(8, 6, tile, |_, _| [200, 90, 30]);
            let FrameImage::Rgb(img) = decode_raw_image(enc, 8, 6, 8, false, &flat).unwrap() else { panic!() };
            assert!(img.pixels().all(|p| p.0 == [200, 90, 30]), "{enc}");
            // Linear ramps are interpolated exactly away from the border.
            let ramp = |x: usize, y: usize| [(10 * x) as u8, (5 * y + 20) as u8, (100 + 4 * x + 3 * y) as u8];
            let m = mosaic(12, 10, tile, ramp);
            let FrameImage::Rgb(img) = decode_raw_image(enc, 12, 10, 12, false, &m).unwrap() else { panic!() };
            for y in 1..9 {
                for x in 1..11 {
                    assert_eq!(img.get_pixel(x as u32, y as u32).0, ramp(x, y), "{enc} at {x},{y}");
                }
            }
        }
    }

    #[test]
    fn strides_channel_orders_and_mono16() {
        // 2x2 bgra8 with 2 padding bytes per row.
        let data = [1, 2, 3, 9, 4, 5, 6, 9, 0, 0, 7, 8, 9, 9, 10, 11, 12, 9, 0, 0];
        let FrameImage::Rgb(img) = decode_raw_image("bgra8", 2, 2, 10, false, &data).unwrap() else { panic!() };
        assert_eq!(img.into_raw(), vec![3, 2, 1, 6, 5, 4, 9, 8, 7, 12, 11, 10]);
        let le = [0x34, 0x12, 0xff, 0xab];
        let FrameImage::Gray(g) = decode_raw_image("mono16", 2, 1, 4, false, &le).unwrap() else { panic!() };
        assert_eq!(g.into_raw(), vec![0x12, 0xab]);
        let FrameImage::Gray(g) = decode_raw_image("mono16", 2, 1, 4, true, &le).unwrap() else { panic!() };
        assert_eq!(g.into_raw(), vec![0x34, 0xff]);
        let mono = [1, 2, 0, 3, 4, 0];
        let FrameImage::Gray(g) = decode_raw_image("mono8", 2, 2, 3, false, &mono).unwrap() else { panic!() };
        assert_eq!(g.into_raw(), vec![1, 2, 3, 4]);
    }

    #[test]
    fn bad_input_is_reported() {
        assert!(decode_raw_image("yuv422", 2, 2, 4, false, &[0; 8]).unwrap_err().contains("unknown image encoding"));
        assert!(decode_raw_image("mono8", 4, 2, 3, false, &[0; 8]).unwrap_err().contains("step"));
        assert!(decode_raw_image("rgb8", 4, 2, 12, false, &[0; 20]).unwrap_err().contains("needs 24 bytes"));
        assert!(decode_raw_image("mono8", u32::MAX, u32::MAX, u32::MAX, false, &[0; 8]).is_err());
        assert!(decode_compressed_image("jpeg", &[1, 2, 3]).is_err());
    }

    #[test]
    fn png_compressed_image_decodes() {
        let img = RgbImage::from_fn(5, 3, |x, y| image::Rgb([x as u8 * 40, y as u8 * 60, 7]));
        let mut png = Vec::new();
        image::DynamicImage::ImageRgb8(img.clone())
            .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
            .unwrap();
        assert_eq!(decode_compressed_image("png", &png).unwrap(), FrameImage::Rgb(img.clone()));
        assert_eq!(decode_compressed_image("", &png).unwrap(), FrameImage::Rgb(img));
    }
}
