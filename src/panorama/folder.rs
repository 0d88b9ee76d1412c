//! Panorama folders on disk: `pano.json` with the image, depth and truth.
//!
//! Takes a directory, gives a [`Panorama`] (and the truth image when the
//! folder is synthetic); writes generated panoramas the same way. A folder
//! holds:
//!
//! - `pano.json`: `lat`, `lon`, `heading_deg` (required), `camera_height_m`
//!   (default 2.5), file names and sizes, the map origin and the truth
//!   legend (see [`PanoMeta`]);
//! - the RGB image (`pano.png` or `pano.jpg`, 2:1);
//! - the depth: `depth.gsv.txt` (a Street View depth-map string) and/or
//!   `depth.png` (16-bit grayscale, millimetres, 0 = none);
//! - for synthetic folders, `truth.png` (16-bit label image; its legend in
//!   `pano.json` and in the PNG's `legend` text chunk).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::depth::{depth_from_png, gray16_from_png, DepthImageError};
use super::gsv::{GsvError, PlaneDepthMap};
use super::{DepthMap, Panorama, PanoramaError, PanoramaPose};
use crate::frame::LatLon;
use crate::map::OsmId;

/// Largest image accepted (pixels), checked before decoding.
pub use crate::limits::MAX_IMAGE_PIXELS;

/// The contents of `pano.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PanoMeta {
    /// Latitude of the camera, degrees.
    pub lat: f64,
    /// Longitude of the camera, degrees.
    pub lon: f64,
    /// Heading of the image's centre column, degrees clockwise from north.
    pub heading_deg: f64,
    /// Camera height above the ground, metres.
    #[serde(default = "default_camera_height")]
    pub camera_height_m: f64,
    /// The image's file name.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub image: Option<String>,
    /// The image's size `[width, height]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub image_size: Option<[u32; 2]>,
    /// The depth PNG's file name.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depth_png: Option<String>,
    /// The depth PNG's size.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depth_png_size: Option<[u32; 2]>,
    /// The Street View depth string's file name.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depth_gsv: Option<String>,
    /// The Street View depth grid's size.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depth_gsv_size: Option<[u32; 2]>,
    /// The truth image's file name.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub truth: Option<String>,
    /// Truth value -> `"sky"`, `"ground"`, `"street"`, `"intersection:<id>"`
    /// or a building's OSM id (`"w123"`, `"r456"`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub truth_legend: Option<BTreeMap<String, String>>,
    /// The origin `[lat, lon]` of the map frame the truth's intersection ids
    /// refer to.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub map_origin: Option<[f64; 2]>,
    /// Depth cells that lost their plane to the format's 255-plane limit.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gsv_dropped_cells: Option<usize>,
    /// What wrote the folder.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub generator: Option<String>,
}

impl PanoMeta {
    /// A warning when the folder `dir` was made for a map whose origin is
    /// not `origin` (its truth's intersection ids are then another map's;
    /// the panorama is still placed by its own latitude and longitude).
    pub fn other_origin_warning(&self, dir: &Path, origin: LatLon) -> Option<String> {
        let [lat, lon] = self.map_origin?;
        ((lat - origin.lat).abs() > 1e-9 || (lon - origin.lon).abs() > 1e-9).then(|| {
            format!(
                "{} was made for a map with origin {lat},{lon}; placing it by its own lat/lon",
                dir.display()
            )
        })
    }
}

fn default_camera_height() -> f64 {
    2.5
}

/// One truth class as files name it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum TruthClass {
    /// Sky.
    Sky,
    /// Ground off the streets.
    Ground,
    /// A street outside intersections.
    Street,
    /// Intersection `id` of the map.
    Intersection(usize),
    /// A building.
    Building(OsmId),
}

impl TruthClass {
    /// Parses a legend entry.
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "sky" => Some(Self::Sky),
            "ground" => Some(Self::Ground),
            "street" => Some(Self::Street),
            _ => {
                if let Some(id) = s.strip_prefix("intersection:") {
                    id.parse().ok().map(Self::Intersection)
                } else {
                    s.parse().ok().map(Self::Building)
                }
            }
        }
    }
}

