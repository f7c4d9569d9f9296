//! Decoders of the ROS 2 messages a stereo bag carries: `std_msgs/msg/Header`,
//! `sensor_msgs/msg/Image`, `sensor_msgs/msg/CompressedImage` and `sensor_msgs/msg/CameraInfo`,
//! hand-written over borrowed CDR buffers (image data is not copied).

use super::cdr::{CdrReader, CdrResult};

/// ROS schema name of raw images.
pub const IMAGE_TYPE: &str = "sensor_msgs/msg/Image";
/// ROS schema name of compressed images.
pub const COMPRESSED_IMAGE_TYPE: &str = "sensor_msgs/msg/CompressedImage";
/// ROS schema name of camera calibrations.
pub const CAMERA_INFO_TYPE: &str = "sensor_msgs/msg/CameraInfo";

/// `builtin_interfaces/msg/Time`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RosTime {
    /// Whole seconds.
    pub sec: i32,
    /// Nanoseconds within the second.
    pub nanosec: u32,
}

impl RosTime {
    /// Seconds as a float.
    pub fn as_secs_f64(&self) -> f64 {
        f64::from(self.sec) + f64::from(self.nanosec) * 1e-9
    }

    /// Nearest representable time of `seconds` (rounded to the nanosecond; negative times keep
    /// `nanosec` in `0..1e9`, as ROS does).
    pub fn from_secs_f64(seconds: f64) -> Self {
        let total_ns = (seconds * 1e9).round();
        let total_ns = if total_ns.is_finite() { total_ns as i64 } else { 0 };
        let sec = total_ns.div_euclid(1_000_000_000);
        let nanosec = total_ns.rem_euclid(1_000_000_000) as u32;
        Self { sec: sec.clamp(i64::from(i32::MIN), i64::from(i32::MAX)) as i32, nanosec }
    }

    /// Nanoseconds since the epoch (saturating at 0 for times before it), as MCAP log times are.
    pub fn as_nanos_u64(&self) -> u64 {
        let ns = i64::from(self.sec) * 1_000_000_000 + i64::from(self.nanosec);
        ns.max(0) as u64
    }

    pub(crate) fn read(r: &mut CdrReader<'_>) -> CdrResult<Self> {
        Ok(Self { sec: r.i32("stamp.sec")?, nanosec: r.u32("stamp.nanosec")? })
    }
}

/// `std_msgs/msg/Header`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RosHeader<'a> {
    /// Acquisition time.
    pub stamp: RosTime,
    /// Coordinate frame.
    pub frame_id: &'a str,
}

impl<'a> RosHeader<'a> {
    /// Reads a header at the reader's position.
    pub fn read(r: &mut CdrReader<'a>) -> CdrResult<Self> {
        let stamp = RosTime::read(r)?;
        let frame_id = r.string("header.frame_id")?;
        Ok(Self { stamp, frame_id })
    }

    /// Decodes the header that starts every stamped message (cheap: reads only the first fields).
    pub fn decode_prefix(message: &'a [u8]) -> CdrResult<Self> {
        Self::read(&mut CdrReader::new(message)?)
    }
}

/// `sensor_msgs/msg/Image`, pixel data borrowed.
#[derive(Debug, Clone, PartialEq)]
pub struct RosImage<'a> {
    /// Header.
    pub header: RosHeader<'a>,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// Pixel encoding (`mono8`, `rgb8`, `bayer_rggb8`, ...).
    pub encoding: &'a str,
    /// Whether multi-byte pixels are big endian.
    pub is_bigendian: bool,
    /// Row stride, bytes.
    pub step: u32,
    /// Pixel bytes (`step * height`).
    pub data: &'a [u8],
}

impl<'a> RosImage<'a> {
    /// Decodes a CDR message.
    pub fn decode(message: &'a [u8]) -> CdrResult<Self> {
        let mut r = CdrReader::new(message)?;
        Ok(Self {
            header: RosHeader::read(&mut r)?,
            height: r.u32("Image.height")?,
            width: r.u32("Image.width")?,
            encoding: r.string("Image.encoding")?,
            is_bigendian: r.bool("Image.is_bigendian")?,
            step: r.u32("Image.step")?,
            data: r.byte_sequence("Image.data")?,
        })
    }
}

/// `sensor_msgs/msg/CompressedImage`, data borrowed.
#[derive(Debug, Clone, PartialEq)]
pub struct RosCompressedImage<'a> {
    /// Header.
    pub header: RosHeader<'a>,
    /// `jpeg`, `png` (possibly with a prefix such as `mono8; jpeg compressed mono8`).
    pub format: &'a str,
    /// The compressed file bytes.
    pub data: &'a [u8],
}

impl<'a> RosCompressedImage<'a> {
    /// Decodes a CDR message.
    pub fn decode(message: &'a [u8]) -> CdrResult<Self> {
        let mut r = CdrReader::new(message)?;
        Ok(Self {
            header: RosHeader::read(&mut r)?,
            format: r.string("CompressedImage.format")?,
            data: r.byte_sequence("CompressedImage.data")?,
        })
    }
}

