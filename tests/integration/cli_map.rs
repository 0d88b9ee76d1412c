//! `wayglass map info|export` end to end, and bad input: one clear message
//! naming the file, exit status 2, never a panic.

use std::path::{Path, PathBuf};

use wayglass::frame::LatLon;
use wayglass::map::osm::OsmBuilder;
use wayglass::map::pbf::{encode_pbf, parse_pbf};

use crate::common::helsinki_path as sample;
use crate::common::wayglass;

fn assert_bad_input(file: &Path, expect: &str) {
    let (code, _, err) = wayglass(&["map", "info", "--osm", file.to_str().unwrap()]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains(&file.display().to_string()), "{err}");
    assert!(err.contains(expect), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
}

#[test]
fn info_json_has_the_documented_keys() {
    let (code, out, err) =
        wayglass(&["map", "info", "--osm", sample().to_str().unwrap(), "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["buildings"], 446);
    assert_eq!(v["buildings_from_ways"], 385);
    assert_eq!(v["buildings_from_relations"], 61);
    assert_eq!(v["named_buildings"], 74);
    for key in [
        "buildings_skipped",
        "walkable_ways",
        "intersections",
        "load_ms",
    ] {
        assert!(v[key].is_number(), "{key}");
    }
    let origin = v["origin"].as_array().unwrap();
    // The centre of the extract's bounding box (its README gives the box).
    assert!((origin[0].as_f64().unwrap() - (60.16416 + 60.17911) / 2.0).abs() < 1e-4);
    assert!((origin[1].as_f64().unwrap() - (24.93518 + 24.95341) / 2.0).abs() < 1e-4);
}

#[test]
fn export_writes_a_feature_collection_in_wgs84() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("map.geojson");
    let (code, _, err) = wayglass(&[
        "map",
        "export",
        "--osm",
        sample().to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let fc: geojson::FeatureCollection = std::fs::read_to_string(&out).unwrap().parse().unwrap();
    let kind = |f: &geojson::Feature| {
        f.properties.as_ref().unwrap()["kind"]
            .as_str()
            .unwrap()
            .to_owned()
    };
    let count = |k: &str| fc.features.iter().filter(|f| kind(f) == k).count();
    assert_eq!(count("building"), 446);
    assert!(count("street") > 2000);
    assert!(count("intersection") > 400);
    let ateneum = fc
        .features
        .iter()
        .find(|f| f.properties.as_ref().unwrap()["name"] == "Ateneum")
        .unwrap();
    let props = ateneum.properties.as_ref().unwrap();
    assert!(props["osm_id"].as_str().unwrap().starts_with(['w', 'r']));
    assert!(props["height_m"].as_f64().unwrap() > 5.0);
    // Coordinates are lon/lat inside the extract's box.
    let geom = serde_json::to_value(ateneum.geometry.as_ref().unwrap()).unwrap();
    let first = &geom["coordinates"][0][0];
    let (lon, lat) = (first[0].as_f64().unwrap(), first[1].as_f64().unwrap());
    assert!((24.93518..24.95341).contains(&lon) && (60.16416..60.17911).contains(&lat));
    let isect = fc
        .features
        .iter()
        .find(|f| kind(f) == "intersection")
        .unwrap();
    let arm = &isect.properties.as_ref().unwrap()["arms"][0];
    // Each intersection says what meets there; central Helsinki has all
    // three kinds, road junctions the most.
    let junctions = |j: &str| {
        fc.features
            .iter()
            .filter(|f| kind(f) == "intersection")
            .filter(|f| f.properties.as_ref().unwrap()["junction"] == j)
            .count()
    };
    let (roads, fork, paths) = (junctions("roads"), junctions("fork"), junctions("paths"));
    assert_eq!(roads + fork + paths, count("intersection"));
    assert!(
        roads > fork && roads > 0 && fork > 0 && paths > 0,
        "{roads} {fork} {paths}"
    );
    for key in ["bearing_deg", "width_m", "mouth"] {
        assert!(!arm[key].is_null(), "{key}");
    }
}

#[test]
fn missing_file() {
    assert_bad_input(Path::new("/nonexistent/helsinki.osm.pbf"), "cannot read");
    // The cause once, with the path.
    let (_, _, err) = wayglass(&["map", "info", "--osm", "/nonexistent/helsinki.osm.pbf"]);
    assert_eq!(err.matches("No such file").count(), 1, "{err}");
    assert_eq!(
        err.matches("/nonexistent/helsinki.osm.pbf").count(),
        1,
        "{err}"
    );
}

#[test]
fn not_a_pbf() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("map.osm.pbf");
    // XML, whatever the name says: read as XML, and empty.
    std::fs::write(&f, "<?xml version='1.0'?>\n<osm version='0.6'></osm>\n").unwrap();
    assert_bad_input(&f, "holds no nodes");
    std::fs::write(&f, "").unwrap();
    assert_bad_input(&f, "empty");
    std::fs::write(&f, "PK\x03\x04 a zip archive").unwrap();
    assert_bad_input(&f, "not a valid OSM PBF");
}

#[test]
fn truncated_pbf() {
    let bytes = std::fs::read(sample()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("cut.osm.pbf");
    std::fs::write(&f, &bytes[..bytes.len() / 2]).unwrap();
    assert_bad_input(&f, "truncated");
}

#[test]
fn corrupted_pbf() {
    let mut bytes = std::fs::read(sample()).unwrap();
    // Scribble over the middle of a compressed blob: zlib's checksum or
    // the protobuf decoder catches it.
    for b in &mut bytes[300_000..300_064] {
        *b ^= 0x5a;
    }
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("bad.osm.pbf");
    std::fs::write(&f, &bytes).unwrap();
    assert_bad_input(&f, "not a valid OSM PBF");
}

#[test]
fn random_corruptions_never_panic() {
    let bytes = std::fs::read(sample()).unwrap();
    let mut state: u64 = 0x9e37_79b9_7f4a_7c15;
    let mut next = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    let mut errors = 0;
    for _ in 0..200 {
        let mut b = bytes.clone();
        for _ in 0..1 + next() % 4 {
            let at = (next() % b.len() as u64) as usize;
            b[at] = next() as u8;
        }
        if parse_pbf(&b).is_err() {
            errors += 1;
        }
    }
    // Nearly every change lands in zlib data, whose checksum catches it.
    assert!(errors >= 170, "{errors}");
}

fn write_extract(dir: &Path, name: &str, b: OsmBuilder) -> PathBuf {
    let f = dir.join(name);
    std::fs::write(&f, encode_pbf(&b.finish())).unwrap();
    f
}

#[test]
fn extract_without_buildings_or_streets() {
    let dir = tempfile::tempdir().unwrap();
    let mut b = OsmBuilder::new(LatLon::new(60.17, 24.94));
    b.way_at(&[(0.0, 0.0), (0.0, 50.0)], &[("highway", "footway")]);
    let f = write_extract(dir.path(), "streets-only.osm.pbf", b);
    // No buildings: loaded, with a warning that says what is missing.
    let (code, out, err) = wayglass(&["map", "info", "--osm", f.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert!(
        err.starts_with("warning: ") && err.contains("no buildings"),
        "{err}"
    );
    assert!(out.contains("missing:        no buildings"), "{out}");

    let mut b = OsmBuilder::new(LatLon::new(60.17, 24.94));
    b.building(0.0, 0.0, 10.0, 10.0, &[]);
    b.way_at(&[(0.0, 20.0), (0.0, 50.0)], &[("highway", "motorway")]);
    let f = write_extract(dir.path(), "buildings-only.osm.pbf", b);
    // No walkable street (a motorway alone): described, with a warning;
    // routing on it is refused as bad input.
    let (code, out, err) = wayglass(&["map", "info", "--osm", f.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert!(
        err.contains("warning: ") && err.contains("no walkable streets"),
        "{err}"
    );
    assert!(out.contains("wayglass needs them to route"), "{out}");
    let (code, _, err) = wayglass(&[
        "route",
        "--osm",
        f.to_str().unwrap(),
        "--from",
        "60.17,24.94",
        "--to",
        "60.1701,24.9401",
        "--out",
        dir.path().join("r.geojson").to_str().unwrap(),
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("wayglass needs them to route"), "{err}");
}

#[test]
fn usage_errors_exit_2() {
    let (code, _, err) = wayglass(&["map", "info", "--osm"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--osm"));
}

/// With no `--osm`, a command takes the Helsinki sample embedded in the
/// binary.
#[test]
fn no_osm_is_the_embedded_sample() {
    let (code, out, err) = wayglass(&["map", "info", "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["buildings"], 446);
    assert_eq!(v["format"], "pbf");
    assert!(v["file"].as_str().unwrap().contains("embedded sample"));
}
