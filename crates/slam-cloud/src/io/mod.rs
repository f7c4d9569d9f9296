//! Point cloud files: PLY, PCD and XYZ text, chosen by extension in [`read_cloud`] / [`write_cloud`].
//!
//! Readers drop points whose position or normal is not finite (the rest of the crate assumes
//! finite clouds); every error names the file, and the line for text formats.

mod lzf;
mod pcd;
mod ply;
mod scalar;
mod xyz;

use std::path::Path;

pub use pcd::{PcdFormat, encode_pcd, parse_pcd, read_pcd, write_pcd};
pub use ply::{PlyFormat, encode_ply, parse_ply, read_ply, write_ply};
pub use xyz::{parse_xyz, read_xyz, write_xyz};

use crate::error::{Error, Result};
use crate::point_cloud::PointCloud;

fn extension(path: &Path) -> Option<String> {
    path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase)
}

/// Reads a cloud, choosing the format by extension: `.ply`, `.pcd` or `.xyz`/`.txt`.
pub fn read_cloud(path: &Path) -> Result<PointCloud> {
    match extension(path).as_deref() {
        Some("ply") => read_ply(path),
        Some("pcd") => read_pcd(path),
        Some("xyz" | "txt") => read_xyz(path),
        _ => Err(Error::UnknownFormat { path: path.to_path_buf() }),
    }
}

/// Writes a cloud, choosing the format by extension (`.ply` binary little-endian, `.pcd`
/// binary, `.xyz`/`.txt` text).
pub fn write_cloud(path: &Path, cloud: &PointCloud) -> Result<()> {
    match extension(path).as_deref() {
        Some("ply") => write_ply(path, cloud, PlyFormat::BinaryLittleEndian),
        Some("pcd") => write_pcd(path, cloud, PcdFormat::Binary),
        Some("xyz" | "txt") => write_xyz(path, cloud),
        _ => Err(Error::UnknownFormat { path: path.to_path_buf() }),
    }
}
