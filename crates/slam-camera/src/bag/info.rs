//! [`bag_info`]: what a bag holds, per topic, from a full header-only scan (message bytes are
//! not copied; the counts are what the file really holds, not what its summary claims).

use std::collections::{BTreeMap, HashSet};
use std::path::{Path, PathBuf};

use serde::Serialize;

use super::files::bag_files;
use super::scan::{McapScanner, ScanFilter};
use super::topics::{StereoTopics, TopicType, choose_stereo_topics};
use crate::error::Result;

/// One topic of a bag.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TopicInfo {
    /// Topic name.
    pub name: String,
    /// Message type (the schema name, e.g. `sensor_msgs/msg/Image`).
    pub message_type: String,
    /// Serialisation (`cdr`).
    pub message_encoding: String,
    /// Schema language (`ros2msg`).
    pub schema_encoding: String,
    /// Messages on the topic.
    pub message_count: u64,
    /// Mean message rate from log times, Hz: (count - 1) / (last - first); `None` below two messages.
    pub rate_hz: Option<f64>,
}

/// The stereo pair a [`BagStereoSource`](super::BagStereoSource) would read, or why none.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StereoPairInfo {
    /// The topics, when a pair was found.
    pub topics: Option<StereoTopics>,
    /// Why no pair was picked.
    pub reason: Option<String>,
}

/// Summary of a bag (serialisable as JSON for the CLI).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BagInfo {
    /// The bag path as given.
    pub path: PathBuf,
    /// Its `.mcap` files.
    pub files: Vec<PathBuf>,
    /// Messages in all topics.
    pub message_count: u64,
    /// First log time, seconds (`None` for an empty bag).
    pub start_time_s: Option<f64>,
    /// Last log time, seconds.
    pub end_time_s: Option<f64>,
    /// Topics sorted by name, including declared topics without messages.
    pub topics: Vec<TopicInfo>,
    /// The stereo pair that would be read.
    pub stereo_pair: StereoPairInfo,
    /// Non-fatal problems (files cut short).
    pub warnings: Vec<String>,
}

#[derive(Default)]
struct Tally {
    message_type: String,
    message_encoding: String,
    schema_encoding: String,
    count: u64,
    first_ns: Option<u64>,
    last_ns: Option<u64>,
}

/// Scans every file of the bag at `path` (file, rosbag2 folder or `metadata.yaml`).
pub fn bag_info(path: &Path) -> Result<BagInfo> {
    let files = bag_files(path)?;
    let mut tallies: BTreeMap<String, Tally> = BTreeMap::new();
    let mut warnings = Vec::new();
    let (mut start, mut end): (Option<u64>, Option<u64>) = (None, None);
    for file in &files {
        let mut scanner = McapScanner::open(file, ScanFilter::HeadersExcept(HashSet::new()))?;
        for item in scanner.by_ref() {
            let m = item?;
            let t = tallies.entry(m.channel.topic.clone()).or_default();
            t.count += 1;
            t.first_ns = Some(t.first_ns.map_or(m.log_time_ns, |f| f.min(m.log_time_ns)));
            t.last_ns = Some(t.last_ns.map_or(m.log_time_ns, |l| l.max(m.log_time_ns)));
            start = Some(start.map_or(m.log_time_ns, |s| s.min(m.log_time_ns)));
            end = Some(end.map_or(m.log_time_ns, |e| e.max(m.log_time_ns)));
        }
        let declared = scanner.summary_channels();
        for channel in scanner.channels().map(|c| c.as_ref()).chain(&declared) {
            let t = tallies.entry(channel.topic.clone()).or_default();
            if t.message_type.is_empty() {
                t.message_type.clone_from(&channel.schema_name);
                t.message_encoding.clone_from(&channel.message_encoding);
                t.schema_encoding.clone_from(&channel.schema_encoding);
            }
        }
        warnings.extend(scanner.warnings().iter().cloned());
    }
    let topics: Vec<TopicInfo> = tallies
        .into_iter()
        .map(|(name, t)| {
            let rate_hz = match (t.first_ns, t.last_ns) {
                (Some(f), Some(l)) if t.count >= 2 && l > f => Some((t.count - 1) as f64 / ((l - f) as f64 * 1e-9)),
                _ => None,
            };
            TopicInfo {
                name,
                message_type: t.message_type,
                message_encoding: t.message_encoding,
                schema_encoding: t.schema_encoding,
                message_count: t.count,
                rate_hz,
            }
        })
        .collect();
    let types: Vec<TopicType> =
        topics.iter().map(|t| TopicType { topic: t.name.clone(), schema_name: t.message_type.clone() }).collect();
    let stereo_pair = match choose_stereo_topics(&types, None, None) {
        Ok(pair) => StereoPairInfo { topics: Some(pair), reason: None },
        Err(reason) => StereoPairInfo { topics: None, reason: Some(reason) },
    };
    Ok(BagInfo {
        path: path.to_path_buf(),
        files,
        message_count: topics.iter().map(|t| t.message_count).sum(),
        start_time_s: start.map(|s| s as f64 * 1e-9),
        end_time_s: end.map(|e| e as f64 * 1e-9),
        topics,
        stereo_pair,
        warnings,
    })
}
