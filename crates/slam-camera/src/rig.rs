//! The stereo rig: intrinsics of the rectified left camera, baseline and image size, with
//! readers for KITTI `calib.txt`, a small TOML file of our own and ROS `CameraInfo` YAML.

use std::path::Path;

use nalgebra::{Point2, Point3};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// Calibration of a rectified stereo pair (pinhole, no distortion).
///
/// Both cameras share the intrinsics; the right camera sits `baseline_m` metres along +x of
/// the left one. Pixel coordinates have their origin at the centre of the top-left pixel.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StereoRig {
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
    /// Distance between the optical centres, metres (positive).
    pub baseline_m: f64,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
}

impl StereoRig {
    /// Builds a rig and checks that it is physically meaningful.
    pub fn new(fx: f64, fy: f64, cx: f64, cy: f64, baseline_m: f64, width: u32, height: u32) -> Result<Self> {
        let rig = Self { fx, fy, cx, cy, baseline_m, width, height };
        rig.validate()?;
        Ok(rig)
    }

    /// Checks focal lengths, baseline and image size.
    pub fn validate(&self) -> Result<()> {
        let finite = [self.fx, self.fy, self.cx, self.cy, self.baseline_m].iter().all(|v| v.is_finite());
        if !finite {
            return Err(Error::InvalidRig(format!("non-finite value in {self:?}")));
        }
        if self.fx <= 0.0 || self.fy == 0.0 {
            return Err(Error::InvalidRig(format!(
                "focal lengths must be non-zero (fx > 0), got fx={} fy={}",
                self.fx, self.fy
            )));
        }
        if self.baseline_m <= 0.0 {
            return Err(Error::InvalidRig(format!("baseline must be positive, got {} m", self.baseline_m)));
        }
        if self.width == 0 || self.height == 0 {
            return Err(Error::InvalidRig(format!("image size must be non-zero, got {}x{}", self.width, self.height)));
        }
        Ok(())
    }

    /// The same rig for images of another size (the size is not part of some calibration files).
    pub fn with_size(mut self, width: u32, height: u32) -> Self {
        self.width = width;
        self.height = height;
        self
    }

    /// `fx * baseline`: depth (m) = this / disparity (px).
    pub fn focal_baseline(&self) -> f64 {
        self.fx * self.baseline_m
    }

    /// Depth in metres of a disparity in pixels (`None` for non-positive disparity).
    pub fn depth_from_disparity(&self, disparity_px: f64) -> Option<f64> {
        (disparity_px > 0.0 && disparity_px.is_finite()).then(|| self.focal_baseline() / disparity_px)
    }

    /// Disparity in pixels of a point at depth `depth_m`.
    pub fn disparity_from_depth(&self, depth_m: f64) -> f64 {
        self.focal_baseline() / depth_m
    }

    /// Projects a point in the left camera frame to left-image pixels (`None` behind the camera).
    pub fn project(&self, p: &Point3<f64>) -> Option<Point2<f64>> {
        (p.z > 0.0).then(|| Point2::new(self.fx * p.x / p.z + self.cx, self.fy * p.y / p.z + self.cy))
    }

    /// Back-projects left-image pixel (u, v) with disparity `d` (px) into the left camera frame.
    ///
    /// This is the original method's X = b*x/d, Y = b*y/d, Z = b*f/d with x, y relative to the
    /// principal point (and fy accounted for when it differs from fx).
    pub fn back_project(&self, u: f64, v: f64, disparity_px: f64) -> Option<Point3<f64>> {
        let z = self.depth_from_disparity(disparity_px)?;
        Some(Point3::new((u - self.cx) * z / self.fx, (v - self.cy) * z / self.fy, z))
    }

    /// Reads a KITTI odometry `calib.txt`: rows `P0: ...` and `P1: ...` (3x4, row-major), or
    /// the first two unlabelled rows of 12 numbers. Baseline = `-P1[0,3] / P1[0,0]`.
    /// KITTI calibration files hold no image size: pass it (read it from the first image).
    pub fn from_kitti_calib(path: &Path, width: u32, height: u32) -> Result<Self> {
        Self::from_kitti_calib_rows(path, 0, 1, width, height)
    }

