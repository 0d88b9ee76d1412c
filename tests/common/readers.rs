//! Every reader of a file format, by the name of its fuzz target: one table
//! shared by the fuzz targets (`fuzz/fuzz_targets/*.rs` include this file)
//! and the stable test that replays the committed corpus through them
//! (`tests/integration/fuzz_corpus.rs`). A reader may refuse its input with
//! an error; it may not panic, hang or allocate without bound.

use std::sync::OnceLock;

use wayglass::frame::{LatLon, LocalFrame};
use wayglass::map::{Map, MapOptions};

/// The fuzz targets, each a reader.
pub const TARGETS: &[&str] = &[
    "pbf",
    "osm",
    "gsv_depth",
    "depth_png",
    "image",
    "ply",
    "poses_jsonl",
    "poses_csv",
    "poses_colmap",
    "poses_nvm",
    "model_transform",
    "gpx",
    "geojson_route",
    "osrm",
    "style",
    "pano_json",
];

/// The Helsinki sample's map, built once: given routes are matched on it.
pub fn map() -> &'static Map {
    static MAP: OnceLock<Map> = OnceLock::new();
    MAP.get_or_init(|| {
        let bytes = include_bytes!("../../osm_samples/helsinki-center.osm.pbf");
        let data = wayglass::map::pbf::parse_pbf(bytes).expect("the Helsinki sample");
        Map::build(&data, &MapOptions::default(), "helsinki-center").expect("its map")
    })
}

fn frame() -> LocalFrame {
    LocalFrame::new(LatLon::new(60.171634, 24.9442954))
}

/// Runs the reader `target` on `data`. Unknown targets panic (a test bug).
pub fn run(target: &str, data: &[u8]) {
    use wayglass::pose::adapters::{read_poses, ModelTransform, PoseFormat};
    let text = || std::str::from_utf8(data).ok();
    let identity = || ModelTransform {
        scale: 1.0,
        rotation_wxyz: None,
        rotation_matrix: None,
        translation: [0.0; 3],
        frame_interval_s: None,
    };
    match target {
        "pbf" => {
            if let Ok(d) = wayglass::map::pbf::parse_pbf(data) {
                let _ = Map::build(&d, &MapOptions::default(), "fuzz");
            }
        }
        "osm" => {
            if let Ok((d, _)) = wayglass::map::osm_file::parse_osm(data) {
                let _ = Map::build(&d, &MapOptions::default(), "fuzz");
            }
        }
        "gsv_depth" => {
            if let Some(t) = text() {
                if let Ok(m) = wayglass::panorama::gsv::PlaneDepthMap::decode(t) {
                    let _ = m.to_depth_grid();
                }
            }
            let _ = wayglass::panorama::gsv::PlaneDepthMap::from_raw(data);
        }
        "depth_png" => {
            let _ = wayglass::panorama::depth::depth_from_png(data);
        }
        "image" => {
            let _ = wayglass::limits::decode_image(data);
        }
        "ply" => {
            let _ = wayglass::cloud::ply::read_ply(data);
        }
        "poses_jsonl" | "poses_csv" | "poses_colmap" | "poses_nvm" => {
            let format = match target {
                "poses_jsonl" => PoseFormat::JsonLines,
                "poses_csv" => PoseFormat::Csv,
                "poses_colmap" => PoseFormat::Colmap,
                _ => PoseFormat::Nvm,
            };
            if let Some(t) = text() {
                let _ = read_poses(t, format, &frame(), Some(&identity()));
            }
        }
        "model_transform" => {
            if let Some(t) = text() {
                if let Ok(m) = ModelTransform::from_json(t) {
                    let _ = m.rotation();
                }
            }
        }
        "gpx" | "geojson_route" | "osrm" => {
            use wayglass::route::io::{read_route, RouteFormat};
            let format = match target {
                "gpx" => RouteFormat::Gpx,
                "osrm" => RouteFormat::Osrm,
                _ => RouteFormat::GeoJson,
            };
            if let Some(t) = text() {
                let _ = read_route(t, format, map());
            }
        }
        "style" => {
            if let Some(t) = text() {
                let _ = wayglass::overlay::style::Style::parse(t);
            }
        }
        "pano_json" => {
            use wayglass::panorama::folder::{file_in, PanoMeta};
            if let Ok(m) = serde_json::from_slice::<PanoMeta>(data) {
                let dir = std::path::Path::new("pano");
                for name in [&m.image, &m.depth_gsv, &m.depth_png, &m.truth]
                    .into_iter()
                    .flatten()
                {
                    if let Ok(p) = file_in(dir, name) {
                        assert!(p.starts_with(dir), "{name:?} left the folder");
                    }
                }
            }
        }
        other => panic!("no fuzz target {other}"),
    }
}
