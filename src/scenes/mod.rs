//! The scene cache: a prepared panorama as a versioned file, and the
//! index of a store's scenes.
//!
//! Takes a [`PreparedPano`] (its cloud, labels, aligned footprints and
//! refined pose: all a frame loop needs of a panorama that does not depend
//! on the route) with its [`Provenance`]; gives the bytes of a scene file
//! ([`encode`]), and back ([`decode`]), refusing a truncated, corrupt or
//! stale one with a [`SceneFileError`] that says why. The route's overlay
//! layer is made from the decoded panorama when it is loaded
//! ([`crate::overlay::PanoLayer::build`], a few milliseconds), since it
//! depends on the route and the style. [`io`] reads and writes them in a
//! [`crate::store::Store`] (the edge); this module does no I/O.
//!
//! # The format (version [`FORMAT_VERSION`])
//!
//! All integers little-endian:
//!
//! | bytes | what |
//! | --- | --- |
//! | 8 | magic `WGSCENE\0` |
//! | 4 | format version (u32) |
//! | 4 | header length H (u32, at most [`MAX_HEADER_BYTES`]) |
//! | 8 | body length B (u64) |
//! | H | header: JSON ([`Header`]): provenance and the panorama's pose, ground, alignments |
//! | B | body: per point, in the cloud's order, each array whole before the next: positions (3 x f32), colours (3 x u8), source pixels (2 x u16, or none), labels (u8), instances (i32) |
//! | 4 | CRC-32 (IEEE) of everything before it |
//!
//! The header's `points` and `pixels` say how long the body must be; a
//! file whose lengths disagree is refused before anything is allocated
//! for it.

pub mod io;

use std::collections::BTreeMap;
use std::sync::Arc;

use glam::DVec3;
use serde::{Deserialize, Serialize};

use crate::cloud::{PointCloud, PointLabels};
use crate::frame::LatLon;
use crate::panorama::PanoramaPose;
use crate::segment::align::{Alignment, CommonMotion};
use crate::segment::{GroundPlane, Segmentation, StageTimes};
use crate::session::PreparedPano;

/// The file's first 8 bytes.
pub const MAGIC: &[u8; 8] = b"WGSCENE\0";
/// The format's version: a file of another is stale.
pub const FORMAT_VERSION: u32 = 1;
/// Longest header, bytes.
pub const MAX_HEADER_BYTES: u32 = 4 * 1024 * 1024;
/// Largest scene file read, bytes (a 32 M-point cloud at 24 bytes a
/// point, and its header).
pub const MAX_SCENE_BYTES: u64 = crate::limits::MAX_CLOUD_POINTS as u64 * 24 + 8 * 1024 * 1024;
/// The scene file's name ending.
pub const EXTENSION: &str = "wgscene";
/// Where a store keeps its index of scenes.
pub const INDEX_KEY: &str = "scenes/index.json";

const FIXED: usize = 8 + 4 + 4 + 8;
const TRAILER: usize = 4;
/// Bytes per point with and without the source pixels.
const POINT_BYTES: u64 = 12 + 3 + 1 + 4;
const PIXEL_BYTES: u64 = 4;

/// What a scene was made from and by: a scene made by another wayglass, for
/// another map, from other inputs or with other options is stale.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Provenance {
    /// wayglass's version ([`crate::VERSION`]).
    pub wayglass_version: String,
    /// SHA-256 (hex) of the OSM extract's bytes.
    pub map_sha256: String,
    /// Each input file (by its name) with its SHA-256 (hex); for a
    /// synthetic panorama, none (its site and options say what it is).
    pub inputs: BTreeMap<String, String>,
    /// The options it was prepared with.
    pub options: serde_json::Value,
}

/// What the scene's stale against: the wayglass and the map loading it.
#[derive(Debug, Clone, PartialEq)]
pub struct Expected {
    /// The loader's version.
    pub wayglass_version: String,
    /// The loader's map.
    pub map_sha256: String,
}