    /// Reads the rig of cameras `Pleft`/`Pright` (e.g. 2 and 3 for KITTI's colour pair) from a
    /// KITTI `calib.txt`; unlabelled files are indexed by row. Baseline = `-(Pr[0,3] - Pl[0,3]) / Pr[0,0]`.
    pub fn from_kitti_calib_rows(path: &Path, left: usize, right: usize, width: u32, height: u32) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let mut rows: Vec<(Option<String>, [f64; 12], usize)> = Vec::new();
        for (i, line) in text.lines().enumerate() {
            let line_no = i + 1;
            let trimmed = line.trim();
            if trimmed.is_empty() || trimmed.starts_with('#') {
                continue;
            }
            let (label, rest) = match trimmed.split_once(':') {
                Some((l, r)) => (Some(l.trim().to_string()), r),
                None => (None, trimmed),
            };
            if label.as_deref().is_some_and(|l| !l.starts_with('P')) {
                continue; // Tr:, R0_rect: and friends
            }
            let values = parse_numbers(rest).map_err(|m| Error::parse(path, line_no, m))?;
            let arr: [f64; 12] = values.as_slice().try_into().map_err(|_| {
                Error::parse(
                    path,
                    line_no,
                    format!("expected 12 numbers of a 3x4 projection matrix, found {}", values.len()),
                )
            })?;
            rows.push((label, arr, line_no));
        }
        let labelled = rows.iter().any(|r| r.0.is_some());
        let find = |index: usize| -> Result<([f64; 12], usize)> {
            let name = format!("P{index}");
            let row =
                if labelled { rows.iter().find(|r| r.0.as_deref() == Some(name.as_str())) } else { rows.get(index) };
            row.map(|r| (r.1, r.2)).ok_or_else(|| {
                Error::parse(path, 0, format!("no projection matrix {name} found; truncated calibration file?"))
            })
        };
        let (pl, _) = find(left)?;
        let (pr, line_r) = find(right)?;
        if pr[0] == 0.0 {
            return Err(Error::parse(path, line_r, format!("P{right}[0,0] is zero")));
        }
        let baseline = -(pr[3] - pl[3]) / pr[0];
        Self::new(pl[0], pl[5], pl[2], pl[6], baseline, width, height)
            .map_err(|e| Error::parse(path, line_r, e.to_string()))
    }

    /// Writes the rig as KITTI `calib.txt` rows P0 and P1 (and P2, P3 copies for tools that expect them).
    pub fn to_kitti_calib(&self) -> String {
        let p = |tx: f64| {
            format!(
                "{:.12e} 0.000000000000e+00 {:.12e} {:.12e} 0.000000000000e+00 {:.12e} {:.12e} 0.000000000000e+00 0.000000000000e+00 0.000000000000e+00 1.000000000000e+00 0.000000000000e+00",
                self.fx, self.cx, tx, self.fy, self.cy
            )
        };
        let right = p(-self.fx * self.baseline_m);
        let left = p(0.0);
        format!("P0: {left}\nP1: {right}\nP2: {left}\nP3: {right}\n")
    }

    /// Parses the rig TOML format (the fields of this struct, flat; see the README).
    pub fn from_toml_str(text: &str, origin: &Path) -> Result<Self> {
        let rig: Self = toml::from_str(text).map_err(|e| {
            let line = e.span().map(|s| text[..s.start.min(text.len())].lines().count().max(1)).unwrap_or(0);
            Error::parse(origin, line, e.message().to_string())
        })?;
        rig.validate().map_err(|e| Error::parse(origin, 0, e.to_string()))?;
        Ok(rig)
    }

    /// Reads a rig TOML file.
    pub fn from_toml_file(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Self::from_toml_str(&text, path)
    }

    /// Serialises the rig as TOML.
    pub fn to_toml_string(&self) -> String {
        format!(
            "# slam-rs stereo rig: rectified pinhole, pixels and metres\nfx = {:?}\nfy = {:?}\ncx = {:?}\ncy = {:?}\nbaseline_m = {:?}\nwidth = {}\nheight = {}\n",
            self.fx, self.fy, self.cx, self.cy, self.baseline_m, self.width, self.height
        )
    }

    /// Reads a pair of ROS `CameraInfo`-style YAML files (as written by `camera_calibration`):
    /// `image_width`, `image_height` and `projection_matrix: {data: [12 numbers]}`; intrinsics
    /// from the left P, baseline = `-P_right[0,3] / P_right[0,0]`.
    pub fn from_camera_info_yaml(left: &Path, right: &Path) -> Result<Self> {
        let l = CameraInfoYaml::read(left)?;
        let r = CameraInfoYaml::read(right)?;
        if (l.width, l.height) != (r.width, r.height) {
            return Err(Error::SizeMismatch {
                what: format!("camera info {} vs {}", left.display(), right.display()),
                left_w: l.width,
                left_h: l.height,
                right_w: r.width,
                right_h: r.height,
            });
        }
        if r.p[0] == 0.0 {
            return Err(Error::parse(right, 0, "projection_matrix[0] is zero"));
        }
        let baseline = -r.p[3] / r.p[0];
        Self::new(l.p[0], l.p[5], l.p[2], l.p[6], baseline, l.width, l.height).map_err(|e| {
            Error::parse(right, 0, format!("{e}: does the right projection matrix carry Tx = -fx*baseline?"))
        })
    }

    /// Finds and reads a rig file in `dir`: `rig.toml`, then `calib.txt` (KITTI) with the
    /// given image size, then `left.yaml` + `right.yaml` (CameraInfo).
    pub fn find_in(dir: &Path, width: u32, height: u32) -> Result<Self> {
        let toml_path = dir.join("rig.toml");
        if toml_path.is_file() {
            return Self::from_toml_file(&toml_path).map(|r| r.with_size(width, height));
        }
        let calib = dir.join("calib.txt");
        if calib.is_file() {
            return Self::from_kitti_calib(&calib, width, height);
        }
        let (l, r) = (dir.join("left.yaml"), dir.join("right.yaml"));
        if l.is_file() && r.is_file() {
            return Self::from_camera_info_yaml(&l, &r);
        }
        Err(Error::layout(
            dir,
            "no calibration found: expected rig.toml, calib.txt (KITTI) or left.yaml + right.yaml (ROS CameraInfo)",
        ))
    }
}

