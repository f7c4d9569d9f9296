//! Portable float maps (PFM), the format of Middlebury ground truth and raw disparity output.
//!
//! Only single-channel (`Pf`) maps are supported. PFM stores rows bottom-to-top; this module
//! hides that: data is returned and taken top-to-bottom, row-major.

use std::io::Write;
use std::path::Path;

use crate::error::{Error, Result};

/// A single-channel float image, row-major, top row first.
#[derive(Debug, Clone, PartialEq)]
pub struct FloatImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height` values, row-major, top row first.
    pub data: Vec<f32>,
}

/// Reads a `Pf` PFM file (either endianness).
pub fn read_pfm(path: &Path) -> Result<FloatImage> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    parse_pfm(&bytes, path)
}

/// Parses PFM bytes; `origin` only names the source in errors.
pub fn parse_pfm(bytes: &[u8], origin: &Path) -> Result<FloatImage> {
    // Header: three whitespace-separated tokens "Pf", "W H", "scale", then one whitespace byte.
    let mut tokens = Vec::with_capacity(4);
    let mut pos = 0usize;
    while tokens.len() < 4 {
        while pos < bytes.len() && bytes[pos].is_ascii_whitespace() {
            pos += 1;
        }
        let start = pos;
        while pos < bytes.len() && !bytes[pos].is_ascii_whitespace() {
            pos += 1;
        }
        if start == pos {
            return Err(Error::parse(origin, 1, "truncated PFM header"));
        }
        tokens.push(String::from_utf8_lossy(&bytes[start..pos]).to_string());
    }
    pos += 1; // the single whitespace after the scale
    if tokens[0] != "Pf" {
        return Err(Error::parse(origin, 1, format!("expected a single-channel 'Pf' PFM, found '{}'", tokens[0])));
    }
    let width: u32 = tokens[1].parse().map_err(|_| Error::parse(origin, 2, "bad PFM width"))?;
    let height: u32 = tokens[2].parse().map_err(|_| Error::parse(origin, 2, "bad PFM height"))?;
    let scale: f32 = tokens[3].parse().map_err(|_| Error::parse(origin, 3, "bad PFM scale"))?;
    let little = scale < 0.0;
    let n = width as usize * height as usize;
    let body = bytes.get(pos..).unwrap_or(&[]);
    if body.len() < n * 4 {
        return Err(Error::parse(
            origin,
            0,
            format!("PFM body truncated: {} bytes for {width}x{height} floats", body.len()),
        ));
    }
    let mut data = vec![0f32; n];
    for row in 0..height as usize {
        let dst_row = height as usize - 1 - row;
        for col in 0..width as usize {
            let i = (row * width as usize + col) * 4;
            let b = [body[i], body[i + 1], body[i + 2], body[i + 3]];
            data[dst_row * width as usize + col] = if little { f32::from_le_bytes(b) } else { f32::from_be_bytes(b) };
        }
    }
    Ok(FloatImage { width, height, data })
}

/// Writes a little-endian `Pf` PFM file.
pub fn write_pfm(path: &Path, img: &FloatImage) -> Result<()> {
    if img.data.len() != img.width as usize * img.height as usize {
        return Err(Error::parse(path, 0, "float image data length does not match its size"));
    }
    let mut out = Vec::with_capacity(img.data.len() * 4 + 32);
    let _ = write!(out, "Pf\n{} {}\n-1\n", img.width, img.height);
    for row in (0..img.height as usize).rev() {
        for v in &img.data[row * img.width as usize..(row + 1) * img.width as usize] {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    std::fs::write(path, out).map_err(|e| Error::io(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_keeps_orientation_and_infinity() {
        let img = FloatImage { width: 3, height: 2, data: vec![1.0, 2.0, 3.0, 4.5, f32::INFINITY, -1.0] };
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("d.pfm");
        write_pfm(&p, &img).unwrap();
        assert_eq!(read_pfm(&p).unwrap(), img);
        let bytes = std::fs::read(&p).unwrap();
        assert!(parse_pfm(&bytes[..bytes.len() - 3], &p).is_err(), "truncated body");
        assert!(parse_pfm(b"PF\n1 1\n-1\n", &p).is_err(), "colour PFM");
    }
}
