//! The Street View depth-map string: decoder and encoder.
//!
//! Takes the base64 text (URL-safe or standard alphabet, with or without
//! padding, raw or zlib-wrapped) and gives a [`PlaneDepthMap`]: a small
//! equirectangular grid whose cells name one of a few hundred planes. The
//! layout is in `docs/streetview-depth-format.md` (header, index grid, plane
//! list, all little-endian); every size is checked against the buffer and
//! against the limits below before anything is allocated.
//!
//! The planes live in the format's own frame: `x` points right of the
//! panorama's heading, `-y` along it, `z` down ([`plane_frame_from_enu`]).
//! The decoder's index grid is mirrored relative to the image; this module
//! stores it image-aligned, so cell `(x, y)` covers the same directions as
//! the image columns and rows at the same fractions.

use std::io::Read;

use base64::engine::{DecodePaddingMode, GeneralPurpose, GeneralPurposeConfig};
use base64::Engine;
use glam::{DVec2, DVec3};

/// Largest grid accepted (cells): 4096 x 2048.
pub const MAX_CELLS: usize = 4096 * 2048;
/// Largest plane count accepted. Indices are bytes, so at most 255 planes
/// can be referenced; real data has a few hundred at most.
pub const MAX_PLANES: usize = 4096;
/// Largest decoded (inflated) size accepted.
pub const MAX_BYTES: usize = 9 + MAX_CELLS + 16 * MAX_PLANES;

/// A plane `n . x = d` in the format's frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    /// Unit normal.
    pub normal: [f32; 3],
    /// Distance from the camera.
    pub d: f32,
}

/// A depth map made of planes: each cell names a plane (0: none, the sky).
#[derive(Debug, Clone, PartialEq)]
pub struct PlaneDepthMap {
    /// Grid width (cells).
    pub width: u32,
    /// Grid height (cells).
    pub height: u32,
    /// Plane index per cell, row by row from the top, image-aligned
    /// (column `x` covers the image columns at the same fraction of the
    /// width). Index `i > 0` names `planes[i]`; index 0 means no plane, as
    /// the format has it.
    pub indices: Vec<u8>,
    /// The planes; `planes[0]` is a placeholder that index 0 never uses.
    pub planes: Vec<Plane>,
}

/// What is wrong with a depth-map string.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GsvError {
    /// Empty text.
    #[error("the depth map is not base64: the text is empty")]
    Empty,
    /// Longer than any depth map the decoder takes.
    #[error("the depth map is not base64: {0} characters is more than a depth map of at most {MAX_BYTES} bytes")]
    TooLong(usize),
    /// Not base64.
    #[error("the depth map is not base64")]
    Base64(#[from] base64::DecodeError),
    /// A zlib stream that does not inflate.
    #[error("the depth map's zlib stream is corrupt or truncated: {0}")]
    Zlib(std::io::ErrorKind),
    /// A zlib stream that inflates past the limit.
    #[error("the depth map's zlib stream inflates to more than {MAX_BYTES} bytes")]
    ZlibTooLarge,
    /// The header or the data is inconsistent.
    #[error("bad depth map: {0}")]
    Layout(String),
}

fn layout(s: impl Into<String>) -> GsvError {
    GsvError::Layout(s.into())
}

/// The format's frame for a panorama heading: `x` right of the heading,
/// `-y` along it, `z` down.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlaneFrame {
    forward: DVec2,
    right: DVec2,
}

impl PlaneFrame {
    /// The frame of a panorama whose centre column faces `heading_deg`.
    pub fn new(heading_deg: f64) -> Self {
        Self {
            forward: crate::frame::dir_from_bearing(heading_deg),
            right: crate::frame::dir_from_bearing(heading_deg + 90.0),
        }
    }

    /// An ENU vector in the format's frame.
    #[inline]
    pub fn from_enu(&self, v: DVec3) -> DVec3 {
        let h = DVec2::new(v.x, v.y);
        DVec3::new(h.dot(self.right), -h.dot(self.forward), -v.z)
    }
}

