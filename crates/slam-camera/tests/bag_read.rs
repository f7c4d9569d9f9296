//! Reading real bags: the rosbag2-written files are listed as they are, and the KITTI bag
//! written by an independent writer decodes to the KITTI frames and calibration.

#![allow(clippy::unwrap_used)]

use slam_camera::bag::{BagStereoSource, bag_info};
use slam_camera::{StereoRig, StereoSource, open_kitti, require_data};

/// Expected (topic, type, count) of each rosbag2 file. Counted independently with the Python
/// `mcap` reader (`make_reader(f).iter_messages()`), and equal to the summary statistics
/// (`channel_message_counts`) the recorder wrote; topics declared without messages count 0.
/// (topic, message type, message count) rows of one file.
type Topics = &'static [(&'static str, &'static str, u64)];

const ROSBAG2_FILES: [(&str, Topics); 3] = [
    (
        "mcap/ros2_cdr_test.mcap",
        &[("/array_topic", "test_msgs/msg/Arrays", 4), ("/test_topic", "test_msgs/msg/BasicTypes", 3)],
    ),
    (
        "mcap/ros2_talker.mcap",
        &[
            ("/parameter_events", "rcl_interfaces/msg/ParameterEvent", 0),
            ("/rosout", "rcl_interfaces/msg/Log", 10),
            ("/topic", "std_msgs/msg/String", 10),
        ],
    ),
    (
        "mcap/ros2_topics_and_services.mcap",
        &[
            ("/add_two_ints/_service_event", "example_interfaces/srv/AddTwoInts_Event", 6),
            ("/add_two_ints2/_service_event", "example_interfaces/srv/AddTwoInts_Event", 0),
            ("/events/write_split", "rosbag2_interfaces/msg/WriteSplitEvent", 0),
            ("/parameter_events", "rcl_interfaces/msg/ParameterEvent", 7),
            ("/rosout", "rcl_interfaces/msg/Log", 0),
        ],
    ),
];

#[test]
fn rosbag2_files_are_listed_with_their_topics_types_and_counts() {
    for (file, expected) in ROSBAG2_FILES {
        let path = require_data!(file);
        let info = bag_info(&path).unwrap();
        let got: Vec<(&str, &str, u64)> =
            info.topics.iter().map(|t| (t.name.as_str(), t.message_type.as_str(), t.message_count)).collect();
        assert_eq!(got, expected, "{file}");
        assert!(info.warnings.is_empty(), "{file}: {:?}", info.warnings);
        assert!(info.topics.iter().all(|t| t.message_encoding == "cdr" && t.schema_encoding == "ros2msg"));
        assert!(info.stereo_pair.topics.is_none() && info.stereo_pair.reason.is_some());
        let json = serde_json::to_string(&info).unwrap();
        assert!(json.contains("\"message_count\""));
    }
}

#[test]
fn kitti_bag_decodes_to_the_kitti_frames_and_rig() {
    let bag = require_data!("mcap/kitti_straight_5_stereo.mcap");
    let kitti_dir = require_data!("kitti/straight_51");
    let info = bag_info(&bag).unwrap();
    assert_eq!(info.message_count, 20);
    let rate = info.topics.iter().find(|t| t.name == "/stereo/left/image_rect").and_then(|t| t.rate_hz).unwrap();
    assert!((rate - 10.0).abs() < 1e-6, "{rate}");
    let pair = info.stereo_pair.topics.clone().unwrap();
    assert_eq!(pair.right_camera_info.as_deref(), Some("/stereo/right/camera_info"));

    let mut source = BagStereoSource::open(&bag).unwrap();
    let kitti = open_kitti(&kitti_dir).unwrap();
    let k = *kitti.rig();
    let rig: StereoRig = *source.rig();
    for (a, b) in [(rig.fx, k.fx), (rig.fy, k.fy), (rig.cx, k.cx), (rig.cy, k.cy), (rig.baseline_m, k.baseline_m)] {
        assert!((a - b).abs() < 1e-6, "bag rig {rig:?} vs calib.txt {k:?}");
    }
    assert_eq!((rig.width, rig.height), (k.width, k.height));
    assert_eq!(source.frame_count(), Some(5));
    let frames: Vec<_> = source.by_ref().collect::<Result<_, _>>().unwrap();
    assert_eq!(frames.len(), 5);
    for (i, (f, g)) in frames.iter().zip(kitti).enumerate() {
        let g = g.unwrap();
        assert_eq!(f.index, i);
        assert!(f.left == g.left && f.right == g.right, "frame {i} differs from the KITTI images");
        assert!((f.timestamp_s - (1.0 + 0.1 * i as f64)).abs() < 1e-9, "10 Hz stamps from 1 s: {}", f.timestamp_s);
    }
    assert!(source.warnings().is_empty(), "{:?}", source.warnings());
}