fn parse_numbers(text: &str) -> std::result::Result<Vec<f64>, String> {
    text.split(|c: char| c.is_whitespace() || c == ',')
        .filter(|t| !t.is_empty())
        .map(|t| t.parse::<f64>().map_err(|_| format!("'{t}' is not a number")))
        .collect()
}

/// The parts of a ROS CameraInfo YAML that a rectified rig needs.
struct CameraInfoYaml {
    width: u32,
    height: u32,
    p: [f64; 12],
}

impl CameraInfoYaml {
    /// A small reader for the flat `camera_calibration` YAML layout (no general YAML parser).
    fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let lines: Vec<&str> = text.lines().collect();
        let scalar = |key: &str| -> Result<u32> {
            for (i, line) in lines.iter().enumerate() {
                if let Some(rest) = line.trim().strip_prefix(key).and_then(|r| r.strip_prefix(':')) {
                    return rest
                        .trim()
                        .parse::<u32>()
                        .map_err(|_| Error::parse(path, i + 1, format!("{key} must be a positive integer")));
                }
            }
            Err(Error::parse(path, 0, format!("missing key '{key}'")))
        };
        let width = scalar("image_width").or_else(|_| scalar("width"))?;
        let height = scalar("image_height").or_else(|_| scalar("height"))?;
        // Find `projection_matrix:` (or `P:`) and then the `data: [...]` list, possibly spanning lines.
        let start = lines
            .iter()
            .position(|l| {
                let t = l.trim();
                t.starts_with("projection_matrix:") || t.starts_with("P:") || t.starts_with("p:")
            })
            .ok_or_else(|| Error::parse(path, 0, "missing 'projection_matrix' (3x4 P)"))?;
        let mut collected = String::new();
        let mut open = false;
        let mut end_line = start;
        for (i, line) in lines.iter().enumerate().skip(start) {
            let content = if i == start { line.split_once(':').map(|x| x.1).unwrap_or("") } else { line };
            let content = content.trim().strip_prefix("data:").map(str::trim).unwrap_or(content.trim());
            if let Some(pos) = content.find('[') {
                open = true;
                collected.push_str(&content[pos + 1..]);
            } else if open {
                collected.push(' ');
                collected.push_str(content);
            }
            if open && collected.contains(']') {
                end_line = i;
                break;
            }
        }
        let inner = collected.split(']').next().unwrap_or("");
        let values = parse_numbers(inner).map_err(|m| Error::parse(path, end_line + 1, m))?;
        let p: [f64; 12] = values.as_slice().try_into().map_err(|_| {
            Error::parse(path, end_line + 1, format!("projection_matrix needs 12 numbers, found {}", values.len()))
        })?;
        Ok(Self { width, height, p })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    fn kitti_rig() -> StereoRig {
        StereoRig::new(707.0912, 707.0912, 601.8873, 183.1104, 0.537, 1226, 370).unwrap()
    }

