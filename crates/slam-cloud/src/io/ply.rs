//! PLY (Stanford polygon format) vertices: ASCII, binary little- and big-endian.
//!
//! Reads `x y z` (any scalar type), optional `red green blue` and `nx ny nz`; every other
//! property, element (faces) and list is parsed and skipped. Writes `float x y z`,
//! `uchar red green blue` and `float nx ny nz` (covariances and pixels are not stored).

use std::io::Write;
use std::path::Path;

use nalgebra::{Point3, Vector3};

use super::scalar::{Scalar, colour_channel};
use crate::error::{Error, Result};
use crate::point_cloud::PointCloud;

/// The body encoding of a PLY file written by [`write_ply`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PlyFormat {
    /// Text; floats written with the shortest representation that reads back exactly.
    Ascii,
    /// Little-endian binary (compact and fast).
    #[default]
    BinaryLittleEndian,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Encoding {
    Ascii,
    BinaryLe,
    BinaryBe,
}

#[derive(Debug, Clone)]
enum PropKind {
    Scalar(Scalar),
    List { count: Scalar, item: Scalar },
}

#[derive(Debug, Clone)]
struct Property {
    name: String,
    kind: PropKind,
}

#[derive(Debug, Clone)]
struct Element {
    name: String,
    count: usize,
    props: Vec<Property>,
}

fn scalar_type(name: &str) -> Option<Scalar> {
    Some(match name {
        "char" | "int8" => Scalar::I8,
        "uchar" | "uint8" => Scalar::U8,
        "short" | "int16" => Scalar::I16,
        "ushort" | "uint16" => Scalar::U16,
        "int" | "int32" => Scalar::I32,
        "uint" | "uint32" => Scalar::U32,
        "float" | "float32" => Scalar::F32,
        "double" | "float64" => Scalar::F64,
        _ => return None,
    })
}

struct Header {
    encoding: Encoding,
    elements: Vec<Element>,
    /// Byte offset of the body.
    body_start: usize,
    /// Number of header lines (the body's first line is this + 1).
    lines: usize,
}

fn parse_header(path: &Path, bytes: &[u8]) -> Result<Header> {
    let mut pos = 0usize;
    let mut line_no = 0usize;
    let mut encoding = None;
    let mut elements: Vec<Element> = Vec::new();
    loop {
        let rest = bytes.get(pos..).unwrap_or(&[]);
        let Some(nl) = rest.iter().position(|&b| b == b'\n') else {
            return Err(Error::format(
                path,
                line_no + 1,
                "PLY header has no 'end_header' line; truncated or not a PLY file",
            ));
        };
        line_no += 1;
        let raw = rest.get(..nl).unwrap_or(&[]);
        pos += nl + 1;
        let line = std::str::from_utf8(raw)
            .map_err(|_| Error::format(path, line_no, "PLY header line is not text"))?
            .trim_end_matches('\r')
            .trim();
        let mut tok = line.split_whitespace();
        let key = tok.next().unwrap_or("");
        if line_no == 1 {
            if line != "ply" {
                return Err(Error::format(path, 1, "not a PLY file: the first line must be 'ply'"));
            }
            continue;
        }
        match key {
            "" | "comment" | "obj_info" => {}
            "format" => {
                encoding = Some(match tok.next() {
                    Some("ascii") => Encoding::Ascii,
                    Some("binary_little_endian") => Encoding::BinaryLe,
                    Some("binary_big_endian") => Encoding::BinaryBe,
                    other => {
                        return Err(Error::format(path, line_no, format!("unknown PLY format {other:?}")));
                    }
                })
            }
            "element" => {
                let name = tok.next().unwrap_or("").to_string();
                let count = tok.next().and_then(|c| c.parse::<usize>().ok()).ok_or_else(|| {
                    Error::format(path, line_no, format!("element '{name}' needs a non-negative integer count"))
                })?;
                elements.push(Element { name, count, props: Vec::new() });
            }
            "property" => {
                let Some(element) = elements.last_mut() else {
                    return Err(Error::format(path, line_no, "property before any element"));
                };
                let t = tok.next().unwrap_or("");
                let kind = if t == "list" {
                    let c = tok.next().and_then(scalar_type);
                    let i = tok.next().and_then(scalar_type);
                    match (c, i) {
                        (Some(count), Some(item)) => PropKind::List { count, item },
                        _ => return Err(Error::format(path, line_no, "list property needs two scalar types")),
                    }
                } else {
                    PropKind::Scalar(
                        scalar_type(t)
                            .ok_or_else(|| Error::format(path, line_no, format!("unknown property type '{t}'")))?,
                    )
                };
                let name = tok.next().ok_or_else(|| Error::format(path, line_no, "property has no name"))?.to_string();
                element.props.push(Property { name, kind });
            }
            "end_header" => break,
            other => return Err(Error::format(path, line_no, format!("unexpected PLY header keyword '{other}'"))),
        }
    }
    let encoding = encoding.ok_or_else(|| Error::format(path, line_no, "PLY header has no 'format' line"))?;
    Ok(Header { encoding, elements, body_start: pos, lines: line_no })
}

