//! Choosing the left/right image topics (and their camera-info topics) of a stereo bag.
//!
//! Two image topics of the same type form a stereo pair when their names differ in exactly
//! one token (tokens are runs of letters, runs of digits, or single other characters) and the
//! two tokens are `left`/`right`, `l`/`r`, `0`/`1` or `1`/`2` (case-insensitive), e.g.
//! `/stereo/left/image_rect` + `/stereo/right/image_rect`, `/cam0/image_raw` + `/cam1/image_raw`.
//! When several pairs qualify and exactly one of them is rectified (`rect` in the name), it is
//! taken; otherwise the choice is ambiguous and the error lists the candidates. The camera info
//! of an image topic is the only `CameraInfo` topic in the nearest enclosing namespace
//! (`/stereo/left/camera_info` for `/stereo/left/image_rect`).

use serde::Serialize;

use super::messages::CAMERA_INFO_TYPE;

/// Whether a schema name is an image message this module can read.
pub fn is_image_type(schema_name: &str) -> bool {
    super::image_msg::is_image_schema(schema_name)
}

/// The topics a stereo source reads.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct StereoTopics {
    /// Left image topic.
    pub left: String,
    /// Right image topic.
    pub right: String,
    /// Left `CameraInfo` topic, when one was found.
    pub left_camera_info: Option<String>,
    /// Right `CameraInfo` topic, when one was found.
    pub right_camera_info: Option<String>,
}

/// A topic and its schema name, as the chooser sees them.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicType {
    /// Topic name.
    pub topic: String,
    /// Schema name (`sensor_msgs/msg/Image`).
    pub schema_name: String,
}

fn tokens(name: &str) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    let mut kind_prev = 0u8;
    for ch in name.chars() {
        let kind = if ch.is_ascii_alphabetic() {
            1
        } else if ch.is_ascii_digit() {
            2
        } else {
            3
        };
        match out.last_mut() {
            Some(last) if kind == kind_prev && kind != 3 => last.push(ch.to_ascii_lowercase()),
            _ => out.push(ch.to_ascii_lowercase().to_string()),
        }
        kind_prev = kind;
    }
    out
}

/// `Some(true)` when `a` is the left one of a stereo pair with `b`, `Some(false)` when `b` is.
pub fn stereo_order(a: &str, b: &str) -> Option<bool> {
    let (ta, tb) = (tokens(a), tokens(b));
    if ta.len() != tb.len() {
        return None;
    }
    let mut diffs = ta.iter().zip(&tb).filter(|(x, y)| x != y);
    let (da, db) = diffs.next()?;
    if diffs.next().is_some() {
        return None;
    }
    const PAIRS: [(&str, &str); 4] = [("left", "right"), ("l", "r"), ("0", "1"), ("1", "2")];
    PAIRS.iter().find_map(|&(l, r)| {
        if da == l && db == r {
            Some(true)
        } else if da == r && db == l {
            Some(false)
        } else {
            None
        }
    })
}

/// The camera-info topic of `image_topic`: the only `CameraInfo` topic in its nearest namespace.
pub fn camera_info_for(image_topic: &str, topics: &[TopicType]) -> Option<String> {
    let infos: Vec<&str> =
        topics.iter().filter(|t| t.schema_name == CAMERA_INFO_TYPE).map(|t| t.topic.as_str()).collect();
    let mut prefix = image_topic;
    while let Some(cut) = prefix.rfind('/') {
        prefix = &prefix[..cut];
        let ns = format!("{prefix}/");
        let under: Vec<&str> = infos.iter().copied().filter(|t| t.starts_with(&ns)).collect();
        match under.len() {
            0 => continue,
            1 => return under.first().map(|s| s.to_string()),
            _ => return None,
        }
    }
    None
}

