//! A stream's inputs from paths and option strings: the map (a file, or
//! the embedded sample), the route (a file, or computed from a start to a
//! named building), the panoramas (folders, prepared and refined
//! together) and the [`SessionConfig`] (display, stereo, background,
//! layers, style, adapter).
//!
//! Takes what `wayglass stream`'s options hold, as strings and paths, or
//! as one JSON object ([`StreamSpec`], the C ABI's config); gives a
//! [`Loaded`] stream, its warnings apart, or a [`SetupError`] that says
//! what and where. This is an edge (it reads files); the command line and
//! the C ABI (`capi/`) both go through it, so that their frames are the
//! same.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::camera::{DisplayError, DisplayProfile};
use crate::cloud::CloudOptions;
use crate::frame::LatLon;
use crate::limits::ReadError;
use crate::map::osm_file::{parse_osm, read_osm, OsmFileError, OsmFormat};
use crate::map::{sample, Map, MapError, MapOptions};
use crate::overlay::style::StyleError;
use crate::overlay::{Background, Layers, Style};
use crate::panorama::folder::{read_pano_folder, DepthChoice, FolderError};
use crate::panorama::Panorama;
use crate::render::AdapterPreference;
use crate::route::io::{read_route_file, RouteFileError};
use crate::route::router::{route, swapped_lat_lon, Target};
use crate::route::{Route, RouteError};
use crate::segment::{SegmentError, SegmentOptions, Segmenter};

use super::{prepare_panorama, refine_panorama_poses, PrepareError, PreparedPano, SessionConfig};

