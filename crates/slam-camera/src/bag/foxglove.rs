//! Foxglove image schemas: `foxglove.RawImage` / `foxglove.CompressedImage` (protobuf) and
//! `foxglove_msgs/msg/RawImage` / `foxglove_msgs/msg/CompressedImage` (ROS 2 CDR).
//!
//! Protobuf field numbers (foxglove schemas): RawImage `timestamp = 1`, `width = 2`,
//! `height = 3`, `encoding = 4`, `step = 5`, `data = 6`, `frame_id = 7`; CompressedImage
//! `timestamp = 1`, `data = 2`, `format = 3`, `frame_id = 4`; `google.protobuf.Timestamp`
//! `seconds = 1`, `nanos = 2`. Integers are accepted as varint or fixed32 whatever the schema says.

use super::cdr::CdrReader;
use super::encoding::{decode_compressed_image, decode_raw_image};
use super::messages::RosTime;
use crate::frame::FrameImage;

/// Protobuf raw image schema name.
pub const PROTOBUF_RAW_IMAGE: &str = "foxglove.RawImage";
/// Protobuf compressed image schema name.
pub const PROTOBUF_COMPRESSED_IMAGE: &str = "foxglove.CompressedImage";
/// ROS 2 raw image schema name.
pub const ROS2_RAW_IMAGE: &str = "foxglove_msgs/msg/RawImage";
/// ROS 2 compressed image schema name.
pub const ROS2_COMPRESSED_IMAGE: &str = "foxglove_msgs/msg/CompressedImage";

/// One protobuf field value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Value<'a> {
    Int(u64),
    Bytes(&'a [u8]),
}

/// Iterates the top-level fields of a protobuf message; stops with an error on malformed input.
struct Fields<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> Fields<'a> {
    fn varint(&mut self) -> Result<u64, String> {
        let mut value = 0u64;
        for shift in (0..64).step_by(7) {
            let byte = *self.buf.get(self.pos).ok_or("protobuf varint runs past the end")?;
            self.pos += 1;
            value |= u64::from(byte & 0x7f) << shift;
            if byte & 0x80 == 0 {
                return Ok(value);
            }
        }
        Err("protobuf varint longer than 10 bytes".into())
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8], String> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.buf.len()).ok_or("protobuf field runs past the end")?;
        let out = self.buf.get(self.pos..end).ok_or("protobuf field out of range")?;
        self.pos = end;
        Ok(out)
    }

    fn next_field(&mut self) -> Option<Result<(u64, Value<'a>), String>> {
        if self.pos >= self.buf.len() {
            return None;
        }
        Some((|| {
            let key = self.varint()?;
            let value = match key & 7 {
                0 => Value::Int(self.varint()?),
                1 => Value::Int(u64::from_le_bytes(self.take(8)?.try_into().map_err(|_| "fixed64")?)),
                2 => {
                    let n = usize::try_from(self.varint()?).map_err(|_| "protobuf length overflows")?;
                    Value::Bytes(self.take(n)?)
                }
                5 => Value::Int(u64::from(u32::from_le_bytes(self.take(4)?.try_into().map_err(|_| "fixed32")?))),
                w => return Err(format!("unsupported protobuf wire type {w}")),
            };
            Ok((key >> 3, value))
        })())
    }
}

fn fields(buf: &[u8]) -> impl Iterator<Item = Result<(u64, Value<'_>), String>> {
    let mut f = Fields { buf, pos: 0 };
    std::iter::from_fn(move || f.next_field())
}

fn timestamp(buf: &[u8]) -> Result<RosTime, String> {
    let mut t = RosTime::default();
    for field in fields(buf) {
        match field? {
            (1, Value::Int(s)) => t.sec = s as i64 as i32,
            (2, Value::Int(n)) => t.nanosec = n as u32,
            _ => {}
        }
    }
    Ok(t)
}

fn text<'a>(b: &'a [u8], what: &str) -> Result<&'a str, String> {
    std::str::from_utf8(b).map_err(|_| format!("{what} is not UTF-8"))
}

/// Decodes a protobuf `foxglove.RawImage`.
pub fn decode_protobuf_raw_image(buf: &[u8]) -> Result<(RosTime, FrameImage), String> {
    let (mut stamp, mut width, mut height, mut step) = (RosTime::default(), 0u64, 0u64, 0u64);
    let (mut encoding, mut data): (&str, &[u8]) = ("", &[]);
    for field in fields(buf) {
        match field? {
            (1, Value::Bytes(b)) => stamp = timestamp(b)?,
            (2, Value::Int(v)) => width = v,
            (3, Value::Int(v)) => height = v,
            (4, Value::Bytes(b)) => encoding = text(b, "RawImage.encoding")?,
            (5, Value::Int(v)) => step = v,
            (6, Value::Bytes(b)) => data = b,
            _ => {}
        }
    }
    let to_u32 = |v: u64, what: &str| u32::try_from(v).map_err(|_| format!("RawImage.{what} {v} is too large"));
    let img = decode_raw_image(
        encoding,
        to_u32(width, "width")?,
        to_u32(height, "height")?,
        to_u32(step, "step")?,
        false,
        data,
    )?;
    Ok((stamp, img))
}