/// The format's frame from ENU: `x` right of the heading, `-y` along it,
/// `z` down.
pub fn plane_frame_from_enu(v: DVec3, heading_deg: f64) -> DVec3 {
    PlaneFrame::new(heading_deg).from_enu(v)
}

/// The ray of decoder cell `(x, y)` in the format's frame, as the format
/// document gives it (pixel centres). Decoder column `x` is image column
/// `W - 1 - x`.
pub fn decoder_ray(x: u32, y: u32, width: u32, height: u32) -> DVec3 {
    let (w, h) = (width as f64, height as f64);
    let theta = (h - y as f64 - 0.5) / h * std::f64::consts::PI;
    let phi = (w - x as f64 - 0.5) / w * 2.0 * std::f64::consts::PI + std::f64::consts::FRAC_PI_2;
    DVec3::new(
        theta.sin() * phi.cos(),
        theta.sin() * phi.sin(),
        theta.cos(),
    )
}

/// Decodes the base64 text into bytes, accepting both alphabets, missing
/// padding and whitespace.
fn base64_bytes(text: &str) -> Result<Vec<u8>, GsvError> {
    let cleaned: String = text
        .chars()
        .filter(|c| !c.is_whitespace() && *c != '=')
        .map(|c| match c {
            '-' => '+',
            '_' => '/',
            c => c,
        })
        .collect();
    if cleaned.is_empty() {
        return Err(GsvError::Empty);
    }
    if cleaned.len() / 4 * 3 > 2 * MAX_BYTES {
        return Err(GsvError::TooLong(cleaned.len()));
    }
    let engine = GeneralPurpose::new(
        &base64::alphabet::STANDARD,
        GeneralPurposeConfig::new().with_decode_padding_mode(DecodePaddingMode::RequireNone),
    );
    Ok(engine.decode(cleaned.as_bytes())?)
}

/// Inflates a zlib stream with a size limit.
fn inflate(bytes: &[u8]) -> Result<Vec<u8>, GsvError> {
    let mut out = Vec::new();
    flate2::read::ZlibDecoder::new(bytes)
        .take(MAX_BYTES as u64 + 1)
        .read_to_end(&mut out)
        .map_err(|e| GsvError::Zlib(e.kind()))?;
    if out.len() > MAX_BYTES {
        return Err(GsvError::ZlibTooLarge);
    }
    Ok(out)
}

fn u16_at(b: &[u8], i: usize) -> u16 {
    u16::from_le_bytes([b[i], b[i + 1]])
}

fn f32_at(b: &[u8], i: usize) -> f32 {
    f32::from_le_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]])
}

impl PlaneDepthMap {
    /// Decodes a depth-map string.
    pub fn decode(text: &str) -> Result<Self, GsvError> {
        let bytes = base64_bytes(text)?;
        // A zlib stream starts with 0x78 and inflates cleanly; raw data
        // starts with the header size (8 or 9).
        let raw = if bytes.first() == Some(&0x78) {
            inflate(&bytes)?
        } else {
            bytes
        };
        Self::from_raw(&raw)
    }

