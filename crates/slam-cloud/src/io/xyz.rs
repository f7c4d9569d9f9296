//! XYZ text: one point per line, `x y z` or `x y z r g b` (colours 0-255); `#` starts a comment.

use std::io::Write;
use std::path::Path;

use nalgebra::Point3;

use crate::error::{Error, Result};
use crate::point_cloud::PointCloud;

/// Reads an XYZ text file; every line must have the same number of columns (3 or 6).
pub fn read_xyz(path: &Path) -> Result<PointCloud> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    parse_xyz(path, &text)
}

/// Parses XYZ text (`path` names the source in errors). Non-finite points are dropped.
pub fn parse_xyz(path: &Path, text: &str) -> Result<PointCloud> {
    let mut cloud = PointCloud::default();
    let mut columns = None;
    let mut colors = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line_no = i + 1;
        let content = line.split('#').next().unwrap_or("").trim();
        if content.is_empty() {
            continue;
        }
        let mut v = [0f64; 6];
        let mut n = 0usize;
        for t in content.split(|c: char| c.is_ascii_whitespace() || c == ',').filter(|t| !t.is_empty()) {
            let slot = v
                .get_mut(n)
                .ok_or_else(|| Error::format(path, line_no, "more than 6 columns (expected x y z [r g b])"))?;
            *slot = t.parse::<f64>().map_err(|_| Error::format(path, line_no, format!("'{t}' is not a number")))?;
            n += 1;
        }
        if n != 3 && n != 6 {
            return Err(Error::format(path, line_no, format!("{n} columns; expected x y z or x y z r g b")));
        }
        if *columns.get_or_insert(n) != n {
            return Err(Error::format(
                path,
                line_no,
                format!("{n} columns where earlier lines have {}", columns.unwrap_or(0)),
            ));
        }
        cloud.positions.push(Point3::new(v[0] as f32, v[1] as f32, v[2] as f32));
        if n == 6 {
            colors.push([v[3], v[4], v[5]].map(|c| c.round().clamp(0.0, 255.0) as u8));
        }
    }
    if columns == Some(6) {
        cloud.colors = Some(colors);
    }
    cloud.retain_finite();
    Ok(cloud)
}

/// Writes `x y z [r g b]` lines (shortest exact floats); normals and covariances are not stored.
pub fn write_xyz(path: &Path, cloud: &PointCloud) -> Result<()> {
    cloud.validate()?;
    let mut out = Vec::with_capacity(cloud.len() * 32);
    let io = |e: std::io::Error| Error::io(path, e);
    for p in cloud.iter() {
        write!(out, "{:?} {:?} {:?}", p.position.x, p.position.y, p.position.z).map_err(io)?;
        if let Some(c) = p.color {
            write!(out, " {} {} {}", c[0], c[1], c[2]).map_err(io)?;
        }
        out.push(b'\n');
    }
    std::fs::write(path, out).map_err(io)
}
