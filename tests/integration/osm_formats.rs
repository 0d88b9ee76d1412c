//! OSM files as people have them (`map::osm_file`): XML, gzip- and
//! bzip2-compressed XML and PBF, told by their content. Real extracts of
//! five cities written as XML by another implementation (libosmium, see
//! `tests/data/osm-formats/README.md`) give the elements and the map that
//! wayglass's PBF reader gives for the PBF they were written from; broken
//! copies are refused with the file, the format and the place.

use std::path::{Path, PathBuf};

use wayglass::map::osm::OsmData;
use wayglass::map::osm_file::{parse_osm, read_osm, OsmFormat};
use wayglass::map::pbf::read_pbf;
use wayglass::map::{Map, MapOptions};

use crate::common::wayglass;

fn data_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data")
}

/// Each XML copy with the PBF it was written from.
fn copies() -> Vec<(PathBuf, PathBuf, OsmFormat)> {
    let d = data_dir();
    let case = |c: &str| d.join("osm2streets").join(c).join("input.osm.pbf");
    let mut v = Vec::new();
    for c in [
        "perth_stretched_lights",
        "seattle_triangle",
        "bristol_sausage_links",
    ] {
        v.push((
            d.join(format!("osm-formats/{c}.osm")),
            case(c),
            OsmFormat::Xml,
        ));
    }
    for c in [
        "perth_stretched_lights",
        "seattle_triangle",
        "bristol_sausage_links",
        "tempe_light_rail",
    ] {
        v.push((
            d.join(format!("osm-formats/{c}.osm.gz")),
            case(c),
            OsmFormat::XmlGz,
        ));
        v.push((
            d.join(format!("osm-formats/{c}.osm.bz2")),
            case(c),
            OsmFormat::XmlBz2,
        ));
    }
    v.push((
        d.join("osm-formats/helsinki-center.osm.bz2"),
        crate::common::helsinki_path(),
        OsmFormat::XmlBz2,
    ));
    v
}

/// The two readings hold the same elements: nodes at the same place (the
/// PBF's 100-nanodegree grid against XML's seven decimals), the same
/// tags, ways and relations in the same order.
fn assert_same(xml: &OsmData, pbf: &OsmData, what: &str) {
    assert!(!pbf.nodes.is_empty(), "{what}");
    assert_eq!(xml.nodes.len(), pbf.nodes.len(), "{what}: nodes");
    for (id, p) in &pbf.nodes {
        let q = xml
            .nodes
            .get(id)
            .unwrap_or_else(|| panic!("{what}: node {id}"));
        assert!(
            (p.lat - q.lat).abs() < 1e-9 && (p.lon - q.lon).abs() < 1e-9,
            "{what}: node {id} at {p} and {q}"
        );
    }
    assert_eq!(xml.node_tags, pbf.node_tags, "{what}: node tags");
    assert_eq!(xml.ways, pbf.ways, "{what}: ways");
    assert_eq!(xml.relations, pbf.relations, "{what}: relations");
}

#[test]
fn xml_gzip_and_bzip2_copies_read_as_their_pbf() {
    let mut cities = std::collections::BTreeSet::new();
    for (xml_path, pbf_path, format) in copies() {
        let what = xml_path.file_name().unwrap().to_string_lossy().into_owned();
        let (xml, got) = read_osm(&xml_path).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(got, format, "{what}");
        let pbf = read_pbf(&pbf_path).unwrap();
        assert_same(&xml, &pbf, &what);
        // And the same map: the same counts, junctions and polygons.
        let a = Map::build(&xml, &MapOptions::default(), &what).unwrap();
        let b = Map::build(&pbf, &MapOptions::default(), &what).unwrap();
        assert_eq!(a.stats, b.stats, "{what}");
        assert_eq!(a.intersections.len(), b.intersections.len(), "{what}");
        assert!(!a.intersections.is_empty(), "{what}");
        cities.insert(what.split('.').next().unwrap().to_owned());
    }
    assert_eq!(cities.len(), 5, "{cities:?}");
    // The PBF through the same door.
    let (_, f) = read_osm(&crate::common::helsinki_path()).unwrap();
    assert_eq!(f, OsmFormat::Pbf);
}

/// Helsinki's XML copy builds the sample's map: its 446 buildings.
#[test]
fn helsinki_from_bzip2_xml_has_the_samples_buildings() {
    let map = Map::load(
        &data_dir().join("osm-formats/helsinki-center.osm.bz2"),
        &MapOptions::default(),
    )
    .unwrap();
    assert_eq!(map.buildings.len(), 446);
    assert!(map.missing().is_empty());
}

/// The name says nothing: a gzip file called `.osm.pbf` and a PBF called
/// `.osm` read as what they hold.
#[test]
fn the_format_is_told_by_the_content_not_the_name() {
    let dir = tempfile::tempdir().unwrap();
    let gz = dir.path().join("looks-like.osm.pbf");
    std::fs::copy(
        data_dir().join("osm-formats/perth_stretched_lights.osm.gz"),
        &gz,
    )
    .unwrap();
    assert_eq!(read_osm(&gz).unwrap().1, OsmFormat::XmlGz);
    let pbf = dir.path().join("looks-like.osm");
    std::fs::copy(crate::common::helsinki_path(), &pbf).unwrap();
    assert_eq!(read_osm(&pbf).unwrap().1, OsmFormat::Pbf);
}

fn err_of(bytes: &[u8]) -> String {
    match parse_osm(bytes) {
        Ok((d, f)) => panic!("read as {f}: {} nodes", d.nodes.len()),
        Err(e) => e.to_string(),
    }
}

