//! PLY files of point clouds.
//!
//! Takes a [`PointCloud`] and writes binary little-endian PLY with `x, y,
//! z` (float), `red, green, blue` (uchar), the source pixel `px, py`
//! (ushort) when known, and `label` (uchar), `instance` (int) when
//! labelled; CloudCompare, Open3D and plyfile open it and ignore what they
//! do not know. Reads binary (either endianness) and ASCII PLY with
//! `ply-rs-bw`, after checking the header's counts against the file's size.
//! The map origin travels in a `comment origin LAT LON` line.
//!
//! The writer is written here rather than with `ply-rs-bw`'s because that
//! one needs the whole payload as a vector of element structs; this one
//! streams the cloud's columns.

use std::io::Write;

use ply_rs_bw::parser::{Parser, Reader};
use ply_rs_bw::ply::{
    DefaultElement, Encoding, Property, PropertyAccess, PropertyAccessResult, PropertyType,
    ScalarType,
};

use super::{PointCloud, PointLabels};
use crate::frame::LatLon;

/// Most points a file may hold.
pub use crate::limits::MAX_CLOUD_POINTS as MAX_POINTS;

/// What is wrong with a PLY file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlyError {
    /// The header is malformed.
    #[error("bad PLY header: {0}")]
    Header(String),
    /// The header lacks what a point cloud needs.
    #[error("the PLY file has no {0}")]
    Missing(String),
    /// The data does not match the header.
    #[error("the PLY data does not match its header: {0}")]
    Data(String),
}

#[derive(Debug, Clone, Copy, Default)]
struct Vertex {
    pos: [f64; 3],
    rgb: [u8; 3],
    pixel: [u16; 2],
    label: u8,
    instance: i32,
    bad: bool,
}

fn as_f64(p: &Property) -> Option<f64> {
    Some(match *p {
        Property::Char(v) => v as f64,
        Property::UChar(v) => v as f64,
        Property::Short(v) => v as f64,
        Property::UShort(v) => v as f64,
        Property::Int(v) => v as f64,
        Property::UInt(v) => v as f64,
        Property::Float(v) => v as f64,
        Property::Double(v) => v,
        _ => return None,
    })
}

impl PropertyAccess for Vertex {
    fn new() -> Self {
        Self {
            instance: -1,
            ..Default::default()
        }
    }

    fn set_property(&mut self, key: &str, property: Property) -> PropertyAccessResult {
        let Some(v) = as_f64(&property) else {
            return PropertyAccessResult::Ignored;
        };
        let byte = |v: f64| v.clamp(0.0, 255.0) as u8;
        match key {
            "x" => self.pos[0] = v,
            "y" => self.pos[1] = v,
            "z" => self.pos[2] = v,
            "red" | "r" => self.rgb[0] = byte(v),
            "green" | "g" => self.rgb[1] = byte(v),
            "blue" | "b" => self.rgb[2] = byte(v),
            "px" => self.pixel[0] = v.clamp(0.0, u16::MAX as f64) as u16,
            "py" => self.pixel[1] = v.clamp(0.0, u16::MAX as f64) as u16,
            "label" => {
                if !(0.0..=255.0).contains(&v) {
                    self.bad = true;
                }
                self.label = byte(v);
            }
            "instance" => self.instance = v.clamp(i32::MIN as f64, i32::MAX as f64) as i32,
            _ => return PropertyAccessResult::Ignored,
        }
        PropertyAccessResult::Set
    }
}

/// Encodes a cloud as binary little-endian PLY, with its points' labels
/// when given (and one per point).
pub fn write_ply(
    cloud: &PointCloud,
    labels: Option<&PointLabels>,
    out: &mut impl Write,
) -> std::io::Result<()> {
    let n = cloud.len();
    let with_pixels = cloud.pixels.len() == n && n > 0;
    let labels = labels.filter(|l| l.labels.len() == n && l.instances.len() == n && n > 0);
    let labelled = labels.is_some();
    let mut header = String::from("ply\nformat binary_little_endian 1.0\n");
    header.push_str("comment written by wayglass; positions in ENU metres (x east, y north, z up) around the origin\n");
    if let Some(o) = cloud.origin {
        header.push_str(&format!("comment origin {:.9} {:.9}\n", o.lat, o.lon));
    }
    if labelled {
        header.push_str("comment label: 0 other, 1 ground, 2 street, 3 intersection, 4 building; instance: intersection id or building index, -1 none\n");
    }
    header.push_str(&format!("element vertex {n}\n"));
    header.push_str("property float x\nproperty float y\nproperty float z\n");
    header.push_str("property uchar red\nproperty uchar green\nproperty uchar blue\n");
    if with_pixels {
        header.push_str("property ushort px\nproperty ushort py\n");
    }
    if labelled {
        header.push_str("property uchar label\nproperty int instance\n");
    }
    header.push_str("end_header\n");
    out.write_all(header.as_bytes())?;
    let stride = 15 + if with_pixels { 4 } else { 0 } + if labelled { 5 } else { 0 };
    let mut buf = Vec::with_capacity(stride * 65536);
    for i in 0..n {
        for v in cloud.positions[i] {
            buf.extend_from_slice(&v.to_le_bytes());
        }
        buf.extend_from_slice(&cloud.colors.get(i).copied().unwrap_or([255, 255, 255]));
        if with_pixels {
            buf.extend_from_slice(&cloud.pixels[i][0].to_le_bytes());
            buf.extend_from_slice(&cloud.pixels[i][1].to_le_bytes());
        }
        if let Some(l) = labels {
            buf.push(l.labels[i]);
            buf.extend_from_slice(&l.instances[i].to_le_bytes());
        }
        if buf.len() >= stride * 65536 {
            out.write_all(&buf)?;
            buf.clear();
        }
    }
    out.write_all(&buf)
}

