//! A sequence of stereo frames stored as pairs of image files, the common core of the KITTI
//! and plain-folder sources.

use std::path::{Path, PathBuf};

use crate::Pose;
use crate::error::{Error, Result};
use crate::frame::StereoFrame;
use crate::image_io::load_frame_image;
use crate::rig::StereoRig;
use crate::source::StereoSource;

/// Stereo frames decoded lazily from left/right image files, in file-name order.
#[derive(Debug, Clone)]
pub struct ImageSequence {
    /// Human-readable layout name ("KITTI odometry", "stereo folder").
    pub layout: &'static str,
    /// The folder the sequence was opened from.
    pub root: PathBuf,
    /// Left image of each frame.
    pub left_paths: Vec<PathBuf>,
    /// Right image of each frame (the file may be missing: that frame then yields an error).
    pub right_paths: Vec<PathBuf>,
    /// Capture time of each frame, seconds.
    pub timestamps_s: Vec<f64>,
    /// Calibration.
    pub rig: StereoRig,
    /// Ground-truth poses, when the dataset has them (one per frame).
    pub ground_truth: Option<Vec<Pose>>,
    next: usize,
}

/// Image file extensions a sequence may hold.
const IMAGE_EXTENSIONS: [&str; 6] = ["png", "jpg", "jpeg", "ppm", "pgm", "pnm"];

/// Lists the image files of `dir`, sorted by name.
pub fn list_images(dir: &Path) -> Result<Vec<PathBuf>> {
    let entries = std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))?;
    let mut files: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension()
                .and_then(|e| e.to_str())
                .is_some_and(|e| IMAGE_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()))
        })
        .collect();
    files.sort();
    Ok(files)
}

impl ImageSequence {
    /// Pairs the images of `left_dir` with same-named files in `right_dir`.
    ///
    /// `rig_for_size` receives the size of the first left image and returns the calibration.
    pub fn from_folders(
        layout: &'static str,
        root: &Path,
        left_dir: &Path,
        right_dir: &Path,
        rig_for_size: impl FnOnce(u32, u32) -> Result<StereoRig>,
    ) -> Result<Self> {
        let left_paths = list_images(left_dir)?;
        if left_paths.is_empty() {
            return Err(Error::layout(left_dir, "no images (png, jpg, ppm, pgm) in the left folder"));
        }
        if !right_dir.is_dir() {
            return Err(Error::layout(right_dir, "right image folder is missing"));
        }
        let right_paths =
            left_paths.iter().map(|l| right_dir.join(l.file_name().unwrap_or_default())).collect::<Vec<_>>();
        let (w, h) = image::image_dimensions(&left_paths[0])
            .map_err(|source| Error::Image { path: left_paths[0].clone(), source })?;
        let rig = rig_for_size(w, h)?;
        let timestamps_s = (0..left_paths.len()).map(|i| i as f64).collect();
        Ok(Self {
            layout,
            root: root.to_path_buf(),
            left_paths,
            right_paths,
            timestamps_s,
            rig,
            ground_truth: None,
            next: 0,
        })
    }

    /// Number of frames.
    pub fn len(&self) -> usize {
        self.left_paths.len()
    }

    /// Whether the sequence has no frames.
    pub fn is_empty(&self) -> bool {
        self.left_paths.is_empty()
    }

    /// Decodes frame `index` (random access; does not move the iterator).
    pub fn frame(&self, index: usize) -> Result<StereoFrame> {
        let (Some(l), Some(r)) = (self.left_paths.get(index), self.right_paths.get(index)) else {
            return Err(Error::layout(&self.root, format!("frame {index} out of range ({} frames)", self.len())));
        };
        if !r.is_file() {
            return Err(Error::layout(r, format!("frame {index}: right image is missing (left is {})", l.display())));
        }
        let left = load_frame_image(l)?;
        let right = load_frame_image(r)?;
        if (left.width(), left.height()) != (self.rig.width, self.rig.height) {
            return Err(Error::SizeMismatch {
                what: format!("{}: image vs calibration", l.display()),
                left_w: left.width(),
                left_h: left.height(),
                right_w: self.rig.width,
                right_h: self.rig.height,
            });
        }
        let mut frame =
            StereoFrame::new(index, self.timestamps_s.get(index).copied().unwrap_or(index as f64), left, right)
                .map_err(|e| match e {
                    Error::SizeMismatch { left_w, left_h, right_w, right_h, .. } => Error::SizeMismatch {
                        what: format!("{} vs {}", l.display(), r.display()),
                        left_w,
                        left_h,
                        right_w,
                        right_h,
                    },
                    other => other,
                })?;
        frame.ground_truth = self.ground_truth.as_ref().and_then(|g| g.get(index).copied());
        Ok(frame)
    }

    /// Restricts the sequence to frames `start..start + count` (clamped).
    pub fn truncate(mut self, start: usize, count: usize) -> Self {
        let end = start.saturating_add(count).min(self.len());
        let start = start.min(end);
        self.left_paths = self.left_paths[start..end].to_vec();
        self.right_paths = self.right_paths[start..end].to_vec();
        self.timestamps_s = self.timestamps_s[start..end].to_vec();
        self.ground_truth = self.ground_truth.map(|g| g.get(start..end).map(<[Pose]>::to_vec).unwrap_or_default());
        self.next = 0;
        self
    }

    /// Attaches ground truth, checking it has one pose per frame.
    pub fn with_ground_truth(mut self, poses: Vec<Pose>, origin: &Path) -> Result<Self> {
        if poses.len() != self.len() {
            return Err(Error::parse(origin, 0, format!("{} poses for {} frames", poses.len(), self.len())));
        }
        self.ground_truth = Some(poses);
        Ok(self)
    }
}

impl Iterator for ImageSequence {
    type Item = Result<StereoFrame>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.next >= self.len() {
            return None;
        }
        let i = self.next;
        self.next += 1;
        Some(self.frame(i))
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        let left = self.len().saturating_sub(self.next);
        (left, Some(left))
    }
}

impl StereoSource for ImageSequence {
    fn rig(&self) -> &StereoRig {
        &self.rig
    }

    fn frame_count(&self) -> Option<usize> {
        Some(self.len())
    }

    fn ground_truth(&self) -> Option<&[Pose]> {
        self.ground_truth.as_deref()
    }

    fn describe(&self) -> String {
        format!(
            "{} at {}: {} frames {}x{}, fx={:.2} baseline={:.4} m{}",
            self.layout,
            self.root.display(),
            self.len(),
            self.rig.width,
            self.rig.height,
            self.rig.fx,
            self.rig.baseline_m,
            if self.ground_truth.is_some() { ", with ground truth" } else { "" }
        )
    }
}
