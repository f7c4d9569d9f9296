//! [`BagStereoSource`]: stereo frames from a ROS 2 bag (MCAP), streamed with bounded memory.

use std::collections::{BTreeMap, HashMap, HashSet, VecDeque};
use std::path::{Path, PathBuf};

use super::files::bag_files;
use super::image_msg::{decode_image_message, image_stamp};
use super::messages::{CAMERA_INFO_TYPE, RosCameraInfo};
use super::scan::{McapScanner, MessageBytes, ScanFilter, ScannedMessage};
use super::topics::{StereoTopics, TopicType, choose_stereo_topics};
use crate::error::{Error, Result};
use crate::frame::StereoFrame;
use crate::rig::StereoRig;
use crate::source::StereoSource;

/// How a [`BagStereoSource`] picks topics, calibration and pairs.
#[derive(Debug, Clone, PartialEq)]
pub struct BagOptions {
    /// Left image topic; `None` picks it automatically (see [`choose_stereo_topics`]).
    pub left_topic: Option<String>,
    /// Right image topic; `None` picks it automatically.
    pub right_topic: Option<String>,
    /// Left `CameraInfo` topic; `None` uses the one beside the left image topic.
    pub left_camera_info_topic: Option<String>,
    /// Right `CameraInfo` topic; `None` uses the one beside the right image topic.
    pub right_camera_info_topic: Option<String>,
    /// Calibration to use instead of the bag's camera info.
    pub rig_override: Option<StereoRig>,
    /// Largest left/right header-stamp difference of a pair, seconds; `None`: half the median
    /// interval of the first left frames, or 5 ms when there are fewer than two.
    pub pair_tolerance_s: Option<f64>,
    /// Unpaired images kept per side while waiting for a partner (bounds memory), frames.
    pub max_buffered_per_side: usize,
}

impl Default for BagOptions {
    fn default() -> Self {
        Self {
            left_topic: None,
            right_topic: None,
            left_camera_info_topic: None,
            right_camera_info_topic: None,
            rig_override: None,
            pair_tolerance_s: None,
            max_buffered_per_side: 4,
        }
    }
}

/// Left frames read ahead (at most) to estimate the frame interval.
const INTERVAL_PROBE_FRAMES: usize = 16;
/// Tolerance when the interval cannot be estimated, seconds.
const FALLBACK_TOLERANCE_S: f64 = 0.005;

/// An image waiting for its partner.
#[derive(Debug)]
struct PendingImage {
    stamp_s: f64,
    topic_index: usize,
    data: MessageBytes,
}

/// The channels of a bag: topic -> schema name, plus message counts when every file has a summary.
pub(crate) struct BagChannels {
    pub topics: Vec<TopicType>,
    pub summary_counts: Option<HashMap<String, u64>>,
}

/// Reads the channel list from the summaries, or by a header-only scan when a summary is missing.
pub(crate) fn discover_channels(files: &[PathBuf]) -> Result<BagChannels> {
    let mut types: BTreeMap<String, String> = BTreeMap::new();
    let mut counts: Option<HashMap<String, u64>> = Some(HashMap::new());
    for file in files {
        let handle = std::fs::File::open(file).map_err(|e| Error::io(file, e))?;
        // SAFETY: read-only private map of a file that is not modified while it is read.
        let map = unsafe { memmap2::Mmap::map(&handle) }.map_err(|e| Error::io(file, e))?;
        let summary = mcap::Summary::read(&map).ok().flatten().filter(|s| !s.channels.is_empty());
        match summary {
            Some(summary) => {
                for channel in summary.channels.values() {
                    let schema = channel.schema.as_ref().map(|s| s.name.clone()).unwrap_or_default();
                    types.entry(channel.topic.clone()).or_insert(schema);
                }
                match (&mut counts, &summary.stats) {
                    (Some(c), Some(stats)) => {
                        for (id, n) in &stats.channel_message_counts {
                            if let Some(ch) = summary.channels.get(id) {
                                *c.entry(ch.topic.clone()).or_default() += n;
                            }
                        }
                    }
                    _ => counts = None,
                }
            }
            None => {
                counts = None;
                let mut scanner = McapScanner::open(file, ScanFilter::Topics(HashSet::new()))?;
                for item in scanner.by_ref() {
                    item?;
                }
                for channel in scanner.channels() {
                    types.entry(channel.topic.clone()).or_insert_with(|| channel.schema_name.clone());
                }
            }
        }
    }
    let topics = types.into_iter().map(|(topic, schema_name)| TopicType { topic, schema_name }).collect();
    Ok(BagChannels { topics, summary_counts: counts })
}