/// Decodes a protobuf `foxglove.CompressedImage`.
pub fn decode_protobuf_compressed_image(buf: &[u8]) -> Result<(RosTime, FrameImage), String> {
    let (mut stamp, mut format, mut data): (RosTime, &str, &[u8]) = (RosTime::default(), "", &[]);
    for field in fields(buf) {
        match field? {
            (1, Value::Bytes(b)) => stamp = timestamp(b)?,
            (2, Value::Bytes(b)) => data = b,
            (3, Value::Bytes(b)) => format = text(b, "CompressedImage.format")?,
            _ => {}
        }
    }
    Ok((stamp, decode_compressed_image(format, data)?))
}

/// The stamp of a protobuf Foxglove image (the `timestamp` field).
pub fn protobuf_stamp(buf: &[u8]) -> Result<RosTime, String> {
    for field in fields(buf) {
        if let (1, Value::Bytes(b)) = field? {
            return timestamp(b);
        }
    }
    Ok(RosTime::default())
}

/// The stamp of a ROS 2 Foxglove image (leading `builtin_interfaces/Time timestamp`).
pub fn cdr_stamp(buf: &[u8]) -> Result<RosTime, String> {
    let mut r = CdrReader::new(buf).map_err(|e| e.to_string())?;
    RosTime::read(&mut r).map_err(|e| e.to_string())
}

/// Decodes a ROS 2 CDR `foxglove_msgs/msg/RawImage`.
pub fn decode_cdr_raw_image(buf: &[u8]) -> Result<(RosTime, FrameImage), String> {
    let mut r = CdrReader::new(buf).map_err(|e| e.to_string())?;
    let e = |e: super::cdr::CdrError| e.to_string();
    let stamp = RosTime::read(&mut r).map_err(e)?;
    let _frame_id = r.string("RawImage.frame_id").map_err(e)?;
    let width = r.u32("RawImage.width").map_err(e)?;
    let height = r.u32("RawImage.height").map_err(e)?;
    let encoding = r.string("RawImage.encoding").map_err(e)?;
    let step = r.u32("RawImage.step").map_err(e)?;
    let data = r.byte_sequence("RawImage.data").map_err(e)?;
    Ok((stamp, decode_raw_image(encoding, width, height, step, false, data)?))
}

/// Decodes a ROS 2 CDR `foxglove_msgs/msg/CompressedImage`.
pub fn decode_cdr_compressed_image(buf: &[u8]) -> Result<(RosTime, FrameImage), String> {
    let mut r = CdrReader::new(buf).map_err(|e| e.to_string())?;
    let e = |e: super::cdr::CdrError| e.to_string();
    let stamp = RosTime::read(&mut r).map_err(e)?;
    let _frame_id = r.string("CompressedImage.frame_id").map_err(e)?;
    let data = r.byte_sequence("CompressedImage.data").map_err(e)?;
    let format = r.string("CompressedImage.format").map_err(e)?;
    Ok((stamp, decode_compressed_image(format, data)?))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn varint(mut v: u64, out: &mut Vec<u8>) {
        loop {
            let b = (v & 0x7f) as u8;
            v >>= 7;
            if v == 0 {
                out.push(b);
                return;
            }
            out.push(b | 0x80);
        }
    }

    fn bytes_field(n: u64, b: &[u8], out: &mut Vec<u8>) {
        varint(n << 3 | 2, out);
        varint(b.len() as u64, out);
        out.extend_from_slice(b);
    }

    #[test]
    fn protobuf_raw_image_with_fixed32_and_varint_sizes() {
        let mut ts = Vec::new();
        varint(1 << 3, &mut ts);
        varint(12, &mut ts);
        varint(2 << 3, &mut ts);
        varint(500, &mut ts);
        let pixels = [10u8, 20, 30, 0, 40, 50, 60, 0];
        let mut msg = Vec::new();
        bytes_field(1, &ts, &mut msg);
        bytes_field(7, b"cam", &mut msg);
        msg.push(2 << 3 | 5); // width, fixed32
        msg.extend_from_slice(&3u32.to_le_bytes());
        varint(3 << 3, &mut msg); // height, varint
        varint(2, &mut msg);
        bytes_field(4, b"mono8", &mut msg);
        msg.push(5 << 3 | 5);
        msg.extend_from_slice(&4u32.to_le_bytes());
        bytes_field(6, &pixels, &mut msg);
        let (stamp, img) = decode_protobuf_raw_image(&msg).unwrap();
        assert_eq!(stamp, RosTime { sec: 12, nanosec: 500 });
        let FrameImage::Gray(g) = img else { panic!("mono8 gives grey") };
        assert_eq!((g.width(), g.height(), g.into_raw()), (3, 2, vec![10, 20, 30, 40, 50, 60]));
        assert_eq!(protobuf_stamp(&msg).unwrap(), stamp);
        for cut in 0..msg.len() {
            let _ = decode_protobuf_raw_image(&msg[..cut]);
        }
    }
}
