//! PCD (point cloud data) files: `ascii`, `binary` and `binary_compressed` (LZF) bodies.
//!
//! Reads `x y z`, optional packed `rgb`/`rgba` (F or U, 4 bytes, `0x00RRGGBB`) and
//! `normal_x normal_y normal_z`; other fields are skipped. Writes ascii or binary with
//! `x y z`, `rgb` as U4 and normals as F4.

use std::io::Write;
use std::path::Path;

use nalgebra::{Point3, Vector3};

use super::lzf;
use super::scalar::Scalar;
use crate::error::{Error, Result};
use crate::point_cloud::PointCloud;

/// The body encoding of a PCD file written by [`write_pcd`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PcdFormat {
    /// Text, shortest exact floats.
    Ascii,
    /// Raw little-endian records.
    #[default]
    Binary,
    /// LZF-framed field-major body (written with literal runs only: readable everywhere, not smaller).
    BinaryCompressed,
}

#[derive(Debug, Clone)]
struct Field {
    name: String,
    ty: Scalar,
    count: usize,
}

fn field_type(path: &Path, line: usize, t: &str, size: &str) -> Result<Scalar> {
    Ok(match (t, size) {
        ("F", "4") => Scalar::F32,
        ("F", "8") => Scalar::F64,
        ("U", "1") => Scalar::U8,
        ("U", "2") => Scalar::U16,
        ("U", "4") => Scalar::U32,
        ("U", "8") => Scalar::U64,
        ("I", "1") => Scalar::I8,
        ("I", "2") => Scalar::I16,
        ("I", "4") => Scalar::I32,
        ("I", "8") => Scalar::I64,
        _ => return Err(Error::format(path, line, format!("unsupported PCD field type {t} of size {size}"))),
    })
}

struct Roles {
    xyz: [usize; 3],
    rgb: Option<usize>,
    normal: Option<[usize; 3]>,
}

/// Reads a PCD file; non-finite points (organised clouds mark holes with NaN) are dropped.
pub fn read_pcd(path: &Path) -> Result<PointCloud> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    parse_pcd(path, &bytes)
}