    #[test]
    fn back_project_inverts_project() {
        let rig = kitti_rig();
        let p = Point3::new(1.5, -0.4, 12.0);
        let uv = rig.project(&p).unwrap();
        let d = rig.disparity_from_depth(p.z);
        let q = rig.back_project(uv.x, uv.y, d).unwrap();
        assert!((p - q).norm() < 1e-9);
    }

    #[test]
    fn kitti_calib_round_trip_and_unlabelled_rows() {
        let rig = kitti_rig();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("calib.txt");
        std::fs::write(&path, rig.to_kitti_calib()).unwrap();
        let back = StereoRig::from_kitti_calib(&path, 1226, 370).unwrap();
        assert!((back.baseline_m - 0.537).abs() < 1e-9 && (back.fx - rig.fx).abs() < 1e-9);
        // Unlabelled rows, as in the shared KITTI clip: baseline = 379.8145 / 707.0912.
        std::fs::write(&path, "707.0912 0 601.8873 0 0 707.0912 183.1104 0 0 0 1 0\n707.0912 0 601.8873 -379.8145 0 707.0912 183.1104 0 0 0 1 0\n").unwrap();
        let un = StereoRig::from_kitti_calib(&path, 1226, 370).unwrap();
        assert!((un.baseline_m - 379.8145 / 707.0912).abs() < 1e-12);
    }

    #[test]
    fn truncated_calib_names_file_and_line() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("calib.txt");
        std::fs::write(
            &path,
            "P0: 707.0912 0 601.8873 0 0 707.0912 183.1104 0 0 0 1 0\nP1: 707.0912 0 601.8873 -379.8145 0 707",
        )
        .unwrap();
        let err = StereoRig::from_kitti_calib(&path, 10, 10).unwrap_err().to_string();
        assert!(err.contains("calib.txt:2") && err.contains("12 numbers"), "{err}");
        std::fs::write(&path, "P0: 707.0912 0 601.8873 0 0 707.0912 183.1104 0 0 0 1 0\n").unwrap();
        let err = StereoRig::from_kitti_calib(&path, 10, 10).unwrap_err().to_string();
        assert!(err.contains("P1"), "{err}");
    }

    #[test]
    fn toml_round_trip_and_errors() {
        let rig = kitti_rig();
        let text = rig.to_toml_string();
        assert_eq!(StereoRig::from_toml_str(&text, Path::new("rig.toml")).unwrap(), rig);
        let bad = text.replace("baseline_m = 0.537", "baseline_m = -0.5");
        assert!(StereoRig::from_toml_str(&bad, Path::new("rig.toml")).is_err());
        let err = StereoRig::from_toml_str("fx = 1.0\nfy = oops\n", Path::new("rig.toml")).unwrap_err().to_string();
        assert!(err.contains("rig.toml:2"), "{err}");
    }

    #[test]
    fn camera_info_yaml_pair() {
        let dir = tempfile::tempdir().unwrap();
        let write = |name: &str, tx: f64| {
            let path = dir.path().join(name);
            let mut f = std::fs::File::create(&path).unwrap();
            write!(
                f,
                "image_width: 640\nimage_height: 480\ncamera_name: cam\nprojection_matrix:\n  rows: 3\n  cols: 4\n  data: [500.0, 0.0, 320.0, {tx},\n         0.0, 501.0, 240.0, 0.0, 0.0, 0.0, 1.0, 0.0]\n"
            )
            .unwrap();
            path
        };
        let l = write("left.yaml", 0.0);
        let r = write("right.yaml", -60.0);
        let rig = StereoRig::from_camera_info_yaml(&l, &r).unwrap();
        assert_eq!((rig.width, rig.height), (640, 480));
        assert!((rig.baseline_m - 0.12).abs() < 1e-12 && rig.fy == 501.0);
        let bad = write("bad.yaml", 0.0);
        assert!(StereoRig::from_camera_info_yaml(&l, &bad).is_err(), "zero baseline must be rejected");
    }
}