impl std::fmt::Display for TruthClass {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Sky => write!(f, "sky"),
            Self::Ground => write!(f, "ground"),
            Self::Street => write!(f, "street"),
            Self::Intersection(i) => write!(f, "intersection:{i}"),
            Self::Building(id) => write!(f, "{id}"),
        }
    }
}

/// A truth image: a class per image pixel.
#[derive(Debug, Clone, PartialEq)]
pub struct TruthImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Value per pixel.
    pub values: Vec<u16>,
    /// Value -> class.
    pub legend: BTreeMap<u16, TruthClass>,
}

impl TruthImage {
    /// The class at pixel `(x, y)`.
    pub fn class_at(&self, x: u32, y: u32) -> Option<TruthClass> {
        if x >= self.width || y >= self.height {
            return None;
        }
        self.legend
            .get(&self.values[(y * self.width + x) as usize])
            .copied()
    }
}

/// A panorama folder read from disk.
#[derive(Debug, Clone)]
pub struct LoadedPano {
    /// The folder.
    pub dir: PathBuf,
    /// Its metadata.
    pub meta: PanoMeta,
    /// The panorama.
    pub panorama: Panorama,
    /// The truth, for synthetic folders.
    pub truth: Option<TruthImage>,
}

/// Which depth of a folder to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DepthChoice {
    /// The Street View string if there is one, else the PNG.
    #[default]
    Auto,
    /// `depth.gsv.txt`.
    Gsv,
    /// `depth.png`.
    Png,
}