/// Broken copies of each format: one message that names the format, says
/// what is wrong and where; never a panic.
#[test]
fn broken_copies_say_what_is_wrong() {
    let d = data_dir().join("osm-formats");
    let xml = std::fs::read(d.join("seattle_triangle.osm")).unwrap();
    let gz = std::fs::read(d.join("seattle_triangle.osm.gz")).unwrap();
    let bz2 = std::fs::read(d.join("seattle_triangle.osm.bz2")).unwrap();

    // Cut short.
    let e = err_of(&xml[..xml.len() / 2]);
    assert!(e.contains("OSM XML") && e.contains("at byte"), "{e}");
    let e = err_of(&gz[..gz.len() / 2]);
    assert!(
        e.contains("gzip") && e.contains("cannot be decompressed"),
        "{e}"
    );
    let e = err_of(&bz2[..bz2.len() / 2]);
    assert!(
        e.contains("bzip2") && e.contains("cannot be decompressed"),
        "{e}"
    );

    // Scribbled over in the middle: the checksums (CRC-32, bzip2's block
    // CRC) or the decoders catch it.
    for (bytes, name) in [(&gz, "gzip"), (&bz2, "bzip2")] {
        let mut b = bytes.clone();
        let mid = b.len() / 2;
        for x in &mut b[mid..mid + 32] {
            *x ^= 0x5a;
        }
        let e = err_of(&b);
        assert!(e.contains(name), "{e}");
    }

    // An element that lost its coordinates, a value that is not one.
    let text = String::from_utf8(xml.clone()).unwrap();
    let at = text.find(" lat=\"").unwrap();
    let end = at + 6 + text[at + 6..].find('"').unwrap() + 1;
    let broken = format!("{}{}", &text[..at], &text[end..]);
    let e = err_of(broken.as_bytes());
    assert!(
        e.contains("not a valid OSM XML") && e.contains("has no lat") && e.contains("at byte"),
        "{e}"
    );
    let e = err_of(text.replacen("lon=\"", "lon=\"east", 1).as_bytes());
    assert!(e.contains("not a number"), "{e}");

    // Compressed, but not XML; XML, but not OSM.
    let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    std::io::Write::write_all(&mut enc, &[0u8, 1, 2, 3, 4, 5]).unwrap();
    let e = err_of(&enc.finish().unwrap());
    assert!(e.contains("something other than XML"), "{e}");
    let e = err_of(b"<?xml version='1.0'?><gpx version='1.1'></gpx>");
    assert!(e.contains("not <osm>"), "{e}");

    // Random damage never panics.
    let mut state: u64 = 0x2545_f491_4f6c_dd1d;
    let mut next = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    for bytes in [&xml, &gz, &bz2] {
        for _ in 0..40 {
            let mut b = bytes.clone();
            for _ in 0..1 + next() % 4 {
                let at = (next() % b.len() as u64) as usize;
                b[at] = next() as u8;
            }
            let _ = parse_osm(&b);
        }
    }
}

/// `map info` on each format names it, and on an extract with no
/// buildings says what is missing instead of refusing it.
#[test]
fn map_info_names_the_format_and_what_is_missing() {
    let d = data_dir().join("osm-formats");
    let f = d.join("bristol_sausage_links.osm.bz2");
    let (code, out, err) = wayglass(&["map", "info", "--osm", f.to_str().unwrap(), "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["format"], "xml-bz2");
    assert_eq!(v["buildings"], 33);
    assert_eq!(v["missing"], serde_json::json!([]));
    assert!(err.is_empty(), "{err}");

    // Seattle with its buildings taken out (a fresh import, a rural walk).
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(d.join("seattle_triangle.osm")).unwrap();
    let bare: String = text
        .lines()
        .filter(|l| !l.contains("<tag k=\"building"))
        .map(|l| format!("{l}\n"))
        .collect();
    let rural = dir.path().join("no-buildings.osm");
    std::fs::write(&rural, bare).unwrap();
    let (code, out, err) = wayglass(&["map", "info", "--osm", rural.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert!(
        out.contains("(OSM XML)") && out.contains("missing:        no buildings"),
        "{out}"
    );
    assert!(
        err.starts_with("warning: ") && err.contains("no buildings"),
        "{err}"
    );
    // It routes to a point; a destination building is the usual error.
    let map = Map::load(&rural, &MapOptions::default()).unwrap();
    assert!(map.buildings.is_empty());
    let ends = |s: &wayglass::map::Street| {
        let (a, b) = (s.nodes[0], *s.nodes.last().unwrap());
        (map.graph.pos(a) - map.graph.pos(b)).length()
    };
    let street = map
        .streets
        .iter()
        .max_by(|a, b| ends(a).total_cmp(&ends(b)))
        .unwrap();
    let at = |n: u32| map.frame.to_latlon(map.graph.pos(n)).to_string();
    let (from, to) = (at(street.nodes[0]), at(*street.nodes.last().unwrap()));
    let route = dir.path().join("route.geojson");
    let r = rural.to_str().unwrap();
    let (code, _, err) = wayglass(&[
        "route",
        "--osm",
        r,
        "--from",
        &from,
        "--to-point",
        &to,
        "--out",
        route.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let (code, _, err) = wayglass(&[
        "route",
        "--osm",
        r,
        "--from",
        &from,
        "--to",
        "Ateneum",
        "--out",
        route.to_str().unwrap(),
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("Ateneum"), "{err}");

    // A broken one: exit 2, one line naming the file.
    let cut = dir.path().join("cut.osm.gz");
    let gz = std::fs::read(d.join("seattle_triangle.osm.gz")).unwrap();
    std::fs::write(&cut, &gz[..gz.len() / 3]).unwrap();
    let (code, _, err) = wayglass(&["map", "info", "--osm", cut.to_str().unwrap()]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains(cut.to_str().unwrap()), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
}