/// Picks the stereo image topics (explicit ones win) and their camera-info topics; the error
/// text lists the candidates.
pub fn choose_stereo_topics(
    topics: &[TopicType],
    left: Option<&str>,
    right: Option<&str>,
) -> std::result::Result<StereoTopics, String> {
    let images: Vec<&TopicType> = topics.iter().filter(|t| is_image_type(&t.schema_name)).collect();
    let listing = || {
        if images.is_empty() {
            let all: Vec<String> = topics.iter().map(|t| format!("{} ({})", t.topic, t.schema_name)).collect();
            format!("the bag has no image topics; its topics are: {}", all.join(", "))
        } else {
            let names: Vec<String> = images.iter().map(|t| format!("{} ({})", t.topic, t.schema_name)).collect();
            format!("image topics: {}", names.join(", "))
        }
    };
    let exists = |name: &str| images.iter().any(|t| t.topic == name);
    let (l, r) = match (left, right) {
        (Some(l), Some(r)) => (l.to_string(), r.to_string()),
        (Some(given), None) | (None, Some(given)) => {
            let is_left = left.is_some();
            let partners: Vec<&str> = images
                .iter()
                .filter(|t| stereo_order(given, &t.topic) == Some(is_left))
                .map(|t| t.topic.as_str())
                .collect();
            match partners.as_slice() {
                [p] if is_left => (given.to_string(), p.to_string()),
                [p] => (p.to_string(), given.to_string()),
                _ => {
                    return Err(format!(
                        "cannot find the partner of image topic {given}: set both topics; {}",
                        listing()
                    ));
                }
            }
        }
        (None, None) => {
            let mut pairs: Vec<(String, String)> = Vec::new();
            for (i, a) in images.iter().enumerate() {
                for b in images.iter().skip(i + 1) {
                    if a.schema_name != b.schema_name {
                        continue;
                    }
                    match stereo_order(&a.topic, &b.topic) {
                        Some(true) => pairs.push((a.topic.clone(), b.topic.clone())),
                        Some(false) => pairs.push((b.topic.clone(), a.topic.clone())),
                        None => {}
                    }
                }
            }
            if pairs.len() > 1 {
                let rect: Vec<&(String, String)> = pairs.iter().filter(|(l, _)| l.contains("rect")).collect();
                if let [only] = rect.as_slice() {
                    pairs = vec![(*only).clone()];
                }
            }
            match pairs.as_slice() {
                [(l, r)] => (l.clone(), r.clone()),
                [] => {
                    return Err(format!(
                        "no left/right pair of image topics found: set left_topic and right_topic; {}",
                        listing()
                    ));
                }
                many => {
                    let names: Vec<String> = many.iter().map(|(l, r)| format!("{l} + {r}")).collect();
                    return Err(format!(
                        "several stereo pairs of image topics ({}): set left_topic and right_topic",
                        names.join("; ")
                    ));
                }
            }
        }
    };
    for t in [&l, &r] {
        if !exists(t) {
            return Err(format!("image topic {t} is not in the bag; {}", listing()));
        }
    }
    if l == r {
        return Err(format!("left and right topics are both {l}"));
    }
    let (mut li, mut ri) = (camera_info_for(&l, topics), camera_info_for(&r, topics));
    if li.is_some() && li == ri {
        // One camera info shared by both cameras cannot hold the baseline.
        (li, ri) = (None, None);
    }
    Ok(StereoTopics { left_camera_info: li, right_camera_info: ri, left: l, right: r })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bag::messages::IMAGE_TYPE;

    fn t(topic: &str, ty: &str) -> TopicType {
        TopicType { topic: topic.into(), schema_name: ty.into() }
    }

    #[test]
    fn pairs_by_left_right_tokens() {
        assert_eq!(stereo_order("/stereo/left/image_rect", "/stereo/right/image_rect"), Some(true));
        assert_eq!(stereo_order("/cam1/image_raw", "/cam0/image_raw"), Some(false));
        assert_eq!(stereo_order("/image_l", "/image_r"), Some(true));
        assert_eq!(stereo_order("/left/a", "/right/b"), None);
        assert_eq!(stereo_order("/lidar", "/radar"), None);
    }

    #[test]
    fn chooses_pair_and_camera_info_or_lists_candidates() {
        let topics = vec![
            t("/stereo/left/image_rect", IMAGE_TYPE),
            t("/stereo/left/camera_info", CAMERA_INFO_TYPE),
            t("/stereo/right/image_rect", IMAGE_TYPE),
            t("/stereo/right/camera_info", CAMERA_INFO_TYPE),
            t("/imu", "sensor_msgs/msg/Imu"),
        ];
        let s = choose_stereo_topics(&topics, None, None).unwrap();
        assert_eq!(s.left, "/stereo/left/image_rect");
        assert_eq!(s.right_camera_info.as_deref(), Some("/stereo/right/camera_info"));
        let mut more = topics.clone();
        more.push(t("/cam0/image", IMAGE_TYPE));
        more.push(t("/cam1/image", IMAGE_TYPE));
        // Only one pair is rectified: it wins.
        assert_eq!(choose_stereo_topics(&more, None, None).unwrap().left, "/stereo/left/image_rect");
        more.push(t("/cam0/image_rect", IMAGE_TYPE));
        more.push(t("/cam1/image_rect", IMAGE_TYPE));
        let err = choose_stereo_topics(&more, None, None).unwrap_err();
        assert!(err.contains("several") && err.contains("/cam0/image_rect"), "{err}");
        let s = choose_stereo_topics(&more, Some("/cam0/image"), None).unwrap();
        assert_eq!((s.right.as_str(), s.left_camera_info), ("/cam1/image", None));
        let err = choose_stereo_topics(&[t("/imu", "sensor_msgs/msg/Imu")], None, None).unwrap_err();
        assert!(err.contains("no image topics") && err.contains("/imu"), "{err}");
    }
}