/// What is wrong with a panorama folder.
#[derive(Debug, thiserror::Error)]
pub enum FolderError {
    /// A file could not be read, or is past its limit.
    #[error(transparent)]
    Read(#[from] crate::limits::ReadError),
    /// A file could not be written (or a folder read).
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// `pano.json` is malformed or misses a field.
    #[error("{path}: {reason}")]
    Meta {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// The image could not be decoded.
    #[error("{path}: not a readable image: {reason}")]
    Image {
        /// The file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// A depth PNG problem.
    #[error("{path}: {source}")]
    DepthImage {
        /// The file.
        path: PathBuf,
        /// The error.
        source: DepthImageError,
    },
    /// A depth string problem.
    #[error("{path}: {source}")]
    Gsv {
        /// The file.
        path: PathBuf,
        /// The error.
        source: GsvError,
    },
    /// The panorama itself is inconsistent.
    #[error("{path}: {source}")]
    Panorama {
        /// The folder.
        path: PathBuf,
        /// The error.
        source: PanoramaError,
    },
    /// No depth in the folder.
    #[error("{0}: no depth (neither depth.gsv.txt nor depth.png, or not the one asked for)")]
    NoDepth(PathBuf),
}

fn read(path: &Path, max_bytes: u64, what: &'static str) -> Result<Vec<u8>, FolderError> {
    Ok(crate::limits::read_file(path, max_bytes, what)?)
}

/// `dir` joined with a file name from `pano.json`, refused unless it is a
/// plain name inside the folder (no root, no `..`): a panorama folder is
/// data a user downloads, and must not read files elsewhere.
pub fn file_in(dir: &Path, name: &str) -> Result<PathBuf, FolderError> {
    use std::path::Component;
    let rel = Path::new(name);
    let plain = !name.is_empty()
        && rel
            .components()
            .all(|c| matches!(c, Component::Normal(_) | Component::CurDir));
    if !plain {
        return Err(FolderError::Meta {
            path: dir.join("pano.json"),
            reason: format!(
                "the file name {:?} leaves the panorama folder: only names inside it are read",
                crate::limits::echo(name)
            ),
        });
    }
    Ok(dir.join(rel))
}

pub(crate) fn write(path: &Path, bytes: &[u8]) -> Result<(), FolderError> {
    std::fs::write(path, bytes).map_err(|source| FolderError::Io {
        path: path.to_owned(),
        source,
    })
}

/// Decodes an RGB image, checking its size before decoding.
pub fn read_rgb_image(path: &Path) -> Result<image::RgbImage, FolderError> {
    let bytes = read(path, crate::limits::MAX_IMAGE_BYTES, "an image")?;
    let img = crate::limits::decode_image(&bytes).map_err(|reason| FolderError::Image {
        path: path.to_owned(),
        reason,
    })?;
    Ok(img.into_rgb8())
}

/// Reads `pano.json` of a folder.
pub fn read_meta(dir: &Path) -> Result<PanoMeta, FolderError> {
    let path = dir.join("pano.json");
    let bytes = read(
        &path,
        crate::limits::MAX_PANO_META_BYTES,
        "panorama metadata",
    )?;
    let meta: PanoMeta = serde_json::from_slice(&bytes).map_err(|e| FolderError::Meta {
        path: path.clone(),
        reason: crate::limits::clip_message(&e.to_string()),
    })?;
    Ok(meta)
}

/// Reads a panorama folder.
pub fn read_pano_folder(dir: &Path, choice: DepthChoice) -> Result<LoadedPano, FolderError> {
    if !dir.is_dir() {
        return Err(FolderError::Io {
            path: dir.to_owned(),
            source: std::io::Error::new(std::io::ErrorKind::NotFound, "no such panorama folder"),
        });
    }
    let meta = read_meta(dir)?;
    let image_name = meta.image.clone().unwrap_or_else(|| {
        if dir.join("pano.png").exists() || !dir.join("pano.jpg").exists() {
            "pano.png".into()
        } else {
            "pano.jpg".into()
        }
    });
    let image = read_rgb_image(&file_in(dir, &image_name)?)?;
    let gsv_name = meta
        .depth_gsv
        .clone()
        .unwrap_or_else(|| "depth.gsv.txt".into());
    let png_name = meta.depth_png.clone().unwrap_or_else(|| "depth.png".into());
    let use_gsv = match choice {
        DepthChoice::Gsv => true,
        DepthChoice::Png => false,
        DepthChoice::Auto => file_in(dir, &gsv_name)?.exists(),
    };
    let depth = if use_gsv {
        let path = file_in(dir, &gsv_name)?;
        if !path.exists() {
            return Err(FolderError::NoDepth(dir.to_owned()));
        }
        let bytes = read(
            &path,
            crate::panorama::gsv::MAX_BYTES as u64 * 2 + 4096,
            "a depth string",
        )?;
        let text = String::from_utf8_lossy(&bytes).into_owned();
        DepthMap::Planes(
            PlaneDepthMap::decode(&text).map_err(|source| FolderError::Gsv { path, source })?,
        )
    } else {
        let path = file_in(dir, &png_name)?;
        if !path.exists() {
            return Err(FolderError::NoDepth(dir.to_owned()));
        }
        DepthMap::Grid(
            depth_from_png(&read(
                &path,
                crate::limits::MAX_IMAGE_BYTES,
                "a depth image",
            )?)
            .map_err(|source| FolderError::DepthImage { path, source })?,
        )
    };
    let pose = PanoramaPose {
        pos: LatLon::new(meta.lat, meta.lon),
        heading_deg: meta.heading_deg,
        camera_height_m: meta.camera_height_m,
    };
    let panorama = Panorama::new(pose, image, depth).map_err(|source| FolderError::Panorama {
        path: dir.to_owned(),
        source,
    })?;
    let truth = match &meta.truth {
        Some(name) => Some(read_truth(&file_in(dir, name)?, &meta, dir)?),
        None => None,
    };
    Ok(LoadedPano {
        dir: dir.to_owned(),
        meta,
        panorama,
        truth,
    })
}

fn read_truth(path: &Path, meta: &PanoMeta, dir: &Path) -> Result<TruthImage, FolderError> {
    let (width, height, values) = gray16_from_png(&read(
        path,
        crate::limits::MAX_IMAGE_BYTES,
        "a truth image",
    )?)
    .map_err(|source| FolderError::DepthImage {
        path: path.to_owned(),
        source,
    })?;
    let meta_err = |reason: String| FolderError::Meta {
        path: dir.join("pano.json"),
        reason,
    };
    let raw = meta
        .truth_legend
        .as_ref()
        .ok_or_else(|| meta_err("the truth image has no truth_legend".into()))?;
    let mut legend = BTreeMap::new();
    for (k, v) in raw {
        let value: u16 = k
            .parse()
            .map_err(|_| meta_err(format!("truth_legend key {k:?} is not a 16-bit value")))?;
        let class = TruthClass::parse(v)
            .ok_or_else(|| meta_err(format!("truth_legend entry {v:?} is not a class")))?;
        legend.insert(value, class);
    }
    Ok(TruthImage {
        width,
        height,
        values,
        legend,
    })
}