/// The panorama's part of the header.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PanoHeader {
    /// Its name (the panorama folder's, or the site's).
    pub name: String,
    /// Camera centre, ENU metres of the map.
    pub centre_enu: [f64; 3],
    /// Cloud samples per full turn.
    pub samples_per_turn: f64,
    /// The pose its cloud was built from.
    pub pose: PanoramaPose,
    /// The correction [`crate::session::refine_panorama_poses`] made.
    pub pose_correction: Option<CommonMotion>,
    /// The map origin its cloud is relative to.
    pub origin: Option<LatLon>,
    /// The ground its segmentation estimated.
    pub ground: GroundPlane,
    /// Points outlier removal dropped.
    pub outliers_removed: usize,
    /// Points with non-finite coordinates.
    pub non_finite: usize,
    /// The footprints moved onto its walls.
    pub alignments: Vec<Alignment>,
    /// The buildings its walls confirm where they are mapped.
    pub confirmed: Vec<usize>,
    /// Points in the body.
    pub points: usize,
    /// Whether the body carries each point's source pixel.
    pub pixels: bool,
}

/// A scene file's header.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Header {
    /// What it was made from and by.
    pub provenance: Provenance,
    /// The panorama.
    pub pano: PanoHeader,
}

/// A scene file, decoded.
#[derive(Debug, Clone)]
pub struct SceneFile {
    /// Its header.
    pub header: Header,
    /// The panorama, prepared.
    pub prepared: PreparedPano,
}

/// Why a scene file cannot be used. Each names the file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SceneFileError {
    /// Not a scene file.
    #[error("{file}: not a wayglass scene file (no WGSCENE header)")]
    NotScene {
        /// The file.
        file: String,
    },
    /// Shorter or longer than its header says.
    #[error("{file}: truncated or padded: {len} bytes, its header says {want}")]
    Length {
        /// The file.
        file: String,
        /// Its length.
        len: u64,
        /// What its lengths add up to.
        want: u64,
    },
    /// Its checksum does not match.
    #[error("{file}: corrupt: its checksum is {stored:08x}, its bytes give {computed:08x}")]
    Checksum {
        /// The file.
        file: String,
        /// The checksum stored.
        stored: u32,
        /// The checksum of its bytes.
        computed: u32,
    },
    /// Made by another wayglass or format version, or for another map.
    #[error("{file}: stale: {why}; prepare it again (wayglass prepare, or batch run)")]
    Stale {
        /// The file.
        file: String,
        /// What differs.
        why: String,
    },
    /// Its header or body is not what the format says.
    #[error("{file}: bad {what}: {why}")]
    Bad {
        /// The file.
        file: String,
        /// Which part.
        what: &'static str,
        /// Why.
        why: String,
    },
}

/// The bytes of a scene file for `prepared`, named `name`.
pub fn encode(prepared: &PreparedPano, name: &str, provenance: &Provenance) -> Vec<u8> {
    let seg = &prepared.segmentation;
    let c = &seg.cloud;
    let n = c.len();
    let pixels = c.pixels.len() == n && n > 0;
    let header = Header {
        provenance: provenance.clone(),
        pano: PanoHeader {
            name: name.to_owned(),
            centre_enu: prepared.centre_enu.to_array(),
            samples_per_turn: prepared.samples_per_turn,
            pose: prepared.pose,
            pose_correction: prepared.pose_correction,
            origin: c.origin,
            ground: seg.ground,
            outliers_removed: seg.outliers_removed,
            non_finite: seg.non_finite,
            alignments: seg.alignments.clone(),
            confirmed: seg.confirmed.clone(),
            points: n,
            pixels,
        },
    };
    // Serialising these plain structs cannot fail.
    let head = serde_json::to_vec(&header).unwrap_or_default();
    let body_len = body_bytes(n, pixels);
    let mut out = Vec::with_capacity(FIXED + head.len() + body_len as usize + TRAILER);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&(head.len() as u32).to_le_bytes());
    out.extend_from_slice(&body_len.to_le_bytes());
    out.extend_from_slice(&head);
    for p in &c.positions {
        for v in p {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    for i in 0..n {
        out.extend_from_slice(&c.colors.get(i).copied().unwrap_or([0; 3]));
    }
    if pixels {
        for p in &c.pixels {
            out.extend_from_slice(&p[0].to_le_bytes());
            out.extend_from_slice(&p[1].to_le_bytes());
        }
    }
    for i in 0..n {
        out.push(seg.labels.labels.get(i).copied().unwrap_or(0));
    }
    for i in 0..n {
        let v = seg.labels.instances.get(i).copied().unwrap_or(-1);
        out.extend_from_slice(&v.to_le_bytes());
    }
    let crc = crc32fast::hash(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    out
}

fn body_bytes(points: usize, pixels: bool) -> u64 {
    points as u64 * (POINT_BYTES + if pixels { PIXEL_BYTES } else { 0 })
}

fn le_u32(b: &[u8], at: usize) -> u32 {
    let mut a = [0u8; 4];
    a.copy_from_slice(&b[at..at + 4]);
    u32::from_le_bytes(a)
}

fn le_u64(b: &[u8], at: usize) -> u64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[at..at + 8]);
    u64::from_le_bytes(a)
}

