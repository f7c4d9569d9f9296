//! A synthetic sequence: a rig, a scene and a camera path, rendered frame by frame on demand.

use slam_camera::{Pose, StereoFrame, StereoRig, StereoSource};

use crate::error::{Error, Result};
use crate::noise::mix64;
use crate::render::{SimFrame, occlusion_mask, render_pair};
use crate::scene::Scene;

/// How frames of a [`Sequence`] are rendered.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderSettings {
    /// Standard deviation of the Gaussian image noise, 8-bit grey levels (0 = none).
    pub noise_sigma: f64,
    /// Seed of the image noise (frames and views get their own streams from it).
    pub noise_seed: u64,
    /// Time between frames, seconds.
    pub frame_interval_s: f64,
    /// Whether [`Sequence::frame`] fills [`SimFrame::occluded_in_right`] (costs one more ray per pixel).
    pub occlusion_mask: bool,
}

impl Default for RenderSettings {
    fn default() -> Self {
        Self { noise_sigma: 0.0, noise_seed: 0, frame_interval_s: 0.1, occlusion_mask: false }
    }
}

/// A rig, a scene and one left-camera pose per frame.
///
/// The world frame is the first camera's frame (as in KITTI): the first pose is the identity
/// and the scene is re-expressed accordingly when the sequence is built.
#[derive(Debug, Clone)]
pub struct Sequence {
    name: String,
    rig: StereoRig,
    scene: Scene,
    poses: Vec<Pose>,
    settings: RenderSettings,
}

impl Sequence {
    /// Builds a sequence from poses in any world frame; poses and scene are re-expressed
    /// relative to the first pose. Needs at least one pose and a valid rig.
    pub fn new(
        name: impl Into<String>,
        rig: StereoRig,
        scene: Scene,
        poses_world: &[Pose],
        settings: RenderSettings,
    ) -> Result<Self> {
        if rig.width == 0 || rig.height == 0 {
            return Err(Error::ZeroImageSize { width: rig.width, height: rig.height });
        }
        rig.validate()?;
        if !(settings.noise_sigma.is_finite() && settings.noise_sigma >= 0.0) {
            return Err(Error::InvalidConfig(format!(
                "noise_sigma must be a finite number >= 0, got {}",
                settings.noise_sigma
            )));
        }
        if !(settings.frame_interval_s.is_finite() && settings.frame_interval_s > 0.0) {
            return Err(Error::InvalidConfig(format!(
                "frame_interval_s must be positive, got {}",
                settings.frame_interval_s
            )));
        }
        let first = poses_world
            .first()
            .ok_or_else(|| Error::InvalidConfig("a sequence needs at least one camera pose".into()))?;
        #[allow(non_snake_case)]
        let T_first_world = first.inverse();
        let poses = poses_world.iter().map(|p| T_first_world * p).collect();
        let scene = scene.transformed(&T_first_world)?;
        Ok(Self { name: name.into(), rig, scene, poses, settings })
    }

    /// Short name (the preset's name for built-in scenes).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Number of frames.
    pub fn len(&self) -> usize {
        self.poses.len()
    }

    /// Whether the sequence has no frames (never true for a built sequence).
    pub fn is_empty(&self) -> bool {
        self.poses.is_empty()
    }

    /// Ground-truth left-camera poses (camera-to-world, first pose identity).
    pub fn poses(&self) -> &[Pose] {
        &self.poses
    }

    /// The stereo rig.
    pub fn rig(&self) -> &StereoRig {
        &self.rig
    }

    /// The scene, in the first camera's frame.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// Render settings.
    pub fn settings(&self) -> &RenderSettings {
        &self.settings
    }

    /// Time stamp of frame `index`, seconds.
    pub fn timestamp_s(&self, index: usize) -> f64 {
        index as f64 * self.settings.frame_interval_s
    }

    /// Sum of the distances between consecutive camera centres, metres.
    pub fn path_length_m(&self) -> f64 {
        self.poses.windows(2).map(|w| (w[1].translation.vector - w[0].translation.vector).norm()).sum()
    }

    /// Renders frame `index` (any order; the same index always gives the same bytes).
    pub fn frame(&self, index: usize) -> Result<SimFrame> {
        let pose = *self.poses.get(index).ok_or(Error::FrameIndex { index, len: self.poses.len() })?;
        let seed = mix64(self.settings.noise_seed ^ mix64(index as u64 ^ 0xF7A3_E000));
        let (left, right, disparity_px, depth_m) =
            render_pair(&self.scene, &self.rig, &pose, self.settings.noise_sigma, seed);
        let occluded_in_right =
            self.settings.occlusion_mask.then(|| occlusion_mask(&self.scene, &self.rig, &pose, &depth_m));
        Ok(SimFrame {
            index,
            timestamp_s: self.timestamp_s(index),
            left,
            right,
            disparity_px,
            depth_m,
            occluded_in_right,
            T_world_camera: pose,
        })
    }

    /// The occlusion mask of frame `index` (see [`SimFrame::occluded_in_right`]).
    pub fn occlusion_mask(&self, index: usize) -> Result<Vec<bool>> {
        let frame = self.frame(index)?;
        Ok(occlusion_mask(&self.scene, &self.rig, &frame.T_world_camera, &frame.depth_m))
    }

    /// A [`StereoSource`] over all frames.
    pub fn into_source(self) -> SimSource {
        SimSource { sequence: self, next: 0 }
    }
}

/// A [`StereoSource`] rendering a [`Sequence`] frame by frame.
#[derive(Debug, Clone)]
pub struct SimSource {
    sequence: Sequence,
    next: usize,
}

impl SimSource {
    /// The sequence being rendered.
    pub fn sequence(&self) -> &Sequence {
        &self.sequence
    }
}

impl Iterator for SimSource {
    type Item = slam_camera::Result<StereoFrame>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.next >= self.sequence.len() {
            return None;
        }
        let index = self.next;
        self.next += 1;
        Some(self.sequence.frame(index).and_then(SimFrame::into_stereo_frame).map_err(|e| match e {
            Error::Camera(c) => c,
            other => slam_camera::Error::layout(format!("sim:{}", self.sequence.name), other.to_string()),
        }))
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        let left = self.sequence.len().saturating_sub(self.next);
        (left, Some(left))
    }
}

impl StereoSource for SimSource {
    fn rig(&self) -> &StereoRig {
        &self.sequence.rig
    }

    fn frame_count(&self) -> Option<usize> {
        Some(self.sequence.len())
    }

    fn ground_truth(&self) -> Option<&[Pose]> {
        Some(&self.sequence.poses)
    }

    fn describe(&self) -> String {
        format!(
            "synthetic '{}' sequence: {} frames {}x{}, baseline {} m, noise sigma {}",
            self.sequence.name,
            self.sequence.len(),
            self.sequence.rig.width,
            self.sequence.rig.height,
            self.sequence.rig.baseline_m,
            self.sequence.settings.noise_sigma
        )
    }
}
