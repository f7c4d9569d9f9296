//! ROS 2 bags in MCAP storage: read stereo recordings ([`BagStereoSource`], [`bag_info`]) and
//! write ROS 2 messages ([`BagWriter`], [`record_source`]).
//!
//! Messages are CDR (XCDR1) encoded with hand-written, bounds-checked decoders over borrowed
//! bytes ([`cdr`], [`messages`]); files are memory-mapped and scanned lazily ([`scan`]), so
//! memory stays bounded by one chunk plus a few frames however long the bag. A file cut short
//! by a killed recorder yields what it holds up to the cut, plus a warning.

pub mod cdr;
pub mod encode;
pub mod encoding;
pub mod files;
pub mod foxglove;
pub mod image_msg;
pub mod info;
pub mod messages;
pub mod record;
pub mod scan;
pub mod schemas;
pub mod source;
pub mod topics;
pub mod writer;

pub use encode::OccupancyGridData;
pub use files::bag_files;
pub use info::{BagInfo, StereoPairInfo, TopicInfo, bag_info};
pub use record::{RecordSummary, record_source};
pub use source::{BagOptions, BagStereoSource};
pub use topics::{StereoTopics, choose_stereo_topics};
pub use writer::{BagCompression, BagWriter, BagWriterOptions};
