//! A source adapter that reads and decodes the next frames on a background thread while the
//! current one is being processed.

use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::thread::JoinHandle;

use crate::Pose;
use crate::error::{Error, Result};
use crate::frame::StereoFrame;
use crate::rig::StereoRig;
use crate::source::StereoSource;

/// Wraps a [`StereoSource`] so that up to `depth` frames are read ahead on a thread of their
/// own (file decoding overlaps the caller's processing). Frames, decode errors and the end
/// of the sequence come out in the source's order; calibration, frame count, ground truth and
/// description are the wrapped source's.
///
/// Dropping the adapter stops the reader after the frame it is decoding.
pub struct Prefetched {
    rig: StereoRig,
    frame_count: Option<usize>,
    ground_truth: Option<Vec<Pose>>,
    description: String,
    /// `None` once dropped (the reader then stops at its next send).
    frames: Option<Receiver<Result<StereoFrame>>>,
    reader: Option<JoinHandle<()>>,
}

impl Prefetched {
    /// Frames read ahead by `slam-rs run` and Python `run`: enough to hide one frame's
    /// decoding behind the processing of the one before.
    pub const DEFAULT_DEPTH: usize = 2;

    /// Starts reading `source` ahead by up to `depth` frames (at least one).
    ///
    /// Fails with [`Error::ReaderThread`] when the reader thread cannot be spawned.
    pub fn new(source: Box<dyn StereoSource>, depth: usize) -> Result<Self> {
        let rig = *source.rig();
        let frame_count = source.frame_count();
        let ground_truth = source.ground_truth().map(<[Pose]>::to_vec);
        let described = source.describe();
        let description = format!("{described} (read ahead by {} frames)", depth.max(1));
        let (sender, frames) = sync_channel(depth.max(1));
        let reader = std::thread::Builder::new()
            .name("frame-reader".into())
            .spawn(move || read_into(source, &sender))
            .map_err(|source| Error::ReaderThread { source_description: described, source })?;
        Ok(Self { rig, frame_count, ground_truth, description, frames: Some(frames), reader: Some(reader) })
    }
}

/// The reader thread: forwards every item until the source ends or the adapter is gone.
fn read_into(source: Box<dyn StereoSource>, sender: &SyncSender<Result<StereoFrame>>) {
    for item in source {
        if sender.send(item).is_err() {
            return;
        }
    }
}

impl Iterator for Prefetched {
    type Item = Result<StereoFrame>;

    fn next(&mut self) -> Option<Self::Item> {
        self.frames.as_ref()?.recv().ok()
    }
}

impl StereoSource for Prefetched {
    fn rig(&self) -> &StereoRig {
        &self.rig
    }

    fn frame_count(&self) -> Option<usize> {
        self.frame_count
    }

    fn ground_truth(&self) -> Option<&[Pose]> {
        self.ground_truth.as_deref()
    }

    fn describe(&self) -> String {
        self.description.clone()
    }
}

impl Drop for Prefetched {
    fn drop(&mut self) {
        // Close the channel first so a reader blocked on a full queue returns, then wait for
        // it (at most the frame it is decoding).
        self.frames = None;
        if let Some(reader) = self.reader.take() {
            let _ = reader.join();
        }
    }
}

impl std::fmt::Debug for Prefetched {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Prefetched").field("description", &self.description).finish()
    }
}