/// Which vertex properties feed which attribute.
struct Roles {
    xyz: [usize; 3],
    rgb: Option<[usize; 3]>,
    normal: Option<[usize; 3]>,
}

fn find_roles(path: &Path, vertex: &Element) -> Result<Roles> {
    let find = |names: &[&str]| {
        vertex.props.iter().position(|p| names.contains(&p.name.as_str()) && matches!(p.kind, PropKind::Scalar(_)))
    };
    let triple = |a: &[&str], b: &[&str], c: &[&str]| match (find(a), find(b), find(c)) {
        (Some(x), Some(y), Some(z)) => Some([x, y, z]),
        _ => None,
    };
    let xyz = triple(&["x"], &["y"], &["z"])
        .ok_or_else(|| Error::format(path, 0, "vertex element lacks scalar x, y and z properties"))?;
    let rgb = triple(&["red", "r", "diffuse_red"], &["green", "g", "diffuse_green"], &["blue", "b", "diffuse_blue"]);
    let normal = triple(&["nx", "normal_x"], &["ny", "normal_y"], &["nz", "normal_z"]);
    Ok(Roles { xyz, rgb, normal })
}

/// Collects one vertex's decoded scalar properties into the cloud.
struct VertexSink<'a> {
    roles: &'a Roles,
    types: Vec<Scalar>,
    cloud: PointCloud,
}

impl VertexSink<'_> {
    fn push(&mut self, values: &[f64]) {
        let v = |i: usize| values.get(i).copied().unwrap_or(f64::NAN);
        let [x, y, z] = self.roles.xyz;
        self.cloud.positions.push(Point3::new(v(x) as f32, v(y) as f32, v(z) as f32));
        if let (Some(rgb), Some(colors)) = (self.roles.rgb, self.cloud.colors.as_mut()) {
            let ch = |i: usize| colour_channel(v(i), self.types.get(i).copied().unwrap_or(Scalar::U8));
            colors.push([ch(rgb[0]), ch(rgb[1]), ch(rgb[2])]);
        }
        if let (Some(n), Some(normals)) = (self.roles.normal, self.cloud.normals.as_mut()) {
            normals.push(Vector3::new(v(n[0]) as f32, v(n[1]) as f32, v(n[2]) as f32));
        }
    }
}

/// Reads the vertices of a PLY file; non-finite vertices are dropped.
pub fn read_ply(path: &Path) -> Result<PointCloud> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    parse_ply(path, &bytes)
}

