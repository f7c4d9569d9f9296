//! 2D occupancy grid of the x-z plane (y is down) at a height band, with free space found by
//! ray casting from the camera poses, exportable in the ROS map_server convention.
//!
//! Grid frame: cell column grows with world x, cell row grows with world z; the PNG is
//! written with +z up (row 0 = largest z), so the image is a top-down view with x to the
//! right, and `origin` is the world (x, z) of the lower-left cell corner, as map_server expects.

use std::io::Write;
use std::path::Path;

use nalgebra::{Isometry3, Point3};
use serde::Serialize;

use crate::error::{Error, Result};

/// State of one grid cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum CellState {
    /// Never observed.
    Unknown,
    /// Seen through by a ray from a camera.
    Free,
    /// Holds map points in the height band.
    Occupied,
}

/// How the grid is built.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct OccupancySettings {
    /// Cell edge length, metres.
    pub resolution_m: f64,
    /// Lowest world y of points counted as obstacles (y is down: the top of the band), metres.
    pub min_y_m: f64,
    /// Highest world y of points counted as obstacles (the bottom of the band), metres.
    pub max_y_m: f64,
    /// Rays from a pose reach obstacles at most this far, metres.
    pub max_range_m: f64,
    /// Horizontal field of view around each camera's forward axis used for free-space rays,
    /// degrees (360 = all around).
    pub horizontal_fov_deg: f64,
    /// Cells of margin around the bounds of points and poses.
    pub margin_cells: u32,
    /// Largest grid side, cells (guards against runaway extents).
    pub max_cells_per_side: u32,
}

impl Default for OccupancySettings {
    fn default() -> Self {
        Self {
            resolution_m: 0.1,
            min_y_m: -2.0,
            max_y_m: 0.5,
            max_range_m: 30.0,
            horizontal_fov_deg: 360.0,
            margin_cells: 5,
            max_cells_per_side: 8192,
        }
    }
}

/// A 2D occupancy grid of the x-z plane.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OccupancyGrid {
    /// Columns (along x).
    pub width: u32,
    /// Rows (along z).
    pub height: u32,
    /// Cell edge length, metres.
    pub resolution_m: f64,
    /// World x of the grid's lower corner, metres.
    pub origin_x_m: f64,
    /// World z of the grid's lower corner, metres.
    pub origin_z_m: f64,
    /// `width * height` cells, index `row * width + col`, row 0 at `origin_z_m`.
    pub cells: Vec<CellState>,
}

/// ROS map_server thresholds (written to the YAML file).
pub const OCCUPIED_THRESH: f64 = 0.65;
/// ROS map_server free threshold.
pub const FREE_THRESH: f64 = 0.196;

impl OccupancyGrid {
    /// Cell (col, row) of world (x, z), `None` outside the grid.
    pub fn cell_of(&self, x: f64, z: f64) -> Option<(u32, u32)> {
        let c = ((x - self.origin_x_m) / self.resolution_m).floor();
        let r = ((z - self.origin_z_m) / self.resolution_m).floor();
        (c >= 0.0 && r >= 0.0 && c < self.width as f64 && r < self.height as f64).then_some((c as u32, r as u32))
    }

    /// State at world (x, z); `Unknown` outside the grid.
    pub fn state_at(&self, x: f64, z: f64) -> CellState {
        self.cell_of(x, z).map_or(CellState::Unknown, |(c, r)| self.cells[(r * self.width + c) as usize])
    }