/// Decodes a scene file's bytes (`file` names it in errors). Checks, in
/// order: the magic, the format version, the lengths, the checksum, the
/// header, then every label; nothing is allocated for the body before its
/// length is known to match the file's.
pub fn decode(bytes: &[u8], file: &str) -> Result<SceneFile, SceneFileError> {
    let file_s = || file.to_owned();
    if bytes.len() < FIXED + TRAILER || &bytes[..8] != MAGIC {
        return Err(SceneFileError::NotScene { file: file_s() });
    }
    let version = le_u32(bytes, 8);
    if version != FORMAT_VERSION {
        return Err(SceneFileError::Stale {
            file: file_s(),
            why: format!("format version {version}, this wayglass reads {FORMAT_VERSION}"),
        });
    }
    let head_len = le_u32(bytes, 12);
    if head_len > MAX_HEADER_BYTES {
        return Err(SceneFileError::Bad {
            file: file_s(),
            what: "header",
            why: format!("{head_len} bytes, over {MAX_HEADER_BYTES}"),
        });
    }
    let body_len = le_u64(bytes, 16);
    let want = (FIXED as u64 + TRAILER as u64)
        .saturating_add(head_len as u64)
        .saturating_add(body_len);
    if want != bytes.len() as u64 {
        return Err(SceneFileError::Length {
            file: file_s(),
            len: bytes.len() as u64,
            want,
        });
    }
    let (data, trailer) = bytes.split_at(bytes.len() - TRAILER);
    let stored = le_u32(trailer, 0);
    let computed = crc32fast::hash(data);
    if stored != computed {
        return Err(SceneFileError::Checksum {
            file: file_s(),
            stored,
            computed,
        });
    }
    let head = &data[FIXED..FIXED + head_len as usize];
    let header: Header = serde_json::from_slice(head).map_err(|e| SceneFileError::Bad {
        file: file_s(),
        what: "header",
        why: crate::limits::clip_message(&e.to_string()),
    })?;
    let p = &header.pano;
    if p.points > crate::limits::MAX_CLOUD_POINTS {
        return Err(SceneFileError::Bad {
            file: file_s(),
            what: "header",
            why: format!(
                "{} points, over {}",
                p.points,
                crate::limits::MAX_CLOUD_POINTS
            ),
        });
    }
    if body_bytes(p.points, p.pixels) != body_len {
        return Err(SceneFileError::Bad {
            file: file_s(),
            what: "body",
            why: format!(
                "{body_len} bytes, but {} points{} take {}",
                p.points,
                if p.pixels { " with pixels" } else { "" },
                body_bytes(p.points, p.pixels)
            ),
        });
    }
    let body = &data[FIXED + head_len as usize..];
    let segmentation = decode_body(body, &header, file)?;
    let finite = p.centre_enu.iter().all(|v| v.is_finite())
        && p.samples_per_turn.is_finite()
        && p.samples_per_turn > 0.0;
    if !finite {
        return Err(SceneFileError::Bad {
            file: file_s(),
            what: "header",
            why: "a centre or sampling that is not finite".into(),
        });
    }
    let prepared = PreparedPano {
        centre_enu: DVec3::from_array(p.centre_enu),
        segmentation: Arc::new(segmentation),
        samples_per_turn: p.samples_per_turn,
        pose: p.pose,
        pose_correction: p.pose_correction,
    };
    Ok(SceneFile { header, prepared })
}