/// Parses PCD bytes (`path` names the source in errors).
pub fn parse_pcd(path: &Path, bytes: &[u8]) -> Result<PointCloud> {
    let (mut names, mut sizes, mut types, mut counts) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let (mut points, mut width_height) = (None, (None, None));
    let mut pos = 0usize;
    let mut line_no = 0usize;
    let data = loop {
        let rest = bytes.get(pos..).unwrap_or(&[]);
        let Some(nl) = rest.iter().position(|&b| b == b'\n') else {
            return Err(Error::format(path, line_no + 1, "PCD header has no DATA line; truncated or not a PCD file"));
        };
        line_no += 1;
        pos += nl + 1;
        let line = std::str::from_utf8(rest.get(..nl).unwrap_or(&[]))
            .map_err(|_| Error::format(path, line_no, "PCD header line is not text"))?
            .trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let mut tok = line.split_whitespace();
        let key = tok.next().unwrap_or("");
        let vals: Vec<String> = tok.map(str::to_string).collect();
        let num = |v: Option<&String>| -> Result<usize> {
            v.and_then(|s| s.parse::<usize>().ok())
                .ok_or_else(|| Error::format(path, line_no, format!("{key} needs a non-negative integer")))
        };
        match key {
            "VERSION" | "VIEWPOINT" => {}
            "FIELDS" => names = vals,
            "SIZE" => sizes = vals,
            "TYPE" => types = vals,
            "COUNT" => counts = vals.iter().map(|v| num(Some(v))).collect::<Result<_>>()?,
            "WIDTH" => width_height.0 = Some(num(vals.first())?),
            "HEIGHT" => width_height.1 = Some(num(vals.first())?),
            "POINTS" => points = Some(num(vals.first())?),
            "DATA" => break vals.first().cloned().unwrap_or_default(),
            other => return Err(Error::format(path, line_no, format!("unexpected PCD header keyword '{other}'"))),
        }
    };
    if counts.is_empty() {
        counts = vec![1; names.len()];
    }
    if names.is_empty() || sizes.len() != names.len() || types.len() != names.len() || counts.len() != names.len() {
        return Err(Error::format(path, line_no, "FIELDS, SIZE, TYPE and COUNT must list the same number of entries"));
    }
    let fields: Vec<Field> = names
        .iter()
        .zip(&sizes)
        .zip(&types)
        .zip(&counts)
        .map(|(((n, s), t), &c)| Ok(Field { name: n.clone(), ty: field_type(path, line_no, t, s)?, count: c }))
        .collect::<Result<_>>()?;
    let n = match (points, width_height) {
        (Some(p), _) => p,
        (None, (Some(w), Some(h))) => w * h,
        _ => return Err(Error::format(path, line_no, "PCD header gives neither POINTS nor WIDTH and HEIGHT")),
    };
    let find = |name: &str| fields.iter().position(|f| f.name == name && f.count == 1);
    let xyz = match (find("x"), find("y"), find("z")) {
        (Some(x), Some(y), Some(z)) => [x, y, z],
        _ => return Err(Error::format(path, 0, "PCD fields lack x, y and z")),
    };
    let rgb = find("rgb").or_else(|| find("rgba")).filter(|&i| fields.get(i).is_some_and(|f| f.ty.size() == 4));
    let normal = match (find("normal_x"), find("normal_y"), find("normal_z")) {
        (Some(a), Some(b), Some(c)) => Some([a, b, c]),
        _ => None,
    };
    let roles = Roles { xyz, rgb, normal };
    let body = bytes.get(pos..).unwrap_or(&[]);
    let mut cloud = match data.as_str() {
        "ascii" => read_ascii(path, body, line_no, &fields, &roles, n)?,
        "binary" => read_binary(path, body, &fields, &roles, n, false)?,
        "binary_compressed" => {
            let head = |o: usize| body.get(o..o + 4).and_then(|b| b.try_into().ok()).map(u32::from_le_bytes);
            let (Some(packed), Some(unpacked)) = (head(0), head(4)) else {
                return Err(Error::format(path, 0, "binary_compressed body shorter than its 8-byte size header"));
            };
            let block = body.get(8..8 + packed as usize).ok_or_else(|| {
                Error::format(path, 0, "binary_compressed body truncated: fewer bytes than its header says")
            })?;
            let raw = lzf::decompress(block, unpacked as usize).ok_or_else(|| {
                Error::format(path, 0, "binary_compressed body is corrupt (LZF decompression failed)")
            })?;
            read_binary(path, &raw, &fields, &roles, n, true)?
        }
        other => return Err(Error::format(path, line_no, format!("unknown PCD DATA type '{other}'"))),
    };
    cloud.retain_finite();
    Ok(cloud)
}

fn new_cloud(roles: &Roles, n: usize, limit: usize) -> PointCloud {
    let cap = n.min(limit);
    PointCloud {
        positions: Vec::with_capacity(cap),
        colors: roles.rgb.map(|_| Vec::with_capacity(cap)),
        normals: roles.normal.map(|_| Vec::with_capacity(cap)),
        ..Default::default()
    }
}

fn unpack_rgb(bits: u32) -> [u8; 3] {
    [(bits >> 16) as u8, (bits >> 8) as u8, bits as u8]
}