/// Stereo frames of a ROS 2 bag: one `.mcap` file or a rosbag2 folder.
///
/// Images are paired by header stamp; the rig comes from the left and right `CameraInfo`
/// (fx, fy, cx, cy from the left P, baseline = -P_right\[0,3\] / P_right\[0,0\]) unless
/// overridden. Files are memory-mapped and read lazily; at most
/// [`BagOptions::max_buffered_per_side`] images per side are held. A file cut short yields
/// the frames before the cut and a warning ([`BagStereoSource::warnings`]).
pub struct BagStereoSource {
    path: PathBuf,
    files: Vec<PathBuf>,
    next_file: usize,
    scanner: Option<McapScanner>,
    topics: StereoTopics,
    left_schema: String,
    right_schema: String,
    rig: StereoRig,
    tolerance_s: f64,
    max_buffered: usize,
    left_queue: VecDeque<PendingImage>,
    right_queue: VecDeque<PendingImage>,
    left_seen: usize,
    right_seen: usize,
    frames_emitted: usize,
    dropped: usize,
    frame_count: Option<usize>,
    warnings: Vec<String>,
}

impl std::fmt::Debug for BagStereoSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BagStereoSource")
            .field("path", &self.path)
            .field("topics", &self.topics)
            .field("rig", &self.rig)
            .finish_non_exhaustive()
    }
}

fn bag_error(path: &Path, topic: &str, index: usize, message: impl Into<String>) -> Error {
    Error::Bag { path: path.to_path_buf(), topic: topic.to_string(), index, message: message.into() }
}

impl BagStereoSource {
    /// Opens a bag with default options (automatic topics, rig from camera info).
    pub fn open(path: &Path) -> Result<Self> {
        Self::open_with(path, &BagOptions::default())
    }

    /// Opens a bag: resolves its files, picks the topics, reads the rig and estimates the
    /// pairing tolerance (reading only the first messages).
    pub fn open_with(path: &Path, options: &BagOptions) -> Result<Self> {
        let files = bag_files(path)?;
        let channels = discover_channels(&files)?;
        let mut topics =
            choose_stereo_topics(&channels.topics, options.left_topic.as_deref(), options.right_topic.as_deref())
                .map_err(|m| bag_error(path, "", 0, m))?;
        if let Some(t) = &options.left_camera_info_topic {
            topics.left_camera_info = Some(t.clone());
        }
        if let Some(t) = &options.right_camera_info_topic {
            topics.right_camera_info = Some(t.clone());
        }
        let schema_of = |topic: &str| {
            channels.topics.iter().find(|t| t.topic == topic).map(|t| t.schema_name.clone()).unwrap_or_default()
        };
        for info in [&topics.left_camera_info, &topics.right_camera_info].into_iter().flatten() {
            let ty = schema_of(info);
            if ty != CAMERA_INFO_TYPE {
                return Err(bag_error(
                    path,
                    info,
                    0,
                    format!("camera info topic has type '{ty}', not {CAMERA_INFO_TYPE}"),
                ));
            }
        }
        let frame_count = channels.summary_counts.as_ref().and_then(|c| {
            let (l, r) = (c.get(&topics.left).copied()?, c.get(&topics.right).copied()?);
            (l == r).then_some(l as usize)
        });
        let probe = Probe::run(path, &files, &topics, options.rig_override.is_none())?;
        let rig = match options.rig_override {
            Some(rig) => rig,
            None => probe.rig(path, &topics)?,
        };
        let tolerance_s = options.pair_tolerance_s.unwrap_or_else(|| probe.default_tolerance_s());
        Ok(Self {
            path: path.to_path_buf(),
            left_schema: schema_of(&topics.left),
            right_schema: schema_of(&topics.right),
            files,
            next_file: 0,
            scanner: None,
            topics,
            rig,
            tolerance_s,
            max_buffered: options.max_buffered_per_side.max(1),
            left_queue: VecDeque::new(),
            right_queue: VecDeque::new(),
            left_seen: 0,
            right_seen: 0,
            frames_emitted: 0,
            dropped: 0,
            frame_count,
            warnings: probe.warnings,
        })
    }

    /// The topics being read.
    pub fn topics(&self) -> &StereoTopics {
        &self.topics
    }

    /// The `.mcap` files of the bag, in reading order.
    pub fn files(&self) -> &[PathBuf] {
        &self.files
    }

    /// The pairing tolerance in use, seconds.
    pub fn pair_tolerance_s(&self) -> f64 {
        self.tolerance_s
    }

    /// Non-fatal problems so far: files cut short, images left without a partner.
    pub fn warnings(&self) -> Vec<String> {
        let mut all = self.warnings.clone();
        if let Some(s) = &self.scanner {
            all.extend(s.warnings().iter().cloned());
        }
        if self.dropped > 0 {
            all.push(format!(
                "{}: {} images had no partner within {:.4} s and were skipped",
                self.path.display(),
                self.dropped,
                self.tolerance_s
            ));
        }
        all
    }

