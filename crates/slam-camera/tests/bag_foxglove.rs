//! Foxglove protobuf image bags (`foxglove.RawImage`, `foxglove.CompressedImage`) read as stereo.

#![allow(clippy::unwrap_used)]

use std::collections::BTreeMap;

use image::{GrayImage, Luma};
use slam_camera::bag::{BagOptions, BagStereoSource};
use slam_camera::{FrameImage, StereoRig};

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

fn len_field(n: u64, b: &[u8], out: &mut Vec<u8>) {
    varint(n << 3 | 2, out);
    varint(b.len() as u64, out);
    out.extend_from_slice(b);
}

fn fixed32(n: u64, v: u32, out: &mut Vec<u8>) {
    varint(n << 3 | 5, out);
    out.extend_from_slice(&v.to_le_bytes());
}

fn timestamp(t_ns: u64) -> Vec<u8> {
    let mut ts = Vec::new();
    varint(1 << 3, &mut ts);
    varint(t_ns / 1_000_000_000, &mut ts);
    varint(2 << 3, &mut ts);
    varint(t_ns % 1_000_000_000, &mut ts);
    ts
}

/// `foxglove.RawImage` as the protobuf wire format lays it out (fields 1-7).
fn raw_image(t_ns: u64, img: &GrayImage) -> Vec<u8> {
    let mut m = Vec::new();
    len_field(1, &timestamp(t_ns), &mut m);
    fixed32(2, img.width(), &mut m);
    fixed32(3, img.height(), &mut m);
    len_field(4, b"mono8", &mut m);
    fixed32(5, img.width(), &mut m);
    len_field(6, img.as_raw(), &mut m);
    len_field(7, b"cam", &mut m);
    m
}

/// `foxglove.CompressedImage` with a PNG payload.
fn compressed_image(t_ns: u64, img: &GrayImage) -> Vec<u8> {
    let mut png = Vec::new();
    image::DynamicImage::ImageLuma8(img.clone())
        .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .unwrap();
    let mut m = Vec::new();
    len_field(1, &timestamp(t_ns), &mut m);
    len_field(2, &png, &mut m);
    len_field(3, b"png", &mut m);
    len_field(4, b"cam", &mut m);
    m
}

#[test]
fn foxglove_protobuf_raw_and_compressed_images_pair_into_frames() {
    let tmp = tempfile::tempdir().unwrap();
    for (schema, encode) in [
        ("foxglove.RawImage", raw_image as fn(u64, &GrayImage) -> Vec<u8>),
        ("foxglove.CompressedImage", compressed_image),
    ] {
        let path = tmp.path().join(format!("{schema}.mcap"));
        let mut w = mcap::Writer::new(std::io::BufWriter::new(std::fs::File::create(&path).unwrap())).unwrap();
        let schema_id = w.add_schema(schema, "protobuf", b"").unwrap();
        let left = w.add_channel(schema_id, "/cam_left/image", "protobuf", &BTreeMap::new()).unwrap();
        let right = w.add_channel(schema_id, "/cam_right/image", "protobuf", &BTreeMap::new()).unwrap();
        let mut expected = Vec::new();
        for i in 0..3u64 {
            let t = 2_000_000_000 + i * 33_000_000;
            let l = GrayImage::from_fn(6, 4, |x, y| Luma([(x * 10 + y + i as u32) as u8]));
            let r = GrayImage::from_fn(6, 4, |x, y| Luma([(x * 10 + y + 100 + i as u32) as u8]));
            for (ch, img) in [(left, &l), (right, &r)] {
                let header =
                    mcap::records::MessageHeader { channel_id: ch, sequence: i as u32, log_time: t, publish_time: t };
                w.write_to_known_channel(&header, &encode(t, img)).unwrap();
            }
            expected.push((t, l, r));
        }
        w.finish().unwrap();
        drop(w);
        let rig = StereoRig::new(10.0, 10.0, 3.0, 2.0, 0.1, 6, 4).unwrap();
        let options = BagOptions { rig_override: Some(rig), ..BagOptions::default() };
        let source = BagStereoSource::open_with(&path, &options).unwrap();
        assert_eq!(source.topics().left, "/cam_left/image");
        let frames: Vec<_> = source.collect::<Result<_, _>>().unwrap();
        assert_eq!(frames.len(), 3, "{schema}");
        for (f, (t, l, r)) in frames.iter().zip(expected) {
            assert_eq!((f.left.clone(), f.right.clone()), (FrameImage::Gray(l), FrameImage::Gray(r)), "{schema}");
            assert!((f.timestamp_s - t as f64 * 1e-9).abs() < 1e-9);
        }
    }
}
