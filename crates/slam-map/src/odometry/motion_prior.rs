//! An external odometry (wheel odometry, an IMU) turned into per-frame motion priors.

use std::path::Path;

use nalgebra::Isometry3;
use slam_camera::{Pose, StereoFrame, Trajectory, TrajectoryFormat};

use crate::error::{Error, Result};

/// How the odometry's poses are found for a frame.
#[derive(Debug, Clone)]
enum Lookup {
    /// Pose `i` belongs to frame index `i` (KITTI pose files).
    ByIndex(Vec<Pose>),
    /// Interpolated at the frame's time stamp (TUM files).
    ByTime(Trajectory),
}

/// Camera poses of an external odometry, handed to
/// [`super::StereoOdometry::process_with_prior`] one frame at a time as the motion since the
/// previous frame.
#[derive(Debug, Clone)]
pub struct MotionPrior {
    lookup: Lookup,
    previous: Option<Pose>,
}

impl MotionPrior {
    /// Poses by frame index: `poses[i]` is the odometry's camera pose at frame `i`.
    pub fn by_index(poses: Vec<Pose>) -> Self {
        Self { lookup: Lookup::ByIndex(poses), previous: None }
    }

    /// Poses by time: the odometry's camera pose at a frame's time stamp, interpolated
    /// ([`Trajectory::pose_at_time`]).
    pub fn by_time(trajectory: Trajectory) -> Self {
        Self { lookup: Lookup::ByTime(trajectory), previous: None }
    }

    /// Reads a trajectory file of the camera: KITTI pose files are matched by frame index,
    /// TUM files (with time stamps) by time.
    pub fn read(path: &Path) -> Result<Self> {
        let format = Trajectory::detect_format(path)?;
        let trajectory = match format {
            TrajectoryFormat::Kitti => Trajectory::read_kitti(path)?,
            TrajectoryFormat::Tum => Trajectory::read_tum(path)?,
        };
        if trajectory.is_empty() {
            return Err(Error::setting("motion_prior", format!("{}: the odometry file has no poses", path.display())));
        }
        Ok(match format {
            TrajectoryFormat::Kitti => Self::by_index(trajectory.poses),
            TrajectoryFormat::Tum => Self::by_time(trajectory),
        })
    }

    /// The odometry's pose at `frame`, if it covers it.
    pub fn pose_at(&self, frame: &StereoFrame) -> Option<Pose> {
        match &self.lookup {
            Lookup::ByIndex(poses) => poses.get(frame.index).copied(),
            Lookup::ByTime(trajectory) => trajectory.pose_at_time(frame.timestamp_s),
        }
    }

    /// The camera's motion `T_previous_current` from the frame last passed here to `frame`
    /// (`None` for the first frame, or where the odometry lacks either pose). Call it once
    /// per processed frame, in order.
    pub fn next_motion(&mut self, frame: &StereoFrame) -> Option<Isometry3<f64>> {
        let current = self.pose_at(frame);
        let motion = self.previous.zip(current).map(|(a, b)| a.inverse() * b);
        self.previous = current;
        motion
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};
    use slam_camera::FrameImage;

    fn frame(index: usize, t: f64) -> StereoFrame {
        let grey = || FrameImage::Gray(image::GrayImage::new(4, 4));
        StereoFrame::new(index, t, grey(), grey()).unwrap()
    }

    fn pose(x: f64) -> Pose {
        Pose::from_parts(Translation3::new(x, 0.0, 0.0), UnitQuaternion::identity())
    }

    #[test]
    fn motions_follow_frame_indices_or_interpolated_times() {
        let mut by_index = MotionPrior::by_index(vec![pose(0.0), pose(1.0), pose(3.0), pose(6.0)]);
        assert_eq!(by_index.next_motion(&frame(0, 0.0)), None, "no previous frame");
        // Frame 1 is skipped (it failed to decode): frame 2 moves from frame 0.
        let m = by_index.next_motion(&frame(2, 0.2)).unwrap();
        assert!((m.translation.vector.x - 3.0).abs() < 1e-12);
        assert_eq!(by_index.next_motion(&frame(9, 0.9)), None, "beyond the file");
        assert_eq!(by_index.next_motion(&frame(3, 0.3)), None, "no pose at the previous frame");

        let traj = Trajectory { timestamps_s: vec![0.0, 1.0, 2.0], poses: vec![pose(0.0), pose(2.0), pose(2.0)] };
        let mut by_time = MotionPrior::by_time(traj);
        assert_eq!(by_time.next_motion(&frame(0, 0.25)), None);
        let m = by_time.next_motion(&frame(1, 0.75)).unwrap();
        assert!((m.translation.vector.x - 1.0).abs() < 1e-12, "0.5 -> 1.5 m: {m}");
    }
}