    /// The next message of the two image topics, across files; `None` at the end.
    fn next_message(&mut self) -> Option<Result<ScannedMessage>> {
        loop {
            if let Some(scanner) = self.scanner.as_mut() {
                match scanner.next() {
                    Some(item) => return Some(item),
                    None => {
                        self.warnings.extend(scanner.warnings().iter().cloned());
                        self.scanner = None;
                    }
                }
            }
            let file = self.files.get(self.next_file)?.clone();
            self.next_file += 1;
            let filter = ScanFilter::Topics([self.topics.left.clone(), self.topics.right.clone()].into());
            match McapScanner::open(&file, filter) {
                Ok(s) => self.scanner = Some(s),
                Err(e) => return Some(Err(e)),
            }
        }
    }

    fn decode_pair(&mut self, left: PendingImage, right: PendingImage) -> Result<StereoFrame> {
        let (l_topic, r_topic) = (&self.topics.left, &self.topics.right);
        let (_, l_img) = decode_image_message(&self.left_schema, &left.data)
            .map_err(|m| bag_error(&self.path, l_topic, left.topic_index, m))?;
        let (_, r_img) = decode_image_message(&self.right_schema, &right.data)
            .map_err(|m| bag_error(&self.path, r_topic, right.topic_index, m))?;
        if (l_img.width(), l_img.height()) != (r_img.width(), r_img.height()) {
            return Err(bag_error(
                &self.path,
                r_topic,
                right.topic_index,
                format!(
                    "right image is {}x{} but left image ({l_topic} message {}) is {}x{}",
                    r_img.width(),
                    r_img.height(),
                    left.topic_index,
                    l_img.width(),
                    l_img.height()
                ),
            ));
        }
        if (l_img.width(), l_img.height()) != (self.rig.width, self.rig.height) {
            return Err(bag_error(
                &self.path,
                l_topic,
                left.topic_index,
                format!(
                    "image is {}x{} but the calibration is for {}x{}",
                    l_img.width(),
                    l_img.height(),
                    self.rig.width,
                    self.rig.height
                ),
            ));
        }
        let index = self.frames_emitted;
        self.frames_emitted += 1;
        StereoFrame::new(index, left.stamp_s, l_img, r_img)
            .map_err(|e| bag_error(&self.path, l_topic, left.topic_index, e.to_string()))
    }

    /// Pops a pair whose stamps agree, dropping images that can no longer be matched.
    fn take_pair(&mut self) -> Option<(PendingImage, PendingImage)> {
        loop {
            let (l, r) = (self.left_queue.front()?, self.right_queue.front()?);
            let dt = l.stamp_s - r.stamp_s;
            if dt.abs() <= self.tolerance_s {
                return self.left_queue.pop_front().zip(self.right_queue.pop_front());
            }
            if dt < 0.0 {
                self.left_queue.pop_front();
            } else {
                self.right_queue.pop_front();
            }
            self.dropped += 1;
        }
    }
}

impl Iterator for BagStereoSource {
    type Item = Result<StereoFrame>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            if let Some((l, r)) = self.take_pair() {
                return Some(self.decode_pair(l, r));
            }
            let message = match self.next_message()? {
                Ok(m) => m,
                Err(e) => return Some(Err(e)),
            };
            let is_left = message.channel.topic == self.topics.left;
            let (schema, topic_index) = if is_left {
                self.left_seen += 1;
                (&self.left_schema, self.left_seen - 1)
            } else {
                self.right_seen += 1;
                (&self.right_schema, self.right_seen - 1)
            };
            let stamp = match image_stamp(schema, &message.data) {
                Ok(s) => s,
                Err(m) => return Some(Err(bag_error(&self.path, &message.channel.topic, topic_index, m))),
            };
            let pending = PendingImage { stamp_s: stamp.as_secs_f64(), topic_index, data: message.data };
            let queue = if is_left { &mut self.left_queue } else { &mut self.right_queue };
            queue.push_back(pending);
            if queue.len() > self.max_buffered {
                queue.pop_front();
                self.dropped += 1;
            }
        }
    }
}

impl StereoSource for BagStereoSource {
    fn rig(&self) -> &StereoRig {
        &self.rig
    }

    fn frame_count(&self) -> Option<usize> {
        self.frame_count
    }