fn read_ascii(
    path: &Path,
    body: &[u8],
    header_lines: usize,
    fields: &[Field],
    roles: &Roles,
    n: usize,
) -> Result<PointCloud> {
    let text =
        std::str::from_utf8(body).map_err(|_| Error::format(path, header_lines + 1, "ASCII PCD body is not text"))?;
    // Token position of each field's first value.
    let mut starts = Vec::with_capacity(fields.len());
    let mut total = 0usize;
    for f in fields {
        starts.push(total);
        total += f.count;
    }
    let start = |i: usize| starts.get(i).copied().unwrap_or(0);
    let mut cloud = new_cloud(roles, n, body.len());
    let mut tokens: Vec<&str> = Vec::with_capacity(total);
    let mut lines =
        text.lines().enumerate().map(|(i, l)| (header_lines + 1 + i, l)).filter(|(_, l)| !l.trim().is_empty());
    for k in 0..n {
        let Some((line_no, line)) = lines.next() else {
            return Err(Error::format(
                path,
                0,
                format!("file ends after {k} of {n} points; truncated file or wrong POINTS"),
            ));
        };
        tokens.clear();
        tokens.extend(line.split_ascii_whitespace());
        if tokens.len() != total {
            return Err(Error::format(path, line_no, format!("expected {total} values, found {}", tokens.len())));
        }
        let float = |i: usize| -> Result<f32> {
            let t = tokens.get(start(i)).copied().unwrap_or("");
            t.parse::<f32>().map_err(|_| Error::format(path, line_no, format!("'{t}' is not a number")))
        };
        cloud.positions.push(Point3::new(float(roles.xyz[0])?, float(roles.xyz[1])?, float(roles.xyz[2])?));
        if let (Some(i), Some(colors)) = (roles.rgb, cloud.colors.as_mut()) {
            let t = tokens.get(start(i)).copied().unwrap_or("");
            let bits = match fields.get(i).map(|f| f.ty) {
                Some(Scalar::F32) => t.parse::<f32>().map(f32::to_bits).ok(),
                _ => t.parse::<u32>().ok().or_else(|| t.parse::<i64>().ok().map(|v| v as u32)),
            }
            .ok_or_else(|| Error::format(path, line_no, format!("'{t}' is not a packed rgb value")))?;
            colors.push(unpack_rgb(bits));
        }
        if let (Some(nm), Some(normals)) = (roles.normal, cloud.normals.as_mut()) {
            normals.push(Vector3::new(float(nm[0])?, float(nm[1])?, float(nm[2])?));
        }
    }
    Ok(cloud)
}

/// Reads a binary body: point-major records, or field-major when `field_major` (decompressed).
fn read_binary(
    path: &Path,
    body: &[u8],
    fields: &[Field],
    roles: &Roles,
    n: usize,
    field_major: bool,
) -> Result<PointCloud> {
    let record: usize = fields.iter().map(|f| f.ty.size() * f.count).sum();
    let need = record.checked_mul(n).ok_or_else(|| Error::format(path, 0, "POINTS too large"))?;
    if body.len() < need {
        return Err(Error::format(
            path,
            0,
            format!("binary body truncated: {n} points of {record} bytes need {need} bytes, found {}", body.len()),
        ));
    }
    // Byte offset of field i of point k.
    let mut offsets = Vec::with_capacity(fields.len());
    let mut acc = 0usize;
    for f in fields {
        offsets.push(acc);
        acc += if field_major { f.ty.size() * f.count * n } else { f.ty.size() * f.count };
    }
    let at = |i: usize, k: usize| -> usize {
        let size = fields.get(i).map_or(0, |f| f.ty.size() * f.count);
        offsets.get(i).copied().unwrap_or(0) + if field_major { k * size } else { k * record }
    };
    let ty = |i: usize| fields.get(i).map_or(Scalar::F32, |f| f.ty);
    let value =
        |i: usize, k: usize| body.get(at(i, k)..).and_then(|b| ty(i).read(b, false)).map_or(f32::NAN, |v| v as f32);
    let mut cloud = new_cloud(roles, n, body.len());
    for k in 0..n {
        cloud.positions.push(Point3::new(value(roles.xyz[0], k), value(roles.xyz[1], k), value(roles.xyz[2], k)));
        if let (Some(i), Some(colors)) = (roles.rgb, cloud.colors.as_mut()) {
            let bits = body.get(at(i, k)..).and_then(|b| ty(i).read_bits32(b, false)).unwrap_or(0);
            colors.push(unpack_rgb(bits));
        }
        if let (Some(nm), Some(normals)) = (roles.normal, cloud.normals.as_mut()) {
            normals.push(Vector3::new(value(nm[0], k), value(nm[1], k), value(nm[2], k)));
        }
    }
    Ok(cloud)
}

