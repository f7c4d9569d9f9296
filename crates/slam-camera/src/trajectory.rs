//! Trajectory files: TUM (`t tx ty tz qx qy qz qw`) and KITTI (3x4 row-major per line).

use std::fmt::Write as _;
use std::path::Path;

use nalgebra::{Matrix3, Quaternion, Rotation3, Translation3, UnitQuaternion};

use crate::Pose;
use crate::error::{Error, Result};

/// A sequence of timestamped camera-to-world poses.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Trajectory {
    /// Time of each pose, seconds (frame index when the file has no times).
    pub timestamps_s: Vec<f64>,
    /// Camera-to-world pose of each frame (`T_world_camera`).
    pub poses: Vec<Pose>,
}

/// The two trajectory file formats understood.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrajectoryFormat {
    /// `timestamp tx ty tz qx qy qz qw` per line.
    Tum,
    /// 12 numbers per line: the top 3x4 of the pose matrix, row-major.
    Kitti,
}

impl Trajectory {
    /// How far outside its first and last time stamps [`Trajectory::pose_at_time`] still
    /// answers with the end pose, seconds.
    pub const TIME_TOLERANCE_S: f64 = 1e-6;

    /// A trajectory of poses at times 0, 1, 2, ... seconds.
    pub fn from_poses(poses: Vec<Pose>) -> Self {
        Self { timestamps_s: (0..poses.len()).map(|i| i as f64).collect(), poses }
    }

    /// Number of poses.
    pub fn len(&self) -> usize {
        self.poses.len()
    }

    /// Whether there are no poses.
    pub fn is_empty(&self) -> bool {
        self.poses.is_empty()
    }