    /// Builds the grid from world points and the camera-to-world poses that observed them.
    pub fn build(points: &[Point3<f32>], poses: &[Isometry3<f64>], settings: &OccupancySettings) -> Result<Self> {
        let s = settings;
        if !(s.resolution_m.is_finite() && s.resolution_m > 0.0) {
            return Err(Error::setting("resolution_m", format!("must be positive metres, got {}", s.resolution_m)));
        }
        if s.min_y_m.is_nan()
            || s.max_y_m.is_nan()
            || s.min_y_m > s.max_y_m
            || s.max_range_m.is_nan()
            || s.max_range_m <= 0.0
        {
            return Err(Error::setting(
                "min_y_m / max_y_m / max_range_m",
                "need min_y_m <= max_y_m and a positive range",
            ));
        }
        let in_band: Vec<(f64, f64)> = points
            .iter()
            .filter(|p| p.x.is_finite() && p.z.is_finite() && (s.min_y_m..=s.max_y_m).contains(&(p.y as f64)))
            .map(|p| (p.x as f64, p.z as f64))
            .collect();
        let cams: Vec<(f64, f64, f64)> = poses
            .iter()
            .filter(|p| p.translation.vector.iter().all(|v| v.is_finite()))
            .map(|p| {
                let fwd = p.rotation * nalgebra::Vector3::z();
                (p.translation.x, p.translation.z, fwd.x.atan2(fwd.z))
            })
            .collect();
        let xs = in_band.iter().map(|p| p.0).chain(cams.iter().map(|c| c.0));
        let zs = in_band.iter().map(|p| p.1).chain(cams.iter().map(|c| c.1));
        let (min_x, max_x) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
        let (min_z, max_z) = zs.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
        if !(min_x.is_finite() && min_z.is_finite()) {
            return Err(Error::degenerate(
                "occupancy grid",
                "no points in the height band and no poses: nothing to map",
            ));
        }
        let margin = s.margin_cells as f64 * s.resolution_m;
        let origin_x_m = ((min_x - margin) / s.resolution_m).floor() * s.resolution_m;
        let origin_z_m = ((min_z - margin) / s.resolution_m).floor() * s.resolution_m;
        let width = ((max_x + margin - origin_x_m) / s.resolution_m).ceil().max(1.0);
        let height = ((max_z + margin - origin_z_m) / s.resolution_m).ceil().max(1.0);
        if width > s.max_cells_per_side as f64 || height > s.max_cells_per_side as f64 {
            return Err(Error::setting(
                "max_cells_per_side",
                format!("grid would be {width}x{height} cells; raise resolution_m or max_cells_per_side"),
            ));
        }
        let (width, height) = (width as u32, height as u32);
        let mut grid = Self {
            width,
            height,
            resolution_m: s.resolution_m,
            origin_x_m,
            origin_z_m,
            cells: vec![CellState::Unknown; width as usize * height as usize],
        };
        let mut occupied_cells = Vec::new();
        for &(x, z) in &in_band {
            if let Some((c, r)) = grid.cell_of(x, z) {
                let idx = (r * width + c) as usize;
                if grid.cells[idx] != CellState::Occupied {
                    grid.cells[idx] = CellState::Occupied;
                    occupied_cells.push((c, r));
                }
            }
        }
        let half_fov = (s.horizontal_fov_deg.clamp(0.0, 360.0) / 2.0).to_radians();
        let range_cells = s.max_range_m / s.resolution_m;
        for &(x, z, heading) in &cams {
            let Some((c0, r0)) = grid.cell_of(x, z) else { continue };
            for &(c1, r1) in &occupied_cells {
                let (dc, dr) = (c1 as f64 - c0 as f64, r1 as f64 - r0 as f64);
                if dc.hypot(dr) > range_cells {
                    continue;
                }
                if half_fov < std::f64::consts::PI {
                    let bearing = dc.atan2(dr) - heading;
                    let wrapped = bearing.sin().atan2(bearing.cos());
                    if wrapped.abs() > half_fov {
                        continue;
                    }
                }
                grid.trace_free(c0 as i64, r0 as i64, c1 as i64, r1 as i64);
            }
            let idx = (r0 * width + c0) as usize;
            if grid.cells[idx] == CellState::Unknown {
                grid.cells[idx] = CellState::Free;
            }
        }
        Ok(grid)
    }

    /// Marks cells from (c0, r0) towards (c1, r1) free until the first occupied cell (Bresenham).
    fn trace_free(&mut self, c0: i64, r0: i64, c1: i64, r1: i64) {
        let (dx, dy) = ((c1 - c0).abs(), -(r1 - r0).abs());
        let (sx, sy) = (if c0 < c1 { 1 } else { -1 }, if r0 < r1 { 1 } else { -1 });
        let (mut c, mut r, mut err) = (c0, r0, dx + dy);
        loop {
            if c < 0 || r < 0 || c >= self.width as i64 || r >= self.height as i64 {
                return;
            }
            let idx = (r * self.width as i64 + c) as usize;
            match self.cells[idx] {
                CellState::Occupied => return,
                _ => self.cells[idx] = CellState::Free,
            }
            if c == c1 && r == r1 {
                return;
            }
            let e2 = 2 * err;
            if e2 >= dy {
                err += dy;
                c += sx;
            }
            if e2 <= dx {
                err += dx;
                r += sy;
            }
        }
    }

    /// The grid as an 8-bit image in map_server's trinary convention (occupied 0, free 254,
    /// unknown 205), +z up.
    pub fn to_image(&self) -> image::GrayImage {
        image::GrayImage::from_fn(self.width, self.height, |x, y| {
            let row = self.height - 1 - y;
            let v = match self.cells[(row * self.width + x) as usize] {
                CellState::Occupied => 0,
                CellState::Free => 254,
                CellState::Unknown => 205,
            };
            image::Luma([v])
        })
    }

