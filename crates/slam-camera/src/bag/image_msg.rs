//! Image messages of any supported schema to a timestamp and a [`FrameImage`].

use super::encoding::{decode_compressed_image, decode_raw_image};
use super::foxglove;
use super::messages::{COMPRESSED_IMAGE_TYPE, IMAGE_TYPE, RosCompressedImage, RosHeader, RosImage, RosTime};
use crate::frame::FrameImage;

/// Image schemas understood: ROS 2 `sensor_msgs` and Foxglove (protobuf and ROS 2).
pub const IMAGE_SCHEMAS: [&str; 6] = [
    IMAGE_TYPE,
    COMPRESSED_IMAGE_TYPE,
    foxglove::PROTOBUF_RAW_IMAGE,
    foxglove::PROTOBUF_COMPRESSED_IMAGE,
    foxglove::ROS2_RAW_IMAGE,
    foxglove::ROS2_COMPRESSED_IMAGE,
];

/// Whether a schema name is an image message this module decodes.
pub fn is_image_schema(schema_name: &str) -> bool {
    IMAGE_SCHEMAS.contains(&schema_name)
}

fn unsupported(schema_name: &str) -> String {
    format!("unsupported image message type '{schema_name}' (supported: {})", IMAGE_SCHEMAS.join(", "))
}

/// The acquisition stamp of an image message (reads only its first fields).
pub fn image_stamp(schema_name: &str, data: &[u8]) -> Result<RosTime, String> {
    match schema_name {
        IMAGE_TYPE | COMPRESSED_IMAGE_TYPE => {
            RosHeader::decode_prefix(data).map(|h| h.stamp).map_err(|e| format!("{schema_name} header: {e}"))
        }
        foxglove::PROTOBUF_RAW_IMAGE | foxglove::PROTOBUF_COMPRESSED_IMAGE => foxglove::protobuf_stamp(data),
        foxglove::ROS2_RAW_IMAGE | foxglove::ROS2_COMPRESSED_IMAGE => foxglove::cdr_stamp(data),
        other => Err(unsupported(other)),
    }
}

/// Decodes an image message into its stamp and 8-bit image.
pub fn decode_image_message(schema_name: &str, data: &[u8]) -> Result<(RosTime, FrameImage), String> {
    match schema_name {
        IMAGE_TYPE => {
            let m = RosImage::decode(data).map_err(|e| e.to_string())?;
            let img = decode_raw_image(m.encoding, m.width, m.height, m.step, m.is_bigendian, m.data)?;
            Ok((m.header.stamp, img))
        }
        COMPRESSED_IMAGE_TYPE => {
            let m = RosCompressedImage::decode(data).map_err(|e| e.to_string())?;
            Ok((m.header.stamp, decode_compressed_image(m.format, m.data)?))
        }
        foxglove::PROTOBUF_RAW_IMAGE => foxglove::decode_protobuf_raw_image(data),
        foxglove::PROTOBUF_COMPRESSED_IMAGE => foxglove::decode_protobuf_compressed_image(data),
        foxglove::ROS2_RAW_IMAGE => foxglove::decode_cdr_raw_image(data),
        foxglove::ROS2_COMPRESSED_IMAGE => foxglove::decode_cdr_compressed_image(data),
        other => Err(unsupported(other)),
    }
}