fn decode_body(body: &[u8], header: &Header, file: &str) -> Result<Segmentation, SceneFileError> {
    let p = &header.pano;
    let n = p.points;
    let (pos, rest) = body.split_at(n * 12);
    let (col, rest) = rest.split_at(n * 3);
    let (pix, rest) = rest.split_at(if p.pixels { n * 4 } else { 0 });
    let (lab, ins) = rest.split_at(n);
    let f32_at = |b: &[u8], i: usize| f32::from_le_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
    let positions: Vec<[f32; 3]> = pos
        .chunks_exact(12)
        .map(|c| [f32_at(c, 0), f32_at(c, 4), f32_at(c, 8)])
        .collect();
    let colors: Vec<[u8; 3]> = col.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    let pixels: Vec<[u16; 2]> = pix
        .chunks_exact(4)
        .map(|c| {
            [
                u16::from_le_bytes([c[0], c[1]]),
                u16::from_le_bytes([c[2], c[3]]),
            ]
        })
        .collect();
    if let Some(i) = lab
        .iter()
        .position(|&l| crate::segment::Label::from_u8(l).is_none())
    {
        return Err(SceneFileError::Bad {
            file: file.to_owned(),
            what: "body",
            why: format!("point {i} has label {}, not one of 0-4", lab[i]),
        });
    }
    let instances: Vec<i32> = ins
        .chunks_exact(4)
        .map(|c| i32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    if let Some(i) = instances.iter().position(|&v| v < -1) {
        return Err(SceneFileError::Bad {
            file: file.to_owned(),
            what: "body",
            why: format!("point {i} has instance {}", instances[i]),
        });
    }
    Ok(Segmentation {
        cloud: PointCloud {
            origin: p.origin,
            positions,
            colors,
            pixels,
        },
        labels: PointLabels {
            labels: lab.to_vec(),
            instances,
        },
        ground: p.ground,
        outliers_removed: p.outliers_removed,
        non_finite: p.non_finite,
        alignments: p.alignments.clone(),
        confirmed: p.confirmed.clone(),
        times: StageTimes::default(),
    })
}

impl SceneFile {
    /// Refuses a scene made by another wayglass or for another map, or
    /// whose buildings and junctions are not the map's (`buildings` and
    /// `intersections`: the map's counts).
    pub fn check(
        &self,
        expected: &Expected,
        buildings: usize,
        intersections: usize,
        file: &str,
    ) -> Result<(), SceneFileError> {
        let pv = &self.header.provenance;
        let stale = |why: String| SceneFileError::Stale {
            file: file.to_owned(),
            why,
        };
        if pv.wayglass_version != expected.wayglass_version {
            return Err(stale(format!(
                "made by wayglass {}, this is {}",
                pv.wayglass_version, expected.wayglass_version
            )));
        }
        if pv.map_sha256 != expected.map_sha256 {
            return Err(stale(format!(
                "made for the map {}, this map is {}",
                short(&pv.map_sha256),
                short(&expected.map_sha256)
            )));
        }
        let seg = &self.prepared.segmentation;
        let bad = |why: String| SceneFileError::Bad {
            file: file.to_owned(),
            what: "body",
            why,
        };
        for (i, (&l, &inst)) in seg
            .labels
            .labels
            .iter()
            .zip(&seg.labels.instances)
            .enumerate()
        {
            let limit = match crate::segment::Label::from_u8(l) {
                Some(crate::segment::Label::Building) => buildings,
                Some(crate::segment::Label::Intersection) => intersections,
                _ => continue,
            };
            if inst >= 0 && inst as usize >= limit {
                return Err(bad(format!(
                    "point {i} names instance {inst}, the map has {limit}"
                )));
            }
        }
        let named = seg
            .alignments
            .iter()
            .map(|a| a.building)
            .chain(seg.confirmed.iter().copied());
        for b in named {
            if b >= buildings {
                return Err(bad(format!(
                    "building {b} aligned, the map has {buildings}"
                )));
            }
        }
        Ok(())
    }
}

fn short(h: &str) -> &str {
    h.get(..12).unwrap_or(h)
}

/// One scene in a store's index.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IndexEntry {
    /// Its key in the store.
    pub key: String,
    /// Its name.
    pub name: String,
    /// Where its panorama stands.
    pub site: LatLon,
}