    /// Guesses the format from the first data line: 8 numbers = TUM, 12 = KITTI.
    pub fn detect_format(path: &Path) -> Result<TrajectoryFormat> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        for (i, line) in text.lines().enumerate() {
            let t = line.trim();
            if t.is_empty() || t.starts_with('#') {
                continue;
            }
            return match t.split_whitespace().count() {
                8 => Ok(TrajectoryFormat::Tum),
                12 => Ok(TrajectoryFormat::Kitti),
                n => Err(Error::parse(path, i + 1, format!("{n} columns: expected 8 (TUM) or 12 (KITTI)"))),
            };
        }
        Err(Error::parse(path, 0, "no poses in trajectory file"))
    }

    /// Reads a TUM or KITTI file, detecting the format.
    pub fn read(path: &Path) -> Result<Self> {
        match Self::detect_format(path)? {
            TrajectoryFormat::Tum => Self::read_tum(path),
            TrajectoryFormat::Kitti => Self::read_kitti(path),
        }
    }

    /// Reads a TUM trajectory; `#` comment lines and blank lines are skipped.
    pub fn read_tum(path: &Path) -> Result<Self> {
        let mut traj = Self::default();
        for_each_row(path, 8, |line, v| {
            let q = Quaternion::new(v[7], v[4], v[5], v[6]);
            if q.norm() <= 1e-9 || !q.norm().is_finite() {
                return Err(Error::parse(path, line, "quaternion has zero length"));
            }
            traj.timestamps_s.push(v[0]);
            traj.poses.push(Pose::from_parts(Translation3::new(v[1], v[2], v[3]), UnitQuaternion::from_quaternion(q)));
            Ok(())
        })?;
        Ok(traj)
    }

    /// Reads a KITTI pose file (times are frame indices; see [`Trajectory::read_kitti_times`]).
    pub fn read_kitti(path: &Path) -> Result<Self> {
        let mut traj = Self::default();
        for_each_row(path, 12, |line, v| {
            let m = Matrix3::new(v[0], v[1], v[2], v[4], v[5], v[6], v[8], v[9], v[10]);
            let det = m.determinant();
            if (det - 1.0).abs() > 1e-2 {
                return Err(Error::parse(path, line, format!("rotation part is not a rotation (det = {det:.4})")));
            }
            let rotation = UnitQuaternion::from_quaternion(
                *UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m)).quaternion(),
            );
            traj.timestamps_s.push(traj.poses.len() as f64);
            traj.poses.push(Pose::from_parts(Translation3::new(v[3], v[7], v[11]), rotation));
            Ok(())
        })?;
        Ok(traj)
    }

    /// Replaces the timestamps by those of a KITTI `times.txt` (one number per line).
    pub fn read_kitti_times(&mut self, path: &Path) -> Result<()> {
        let mut times = Vec::new();
        for_each_row(path, 1, |_, v| {
            times.push(v[0]);
            Ok(())
        })?;
        if times.len() != self.poses.len() {
            return Err(Error::parse(path, 0, format!("{} times for {} poses", times.len(), self.poses.len())));
        }
        self.timestamps_s = times;
        Ok(())
    }

    /// Formats the trajectory as TUM text.
    pub fn to_tum_string(&self) -> String {
        let mut s = String::with_capacity(self.poses.len() * 100);
        for (i, p) in self.poses.iter().enumerate() {
            let t = p.translation.vector;
            let q = p.rotation.quaternion().coords; // (x, y, z, w)
            let ts = self.timestamps_s.get(i).copied().unwrap_or(i as f64);
            let _ = writeln!(s, "{ts:.6} {:.9} {:.9} {:.9} {:.9} {:.9} {:.9} {:.9}", t.x, t.y, t.z, q.x, q.y, q.z, q.w);
        }
        s
    }

    /// Formats the trajectory as KITTI text (3x4 row-major per line).
    pub fn to_kitti_string(&self) -> String {
        let mut s = String::with_capacity(self.poses.len() * 160);
        for p in &self.poses {
            let m = p.to_homogeneous();
            let vals: Vec<String> =
                (0..3).flat_map(|r| (0..4).map(move |c| (r, c))).map(|(r, c)| format!("{:.9e}", m[(r, c)])).collect();
            let _ = writeln!(s, "{}", vals.join(" "));
        }
        s
    }

    /// Writes the trajectory in the given format.
    pub fn write(&self, path: &Path, format: TrajectoryFormat) -> Result<()> {
        let text = match format {
            TrajectoryFormat::Tum => self.to_tum_string(),
            TrajectoryFormat::Kitti => self.to_kitti_string(),
        };
        std::fs::write(path, text).map_err(|e| Error::io(path, e))
    }

    /// The same trajectory expressed relative to its first pose (first pose = identity), as
    /// KITTI ground truth is.
    pub fn relative_to_first(&self) -> Self {
        let Some(first_inv) = self.poses.first().map(|p| p.inverse()) else {
            return self.clone();
        };
        Self { timestamps_s: self.timestamps_s.clone(), poses: self.poses.iter().map(|p| first_inv * p).collect() }
    }

    /// The pose at time `t_s`, interpolated between the two samples around it (translation
    /// linearly, rotation by slerp); `None` outside the covered time span (give or take
    /// [`Self::TIME_TOLERANCE_S`], what a file's printed time stamps round away) or where the
    /// times are not increasing there. For odometry recorded at another rate than the frames.
    pub fn pose_at_time(&self, t_s: f64) -> Option<Pose> {
        let times = &self.timestamps_s;
        if times.len() != self.poses.len() || !t_s.is_finite() {
            return None;
        }
        let (&first, &last) = (times.first()?, times.last()?);
        let t_s = if (first - Self::TIME_TOLERANCE_S..first).contains(&t_s) {
            first
        } else if t_s > last && t_s <= last + Self::TIME_TOLERANCE_S {
            last
        } else {
            t_s
        };
        // The first sample at or after t.
        let after = times.partition_point(|&x| x < t_s);
        let b = *self.poses.get(after)?;
        let tb = *times.get(after)?;
        if tb == t_s {
            return Some(b);
        }
        let before = after.checked_sub(1)?;
        let (a, ta) = (*self.poses.get(before)?, *times.get(before)?);
        if tb <= ta {
            return None;
        }
        let f = (t_s - ta) / (tb - ta);
        let translation = a.translation.vector.lerp(&b.translation.vector, f);
        let rotation = a.rotation.try_slerp(&b.rotation, f, 1e-12).unwrap_or(a.rotation);
        Some(Pose::from_parts(translation.into(), rotation))
    }
}

