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
    "registration",
    "scene_file",
];

/// A small panorama of the Helsinki sample's synthetic street view and its
/// registration reference, built once: what the `registration` target
/// registers camera frames against.
fn registration_reference() -> &'static (wayglass::register::PanoramaReference, glam::DVec3, f64) {
    static R: OnceLock<(wayglass::register::PanoramaReference, glam::DVec3, f64)> = OnceLock::new();
    R.get_or_init(|| {
        let m = map();
        let scene = wayglass::sim::synth::SynthScene::from_map(m);
        let at = m.frame.to_enu(LatLon::new(60.17100, 24.94210));
        let synth = scene.render(
            &m.frame,
            at,
            90.0,
            &wayglass::sim::synth::SynthOptions {
                size: (256, 128),
                ..Default::default()
            },
        );
        let r = wayglass::register::PanoramaReference::new(&synth.panorama, &m.frame)
            .expect("a reference");
        (r, glam::DVec3::new(at.x, at.y, 1.6), 90.0)
    })
}

/// The `registration` target's input: width and height (two bytes each,
/// up to 1023), the pose's heading and position offsets (a byte each),
/// then the frame's pixels, repeated to fill it; registered in six
/// degrees of freedom against [`registration_reference`].
fn registration(data: &[u8]) {
    use wayglass::camera::Intrinsics;
    use wayglass::register::{register_pose, RegisterOptions};
    if data.len() < 7 {
        return;
    }
    let w = u32::from(u16::from_le_bytes([data[0], data[1]]) % 1024);
    let h = u32::from(u16::from_le_bytes([data[2], data[3]]) % 1024);
    let (dh, de, dn) = (
        f64::from(data[4] as i8) / 8.0,
        f64::from(data[5] as i8) / 32.0,
        f64::from(data[6] as i8) / 32.0,
    );
    let pixels = &data[7..];
    let frame = image::RgbImage::from_fn(w, h, |x, y| {
        let i = 3 * (y as usize * w as usize + x as usize);
        let at = |k: usize| {
            pixels
                .get((i + k) % pixels.len().max(1))
                .copied()
                .unwrap_or(0)
        };
        image::Rgb([at(0), at(1), at(2)])
    });
    let k = Intrinsics::from_horizontal_fov(w.max(1), h.max(1), 62.0);
    let (reference, eye, heading) = registration_reference();
    let mut pose = wayglass::pose::Pose::from_angles(
        0.0,
        glam::DVec2::new(eye.x + de, eye.y + dn),
        eye.z,
        heading + dh,
        0.0,
        0.0,
    );
    pose.heading_accuracy_deg = Some(2.0);
    pose.accuracy_m = Some(0.5);
    let _ = register_pose(&frame, &k, &pose, reference, &RegisterOptions::default());
}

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
        "scene_file" => {
            // As it is, and resealed (its checksum made good again), so
            // that the header's and body's checks are reached, not only
            // the checksum's.
            let mut resealed = data.to_vec();
            if resealed.len() >= 4 {
                let n = resealed.len() - 4;
                let crc = crc32fast::hash(&resealed[..n]);
                resealed[n..].copy_from_slice(&crc.to_le_bytes());
            }
            for bytes in [data, &resealed[..]] {
                if let Ok(s) = wayglass::scenes::decode(bytes, "fuzz.wgscene") {
                    let m = map();
                    let expected =
                        wayglass::scenes::io::expected_for(&s.header.provenance.map_sha256);
                    let _ = s.check(&expected, m.buildings.len(), m.intersections.len(), "fuzz");
                }
            }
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
        "registration" => registration(data),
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