/// A store's index of scenes (at [`INDEX_KEY`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneIndex {
    /// The format version of its scenes.
    pub format_version: u32,
    /// The wayglass that made them.
    pub wayglass_version: String,
    /// The map they were made for.
    pub map_sha256: String,
    /// The scenes, by key.
    pub scenes: Vec<IndexEntry>,
}

pub use crate::session::setup::sha256_hex;

/// A panorama to prepare into a scene: its name, the panorama, and the
/// SHA-256 of each file it was read from (none for a synthetic one).
pub struct TileInput {
    /// Its name (a folder's, or a site's).
    pub name: String,
    /// The panorama.
    pub panorama: crate::panorama::Panorama,
    /// Its files' names and SHA-256s.
    pub inputs: BTreeMap<String, String>,
}

/// A scene made by [`prepare_tile`].
#[derive(Debug, Clone)]
pub struct TileScene {
    /// Its name.
    pub name: String,
    /// Where its panorama's metadata puts it.
    pub site: LatLon,
    /// The content-addressed key it is kept under: `scenes/<hash>.wgscene`,
    /// the hash of its provenance.
    pub key: String,
    /// The scene file's bytes.
    pub bytes: Vec<u8>,
}

/// The tile a panorama standing at `site_enu` falls in: the grid square
/// of side `tile_m` metres (its panoramas are refined together).
pub fn tile_of(site_enu: glam::DVec2, tile_m: f64) -> (i64, i64) {
    (
        (site_enu.x / tile_m).floor() as i64,
        (site_enu.y / tile_m).floor() as i64,
    )
}

/// The options a scene is prepared with, as its provenance records them.
pub fn prepare_options() -> serde_json::Value {
    let c = crate::cloud::CloudOptions::default();
    serde_json::json!({
        "cloud": { "step": c.step, "max_range_m": c.max_range_m },
        "segment": "default",
        "refined_with_tile": true,
    })
}