/// Calls `f(line_number, values)` for every non-blank, non-comment line of `path`, which must
/// hold exactly `columns` numbers.
fn for_each_row(path: &Path, columns: usize, mut f: impl FnMut(usize, &[f64]) -> Result<()>) -> Result<()> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let mut values = Vec::with_capacity(columns);
    for (i, line) in text.lines().enumerate() {
        let t = line.trim();
        if t.is_empty() || t.starts_with('#') {
            continue;
        }
        values.clear();
        for tok in t.split_whitespace() {
            let v: f64 = tok.parse().map_err(|_| Error::parse(path, i + 1, format!("'{tok}' is not a number")))?;
            if !v.is_finite() {
                return Err(Error::parse(path, i + 1, format!("non-finite value '{tok}'")));
            }
            values.push(v);
        }
        if values.len() != columns {
            return Err(Error::parse(path, i + 1, format!("expected {columns} numbers, found {}", values.len())));
        }
        f(i + 1, &values)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn pose_at_time_interpolates_between_samples_and_refuses_outside() {
        let a = Pose::from_parts(Translation3::new(0.0, 0.0, 0.0), UnitQuaternion::identity());
        let b = Pose::from_parts(Translation3::new(2.0, 0.0, -4.0), UnitQuaternion::from_euler_angles(0.0, 0.4, 0.0));
        let traj = Trajectory { timestamps_s: vec![10.0, 12.0], poses: vec![a, b] };
        let mid = traj.pose_at_time(10.5).unwrap();
        assert!((mid.translation.vector - Vector3::new(0.5, 0.0, -1.0)).norm() < 1e-12);
        assert!((mid.rotation.angle() - 0.1).abs() < 1e-12, "a quarter of the 0.4 rad turn");
        assert_eq!(traj.pose_at_time(12.0), Some(b));
        assert_eq!(traj.pose_at_time(10.0), Some(a));
        assert_eq!(traj.pose_at_time(12.0 + 1e-9), Some(b), "printed time stamps round");
        assert_eq!(traj.pose_at_time(9.99), None);
        assert_eq!(traj.pose_at_time(12.01), None);
        assert_eq!(traj.pose_at_time(f64::NAN), None);
        let repeated = Trajectory { timestamps_s: vec![1.0, 1.0, 3.0], poses: vec![a, a, b] };
        assert!(repeated.pose_at_time(2.0).is_some());
    }

    fn sample() -> Trajectory {
        let poses = (0..5)
            .map(|i| {
                let f = i as f64;
                Pose::new(Vector3::new(0.1 * f, -0.02 * f, 1.0 * f), Vector3::new(0.01 * f, 0.2 * f, -0.03 * f))
            })
            .collect();
        Trajectory::from_poses(poses)
    }

    fn assert_close(a: &Trajectory, b: &Trajectory, tol: f64) {
        assert_eq!(a.len(), b.len());
        for (p, q) in a.poses.iter().zip(&b.poses) {
            let d = p.inverse() * q;
            assert!(d.translation.vector.norm() < tol && d.rotation.angle() < tol, "{p} vs {q}");
        }
    }

    #[test]
    fn tum_and_kitti_round_trips() {
        let dir = tempfile::tempdir().unwrap();
        let traj = sample();
        for (name, fmt) in [("t.tum", TrajectoryFormat::Tum), ("t.kitti", TrajectoryFormat::Kitti)] {
            let path = dir.path().join(name);
            traj.write(&path, fmt).unwrap();
            assert_eq!(Trajectory::detect_format(&path).unwrap(), fmt);
            assert_close(&Trajectory::read(&path).unwrap(), &traj, 1e-8);
        }
    }

    #[test]
    fn malformed_row_names_file_and_line() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("poses.txt");
        std::fs::write(&path, "1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 0 0 1 0 x 0 0 1 0\n").unwrap();
        let err = Trajectory::read_kitti(&path).unwrap_err().to_string();
        assert!(err.contains("poses.txt:2") && err.contains("'x'"), "{err}");
        std::fs::write(&path, "1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 0 0 1 0 0 0 0 1\n").unwrap();
        let err = Trajectory::read_kitti(&path).unwrap_err().to_string();
        assert!(err.contains("poses.txt:2") && err.contains("expected 12"), "{err}");
        std::fs::write(&path, "0 1 2 3 0 0 0 0\n").unwrap();
        assert!(Trajectory::read_tum(&path).unwrap_err().to_string().contains("zero length"));
        assert!(Trajectory::read(&dir.path().join("missing.txt")).is_err());
    }

    #[test]
    fn relative_to_first_starts_at_identity() {
        let mut traj = sample();
        let offset = Pose::new(Vector3::new(5.0, 1.0, -2.0), Vector3::new(0.0, 1.0, 0.0));
        let original = traj.clone();
        traj.poses.iter_mut().for_each(|p| *p = offset * *p);
        let rel = traj.relative_to_first();
        assert!(rel.poses[0].translation.vector.norm() < 1e-12);
        assert_close(&rel, &original.relative_to_first(), 1e-9);
    }
}