/// Why a stream's inputs cannot be used. Each is the caller's input (bad
/// input: exit status 2 on the command line, 2 from the C ABI).
#[derive(Debug, thiserror::Error)]
pub enum SetupError {
    /// The OSM extract cannot be read.
    #[error(transparent)]
    Osm(#[from] OsmFileError),
    /// The map cannot be built from it.
    #[error(transparent)]
    Map(#[from] MapError),
    /// The display's name.
    #[error(transparent)]
    Display(#[from] DisplayError),
    /// The layers' list.
    #[error("{0}")]
    Layers(String),
    /// The background's name.
    #[error("unknown background {0:?}: use see-through (or transparent), black (or additive), virtual or image:PATH")]
    Background(String),
    /// The background's image.
    #[error("cannot use the background image: {0}")]
    BackgroundImage(ReadError),
    /// The interpupillary distance.
    #[error("--stereo {0} m is not an interpupillary distance (0 to 0.2 m)")]
    Stereo(f64),
    /// The adapter preference.
    #[error("unknown adapter preference {0:?}: use gpu or cpu")]
    Adapter(String),
    /// The style file cannot be read.
    #[error(transparent)]
    StyleFile(ReadError),
    /// The style file is not a usable style.
    #[error("{path}: {source}")]
    Style {
        /// The file.
        path: String,
        /// Why.
        source: StyleError,
    },
    /// Neither a route file nor a start and destination, or both.
    #[error("give the route as --route FILE, or as --from LAT,LON --to NAME")]
    NoRoute,
    /// A start given as LON,LAT.
    #[error("{flag} {given} lies off the map, but {swapped} is on it: latitude and longitude swapped? (give LAT,LON)")]
    Swapped {
        /// The option.
        flag: &'static str,
        /// As given.
        given: LatLon,
        /// Its coordinates swapped.
        swapped: LatLon,
    },
    /// The route file.
    #[error(transparent)]
    RouteFile(#[from] RouteFileError),
    /// No route from the start to the destination.
    #[error(transparent)]
    Route(#[from] RouteError),
    /// A panorama folder that is not there.
    #[error("{0}: no such panorama folder")]
    NoPanoFolder(String),
    /// A folder with no panorama in or under it.
    #[error("{0}: neither a panorama folder (no pano.json) nor a folder of them")]
    NotPanoFolder(String),
    /// A folder that cannot be listed.
    #[error("cannot read {path}: {source}")]
    ReadDir {
        /// The folder.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// A panorama folder's files.
    #[error(transparent)]
    Folder(#[from] FolderError),
    /// The map's buildings cannot segment.
    #[error(transparent)]
    Segment(#[from] SegmentError),
    /// A panorama cannot be prepared.
    #[error("{path}: {source}")]
    Prepare {
        /// Its folder.
        path: String,
        /// Why.
        source: PrepareError,
    },
    /// The panoramas' poses cannot be refined together.
    #[error("cannot refine the panoramas' poses: {0}")]
    Refine(PrepareError),
    /// The JSON config is not JSON, or not a [`StreamSpec`].
    #[error("the config: {0}")]
    Spec(String),
}

/// How a map source is named in messages and records: its path, or the
/// sample's name.
pub fn osm_name(osm: Option<&Path>) -> String {
    match osm {
        Some(p) => p.display().to_string(),
        None => sample::SAMPLE_NAME.to_owned(),
    }
}

/// The map of `osm` (the embedded Helsinki sample when `None`), with the
/// format the file was in.
pub fn load_map(osm: Option<&Path>) -> Result<(Map, OsmFormat), SetupError> {
    let (data, format) = match osm {
        Some(p) => read_osm(p)?,
        None => parse_osm(sample::HELSINKI_PBF)?,
    };
    let map = Map::build(&data, &MapOptions::default(), &osm_name(osm))?;
    Ok((map, format))
}

/// SHA-256 (hex) of the OSM extract's bytes (the embedded sample's when
/// `None`): what a prepared scene records of its map
/// ([`crate::scenes::Provenance`]), so that a scene made for another map
/// is refused.
pub fn map_sha256(osm: Option<&Path>) -> Result<String, SetupError> {
    let bytes = match osm {
        Some(p) => crate::limits::read_file(p, crate::limits::MAX_OSM_BYTES, "an OSM extract")
            .map_err(|e| SetupError::Osm(OsmFileError::from(e)))?,
        None => sample::HELSINKI_PBF.to_vec(),
    };
    Ok(sha256_hex(&bytes))
}

/// SHA-256 of `bytes`, as lowercase hex.
pub fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::Digest;
    let d = sha2::Sha256::digest(bytes);
    d.iter().map(|b| format!("{b:02x}")).collect()
}

/// A style file (TOML or JSON), or the default style.
pub fn load_style(path: Option<&Path>) -> Result<Style, SetupError> {
    let Some(p) = path else {
        return Ok(Style::default());
    };
    let text = crate::limits::read_text(p, crate::limits::MAX_STYLE_BYTES, "a style")
        .map_err(SetupError::StyleFile)?;
    Style::parse(&text).map_err(|source| SetupError::Style {
        path: p.display().to_string(),
        source,
    })
}

/// An adapter preference: `gpu` or `cpu`.
pub fn parse_adapter(s: &str) -> Result<AdapterPreference, SetupError> {
    match s {
        "gpu" => Ok(AdapterPreference::Gpu),
        "cpu" => Ok(AdapterPreference::Cpu),
        s => Err(SetupError::Adapter(s.to_owned())),
    }
}

/// A background: `see-through` (or `transparent`), `black` (or
/// `additive`), `virtual` or `image:PATH` (decoded to at most the
/// display's size, to which it is stretched: a 16384 x 8192 picture is
/// never held whole).
pub fn parse_background(s: &str, display: &DisplayProfile) -> Result<Background, SetupError> {
    match s {
        "see-through" | "transparent" => Ok(Background::Transparent),
        "black" | "additive" => Ok(Background::Black),
        "virtual" => Ok(Background::Virtual),
        s => match s.strip_prefix("image:") {
            Some(path) => {
                let k = display.intrinsics();
                let img = crate::limits::read_image_fitted(Path::new(path), k.width, k.height)
                    .map_err(SetupError::BackgroundImage)?;
                Ok(Background::Image(Arc::new(img)))
            }
            None => Err(SetupError::Background(s.to_owned())),
        },
    }
}

/// What a frame is drawn as, as `render`, `stream` and `demo` take it.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameSpec {
    /// A display profile's name (`moverio-bt300`, `vuzix-m100`, `phone`,
    /// `custom:W,H,FX,FY,CX,CY`).
    pub display: String,
    /// Stereo, with this interpupillary distance (metres).
    pub stereo: Option<f64>,
    /// A background ([`parse_background`]).
    pub background: String,
    /// The layers to draw, comma-separated (or `all`).
    pub layers: String,
    /// A style file.
    pub style: Option<PathBuf>,
    /// `gpu` or `cpu`.
    pub adapter: String,
}

impl Default for FrameSpec {
    /// The command line's defaults.
    fn default() -> Self {
        Self {
            display: "moverio-bt300".into(),
            stereo: None,
            background: "see-through".into(),
            layers: "all".into(),
            style: None,
            adapter: "gpu".into(),
        }
    }
}

impl FrameSpec {
    /// The session's configuration.
    pub fn config(&self) -> Result<SessionConfig, SetupError> {
        let display: DisplayProfile = self.display.parse()?;
        let layers: Layers = self.layers.parse().map_err(SetupError::Layers)?;
        let background = parse_background(&self.background, &display)?;
        if let Some(ipd) = self.stereo {
            if !(ipd.is_finite() && (0.0..=0.2).contains(&ipd)) {
                return Err(SetupError::Stereo(ipd));
            }
        }
        let adapter = parse_adapter(&self.adapter)?;
        Ok(SessionConfig {
            display,
            stereo_ipd_m: self.stereo,
            background,
            layers,
            adapter,
            style: load_style(self.style.as_deref())?,
            ..SessionConfig::default()
        })
    }
}

/// Refuses a point (`flag` names it in the message) that lies off the
/// map where the same coordinates swapped lie on it.
pub fn check_lat_lon(map: &Map, flag: &'static str, p: LatLon) -> Result<(), SetupError> {
    match swapped_lat_lon(map, p) {
        Some(swapped) => Err(SetupError::Swapped {
            flag,
            given: p,
            swapped,
        }),
        None => Ok(()),
    }
}

/// The route: a route file (GeoJSON as `wayglass route` writes it, GPX or
/// OSRM), or computed from `from` to the building named `to`; exactly one
/// of the two.
pub fn load_route(
    map: &Map,
    file: Option<&Path>,
    from: Option<LatLon>,
    to: Option<&str>,
) -> Result<Route, SetupError> {
    match (file, from, to) {
        (Some(f), None, None) => Ok(read_route_file(f, map)?),
        (None, Some(from), Some(to)) => {
            check_lat_lon(map, "--from", from)?;
            Ok(route(
                map,
                map.frame.to_enu(from),
                &Target::Name(to.to_owned()),
            )?)
        }
        _ => Err(SetupError::NoRoute),
    }
}

/// Panorama folders: each given folder, or its `pano_*` subfolders (in
/// name order).
pub fn pano_dirs(dirs: &[PathBuf]) -> Result<Vec<PathBuf>, SetupError> {
    let mut out = Vec::new();
    for d in dirs {
        if d.join("pano.json").exists() {
            out.push(d.clone());
            continue;
        }
        if !d.is_dir() {
            return Err(SetupError::NoPanoFolder(d.display().to_string()));
        }
        let mut subs: Vec<PathBuf> = std::fs::read_dir(d)
            .map_err(|source| SetupError::ReadDir {
                path: d.display().to_string(),
                source,
            })?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.join("pano.json").exists())
            .collect();
        subs.sort();
        if subs.is_empty() {
            return Err(SetupError::NotPanoFolder(d.display().to_string()));
        }
        out.extend(subs);
    }
    Ok(out)
}

/// Panoramas, prepared and refined together.
pub struct LoadedPanos {
    /// Prepared, in the folders' order.
    pub prepared: Vec<PreparedPano>,
    /// The panoramas themselves, in the same order (to register camera
    /// frames against).
    pub panoramas: Vec<Arc<Panorama>>,
    /// What the caller should be told (a folder made for another map
    /// origin).
    pub warnings: Vec<String>,
}

/// The panoramas of `dirs` ([`pano_dirs`]) prepared on `map`, their poses
/// corrected together by the buildings they saw.
pub fn load_panos(map: &Map, dirs: &[PathBuf]) -> Result<LoadedPanos, SetupError> {
    let dirs = pano_dirs(dirs)?;
    let mut out = LoadedPanos {
        prepared: Vec::with_capacity(dirs.len()),
        panoramas: Vec::with_capacity(dirs.len()),
        warnings: Vec::new(),
    };
    if dirs.is_empty() {
        return Ok(out);
    }
    let segmenter = Segmenter::new(map, &map.buildings, &SegmentOptions::default())?;
    for d in dirs {
        let loaded = read_pano_folder(&d, DepthChoice::Auto)?;
        out.warnings
            .extend(loaded.meta.other_origin_warning(&d, map.frame.origin()));
        let p = prepare_panorama(&loaded.panorama, map, &segmenter, &CloudOptions::default())
            .map_err(|source| SetupError::Prepare {
                path: d.display().to_string(),
                source,
            })?;
        out.prepared.push(p);
        out.panoramas.push(Arc::new(loaded.panorama));
    }
    let refs: Vec<&Panorama> = out.panoramas.iter().map(|p| p.as_ref()).collect();
    refine_panorama_poses(
        &mut out.prepared,
        &refs,
        map,
        &segmenter,
        &CloudOptions::default(),
    )
    .map_err(SetupError::Refine)?;
    Ok(out)
}

/// A stream's inputs as one JSON object: what `wayglass stream`'s options
/// hold (`stream --all-panoramas`: every panorama prepared before the
/// first frame). Every key is optional but the route's; an unknown key
/// is refused.
///
/// ```
/// use wayglass::session::setup::StreamSpec;
/// let s = StreamSpec::from_json(
///     r#"{"from": "60.1710,24.9421", "to": "Ateneum", "display": "vuzix-m100", "stereo": true}"#,
/// )
/// .unwrap();
/// assert_eq!(s.frame_spec().unwrap().stereo, Some(0.063));
/// assert!(StreamSpec::from_json(r#"{"to": "Ateneum", "colour": "red"}"#)
///     .unwrap_err()
///     .to_string()
///     .contains("unknown field `colour`"));
/// ```
#[derive(Debug, Clone, Default, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StreamSpec {
    /// The OSM extract's path; absent: the embedded Helsinki sample.
    pub osm: Option<PathBuf>,
    /// A route file's path (or `from` and `to`).
    pub route: Option<PathBuf>,
    /// The start of a computed route, `"LAT,LON"`.
    pub from: Option<String>,
    /// The destination building of a computed route.
    pub to: Option<String>,
    /// Panorama folders (or folders of `pano_*` folders).
    #[serde(default)]
    pub pano: Vec<PathBuf>,
    /// A display profile's name.
    pub display: Option<String>,
    /// `true` (0.063 m), `false`, or an interpupillary distance in metres.
    pub stereo: Option<serde_json::Value>,
    /// A style file's path.
    pub style: Option<PathBuf>,
    /// A background ([`parse_background`]).
    pub background: Option<String>,
    /// `gpu` or `cpu`.
    pub adapter: Option<String>,
    /// The layers to draw, comma-separated (or `all`).
    pub layers: Option<String>,
}

/// A stream's inputs, loaded.
pub struct Loaded {
    /// The map.
    pub map: Map,
    /// The route.
    pub route: Route,
    /// The panoramas.
    pub panos: LoadedPanos,
    /// The session's configuration.
    pub config: SessionConfig,
}

impl StreamSpec {
    /// Parses the JSON object.
    pub fn from_json(text: &str) -> Result<Self, SetupError> {
        serde_json::from_str(text)
            .map_err(|e| SetupError::Spec(crate::limits::clip_message(&e.to_string())))
    }

    /// What a frame is drawn as.
    pub fn frame_spec(&self) -> Result<FrameSpec, SetupError> {
        let d = FrameSpec::default();
        let stereo = match &self.stereo {
            None | Some(serde_json::Value::Bool(false)) | Some(serde_json::Value::Null) => None,
            Some(serde_json::Value::Bool(true)) => Some(crate::camera::DEFAULT_IPD_M),
            Some(v) => Some(v.as_f64().ok_or_else(|| {
                SetupError::Spec(format!(
                    "stereo is {v}: give true, false or an interpupillary distance in metres"
                ))
            })?),
        };
        Ok(FrameSpec {
            display: self.display.clone().unwrap_or(d.display),
            stereo,
            background: self.background.clone().unwrap_or(d.background),
            layers: self.layers.clone().unwrap_or(d.layers),
            style: self.style.clone(),
            adapter: self.adapter.clone().unwrap_or(d.adapter),
        })
    }

    /// Loads the map, the route and the panoramas, and makes the session's
    /// configuration.
    pub fn load(&self) -> Result<Loaded, SetupError> {
        let config = self.frame_spec()?.config()?;
        let (map, _) = load_map(self.osm.as_deref())?;
        let from = match &self.from {
            Some(s) => Some(
                s.parse::<LatLon>()
                    .map_err(|e| SetupError::Spec(format!("from: {e}")))?,
            ),
            None => None,
        };
        let route = load_route(&map, self.route.as_deref(), from, self.to.as_deref())?;
        let panos = load_panos(&map, &self.pano)?;
        Ok(Loaded {
            map,
            route,
            panos,
            config,
        })
    }
}