/// Parses PLY bytes (`path` names the source in errors).
pub fn parse_ply(path: &Path, bytes: &[u8]) -> Result<PointCloud> {
    let header = parse_header(path, bytes)?;
    let vertex_pos = header
        .elements
        .iter()
        .position(|e| e.name == "vertex")
        .ok_or_else(|| Error::format(path, 0, "PLY file has no 'vertex' element"))?;
    let vertex = header.elements.get(vertex_pos).ok_or_else(|| Error::format(path, 0, "no vertex element"))?;
    let roles = find_roles(path, vertex)?;
    let n = vertex.count;
    let types = vertex
        .props
        .iter()
        .map(|p| match p.kind {
            PropKind::Scalar(s) => s,
            PropKind::List { item, .. } => item,
        })
        .collect();
    // Cap the preallocation: a corrupt count must not reserve gigabytes.
    let cap = n.min(bytes.len());
    let cloud = PointCloud {
        positions: Vec::with_capacity(cap),
        colors: roles.rgb.map(|_| Vec::with_capacity(cap)),
        normals: roles.normal.map(|_| Vec::with_capacity(cap)),
        ..Default::default()
    };
    let mut sink = VertexSink { roles: &roles, types, cloud };
    let body = bytes.get(header.body_start..).unwrap_or(&[]);
    match header.encoding {
        Encoding::Ascii => read_ascii_body(path, body, &header, vertex_pos, &mut sink)?,
        Encoding::BinaryLe => read_binary_body(path, body, &header, vertex_pos, false, &mut sink)?,
        Encoding::BinaryBe => read_binary_body(path, body, &header, vertex_pos, true, &mut sink)?,
    }
    let mut cloud = sink.cloud;
    cloud.retain_finite();
    Ok(cloud)
}

fn read_ascii_body(path: &Path, body: &[u8], header: &Header, vertex_pos: usize, sink: &mut VertexSink) -> Result<()> {
    let text =
        std::str::from_utf8(body).map_err(|_| Error::format(path, header.lines + 1, "ASCII PLY body is not text"))?;
    let mut lines =
        text.lines().enumerate().map(|(i, l)| (header.lines + 1 + i, l)).filter(|(_, l)| !l.trim().is_empty());
    let mut values = Vec::new();
    for (ei, element) in header.elements.iter().enumerate() {
        if ei > vertex_pos {
            break; // Nothing after the vertices is needed.
        }
        for instance in 0..element.count {
            let Some((line_no, line)) = lines.next() else {
                return Err(Error::format(
                    path,
                    0,
                    format!(
                        "file ends after {instance} of {} '{}' elements; truncated file or wrong count in the header",
                        element.count, element.name
                    ),
                ));
            };
            let mut tokens = line.split_ascii_whitespace();
            let mut next = |what: &str| -> Result<f64> {
                let t = tokens.next().ok_or_else(|| {
                    Error::format(
                        path,
                        line_no,
                        format!("line ends before property '{what}' of element '{}'", element.name),
                    )
                })?;
                t.parse::<f64>()
                    .map_err(|_| Error::format(path, line_no, format!("'{t}' is not a number (property '{what}')")))
            };
            values.clear();
            for p in &element.props {
                match p.kind {
                    PropKind::Scalar(_) => values.push(next(&p.name)?),
                    PropKind::List { .. } => {
                        let c = next(&p.name)?;
                        if !(c >= 0.0 && c.fract() == 0.0) {
                            return Err(Error::format(path, line_no, format!("list length {c} is not a count")));
                        }
                        for _ in 0..c as usize {
                            next(&p.name)?;
                        }
                        values.push(f64::NAN);
                    }
                }
            }
            if ei == vertex_pos {
                sink.push(&values);
            }
        }
    }
    Ok(())
}