/// Bytes of a scalar type.
fn scalar_bytes(t: &ScalarType) -> usize {
    match t {
        ScalarType::Char | ScalarType::UChar => 1,
        ScalarType::Short | ScalarType::UShort => 2,
        ScalarType::Int | ScalarType::UInt | ScalarType::Float => 4,
        ScalarType::Double => 8,
    }
}

/// Decodes a PLY point cloud (the `vertex` element; other elements are
/// skipped), with its points' labels when it has `label` and `instance`.
pub fn read_ply(bytes: &[u8]) -> Result<(PointCloud, Option<PointLabels>), PlyError> {
    let mut reader = Reader::new(std::io::Cursor::new(bytes));
    let parser = Parser::<Vertex>::new();
    let header = parser
        .read_header(&mut reader)
        .map_err(|e| PlyError::Header(e.to_string()))?;
    let Some(vdef) = header.elements.get("vertex") else {
        return Err(PlyError::Missing("vertex element".into()));
    };
    for p in ["x", "y", "z"] {
        match vdef.properties.get(p).map(|d| &d.data_type) {
            Some(PropertyType::Scalar(_)) => {}
            Some(_) => return Err(PlyError::Header(format!("property {p} is a list"))),
            None => return Err(PlyError::Missing(format!("vertex property {p}"))),
        }
    }
    let count = vdef.count;
    if count > MAX_POINTS {
        return Err(PlyError::Data(format!(
            "{count} vertices is more than {MAX_POINTS}"
        )));
    }
    let binary = header.encoding != Encoding::Ascii;
    // Before reading, every element's declared count must fit in the file:
    // in binary at its properties' least size, in ASCII at two bytes (a
    // value and a line break) per element.
    for element in header.elements.values() {
        let min_bytes: usize = if binary {
            element
                .properties
                .values()
                .map(|p| match &p.data_type {
                    PropertyType::Scalar(t) => scalar_bytes(t),
                    PropertyType::List(t, _) => scalar_bytes(t),
                })
                .sum::<usize>()
                .max(1)
        } else {
            2
        };
        let count = element.count;
        if count.saturating_mul(min_bytes) > bytes.len() {
            return Err(PlyError::Data(format!(
                "the header declares {count} {} elements of at least {min_bytes} bytes, but the file has {} bytes",
                crate::limits::echo(&element.name),
                bytes.len()
            )));
        }
    }
    let has = |p: &str| vdef.properties.contains_key(p);
    let has_color =
        (has("red") || has("r")) && (has("green") || has("g")) && (has("blue") || has("b"));
    let has_pixels = has("px") && has("py");
    let has_labels = has("label") && has("instance");
    let mut vertices: Vec<Vertex> = Vec::new();
    let mut last_was_vertex = false;
    for (_, element) in header.elements.iter() {
        if element.name == "vertex" {
            vertices = parser
                .read_payload_for_element(&mut reader, element, &header)
                .map_err(|e| PlyError::Data(e.to_string()))?;
            last_was_vertex = true;
        } else {
            Parser::<DefaultElement>::new()
                .read_payload_for_element(&mut reader, element, &header)
                .map_err(|e| PlyError::Data(format!("element {}: {e}", element.name)))?;
            last_was_vertex = false;
        }
    }
    if vertices.len() != count {
        return Err(PlyError::Data(format!(
            "{} vertices read, {count} declared",
            vertices.len()
        )));
    }
    if binary && last_was_vertex {
        let pos = reader.into_inner().position() as usize;
        if pos != bytes.len() {
            return Err(PlyError::Data(format!(
                "{} bytes follow the {count} declared vertices",
                bytes.len() - pos
            )));
        }
    }
    let mut cloud = PointCloud {
        positions: Vec::with_capacity(count),
        ..Default::default()
    };
    for c in &header.comments {
        let words: Vec<&str> = c.split_whitespace().collect();
        if let ["origin", lat, lon] = words.as_slice() {
            if let (Ok(lat), Ok(lon)) = (lat.parse(), lon.parse()) {
                let ll = LatLon::new(lat, lon);
                if ll.is_valid() {
                    cloud.origin = Some(ll);
                }
            }
        }
    }
    for (i, v) in vertices.iter().enumerate() {
        if v.bad {
            return Err(PlyError::Data(format!(
                "vertex {i} has a label outside 0..=255"
            )));
        }
        cloud.positions.push(v.pos.map(|c| c as f32));
    }
    cloud.colors = if has_color {
        vertices.iter().map(|v| v.rgb).collect()
    } else {
        vec![[255, 255, 255]; count]
    };
    if has_pixels {
        cloud.pixels = vertices.iter().map(|v| v.pixel).collect();
    }
    let labels = has_labels.then(|| PointLabels {
        labels: vertices.iter().map(|v| v.label).collect(),
        instances: vertices.iter().map(|v| v.instance).collect(),
    });
    Ok((cloud, labels))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> PointCloud {
        PointCloud {
            origin: Some(LatLon::new(60.171634, 24.944295)),
            positions: vec![[1.0, 2.0, 3.0], [-4.5, 0.25, 1e-3], [100.0, -200.0, 12.5]],
            colors: vec![[255, 0, 0], [0, 255, 0], [1, 2, 3]],
            pixels: vec![[0, 0], [1000, 500], [3327, 1663]],
        }
    }

    fn sample_labels() -> PointLabels {
        PointLabels {
            labels: vec![1, 4, 0],
            instances: vec![-1, 17, -1],
        }
    }

    fn bytes_with(c: &PointCloud, labels: Option<&PointLabels>) -> Vec<u8> {
        let mut v = Vec::new();
        write_ply(c, labels, &mut v).unwrap();
        v
    }

    fn bytes(c: &PointCloud) -> Vec<u8> {
        bytes_with(c, Some(&sample_labels()))
    }

    #[test]
    fn binary_round_trip() {
        let c = sample();
        assert_eq!(read_ply(&bytes(&c)).unwrap(), (c, Some(sample_labels())));
        let plain = PointCloud {
            pixels: vec![],
            ..sample()
        };
        assert_eq!(read_ply(&bytes_with(&plain, None)).unwrap(), (plain, None));
        // Labels for another number of points are not written.
        let short = PointLabels {
            labels: vec![1],
            instances: vec![2],
        };
        assert_eq!(
            read_ply(&bytes_with(&sample(), Some(&short))).unwrap().1,
            None
        );
    }

    #[test]
    fn reads_ascii_and_big_endian_with_extra_properties_and_faces() {
        let ascii = "ply\nformat ascii 1.0\ncomment origin 60.0 25.0\nelement vertex 2\n\
            property double x\nproperty double y\nproperty double z\nproperty float nx\n\
            property uchar red\nproperty uchar green\nproperty uchar blue\n\
            element face 1\nproperty list uchar int vertex_indices\nend_header\n\
            1 2 3 0.5 10 20 30\n4 5 6 0.5 40 50 60\n2 0 1\n";
        let (c, labels) = read_ply(ascii.as_bytes()).unwrap();
        assert_eq!(c.positions, vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]);
        assert_eq!(c.colors[1], [40, 50, 60]);
        assert_eq!(c.origin, Some(LatLon::new(60.0, 25.0)));
        assert!(labels.is_none());
        let mut be = b"ply\nformat binary_big_endian 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n".to_vec();
        for v in [1.5f32, -2.0, 0.0] {
            be.extend_from_slice(&v.to_be_bytes());
        }
        let (c, _) = read_ply(&be).unwrap();
        assert_eq!(c.positions, vec![[1.5, -2.0, 0.0]]);
        assert_eq!(c.colors, vec![[255, 255, 255]]);
    }

    #[test]
    fn broken_files_are_errors() {
        let good = bytes(&sample());
        let err = |b: &[u8]| read_ply(b).unwrap_err().to_string();
        assert!(err(b"").contains("header"));
        assert!(err(b"not a ply file\n").contains("header"));
        // Truncated data.
        assert!(err(&good[..good.len() - 3]).contains("does not match"));
        // Trailing bytes.
        let mut long = good.clone();
        long.extend_from_slice(&[0; 7]);
        assert!(err(&long).contains("follow"));
        // A lying header: more vertices than the file holds.
        let text =
            String::from_utf8_lossy(&good).replace("element vertex 3", "element vertex 30000000");
        assert!(
            err(text.as_bytes()).contains("declares"),
            "{}",
            err(text.as_bytes())
        );
        // Missing properties.
        let no_z = "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n1 2\n";
        assert!(err(no_z.as_bytes()).contains("vertex property z"));
        let no_vertex = "ply\nformat ascii 1.0\nelement face 0\nproperty list uchar int vertex_indices\nend_header\n";
        assert!(err(no_vertex.as_bytes()).contains("vertex element"));
        // ASCII with a bad number and with too few lines.
        let bad_num = "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 two 3\n";
        assert!(read_ply(bad_num.as_bytes()).is_err());
        let short = "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n";
        assert!(read_ply(short.as_bytes()).is_err());
    }
}