/// Prepares a tile of panoramas together (each cloud built and segmented,
/// their poses corrected together by the buildings they saw,
/// [`crate::session::refine_panorama_poses`]) and encodes a scene file
/// for each, in the order given. `map_sha256`: the map's bytes' hash.
pub fn prepare_tile(
    map: &crate::map::Map,
    map_sha256: &str,
    tile: &[TileInput],
) -> Result<Vec<TileScene>, crate::session::PrepareError> {
    use crate::segment::{SegmentOptions, Segmenter};
    let options = crate::cloud::CloudOptions::default();
    let segmenter = Segmenter::new(map, &map.buildings, &SegmentOptions::default())?;
    let mut prepared = Vec::with_capacity(tile.len());
    for t in tile {
        prepared.push(crate::session::prepare_panorama(
            &t.panorama,
            map,
            &segmenter,
            &options,
        )?);
    }
    let panos: Vec<&crate::panorama::Panorama> = tile.iter().map(|t| &t.panorama).collect();
    crate::session::refine_panorama_poses(&mut prepared, &panos, map, &segmenter, &options)?;
    Ok(tile
        .iter()
        .zip(&prepared)
        .map(|(t, p)| {
            let provenance = Provenance {
                wayglass_version: crate::VERSION.to_owned(),
                map_sha256: map_sha256.to_owned(),
                inputs: t.inputs.clone(),
                options: serde_json::json!({
                    "prepare": prepare_options(),
                    "name": t.name,
                    "site": t.panorama.pose,
                    "tile": tile.iter().map(|o| &o.name).collect::<Vec<_>>(),
                }),
            };
            let key_src = serde_json::to_vec(&provenance).unwrap_or_default();
            TileScene {
                name: t.name.clone(),
                site: t.panorama.pose.pos,
                key: format!("scenes/{}.{EXTENSION}", &sha256_hex(&key_src)[..32]),
                bytes: encode(p, &t.name, &provenance),
            }
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scene() -> (PreparedPano, Provenance) {
        let n = 5;
        let seg = Segmentation {
            cloud: PointCloud {
                origin: Some(LatLon::new(60.17, 24.94)),
                positions: (0..n).map(|i| [i as f32 * 0.5, -1.25, 3.0]).collect(),
                colors: (0..n).map(|i| [i as u8, 2, 3]).collect(),
                pixels: (0..n).map(|i| [i as u16, 7]).collect(),
            },
            labels: PointLabels {
                labels: vec![0, 1, 2, 3, 4],
                instances: vec![-1, -1, -1, 0, 1],
            },
            ground: GroundPlane {
                a: 0.01,
                b: -0.02,
                c: 0.1,
                tolerance_m: 0.3,
                sigma_m: 0.05,
            },
            outliers_removed: 2,
            non_finite: 0,
            alignments: vec![],
            confirmed: vec![1],
            times: StageTimes::default(),
        };
        let p = PreparedPano {
            centre_enu: DVec3::new(1.0 / 3.0, 2.0, 2.5),
            segmentation: Arc::new(seg),
            samples_per_turn: 512.0,
            pose: PanoramaPose {
                pos: LatLon::new(60.1700001, 24.9400002),
                heading_deg: 91.25,
                camera_height_m: 2.5,
            },
            pose_correction: None,
        };
        let pv = Provenance {
            wayglass_version: crate::VERSION.into(),
            map_sha256: "ab".repeat(32),
            inputs: BTreeMap::from([("pano.png".into(), "cd".repeat(32))]),
            options: serde_json::json!({"x": 1}),
        };
        (p, pv)
    }

    #[test]
    fn a_scene_comes_back_as_it_went() {
        let (p, pv) = scene();
        let bytes = encode(&p, "pano_000", &pv);
        // 24 fixed bytes, the header, 5 points of 24 bytes, the checksum.
        let head = le_u32(&bytes, 12) as usize;
        assert_eq!(bytes.len(), 24 + head + 5 * 24 + 4);
        let back = decode(&bytes, "t.wgscene").unwrap();
        let (a, b) = (&back.prepared.segmentation, &p.segmentation);
        assert_eq!(a.cloud, b.cloud);
        assert_eq!(a.labels, b.labels);
        assert_eq!(a.ground, b.ground);
        assert_eq!(a.confirmed, b.confirmed);
        assert_eq!(back.prepared.centre_enu, p.centre_enu);
        assert_eq!(back.prepared.pose, p.pose);
        assert_eq!(back.header.provenance, pv);
        // Encoding is deterministic.
        assert_eq!(encode(&back.prepared, "pano_000", &pv), bytes);
    }

    #[test]
    fn broken_copies_are_refused_with_why() {
        let (p, pv) = scene();
        let good = encode(&p, "pano_000", &pv);
        let name = "s/x.wgscene";
        let cases: Vec<(Vec<u8>, &str)> = vec![
            (good[..good.len() - 1].to_vec(), "truncated"),
            (good[..10].to_vec(), "not a wayglass scene"),
            ([good.clone(), vec![0]].concat(), "truncated or padded"),
            (
                {
                    let mut b = good.clone();
                    let at = b.len() - 20;
                    b[at] ^= 1;
                    b
                },
                "corrupt",
            ),
            (
                {
                    let mut b = good.clone();
                    b[8] = 9;
                    b
                },
                "format version 9",
            ),
            (
                {
                    let mut b = good.clone();
                    b[0] = b'X';
                    b
                },
                "not a wayglass scene",
            ),
            (
                {
                    let mut b = good.clone();
                    b[12..16].copy_from_slice(&u32::MAX.to_le_bytes());
                    b
                },
                "bad header",
            ),
            (
                {
                    // A body length that overflows with the header's.
                    let mut b = good.clone();
                    b[16..24].copy_from_slice(&u64::MAX.to_le_bytes());
                    b
                },
                "truncated or padded",
            ),
        ];
        for (bytes, why) in cases {
            let e = decode(&bytes, name).unwrap_err().to_string();
            assert!(e.contains(name) && e.contains(why), "{why}: {e}");
        }
    }

    /// A copy whose checksum is made good again but whose content lies.
    fn resealed(mut b: Vec<u8>, edit: impl FnOnce(&mut Vec<u8>)) -> Vec<u8> {
        b.truncate(b.len() - 4);
        edit(&mut b);
        let crc = crc32fast::hash(&b);
        b.extend_from_slice(&crc.to_le_bytes());
        b
    }

    #[test]
    fn lies_under_a_good_checksum_are_refused() {
        let (p, pv) = scene();
        let good = encode(&p, "pano_000", &pv);
        let head = le_u32(&good, 12) as usize;
        let label_at = 24 + head + 5 * 12 + 5 * 3 + 5 * 4;
        let bad_label = resealed(good.clone(), |b| b[label_at] = 9);
        let e = decode(&bad_label, "f").unwrap_err().to_string();
        assert!(e.contains("label 9"), "{e}");
        let bad_instance = resealed(good.clone(), |b| {
            let at = label_at + 5;
            b[at..at + 4].copy_from_slice(&(-7i32).to_le_bytes());
        });
        let e = decode(&bad_instance, "f").unwrap_err().to_string();
        assert!(e.contains("instance -7"), "{e}");
        let bad_json = resealed(good.clone(), |b| b[24] = b'[');
        let e = decode(&bad_json, "f").unwrap_err().to_string();
        assert!(e.contains("bad header"), "{e}");
        // More points claimed than the body holds.
        let text = String::from_utf8(good[24..24 + head].to_vec()).unwrap();
        let more = text.replace("\"points\":5", "\"points\":6");
        let lying = resealed([&good[..24], &[0; 4]].concat(), |b| {
            b[12..16].copy_from_slice(&(more.len() as u32).to_le_bytes());
            b.extend_from_slice(more.as_bytes());
            b.extend_from_slice(&good[24 + head..good.len() - 4]);
        });
        let e = decode(&lying, "f").unwrap_err().to_string();
        assert!(e.contains("bad body") && e.contains("6 points"), "{e}");
    }

    #[test]
    fn a_scene_for_another_map_or_wayglass_is_stale() {
        let (p, pv) = scene();
        let s = decode(&encode(&p, "p", &pv), "f").unwrap();
        let ok = Expected {
            wayglass_version: crate::VERSION.into(),
            map_sha256: "ab".repeat(32),
        };
        s.check(&ok, 2, 1, "f").unwrap();
        let other_map = Expected {
            map_sha256: "ef".repeat(32),
            ..ok.clone()
        };
        let e = s.check(&other_map, 2, 1, "f").unwrap_err().to_string();
        assert!(
            e.contains("stale") && e.contains("another map") || e.contains("made for the map"),
            "{e}"
        );
        let other_version = Expected {
            wayglass_version: "0.0.0".into(),
            ..ok.clone()
        };
        let e = s.check(&other_version, 2, 1, "f").unwrap_err().to_string();
        assert!(e.contains("stale") && e.contains("made by wayglass"), "{e}");
        // A building index past the map's.
        let e = s.check(&ok, 1, 1, "f").unwrap_err().to_string();
        assert!(e.contains("instance 1") || e.contains("building 1"), "{e}");
    }
}