fn read_binary_body(
    path: &Path,
    body: &[u8],
    header: &Header,
    vertex_pos: usize,
    big_endian: bool,
    sink: &mut VertexSink,
) -> Result<()> {
    let truncated = |element: &Element, instance: usize| {
        Error::format(
            path,
            0,
            format!(
                "binary body truncated in '{}' element {instance} of {} ({} bytes of body); truncated file or wrong count in the header",
                element.name,
                element.count,
                body.len()
            ),
        )
    };
    let mut pos = 0usize;
    let mut values = Vec::new();
    for (ei, element) in header.elements.iter().enumerate() {
        if ei > vertex_pos {
            break;
        }
        let fixed: Option<usize> = element
            .props
            .iter()
            .map(|p| match p.kind {
                PropKind::Scalar(s) => Some(s.size()),
                PropKind::List { .. } => None,
            })
            .sum();
        if let Some(record) = fixed
            && ei != vertex_pos
        {
            let need = record.checked_mul(element.count).ok_or_else(|| truncated(element, 0))?;
            if body.len() - pos.min(body.len()) < need {
                return Err(truncated(element, (body.len() - pos.min(body.len())) / record.max(1)));
            }
            pos += need;
            continue;
        }
        for instance in 0..element.count {
            values.clear();
            for p in &element.props {
                match p.kind {
                    PropKind::Scalar(s) => {
                        let v = body
                            .get(pos..)
                            .and_then(|b| s.read(b, big_endian))
                            .ok_or_else(|| truncated(element, instance))?;
                        values.push(v);
                        pos += s.size();
                    }
                    PropKind::List { count, item } => {
                        let c = body
                            .get(pos..)
                            .and_then(|b| count.read(b, big_endian))
                            .ok_or_else(|| truncated(element, instance))?;
                        pos += count.size();
                        if c.is_nan() || c < 0.0 {
                            return Err(Error::format(path, 0, format!("negative list length in '{}'", element.name)));
                        }
                        pos = pos.saturating_add((c as usize).saturating_mul(item.size()));
                        if pos > body.len() {
                            return Err(truncated(element, instance));
                        }
                        values.push(f64::NAN);
                    }
                }
            }
            if ei == vertex_pos {
                sink.push(&values);
            }
        }
    }
    Ok(())
}

/// Writes `cloud` as PLY (positions, colours and normals when present).
pub fn write_ply(path: &Path, cloud: &PointCloud, format: PlyFormat) -> Result<()> {
    let bytes = encode_ply(cloud, format)?;
    std::fs::write(path, bytes).map_err(|e| Error::io(path, e))
}

/// Encodes `cloud` as PLY bytes.
pub fn encode_ply(cloud: &PointCloud, format: PlyFormat) -> Result<Vec<u8>> {
    cloud.validate()?;
    let mut out = Vec::with_capacity(cloud.len() * 28 + 256);
    let fmt = match format {
        PlyFormat::Ascii => "ascii",
        PlyFormat::BinaryLittleEndian => "binary_little_endian",
    };
    let io = |e: std::io::Error| Error::io(Path::new("<memory>"), e);
    write!(out, "ply\nformat {fmt} 1.0\ncomment slam-rs point cloud\nelement vertex {}\n", cloud.len()).map_err(io)?;
    out.extend_from_slice(b"property float x\nproperty float y\nproperty float z\n");
    if cloud.colors.is_some() {
        out.extend_from_slice(b"property uchar red\nproperty uchar green\nproperty uchar blue\n");
    }
    if cloud.normals.is_some() {
        out.extend_from_slice(b"property float nx\nproperty float ny\nproperty float nz\n");
    }
    out.extend_from_slice(b"end_header\n");
    for p in cloud.iter() {
        match format {
            PlyFormat::Ascii => {
                write!(out, "{:?} {:?} {:?}", p.position.x, p.position.y, p.position.z).map_err(io)?;
                if let Some(c) = p.color {
                    write!(out, " {} {} {}", c[0], c[1], c[2]).map_err(io)?;
                }
                if let Some(n) = p.normal {
                    write!(out, " {:?} {:?} {:?}", n.x, n.y, n.z).map_err(io)?;
                }
                out.push(b'\n');
            }
            PlyFormat::BinaryLittleEndian => {
                for v in p.position.coords.iter() {
                    out.extend_from_slice(&v.to_le_bytes());
                }
                if let Some(c) = p.color {
                    out.extend_from_slice(c);
                }
                if let Some(n) = p.normal {
                    for v in n.iter() {
                        out.extend_from_slice(&v.to_le_bytes());
                    }
                }
            }
        }
    }
    Ok(out)
}