/// Writes `cloud` as PCD (positions, colours and normals when present).
pub fn write_pcd(path: &Path, cloud: &PointCloud, format: PcdFormat) -> Result<()> {
    let bytes = encode_pcd(cloud, format)?;
    std::fs::write(path, bytes).map_err(|e| Error::io(path, e))
}

/// Encodes `cloud` as PCD bytes.
pub fn encode_pcd(cloud: &PointCloud, format: PcdFormat) -> Result<Vec<u8>> {
    cloud.validate()?;
    let io = |e: std::io::Error| Error::io(Path::new("<memory>"), e);
    let (mut fields, mut sizes, mut types) = (vec!["x", "y", "z"], vec!["4"; 3], vec!["F"; 3]);
    if cloud.colors.is_some() {
        fields.push("rgb");
        sizes.push("4");
        types.push("U");
    }
    if cloud.normals.is_some() {
        fields.extend(["normal_x", "normal_y", "normal_z"]);
        sizes.extend(["4"; 3]);
        types.extend(["F"; 3]);
    }
    let data = match format {
        PcdFormat::Ascii => "ascii",
        PcdFormat::Binary => "binary",
        PcdFormat::BinaryCompressed => "binary_compressed",
    };
    let n = cloud.len();
    let mut out = Vec::with_capacity(n * 4 * fields.len() + 256);
    write!(
        out,
        "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS {}\nSIZE {}\nTYPE {}\nCOUNT {}\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {data}\n",
        fields.join(" "),
        sizes.join(" "),
        types.join(" "),
        vec!["1"; fields.len()].join(" ")
    )
    .map_err(io)?;
    let pack = |c: &[u8; 3]| u32::from(c[0]) << 16 | u32::from(c[1]) << 8 | u32::from(c[2]);
    match format {
        PcdFormat::Ascii => {
            for p in cloud.iter() {
                write!(out, "{:?} {:?} {:?}", p.position.x, p.position.y, p.position.z).map_err(io)?;
                if let Some(c) = p.color {
                    write!(out, " {}", pack(c)).map_err(io)?;
                }
                if let Some(nm) = p.normal {
                    write!(out, " {:?} {:?} {:?}", nm.x, nm.y, nm.z).map_err(io)?;
                }
                out.push(b'\n');
            }
        }
        PcdFormat::Binary => {
            for p in cloud.iter() {
                p.position.coords.iter().for_each(|v| out.extend_from_slice(&v.to_le_bytes()));
                if let Some(c) = p.color {
                    out.extend_from_slice(&pack(c).to_le_bytes());
                }
                if let Some(nm) = p.normal {
                    nm.iter().for_each(|v| out.extend_from_slice(&v.to_le_bytes()));
                }
            }
        }
        PcdFormat::BinaryCompressed => {
            let mut raw = Vec::with_capacity(n * 4 * fields.len());
            for a in 0..3 {
                cloud.positions.iter().for_each(|p| raw.extend_from_slice(&p[a].to_le_bytes()));
            }
            if let Some(colors) = &cloud.colors {
                colors.iter().for_each(|c| raw.extend_from_slice(&pack(c).to_le_bytes()));
            }
            if let Some(normals) = &cloud.normals {
                for a in 0..3 {
                    normals.iter().for_each(|nm| raw.extend_from_slice(&nm[a].to_le_bytes()));
                }
            }
            let block = lzf::literal_only(&raw);
            let len32 =
                |v: usize| u32::try_from(v).map_err(|_| Error::invalid("cloud too large for binary_compressed PCD"));
            out.extend_from_slice(&len32(block.len())?.to_le_bytes());
            out.extend_from_slice(&len32(raw.len())?.to_le_bytes());
            out.extend_from_slice(&block);
        }
    }
    Ok(out)
}