/// `sensor_msgs/msg/RegionOfInterest`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RosRegionOfInterest {
    /// Left edge, pixels.
    pub x_offset: u32,
    /// Top edge, pixels.
    pub y_offset: u32,
    /// Height, pixels (0 = full image).
    pub height: u32,
    /// Width, pixels (0 = full image).
    pub width: u32,
    /// Whether the region should be rectified.
    pub do_rectify: bool,
}

/// `sensor_msgs/msg/CameraInfo` (owned: it is small).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RosCameraInfo {
    /// Acquisition time.
    pub stamp: RosTime,
    /// Coordinate frame.
    pub frame_id: String,
    /// Image rows.
    pub height: u32,
    /// Image columns.
    pub width: u32,
    /// Distortion model name (`plumb_bob`, ...).
    pub distortion_model: String,
    /// Distortion coefficients.
    pub d: Vec<f64>,
    /// Intrinsic matrix (3x3, row-major).
    pub k: [f64; 9],
    /// Rectification rotation (3x3, row-major).
    pub r: [f64; 9],
    /// Projection matrix of the rectified camera (3x4, row-major); `p[3] = -fx * baseline` on a right camera.
    pub p: [f64; 12],
    /// Horizontal binning.
    pub binning_x: u32,
    /// Vertical binning.
    pub binning_y: u32,
    /// Region of interest.
    pub roi: RosRegionOfInterest,
}

impl RosCameraInfo {
    /// Decodes a CDR message.
    pub fn decode(message: &[u8]) -> CdrResult<Self> {
        let mut r = CdrReader::new(message)?;
        let header = RosHeader::read(&mut r)?;
        Ok(Self {
            stamp: header.stamp,
            frame_id: header.frame_id.to_string(),
            height: r.u32("CameraInfo.height")?,
            width: r.u32("CameraInfo.width")?,
            distortion_model: r.string("CameraInfo.distortion_model")?.to_string(),
            d: r.f64_sequence("CameraInfo.d")?,
            k: r.f64_array("CameraInfo.k")?,
            r: r.f64_array("CameraInfo.r")?,
            p: r.f64_array("CameraInfo.p")?,
            binning_x: r.u32("CameraInfo.binning_x")?,
            binning_y: r.u32("CameraInfo.binning_y")?,
            roi: RosRegionOfInterest {
                x_offset: r.u32("CameraInfo.roi.x_offset")?,
                y_offset: r.u32("CameraInfo.roi.y_offset")?,
                height: r.u32("CameraInfo.roi.height")?,
                width: r.u32("CameraInfo.roi.width")?,
                do_rectify: r.bool("CameraInfo.roi.do_rectify")?,
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A big-endian `sensor_msgs/msg/Image`, laid out by hand (offsets relative to the payload).
    #[test]
    fn big_endian_image_decodes() {
        let mut m = vec![0u8, 0, 0, 0]; // CDR_BE
        m.extend_from_slice(&7i32.to_be_bytes()); // 0: sec
        m.extend_from_slice(&9u32.to_be_bytes()); // 4: nanosec
        m.extend_from_slice(&2u32.to_be_bytes()); // 8: frame_id length
        m.extend_from_slice(b"f\0"); // 12
        m.extend_from_slice(&[0, 0]); // 14: pad to 16
        m.extend_from_slice(&1u32.to_be_bytes()); // 16: height
        m.extend_from_slice(&2u32.to_be_bytes()); // 20: width
        m.extend_from_slice(&6u32.to_be_bytes()); // 24: encoding length
        m.extend_from_slice(b"mono8\0"); // 28..34
        m.push(1); // 34: is_bigendian
        m.push(0); // 35: pad to 36
        m.extend_from_slice(&2u32.to_be_bytes()); // 36: step
        m.extend_from_slice(&2u32.to_be_bytes()); // 40: data length
        m.extend_from_slice(&[5, 6]);
        let img = RosImage::decode(&m).unwrap();
        assert_eq!(img.header, RosHeader { stamp: RosTime { sec: 7, nanosec: 9 }, frame_id: "f" });
        assert_eq!((img.height, img.width, img.encoding, img.is_bigendian, img.step), (1, 2, "mono8", true, 2));
        assert_eq!(img.data, &[5, 6]);
        for cut in 0..m.len() {
            assert!(RosImage::decode(&m[..cut]).is_err(), "cut at {cut}");
        }
    }

    #[test]
    fn time_round_trips_through_seconds() {
        let t = RosTime::from_secs_f64(1.25);
        assert_eq!(t, RosTime { sec: 1, nanosec: 250_000_000 });
        assert_eq!(RosTime::from_secs_f64(-0.5), RosTime { sec: -1, nanosec: 500_000_000 });
        assert!((t.as_secs_f64() - 1.25).abs() < 1e-12);
        assert_eq!(t.as_nanos_u64(), 1_250_000_000);
    }
}