    fn describe(&self) -> String {
        format!(
            "ROS 2 bag {} ({} file{}): {} + {}, {}x{}, fx={:.2} baseline={:.4} m",
            self.path.display(),
            self.files.len(),
            if self.files.len() == 1 { "" } else { "s" },
            self.topics.left,
            self.topics.right,
            self.rig.width,
            self.rig.height,
            self.rig.fx,
            self.rig.baseline_m
        )
    }
}

/// What the first messages of a bag tell: camera infos and left stamps.
struct Probe {
    left_info: Option<RosCameraInfo>,
    right_info: Option<RosCameraInfo>,
    left_stamps_s: Vec<f64>,
    warnings: Vec<String>,
}

impl Probe {
    fn run(path: &Path, files: &[PathBuf], topics: &StereoTopics, need_info: bool) -> Result<Self> {
        let mut probe = Self { left_info: None, right_info: None, left_stamps_s: Vec::new(), warnings: Vec::new() };
        let mut wanted: HashSet<String> = [topics.left.clone()].into();
        wanted.extend(topics.left_camera_info.iter().cloned());
        wanted.extend(topics.right_camera_info.iter().cloned());
        let infos_wanted = need_info && topics.left_camera_info.is_some() && topics.right_camera_info.is_some();
        let mut left_schema = String::new();
        'files: for file in files {
            let mut scanner = McapScanner::open(file, ScanFilter::Topics(wanted.clone()))?;
            for item in scanner.by_ref() {
                let message = item?;
                let topic = &message.channel.topic;
                if *topic == topics.left {
                    left_schema.clone_from(&message.channel.schema_name);
                    if probe.left_stamps_s.len() < INTERVAL_PROBE_FRAMES
                        && let Ok(stamp) = image_stamp(&left_schema, &message.data)
                    {
                        probe.left_stamps_s.push(stamp.as_secs_f64());
                    }
                } else {
                    for (side, info_topic) in [(0, &topics.left_camera_info), (1, &topics.right_camera_info)] {
                        if info_topic.as_deref() != Some(topic.as_str()) {
                            continue;
                        }
                        let slot = if side == 0 { &mut probe.left_info } else { &mut probe.right_info };
                        if slot.is_none() {
                            let info = RosCameraInfo::decode(&message.data).map_err(|e| {
                                bag_error(path, topic, 0, format!("cannot decode {CAMERA_INFO_TYPE}: {e}"))
                            })?;
                            *slot = Some(info);
                        }
                    }
                }
                let infos_done = !infos_wanted || (probe.left_info.is_some() && probe.right_info.is_some());
                if infos_done && probe.left_stamps_s.len() >= INTERVAL_PROBE_FRAMES {
                    break 'files;
                }
            }
            probe.warnings.extend(scanner.warnings().iter().cloned());
        }
        Ok(probe)
    }

    fn default_tolerance_s(&self) -> f64 {
        let mut intervals: Vec<f64> =
            self.left_stamps_s.windows(2).map(|w| (w[1] - w[0]).abs()).filter(|d| *d > 0.0).collect();
        if intervals.is_empty() {
            return FALLBACK_TOLERANCE_S;
        }
        intervals.sort_by(f64::total_cmp);
        intervals.get(intervals.len() / 2).map_or(FALLBACK_TOLERANCE_S, |m| m / 2.0)
    }

    fn rig(&self, path: &Path, topics: &StereoTopics) -> Result<StereoRig> {
        let (Some(li_topic), Some(ri_topic)) = (&topics.left_camera_info, &topics.right_camera_info) else {
            return Err(bag_error(
                path,
                &topics.left,
                0,
                format!(
                    "no camera_info topic found beside {} and {}: set left/right camera info topics or pass a rig override",
                    topics.left, topics.right
                ),
            ));
        };
        let (Some(l), Some(r)) = (&self.left_info, &self.right_info) else {
            let missing = if self.left_info.is_none() { li_topic } else { ri_topic };
            return Err(bag_error(path, missing, 0, "camera info topic has no messages: pass a rig override"));
        };
        if (l.width, l.height) != (r.width, r.height) {
            return Err(bag_error(
                path,
                ri_topic,
                0,
                format!("right camera info is {}x{}, left is {}x{}", r.width, r.height, l.width, l.height),
            ));
        }
        if r.p[0] == 0.0 || l.p[0] == 0.0 {
            return Err(bag_error(
                path,
                if l.p[0] == 0.0 { li_topic } else { ri_topic },
                0,
                "projection matrix P is zero (camera not rectified?): pass a rig override",
            ));
        }
        let baseline_m = -r.p[3] / r.p[0];
        StereoRig::new(l.p[0], l.p[5], l.p[2], l.p[6], baseline_m, l.width, l.height).map_err(|e| {
            bag_error(path, ri_topic, 0, format!("{e}: the right P must carry Tx = -fx * baseline in P[3]"))
        })
    }
}