    /// Parses the raw (inflated) layout.
    pub fn from_raw(b: &[u8]) -> Result<Self, GsvError> {
        if b.len() < 9 {
            return Err(layout(format!(
                "{} bytes is too short for the 9-byte header",
                b.len()
            )));
        }
        let header_size = b[0] as usize;
        let n_planes = u16_at(b, 1) as usize;
        let width = u16_at(b, 3) as usize;
        let height = u16_at(b, 5) as usize;
        let offset = u16_at(b, 7) as usize;
        if header_size < 8 {
            return Err(layout(format!("header size {header_size} is below 8")));
        }
        if offset < 8 {
            return Err(layout(format!(
                "index offset {offset} points into the header"
            )));
        }
        if width == 0 || height == 0 {
            return Err(layout(format!("the grid is {width} x {height}")));
        }
        let cells = width * height;
        if cells > MAX_CELLS {
            return Err(layout(format!(
                "the grid is {width} x {height}, more than {MAX_CELLS} cells"
            )));
        }
        if n_planes > MAX_PLANES {
            return Err(layout(format!(
                "{n_planes} planes is more than {MAX_PLANES}"
            )));
        }
        let planes_at = offset + cells;
        let end = planes_at + 16 * n_planes;
        if end > b.len() {
            return Err(layout(format!(
                "the header says {width} x {height} cells and {n_planes} planes from byte {offset}, \
                 {end} bytes in all, but the data has {}",
                b.len()
            )));
        }
        let mut planes = Vec::with_capacity(n_planes.max(1));
        for i in 0..n_planes {
            let at = planes_at + 16 * i;
            let p = Plane {
                normal: [f32_at(b, at), f32_at(b, at + 4), f32_at(b, at + 8)],
                d: f32_at(b, at + 12),
            };
            if !(p.normal.iter().all(|v| v.is_finite()) && p.d.is_finite()) {
                return Err(layout(format!("plane {i} is not finite")));
            }
            planes.push(p);
        }
        if planes.is_empty() {
            planes.push(Plane {
                normal: [0.0, 0.0, 1.0],
                d: 0.0,
            });
        }
        let mut indices = vec![0u8; cells];
        for y in 0..height {
            for x in 0..width {
                let idx = b[offset + y * width + x];
                if idx as usize >= n_planes.max(1) && idx != 0 {
                    return Err(layout(format!(
                        "cell ({x}, {y}) names plane {idx}, but there are {n_planes}"
                    )));
                }
                // Mirror into image alignment.
                indices[y * width + (width - 1 - x)] = idx;
            }
        }
        Ok(Self {
            width: width as u32,
            height: height as u32,
            indices,
            planes,
        })
    }

    /// The raw layout (header of 8 bytes with the overlapping offset byte
    /// when the first cell is sky, as real data has it; else 9).
    pub fn to_raw(&self) -> Vec<u8> {
        let (w, h) = (self.width as usize, self.height as usize);
        let mut decoder_order = vec![0u8; w * h];
        for y in 0..h {
            for x in 0..w {
                decoder_order[y * w + x] = self.indices[y * w + (w - 1 - x)];
            }
        }
        let header = if decoder_order.first() == Some(&0) {
            8
        } else {
            9
        };
        let mut out = Vec::with_capacity(header + w * h + 16 * self.planes.len());
        out.push(header as u8);
        out.extend_from_slice(&(self.planes.len() as u16).to_le_bytes());
        out.extend_from_slice(&(self.width as u16).to_le_bytes());
        out.extend_from_slice(&(self.height as u16).to_le_bytes());
        out.push(header as u8);
        if header == 9 {
            out.push(0);
        }
        // With header 8, the offset's high byte is the first index (0).
        out.extend_from_slice(&decoder_order);
        for p in &self.planes {
            for v in p.normal {
                out.extend_from_slice(&v.to_le_bytes());
            }
            out.extend_from_slice(&p.d.to_le_bytes());
        }
        out
    }

