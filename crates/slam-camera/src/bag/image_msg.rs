//! Image messages of any supported schema to a timestamp and a [`FrameImage`].

use super::encoding::{decode_compressed_image, decode_raw_image};
use super::messages::{COMPRESSED_IMAGE_TYPE, IMAGE_TYPE, RosCompressedImage, RosHeader, RosImage, RosTime};
use crate::frame::FrameImage;

/// The acquisition stamp of an image message (reads only its header).
pub fn image_stamp(schema_name: &str, data: &[u8]) -> Result<RosTime, String> {
    match schema_name {
        IMAGE_TYPE | COMPRESSED_IMAGE_TYPE => {
            RosHeader::decode_prefix(data).map(|h| h.stamp).map_err(|e| format!("{schema_name} header: {e}"))
        }
        other => {
            Err(format!("unsupported image message type '{other}' (supported: {IMAGE_TYPE}, {COMPRESSED_IMAGE_TYPE})"))
        }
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
        other => Err(format!("unsupported image message type '{other}'")),
    }
}
