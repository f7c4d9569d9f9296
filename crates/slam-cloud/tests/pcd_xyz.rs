//! PCD and XYZ: exact round trips, hand-written files of other writers' layouts, bad files.

mod common;

use std::path::Path;

use nalgebra::Point3;
use slam_cloud::Error;
use slam_cloud::io::{PcdFormat, parse_pcd, parse_xyz, read_cloud, write_cloud, write_pcd, write_xyz};

#[test]
fn pcd_round_trips_are_bit_exact() {
    let cloud = common::awkward_cloud(300);
    let dir = tempfile::tempdir().unwrap();
    for format in [PcdFormat::Ascii, PcdFormat::Binary, PcdFormat::BinaryCompressed] {
        let path = dir.path().join(format!("c_{format:?}.pcd"));
        write_pcd(&path, &cloud, format).unwrap();
        common::assert_bitwise_eq(&read_cloud(&path).unwrap(), &cloud);
    }
    let path = dir.path().join("dispatch.pcd");
    write_cloud(&path, &cloud).unwrap();
    common::assert_bitwise_eq(&read_cloud(&path).unwrap(), &cloud);
}

#[test]
fn pcd_float_packed_rgb_extra_fields_and_nan_holes() {
    // rgb packed into a float (the common writer convention), an extra intensity field and
    // an organised 2x1 cloud with one NaN hole.
    let bits = 0x00_11_22_33u32;
    let rgb_float = f32::from_bits(bits);
    let text = format!(
        "# comment\nVERSION .7\nFIELDS x y z intensity rgb\nSIZE 4 4 4 2 4\nTYPE F F F U F\nCOUNT 1 1 1 1 1\nWIDTH 2\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\nDATA ascii\n1 2 3 7 {rgb_float:e}\nnan nan nan 0 0\n"
    );
    let cloud = parse_pcd(Path::new("a.pcd"), text.as_bytes()).unwrap();
    assert_eq!(cloud.positions, vec![Point3::new(1.0, 2.0, 3.0)]);
    assert_eq!(cloud.colors, Some(vec![[0x11, 0x22, 0x33]]));
    // The same as binary: x y z (F4) intensity (U2) rgb (F4) per record.
    let mut bytes = b"VERSION .7\nFIELDS x y z intensity rgb\nSIZE 4 4 4 2 4\nTYPE F F F U F\nWIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA binary\n".to_vec();
    for v in [1.0f32, 2.0, 3.0] {
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    bytes.extend_from_slice(&9u16.to_le_bytes());
    bytes.extend_from_slice(&bits.to_le_bytes());
    let b = parse_pcd(Path::new("b.pcd"), &bytes).unwrap();
    assert_eq!(b.positions, cloud.positions);
    assert_eq!(b.colors, cloud.colors);
}

#[test]
fn pcd_binary_compressed_with_real_back_references() {
    // Field-major body of 4 points, all at (1, 1, 1): 48 bytes made of one repeated 4-byte
    // word, encoded by hand as a 4-byte literal and one long back-reference (offset 4).
    let word = 1.0f32.to_le_bytes();
    let mut block = vec![3];
    block.extend_from_slice(&word);
    // Remaining 44 bytes: length 44 = 7 + extra + 2 -> extra = 35; offset 4 -> (4 - 1) = 3.
    block.extend_from_slice(&[(7 << 5), 35, 3]);
    let mut bytes =
        b"VERSION .7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 4\nHEIGHT 1\nPOINTS 4\nDATA binary_compressed\n"
            .to_vec();
    bytes.extend_from_slice(&(block.len() as u32).to_le_bytes());
    bytes.extend_from_slice(&48u32.to_le_bytes());
    bytes.extend_from_slice(&block);
    let cloud = parse_pcd(Path::new("c.pcd"), &bytes).unwrap();
    assert_eq!(cloud.positions, vec![Point3::new(1.0, 1.0, 1.0); 4]);
    bytes.truncate(bytes.len() - 2);
    assert!(matches!(parse_pcd(Path::new("c.pcd"), &bytes), Err(Error::Format { .. })));
}

#[test]
fn pcd_bad_files() {
    let cloud = common::awkward_cloud(10);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("t.pcd");
    write_pcd(&path, &cloud, PcdFormat::Binary).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&path, &bytes[..bytes.len() - 1]).unwrap();
    let err = read_cloud(&path).unwrap_err().to_string();
    assert!(err.contains("t.pcd") && err.contains("truncated"), "{err}");
    let text = "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nPOINTS 2\nDATA ascii\n1 2 3\n1 x 3\n";
    let err = parse_pcd(Path::new("bad.pcd"), text.as_bytes()).unwrap_err().to_string();
    assert!(err.contains("bad.pcd:7") && err.contains("'x'"), "{err}");
    let text = "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nPOINTS 3\nDATA ascii\n1 2 3\n";
    assert!(parse_pcd(Path::new("short.pcd"), text.as_bytes()).unwrap_err().to_string().contains("1 of 3"));
    let text = "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nPOINTS 1\nDATA zip\n";
    assert!(matches!(parse_pcd(Path::new("z.pcd"), text.as_bytes()), Err(Error::Format { line: 5, .. })));
}

#[test]
fn xyz_round_trip_and_errors() {
    let mut cloud = common::awkward_cloud(200);
    cloud.normals = None; // XYZ stores positions and colours only
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("c.xyz");
    write_xyz(&path, &cloud).unwrap();
    common::assert_bitwise_eq(&read_cloud(&path).unwrap(), &cloud);
    let bare = slam_cloud::PointCloud::from_positions(cloud.positions.clone());
    write_cloud(&dir.path().join("b.txt"), &bare).unwrap();
    common::assert_bitwise_eq(&read_cloud(&dir.path().join("b.txt")).unwrap(), &bare);
    let err = parse_xyz(Path::new("m.xyz"), "# header\n1 2 3\n1 2 3 4 5 6\n").unwrap_err().to_string();
    assert!(err.contains("m.xyz:3"), "{err}");
    let err = parse_xyz(Path::new("n.xyz"), "1 2 3\n1 2 abc\n").unwrap_err().to_string();
    assert!(err.contains("n.xyz:2") && err.contains("abc"), "{err}");
    let c = parse_xyz(Path::new("ok.xyz"), "1,2,3,255,0,10 # comma separated\n\nnan 1 1 1 1 1\n").unwrap();
    assert_eq!(c.positions, vec![Point3::new(1.0, 2.0, 3.0)]);
    assert_eq!(c.colors, Some(vec![[255, 0, 10]]));
}