    /// Writes `<stem>.png` and `<stem>.yaml` (map_server: image, resolution, origin, negate,
    /// occupied_thresh, free_thresh) into `dir`; returns the YAML path.
    pub fn write_ros_map(&self, dir: &Path, stem: &str) -> Result<std::path::PathBuf> {
        let png = dir.join(format!("{stem}.png"));
        self.to_image().save(&png).map_err(|e| Error::ImageWrite { path: png.clone(), message: e.to_string() })?;
        let yaml_path = dir.join(format!("{stem}.yaml"));
        let yaml = format!(
            "image: {stem}.png\nresolution: {}\norigin: [{}, {}, 0.0]\nnegate: 0\noccupied_thresh: {OCCUPIED_THRESH}\nfree_thresh: {FREE_THRESH}\nmode: trinary\n",
            self.resolution_m, self.origin_x_m, self.origin_z_m
        );
        let mut f = std::fs::File::create(&yaml_path).map_err(|e| Error::io(&yaml_path, e))?;
        f.write_all(yaml.as_bytes()).map_err(|e| Error::io(&yaml_path, e))?;
        Ok(yaml_path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A square room (walls at x = ±4.03, z = ±4.03, clear of cell borders) of points 5 cm apart.
    fn room() -> Vec<Point3<f32>> {
        let mut pts = Vec::new();
        for k in -80..80 {
            let t = k as f32 * 0.05 + 0.025;
            for y in [-0.5f32, 0.0, 3.0] {
                pts.extend([
                    Point3::new(-4.03, y, t),
                    Point3::new(4.03, y, t),
                    Point3::new(t, y, -4.03),
                    Point3::new(t, y, 4.03),
                ]);
            }
        }
        pts
    }

    #[test]
    fn room_walls_occupied_inside_free_outside_unknown() {
        let poses = [Isometry3::translation(0.0, 0.0, 0.0), Isometry3::translation(1.0, 0.0, -1.0)];
        let grid = OccupancyGrid::build(&room(), &poses, &OccupancySettings::default()).unwrap();
        assert_eq!(grid.state_at(4.03, 0.0), CellState::Occupied);
        assert_eq!(grid.state_at(0.33, 4.03), CellState::Occupied);
        assert_eq!(grid.state_at(2.0, 2.5), CellState::Free);
        assert_eq!(grid.state_at(-3.5, -3.5), CellState::Free);
        assert_eq!(grid.state_at(4.3, 0.0), CellState::Unknown, "behind the wall");
        // The y = 3 points are outside the band (below the floor, y down): no extra cells.
        let occupied = grid.cells.iter().filter(|c| **c == CellState::Occupied).count();
        assert_eq!(occupied, 4 * 80, "four walls of 8 m at 0.1 m cells");
    }

    #[test]
    fn field_of_view_limits_free_space() {
        let poses = [Isometry3::identity()]; // looking along +z
        let s = OccupancySettings { horizontal_fov_deg: 90.0, ..Default::default() };
        let grid = OccupancyGrid::build(&room(), &poses, &s).unwrap();
        assert_eq!(grid.state_at(0.0, 3.0), CellState::Free);
        assert_eq!(grid.state_at(0.0, -3.0), CellState::Unknown, "behind the camera");
    }

    #[test]
    fn ros_map_files_follow_the_convention() {
        let poses = [Isometry3::identity()];
        let grid = OccupancyGrid::build(&room(), &poses, &OccupancySettings::default()).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let yaml_path = grid.write_ros_map(dir.path(), "map").unwrap();
        let yaml = std::fs::read_to_string(&yaml_path).unwrap();
        assert!(yaml.contains("image: map.png") && yaml.contains("negate: 0") && yaml.contains("resolution: 0.1"));
        let img = image::open(dir.path().join("map.png")).unwrap().to_luma8();
        assert_eq!((img.width(), img.height()), (grid.width, grid.height));
        // Pixel of world (x, z) = (4.03, 0): column from x, row counted from the top (+z up).
        let (c, r) = grid.cell_of(4.03, 0.0).unwrap();
        assert_eq!(img.get_pixel(c, grid.height - 1 - r)[0], 0);
        let (c, r) = grid.cell_of(0.0, 2.0).unwrap();
        assert_eq!(img.get_pixel(c, grid.height - 1 - r)[0], 254);
        // The origin in the YAML is the lower-left corner: parse it back and locate a wall.
        let origin: Vec<f64> = yaml
            .lines()
            .find_map(|l| l.strip_prefix("origin: ["))
            .unwrap()
            .trim_end_matches(']')
            .split(',')
            .map(|v| v.trim().parse().unwrap())
            .collect();
        assert!((origin[0] - grid.origin_x_m).abs() < 1e-12 && (origin[1] - grid.origin_z_m).abs() < 1e-12);
    }
}