    /// Encodes as Street View serves it: zlib-wrapped, URL-safe base64
    /// without padding.
    pub fn encode(&self) -> String {
        use std::io::Write;
        let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::default());
        let _ = z.write_all(&self.to_raw());
        let bytes = z.finish().unwrap_or_default();
        base64::engine::general_purpose::URL_SAFE_NO_PAD.encode(bytes)
    }

    /// Depth along a unit ray given in the format's frame, for the plane of
    /// image-aligned cell `(x, y)`; `None` for sky or a ray parallel to the
    /// plane.
    pub fn depth_along(&self, x: u32, y: u32, ray: DVec3) -> Option<f64> {
        let idx = *self.indices.get((y * self.width + x) as usize)? as usize;
        if idx == 0 {
            return None;
        }
        let p = self.planes.get(idx)?;
        let n = DVec3::new(p.normal[0] as f64, p.normal[1] as f64, p.normal[2] as f64);
        let denom = ray.dot(n);
        if denom.abs() < 1e-9 {
            return None;
        }
        let t = (p.d as f64 / denom).abs();
        t.is_finite().then_some(t)
    }

    /// Depth per cell (metres, image-aligned; infinity for sky), as the
    /// format's decoders compute it.
    pub fn to_depth_grid(&self) -> Vec<f32> {
        let (w, h) = (self.width, self.height);
        let mut out = vec![f32::INFINITY; (w * h) as usize];
        for y in 0..h {
            for x in 0..w {
                let ray = decoder_ray(x, y, w, h);
                let xi = w - 1 - x;
                if let Some(t) = self.depth_along(xi, y, ray) {
                    out[(y * w + xi) as usize] = t as f32;
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A box room around the camera: walls 10 m north, 5 m east, 20 m
    /// south, 8 m west, a floor 2.5 m below; heading 0.
    fn box_room(w: u32, h: u32) -> (PlaneDepthMap, impl Fn(DVec3) -> f64) {
        // Planes in the format's frame (x right = east, -y = north, z down).
        let planes = vec![
            Plane {
                normal: [0.0, 0.0, 1.0],
                d: 0.0,
            }, // placeholder
            Plane {
                normal: [0.0, -1.0, 0.0],
                d: 10.0,
            }, // north wall
            Plane {
                normal: [1.0, 0.0, 0.0],
                d: 5.0,
            }, // east wall
            Plane {
                normal: [0.0, 1.0, 0.0],
                d: 20.0,
            }, // south wall
            Plane {
                normal: [-1.0, 0.0, 0.0],
                d: 8.0,
            }, // west wall
            Plane {
                normal: [0.0, 0.0, 1.0],
                d: 2.5,
            }, // floor
        ];
        // The true depth of an ENU direction.
        let truth = |d: DVec3| -> f64 {
            let mut best = f64::INFINITY;
            for (comp, dist) in [
                (d.y, 10.0),
                (d.x, 5.0),
                (-d.y, 20.0),
                (-d.x, 8.0),
                (-d.z, 2.5),
            ] {
                if comp > 1e-12 {
                    best = best.min(dist / comp);
                }
            }
            best
        };
        let mut indices = vec![0u8; (w * h) as usize];
        for y in 0..h {
            for x in 0..w {
                let d = crate::panorama::dir_enu(x as f64 + 0.5, y as f64 + 0.5, w, h, 0.0);
                if d.z > 0.3 {
                    continue; // open sky above
                }
                let hits = [
                    (d.y, 10.0, 1),
                    (d.x, 5.0, 2),
                    (-d.y, 20.0, 3),
                    (-d.x, 8.0, 4),
                    (-d.z, 2.5, 5),
                ];
                let mut best = (f64::INFINITY, 0u8);
                for (comp, dist, i) in hits {
                    if comp > 1e-12 && dist / comp < best.0 {
                        best = (dist / comp, i);
                    }
                }
                indices[(y * w + x) as usize] = best.1;
            }
        }
        (
            PlaneDepthMap {
                width: w,
                height: h,
                indices,
                planes,
            },
            truth,
        )
    }

    #[test]
    fn decoded_depth_matches_the_known_box() {
        let (map, truth) = box_room(512, 256);
        let text = map.encode();
        let back = PlaneDepthMap::decode(&text).unwrap();
        assert_eq!(back, map);
        let grid = back.to_depth_grid();
        let mut checked = 0;
        for y in 0..256 {
            for x in 0..512 {
                let d = crate::panorama::dir_enu(x as f64 + 0.5, y as f64 + 0.5, 512, 256, 0.0);
                let got = grid[(y * 512 + x) as usize] as f64;
                if d.z > 0.3 {
                    assert!(got.is_infinite());
                    continue;
                }
                let want = truth(d);
                assert!(
                    (got - want).abs() < 1e-4 * want.max(1.0),
                    "({x},{y}): {got} vs {want}"
                );
                checked += 1;
            }
        }
        assert!(checked > 70_000, "{checked}");
    }

    #[test]
    fn accepts_both_alphabets_padding_and_raw() {
        let (map, _) = box_room(64, 32);
        let raw = map.to_raw();
        let std_padded = base64::engine::general_purpose::STANDARD.encode(&raw);
        let url = base64::engine::general_purpose::URL_SAFE_NO_PAD.encode(&raw);
        assert_eq!(PlaneDepthMap::decode(&std_padded).unwrap(), map);
        assert_eq!(PlaneDepthMap::decode(&url).unwrap(), map);
        // Whitespace from a JSON dump or a line-wrapped file is ignored.
        let wrapped: String = url
            .as_bytes()
            .chunks(76)
            .map(|c| std::str::from_utf8(c).unwrap().to_owned() + "\n")
            .collect();
        assert_eq!(PlaneDepthMap::decode(&wrapped).unwrap(), map);
    }

    #[test]
    fn header_follows_the_offset_field_not_eight() {
        let (map, _) = box_room(64, 32);
        let mut raw = map.to_raw();
        // Real data: header size 8 with the offset's high byte the first
        // index. Move the grid to offset 12 with four padding bytes.
        assert_eq!(raw[0], 8);
        raw[7] = 12;
        let tail = raw.split_off(8);
        raw.extend_from_slice(&[0, 0, 0, 0]);
        raw.extend_from_slice(&tail);
        raw[8] = 0;
        assert_eq!(PlaneDepthMap::from_raw(&raw).unwrap(), map);
    }

    #[test]
    fn broken_depth_maps_are_errors() {
        let (map, _) = box_room(64, 32);
        let raw = map.to_raw();
        let b64 = |b: &[u8]| base64::engine::general_purpose::URL_SAFE_NO_PAD.encode(b);
        let err = |t: &str| PlaneDepthMap::decode(t).unwrap_err().to_string();
        assert!(err("").contains("empty"));
        assert!(err("not base64 at all!*").contains("not base64"));
        // Truncated zlib.
        let z = map.encode();
        assert!(
            err(&z[..z.len() / 2]).contains("zlib"),
            "{}",
            err(&z[..z.len() / 2])
        );
        // A header that overruns the buffer.
        assert!(err(&b64(&raw[..raw.len() - 1])).contains("but the data has"));
        // A plane index >= the plane count.
        let mut bad = raw.clone();
        bad[100] = 200;
        assert!(err(&b64(&bad)).contains("names plane 200"));
        // Zero and absurd sizes.
        let mut bad = raw.clone();
        bad[3] = 0;
        bad[4] = 0;
        assert!(err(&b64(&bad)).contains("0 x 32"));
        let mut bad = raw.clone();
        bad[3..7].copy_from_slice(&[0xff, 0xff, 0xff, 0xff]);
        assert!(err(&b64(&bad)).contains("more than"));
        let mut bad = raw.clone();
        bad[1..3].copy_from_slice(&[0xff, 0xff]);
        assert!(err(&b64(&bad)).contains("planes is more than"));
        assert!(err(&b64(&raw[..5])).contains("too short"));
        // Non-finite planes.
        let mut bad = raw.clone();
        let at = bad.len() - 4;
        bad[at..].copy_from_slice(&f32::NAN.to_le_bytes());
        assert!(err(&b64(&bad)).contains("not finite"));
    }

    #[test]
    fn frame_of_the_format() {
        // Heading 0: east is +x, north is -y, down is +z.
        let e = plane_frame_from_enu(DVec3::X, 0.0);
        assert!((e - DVec3::X).length() < 1e-12);
        let n = plane_frame_from_enu(DVec3::Y, 0.0);
        assert!((n + DVec3::Y).length() < 1e-12);
        assert!((plane_frame_from_enu(-DVec3::Z, 0.0) - DVec3::Z).length() < 1e-12);
        // The decoder's ray of image column x agrees with the panorama
        // convention at any heading.
        for heading in [0.0, 90.0, 200.0] {
            for (xi, y) in [(0u32, 10u32), (100, 60), (255, 127), (511, 200)] {
                let enu =
                    crate::panorama::dir_enu(xi as f64 + 0.5, y as f64 + 0.5, 512, 256, heading);
                let ray = decoder_ray(511 - xi, y, 512, 256);
                assert!((plane_frame_from_enu(enu, heading) - ray).length() < 1e-9);
            }
        }
    }
}
