//! PLY reading and writing: exact round trips, the real bunny and Velodyne scans, bad files.

mod common;

use std::path::Path;

use slam_cloud::Error;
use slam_cloud::io::{PlyFormat, parse_ply, read_cloud, read_ply, write_ply};

#[test]
fn round_trips_are_bit_exact() {
    let cloud = common::awkward_cloud(500);
    let dir = tempfile::tempdir().unwrap();
    for format in [PlyFormat::Ascii, PlyFormat::BinaryLittleEndian] {
        let path = dir.path().join(format!("c_{format:?}.ply"));
        write_ply(&path, &cloud, format).unwrap();
        common::assert_bitwise_eq(&read_ply(&path).unwrap(), &cloud);
    }
    // Bare positions stay bare.
    let bare = slam_cloud::PointCloud::from_positions(cloud.positions.clone());
    let path = dir.path().join("bare.ply");
    write_ply(&path, &bare, PlyFormat::Ascii).unwrap();
    let back = read_cloud(&path).unwrap();
    assert!(back.colors.is_none() && back.normals.is_none());
    common::assert_bitwise_eq(&back, &bare);
}

#[test]
fn skips_extra_properties_lists_and_faces_of_any_type() {
    // Hand-written: double positions, extra char/ushort/int props, a list in the vertex, faces first.
    let mut body = Vec::new();
    let header = "ply\nformat binary_little_endian 1.0\ncomment hand made\nobj_info test\nelement face 1\nproperty list uchar int vertex_indices\nelement vertex 2\nproperty double x\nproperty char c\nproperty double y\nproperty double z\nproperty ushort u\nproperty list uchar float l\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nproperty int i\nend_header\n";
    body.extend_from_slice(header.as_bytes());
    body.push(3);
    for v in [0i32, 1, 1] {
        body.extend_from_slice(&v.to_le_bytes());
    }
    for (x, y, z, rgb) in [(1.5f64, -2.25f64, 3.0f64, [10u8, 20, 30]), (0.1, 0.2, 0.3, [255, 0, 7])] {
        body.extend_from_slice(&x.to_le_bytes());
        body.push(0xff);
        body.extend_from_slice(&y.to_le_bytes());
        body.extend_from_slice(&z.to_le_bytes());
        body.extend_from_slice(&7u16.to_le_bytes());
        body.push(2);
        body.extend_from_slice(&1f32.to_le_bytes());
        body.extend_from_slice(&2f32.to_le_bytes());
        body.extend_from_slice(&rgb);
        body.extend_from_slice(&(-5i32).to_le_bytes());
    }
    let cloud = parse_ply(Path::new("hand.ply"), &body).unwrap();
    assert_eq!(cloud.len(), 2);
    assert_eq!(cloud.positions[0], nalgebra::Point3::new(1.5, -2.25, 3.0));
    assert_eq!(cloud.positions[1], nalgebra::Point3::new(0.1f64 as f32, 0.2f64 as f32, 0.3f64 as f32));
    assert_eq!(cloud.colors, Some(vec![[10, 20, 30], [255, 0, 7]]));
    // The same as ASCII, with a face after the vertices.
    let text = "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nproperty float confidence\nproperty list uchar int idx\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n1 2 3 0.5 2 7 8\n4 5 6 1 0\n3 0 1 1\n";
    let cloud = parse_ply(Path::new("hand.ply"), text.as_bytes()).unwrap();
    assert_eq!(cloud.positions, vec![nalgebra::Point3::new(1.0, 2.0, 3.0), nalgebra::Point3::new(4.0, 5.0, 6.0)]);
}

#[test]
fn bad_files_give_typed_errors_naming_file_and_line() {
    let cloud = common::awkward_cloud(20);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("trunc.ply");
    write_ply(&path, &cloud, PlyFormat::BinaryLittleEndian).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&path, &bytes[..bytes.len() - 5]).unwrap();
    let err = read_ply(&path).unwrap_err();
    assert!(matches!(err, Error::Format { .. }), "{err:?}");
    assert!(err.to_string().contains("trunc.ply") && err.to_string().contains("truncated"), "{err}");

    let text = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n4 five 6\n7 8 9\n";
    let err = parse_ply(Path::new("bad.ply"), text.as_bytes()).unwrap_err().to_string();
    assert!(err.contains("bad.ply:9") && err.contains("five"), "{err}");
    let short = text.replace("4 five 6\n7 8 9\n", "4 5 6\n");
    let err = parse_ply(Path::new("short.ply"), short.as_bytes()).unwrap_err().to_string();
    assert!(err.contains("short.ply") && err.contains("2 of 3"), "{err}");
    let err = parse_ply(Path::new("x.ply"), b"plx\nformat ascii 1.0\n").unwrap_err().to_string();
    assert!(err.contains("x.ply:1"), "{err}");
    let err = parse_ply(Path::new("noend.ply"), b"ply\nformat ascii 1.0\nelement vertex 1\n").unwrap_err();
    assert!(matches!(err, Error::Format { .. }));
    assert!(matches!(read_ply(&dir.path().join("missing.ply")), Err(Error::Io { .. })));
    assert!(matches!(read_cloud(&dir.path().join("a.obj")), Err(Error::UnknownFormat { .. })));
}

#[test]
fn nan_vertices_are_dropped() {
    let text = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\nnan 5 6\n7 8 inf\n";
    let cloud = parse_ply(Path::new("nan.ply"), text.as_bytes()).unwrap();
    assert_eq!(cloud.positions, vec![nalgebra::Point3::new(1.0, 2.0, 3.0)]);
}

#[test]
fn reads_the_real_bunny_and_velodyne_scans() {
    let Some(data) = common::data_dir() else { return };
    let bunny = read_cloud(&data.join("clouds/bunny/bun000.ply")).unwrap();
    assert_eq!(bunny.len(), 40_256);
    let b = bunny.aabb().unwrap();
    let e = b.extent();
    // The bunny is about 15 x 15 x 12 cm.
    assert!(e.iter().all(|&v| v > 0.05 && v < 0.3), "bunny extent {e:?}");
    let velodyne = read_cloud(&data.join("clouds/velodyne_pair/source.ply")).unwrap();
    assert_eq!(velodyne.len(), 69_792);
    let e = velodyne.aabb().unwrap().extent();
    // An outdoor Velodyne scan spans tens of metres horizontally, a few vertically.
    assert!(e.x > 20.0 && e.y > 20.0 && e.x < 300.0 && e.z < 30.0, "velodyne extent {e:?}");
    assert!(bunny.colors.is_none() && velodyne.colors.is_none());
}
