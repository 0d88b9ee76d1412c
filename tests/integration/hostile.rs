//! Hostile input (issue 23): one regression test per finding of the
//! campaign, each built from the input it described, through the CLI where
//! that is how it was found. None may panic (exit 101), hang or allocate
//! without bound; bad input exits 2 with an error that names what and where,
//! once, with long values cut.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use wayglass::frame::{LatLon, LocalFrame};
use wayglass::map::osm::{OsmBuilder, OsmData};
use wayglass::map::pbf::{encode_pbf, parse_pbf};
use wayglass::map::{Map, MapOptions};

fn wayglass(args: &[&str]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_wayglass"))
        .args(args)
        .stdin(Stdio::null())
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn sample() -> String {
    crate::common::helsinki_path().display().to_string()
}

/// Exit 2 with one `wayglass: error:` line no longer than `max_chars`.
fn refused(code: i32, stderr: &str, max_chars: usize) {
    assert_eq!(code, 2, "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    let line = stderr
        .lines()
        .find(|l| l.starts_with("wayglass: error:"))
        .unwrap_or_else(|| panic!("no error line in {stderr:?}"));
    assert!(
        line.chars().count() <= max_chars,
        "{} characters: {}",
        line.chars().count(),
        &line[..line.len().min(300)]
    );
}

/// A PLY of `points` (x, y, z) in binary big-endian.
fn big_endian_ply(points: &[[f32; 3]]) -> Vec<u8> {
    let mut b = format!(
        "ply\nformat binary_big_endian 1.0\ncomment origin 60.171634 24.9442954\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nend_header\n",
        points.len()
    )
    .into_bytes();
    for p in points {
        for v in p {
            b.extend_from_slice(&v.to_be_bytes());
        }
    }
    b
}

#[test]
fn segment_on_a_big_endian_cloud_without_ground_is_an_error_not_a_panic() {
    let dir = tempfile::tempdir().unwrap();
    // The issue's minimal cloud: 5 points at z = -1e20 and 7 at z = 0.
    let mut pts = vec![[0.0, 0.0, -1e20f32]; 5];
    pts.extend((0..7).map(|i| [i as f32, 1.0, 0.0]));
    let f = dir.path().join("be.ply");
    std::fs::write(&f, big_endian_ply(&pts)).unwrap();
    // It reads as what it says.
    let (cloud, _) = wayglass::cloud::ply::read_ply(&std::fs::read(&f).unwrap()).unwrap();
    assert_eq!(cloud.positions[7], [2.0, 1.0, 0.0]);
    let (out, report) = (dir.path().join("o.ply"), dir.path().join("r.json"));
    let (c, e) = wayglass(&[
        "segment",
        "--osm",
        &sample(),
        "--cloud",
        f.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--report",
        report.to_str().unwrap(),
    ]);
    assert!(c == 0 || c == 2, "exit {c}: {e}");
    assert!(!e.contains("panicked"), "{e}");
}

#[test]
fn style_values_out_of_range_nan_and_infinities_are_refused() {
    use wayglass::overlay::style::Style;
    for (text, names) in [
        (
            "[alarm]\nsize_fraction = 1.0\n",
            "alarm.size_fraction 1 is more than 0.5",
        ),
        (
            "[hud]\nsize_fraction = 1000\n",
            "hud.size_fraction 1000 is more than 0.25",
        ),
        (
            "[hud]\nsize_fraction = nan\n",
            "hud.size_fraction NaN is not a finite number",
        ),
        ("[arrow]\nlift_m = 1e30\n", "arrow.lift_m"),
        (
            "[arrow]\nlength_m = inf\n",
            "arrow.length_m inf is not a finite number",
        ),
        ("[alarm]\nhysteresis_deg = -inf\n", "alarm.hysteresis_deg"),
        (
            "[guidance]\napproach_m = -4.32e31\n",
            "guidance.approach_m -43200000000000000000000000000000 is negative",
        ),
        (
            "[guidance]\narrive_m = 50\n",
            "guidance.arrive_m 50 exceeds guidance.arrive_exit_m 15",
        ),
        ("[guidance]\ngap_m = nan\n", "guidance.gap_m"),
        (
            "[confidence]\nhide_above_m = inf\n",
            "confidence.hide_above_m",
        ),
        (
            "[smoothing]\nposition_beta = 1e300\n",
            "smoothing.position_beta",
        ),
    ] {
        let e = Style::parse(text).unwrap_err().to_string();
        assert!(e.contains(names), "{text}: {e}");
    }
    // The same through `render --style`: exit 2 before a map is loaded.
    let dir = tempfile::tempdir().unwrap();
    let style = dir.path().join("s.toml");
    std::fs::write(&style, "[alarm]\nsize_fraction = 1.0\n").unwrap();
    let (c, e) = wayglass(&[
        "render",
        "--osm",
        &sample(),
        "--from",
        "60.17100,24.94210",
        "--to",
        "Ateneum",
        "--poses",
        "/nonexistent.jsonl",
        "--style",
        style.to_str().unwrap(),
        "--out",
        dir.path().join("o").to_str().unwrap(),
    ]);
    refused(c, &e, 300);
    assert!(e.contains("alarm.size_fraction"), "{e}");
}

#[test]
fn huge_text_sizes_are_not_rasterised() {
    use wayglass::draw::text::{Fonts, TextItem, Weight};
    use wayglass::render::text::TextRasteriser;
    let fonts = Fonts::shipped();
    let mut r = TextRasteriser::new();
    // hud.size_fraction = 1000 at 720 px made 720,000 px glyphs.
    let item = TextItem {
        text: "Ateneum".into(),
        origin_px: [0.0, 0.0],
        size_px: 720_000.0,
        colour: [1.0; 4],
        weight: Weight::Bold,
    };
    let (_, quads) = r.rasterise(&fonts, &[item], 256);
    assert!(quads.is_empty());
}

/// The Helsinki sample with one building ring 600 km away and a way
/// through a node at (0, 0), as the campaign's crafted extract.
fn helsinki_with_far_nodes() -> OsmData {
    let bytes = std::fs::read(crate::common::helsinki_path()).unwrap();
    let mut data = parse_pbf(&bytes).unwrap();
    data.bbox = None;
    let far = OsmBuilder::new(LatLon::new(65.0, 25.5));
    let mut far = far;
    far.building(
        0.0,
        0.0,
        20.0,
        20.0,
        &[("building", "yes"), ("name", "Far")],
    );
    let far = far.finish();
    let base = 9_000_000_000_000i64;
    for (id, p) in &far.nodes {
        data.nodes.insert(base + id, *p);
    }
    for w in far.ways {
        let mut w = w;
        w.id += base;
        w.node_ids.iter_mut().for_each(|n| *n += base);
        data.ways.push(w);
    }
    data.nodes.insert(base - 1, LatLon::new(0.0, 0.0));
    let some_node = *data.ways[0].node_ids.first().unwrap();
    data.ways.push(wayglass::map::osm::OsmWay {
        id: base - 2,
        node_ids: vec![some_node, base - 1],
        tags: wayglass::map::osm::Tags::from_pairs([("highway", "footway")]),
    });
    data
}

#[test]
fn far_nodes_are_dropped_and_the_map_stays_where_its_streets_are() {
    let data = helsinki_with_far_nodes();
    let map = Map::build(&data, &MapOptions::default(), "crafted").unwrap();
    let plain = crate::common::helsinki();
    // The origin is the median node's, within a kilometre of the sample's
    // own (its box's centre), not halfway to the equator.
    let o = LocalFrame::new(plain.frame.origin()).to_enu(map.frame.origin());
    assert!(o.length() < 1000.0, "origin moved {o:?}");
    // The far building's four corners and the node at (0, 0).
    assert_eq!(map.stats.nodes_outside, 5);
    assert_eq!(map.buildings.len(), plain.buildings.len());
    let (lo, hi) = map.extent_enu();
    assert!((hi - lo).max_element() < 10_000.0, "{lo:?} {hi:?}");
    // The ground index over it is the sample's size, not the world's.
    let _ = map.ground_index();
    // And `pano synth` on it, which aborted on a 4.9 TB allocation.
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("crafted.osm.pbf");
    std::fs::write(&f, encode_pbf(&data)).unwrap();
    let out = synth_pano(f.to_str().unwrap(), &dir.path().join("p"));
    assert!(out.join("pano.json").exists());
}

#[test]
fn frames_past_the_pixel_budget_are_refused() {
    for d in [
        "custom:8192,8192,5000,5000,4096,4096",
        "custom:9000,10,5,5,5,5",
    ] {
        let e = d
            .parse::<wayglass::camera::DisplayProfile>()
            .unwrap_err()
            .to_string();
        assert!(e.contains("limits::MAX_FRAME"), "{e}");
    }
    assert!("custom:3840,2160,2000,2000,1920,1080"
        .parse::<wayglass::camera::DisplayProfile>()
        .is_ok());
    let (c, e) = wayglass(&[
        "stream",
        "--osm",
        &sample(),
        "--from",
        "60.17100,24.94210",
        "--to",
        "Ateneum",
        "--display",
        "custom:8192,8192,5000,5000,4096,4096",
    ]);
    refused(c, &e, 300);
}

/// A PNG (signature, IHDR, an empty IDAT, IEND) declaring `w` x `h` RGB
/// pixels and holding none: 57 bytes that claim gigabytes.
fn png_header(w: u32, h: u32) -> Vec<u8> {
    let mut out = vec![0x89, b'P', b'N', b'G', 0x0d, 0x0a, 0x1a, 0x0a];
    let mut chunk = |kind: &[u8], data: &[u8]| {
        let mut body = kind.to_vec();
        body.extend_from_slice(data);
        let mut crc = flate2::Crc::new();
        crc.update(&body);
        out.extend_from_slice(&(data.len() as u32).to_be_bytes());
        out.extend_from_slice(&body);
        out.extend_from_slice(&crc.sum().to_be_bytes());
    };
    let mut ihdr = Vec::new();
    ihdr.extend_from_slice(&w.to_be_bytes());
    ihdr.extend_from_slice(&h.to_be_bytes());
    ihdr.extend_from_slice(&[8, 2, 0, 0, 0]);
    chunk(b"IHDR", &ihdr);
    chunk(b"IDAT", &[]);
    chunk(b"IEND", &[]);
    out
}

#[test]
fn a_huge_background_image_is_refused_before_decoding() {
    let e = wayglass::limits::decode_image(&png_header(60_000, 60_000)).unwrap_err();
    assert!(e.contains("limits::MAX_IMAGE_PIXELS"), "{e}");
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("big.png");
    std::fs::write(&f, png_header(60_000, 60_000)).unwrap();
    let bg = format!("image:{}", f.display());
    let (c, e) = wayglass(&[
        "stream",
        "--osm",
        &sample(),
        "--from",
        "60.17100,24.94210",
        "--to",
        "Ateneum",
        "--background",
        &bg,
    ]);
    refused(c, &e, 400);
    assert!(e.contains("MAX_IMAGE_PIXELS"), "{e}");
}

fn gpx(points: &[(f64, f64)]) -> String {
    let mut s =
        String::from("<?xml version=\"1.0\"?><gpx version=\"1.1\" creator=\"t\"><trk><trkseg>");
    for (lat, lon) in points {
        s.push_str(&format!("<trkpt lat=\"{lat}\" lon=\"{lon}\"/>"));
    }
    s.push_str("</trkseg></trk></gpx>");
    s
}

fn route_gpx(dir: &Path, text: &str) -> (i32, String, PathBuf) {
    let f = dir.join("r.gpx");
    std::fs::write(&f, text).unwrap();
    let out = dir.join("r.geojson");
    let (c, e) = wayglass(&[
        "route",
        "--osm",
        &sample(),
        "--gpx",
        f.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    (c, e, out)
}

#[test]
fn given_routes_far_from_the_map_or_too_large_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let start = (60.17100, 24.94210);
    // 40 points alternating with (0, 0): 2.6 GB and 17.8 s before.
    let alternating: Vec<(f64, f64)> = (0..40)
        .map(|i| if i % 2 == 0 { start } else { (0.0, 0.0) })
        .collect();
    let (c, e, out) = route_gpx(dir.path(), &gpx(&alternating));
    refused(c, &e, 400);
    assert!(
        e.contains("point 1 ") && e.contains("outside the map"),
        "{e}"
    );
    assert!(!out.exists());
    // To near Helsinki's antipode: accepted as 56 km before, as the plane
    // folded it back.
    let (c, e, _) = route_gpx(dir.path(), &gpx(&[start, (-60.17, -155.06)]));
    refused(c, &e, 400);
    assert!(e.contains("outside the map"), "{e}");
    // 100,000 points near the start.
    let many: Vec<(f64, f64)> = (0..100_000)
        .map(|i| (start.0 + (i % 7) as f64 * 1e-6, start.1))
        .collect();
    let (c, e, _) = route_gpx(dir.path(), &gpx(&many));
    refused(c, &e, 400);
    assert!(e.contains("limits::MAX_ROUTE_VERTICES"), "{e}");
    // A 50,000-vertex route GeoJSON to `guide`.
    let coords: Vec<String> = (0..50_000)
        .map(|i| format!("[{},{}]", start.1 + (i % 5) as f64 * 1e-6, start.0))
        .collect();
    let gj = dir.path().join("long.geojson");
    std::fs::write(
        &gj,
        format!(
            "{{\"type\":\"LineString\",\"coordinates\":[{}]}}",
            coords.join(",")
        ),
    )
    .unwrap();
    let (c, e) = wayglass(&["guide", "--osm", &sample(), "--route", gj.to_str().unwrap()]);
    refused(c, &e, 400);
    assert!(e.contains("MAX_ROUTE_VERTICES"), "{e}");
}

#[test]
fn devices_and_huge_files_fail_fast_as_any_reader() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o");
    let out = out.to_str().unwrap();
    for args in [
        vec!["map", "info", "--osm", "/dev/zero"],
        vec!["map", "info", "--osm", "/dev/urandom"],
        vec![
            "route",
            "--osm",
            &sample(),
            "--gpx",
            "/dev/zero",
            "--out",
            out,
        ],
        vec!["guide", "--osm", &sample(), "--route", "/dev/urandom"],
        vec!["cloud", "--pano", "/dev", "--out", out],
    ] {
        let (c, e) = wayglass(&args);
        refused(c, &e, 300);
        assert!(
            e.contains("a device, not a file") || e.contains("no such") || e.contains("pano.json"),
            "{args:?}: {e}"
        );
    }
    // The poses of `guide`, a stream read line by line, and a segment cloud.
    let route = dir.path().join("r.geojson");
    let (c, e) = wayglass(&[
        "route",
        "--osm",
        &sample(),
        "--from",
        "60.17100,24.94210",
        "--to",
        "Ateneum",
        "--out",
        route.to_str().unwrap(),
    ]);
    assert_eq!(c, 0, "{e}");
    let (c, e) = wayglass(&[
        "guide",
        "--osm",
        &sample(),
        "--route",
        route.to_str().unwrap(),
        "--poses",
        "/dev/zero",
    ]);
    refused(c, &e, 300);
    let (c, e) = wayglass(&[
        "segment",
        "--osm",
        &sample(),
        "--cloud",
        "/dev/zero",
        "--out",
        out,
        "--report",
        out,
    ]);
    refused(c, &e, 300);
    // A pano.json larger than its limit.
    let pano = dir.path().join("pano");
    std::fs::create_dir(&pano).unwrap();
    let big = vec![b' '; wayglass::limits::MAX_PANO_META_BYTES as usize + 1];
    std::fs::write(pano.join("pano.json"), big).unwrap();
    let (c, e) = wayglass(&["cloud", "--pano", pano.to_str().unwrap(), "--out", out]);
    refused(c, &e, 300);
    assert!(e.contains("the limit for panorama metadata"), "{e}");
}

/// A synthetic panorama folder to break (64 x 32), from the sample.
fn pano_folder(dir: &Path) -> PathBuf {
    synth_pano(&sample(), &dir.join("pano"))
}

/// `pano synth` of a 64 x 32 panorama on `osm` into `out`.
fn synth_pano(osm: &str, out: &Path) -> PathBuf {
    let (c, e) = wayglass(&[
        "pano",
        "synth",
        "--osm",
        osm,
        "--at",
        "60.1712,24.9418",
        "--size",
        "64x32",
        "--depth-size",
        "32x16",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(c, 0, "{e}");
    out.to_owned()
}

fn set_meta(p: &Path, key: &str, value: serde_json::Value) {
    let f = p.join("pano.json");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&f).unwrap()).unwrap();
    v[key] = value;
    std::fs::write(&f, serde_json::to_string(&v).unwrap()).unwrap();
}

#[test]
fn pano_json_names_that_leave_the_folder_are_refused() {
    use wayglass::panorama::folder::{read_pano_folder, DepthChoice};
    let dir = tempfile::tempdir().unwrap();
    let p = pano_folder(dir.path());
    std::fs::write(
        dir.path().join("outside.png"),
        std::fs::read(p.join("pano.png")).unwrap(),
    )
    .unwrap();
    assert!(read_pano_folder(&p, DepthChoice::Auto).is_ok());
    let abs = dir.path().join("outside.png").display().to_string();
    for (key, name) in [
        ("image", abs.as_str()),
        ("image", "../outside.png"),
        ("depth_gsv", "/etc/passwd"),
        ("depth_png", "sub/../../x.png"),
        ("truth", "../../../../etc/shadow"),
    ] {
        let q = dir.path().join(format!("case-{key}"));
        let _ = std::fs::remove_dir_all(&q);
        std::fs::create_dir(&q).unwrap();
        for f in std::fs::read_dir(&p).unwrap() {
            let f = f.unwrap().path();
            std::fs::copy(&f, q.join(f.file_name().unwrap())).unwrap();
        }
        set_meta(&q, key, serde_json::json!(name));
        let choice = if key == "depth_png" {
            DepthChoice::Png
        } else {
            DepthChoice::Auto
        };
        let e = read_pano_folder(&q, choice).unwrap_err().to_string();
        assert!(
            e.contains("leaves the panorama folder"),
            "{key} {name}: {e}"
        );
    }
}

#[test]
fn errors_quote_long_values_cut_and_say_each_cause_once() {
    let dir = tempfile::tempdir().unwrap();
    let p = pano_folder(dir.path());
    let out = dir.path().join("o.ply");
    let out = out.to_str().unwrap();
    let ten_mb = "x".repeat(10 * 1024 * 1024 / 2);
    // A 5 MB string where pano.json wants a number.
    let q = dir.path().join("long");
    std::fs::create_dir(&q).unwrap();
    for f in std::fs::read_dir(&p).unwrap() {
        let f = f.unwrap().path();
        std::fs::copy(&f, q.join(f.file_name().unwrap())).unwrap();
    }
    set_meta(&q, "heading_deg", serde_json::json!(ten_mb));
    let (c, e) = wayglass(&["cloud", "--pano", q.to_str().unwrap(), "--out", out]);
    refused(c, &e, 1000);
    // A 100,000-character --to.
    let to = "Ateneum".repeat(100_000 / 7);
    let (c, e) = wayglass(&[
        "route",
        "--osm",
        &sample(),
        "--from",
        "60.17100,24.94210",
        "--to",
        &to,
        "--out",
        out,
    ]);
    refused(c, &e, 400);
    assert!(e.contains("no building is named"), "{e}");
    // A style, a model transform and a route GeoJSON with a long string.
    let style = format!("[hud]\nweight = \"{ten_mb}\"\n");
    let m = wayglass::overlay::style::Style::parse(&style)
        .unwrap_err()
        .to_string();
    assert!(m.len() < 1000, "{}", m.len());
    let t = format!("{{\"scale\": \"{ten_mb}\", \"translation\": [0, 0, 0]}}");
    let m = wayglass::pose::adapters::ModelTransform::from_json(&t)
        .unwrap_err()
        .to_string();
    assert!(m.len() < 1000, "{}", m.len());
    let g = format!("{{\"type\": \"{ten_mb}\"}}");
    let m = wayglass::route::given::line_from_geojson(&g)
        .unwrap_err()
        .to_string();
    assert!(m.len() < 1000, "{}", m.len());
    // An unreadable depth.png and truth.png: said once, and named as what
    // they are.
    std::fs::write(p.join("depth.png"), b"not a png").unwrap();
    let (c, e) = wayglass(&[
        "cloud",
        "--pano",
        p.to_str().unwrap(),
        "--depth",
        "png",
        "--out",
        out,
    ]);
    refused(c, &e, 400);
    assert_eq!(e.matches("not a readable PNG").count(), 1, "{e}");
    std::fs::write(p.join("truth.png"), b"not a png").unwrap();
    let (c, e) = wayglass(&["cloud", "--pano", p.to_str().unwrap(), "--out", out]);
    refused(c, &e, 400);
    assert!(e.contains("truth.png") && !e.contains("depth image"), "{e}");
    assert_eq!(e.matches("not a readable PNG").count(), 1, "{e}");
}

#[test]
fn ply_counts_past_the_file_are_refused_before_reading() {
    let ascii = b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nelement face 1000000000\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n";
    let e = wayglass::cloud::ply::read_ply(ascii)
        .unwrap_err()
        .to_string();
    assert!(e.contains("1000000000 face elements"), "{e}");
    let mut bin = b"ply\nformat binary_little_endian 1.0\nelement vertex 40000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n".to_vec();
    bin.extend_from_slice(&[0u8; 120]);
    let e = wayglass::cloud::ply::read_ply(&bin)
        .unwrap_err()
        .to_string();
    assert!(e.contains("more than"), "{e}");
}

#[test]
fn a_closed_stdout_ends_the_command_quietly() {
    // `wayglass map info | head -0`: the reader is gone before the map is
    // loaded and printed. It panicked in println!.
    let mut child = Command::new(env!("CARGO_BIN_EXE_wayglass"))
        .args(["map", "info", "--osm", &sample()])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let e = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(141), "{e}");
    assert!(e.is_empty(), "{e}");
}

/// Runs wayglass with `args`, sampling its peak resident memory (`VmHWM`,
/// KiB) every few milliseconds while it runs: (exit status, stderr, the
/// last peak read; the peak only grows, so the last read is within a few
/// milliseconds of the whole run's).
fn wayglass_peak_kib(args: &[&str]) -> (i32, String, u64) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_wayglass"))
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let status = format!("/proc/{}/status", child.id());
    let mut peak = 0;
    let code = loop {
        if let Some(hwm) = std::fs::read_to_string(&status).ok().and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("VmHWM:"))
                .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
        }) {
            peak = peak.max(hwm);
        }
        if let Some(st) = child.try_wait().unwrap() {
            break st.code().unwrap_or(-1);
        }
        std::thread::sleep(std::time::Duration::from_millis(3));
    };
    let mut e = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut e).unwrap();
    (code, e, peak)
}

/// A 16384 x 8192 RGB PNG (a Street View panorama's full resolution), a
/// grey gradient by rows, so that it compresses.
fn full_resolution_png(path: &Path) {
    let (w, h) = (16384u32, 8192u32);
    let file = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut enc = png::Encoder::new(file, w, h);
    enc.set_color(png::ColorType::Rgb);
    enc.set_compression(png::Compression::Fast);
    let mut writer = enc.write_header().unwrap();
    let mut stream = writer.stream_writer().unwrap();
    let mut row = vec![0u8; 3 * w as usize];
    for y in 0..h {
        row.fill((y / 32) as u8);
        std::io::Write::write_all(&mut stream, &row).unwrap();
    }
    stream.finish().unwrap();
}

const GIB_KIB: u64 = 1024 * 1024;

/// Issue 44: `cloud --step 1` on a full-resolution panorama aborted on a
/// failed 276 MB allocation after 1.7 GB. Now the step is refused up
/// front with the figure and the step to use, within 1 GB; the default
/// step (a point per depth cell) makes the cloud.
#[test]
fn a_full_resolution_panorama_at_step_1_is_refused_within_a_gigabyte() {
    let dir = tempfile::tempdir().unwrap();
    let pano = pano_folder(dir.path());
    full_resolution_png(&pano.join("pano.png"));
    let out = dir.path().join("c.ply");
    let out = out.to_str().unwrap();
    let p = pano.to_str().unwrap();
    let (c, e, peak) = wayglass_peak_kib(&["cloud", "--pano", p, "--step", "1", "--out", out]);
    assert_eq!(c, 2, "{e}");
    // 134,217,728 points, 262,144 a cell of the 32 x 16 depth map; at most
    // 32,768 (64 a cell): 16384 / s * 8192 / s <= 32768 from s = 64.
    assert!(
        e.contains("gives 134217728 points") && e.contains("use step 64 or more"),
        "{e}"
    );
    assert!(peak < GIB_KIB, "peak {peak} KiB");
    let (c, e, peak) = wayglass_peak_kib(&["cloud", "--pano", p, "--out", out]);
    assert_eq!(c, 0, "{e}");
    assert!(peak < GIB_KIB, "peak {peak} KiB");
}

/// Issue 44: `--background image:` with a 16384 x 8192 PNG went past 2
/// GB. It is scaled to the frame as it is decoded, row by row, and the
/// frame is the picture's grey.
#[test]
fn a_full_resolution_background_is_scaled_as_it_is_decoded() {
    let dir = tempfile::tempdir().unwrap();
    let big = dir.path().join("big.png");
    full_resolution_png(&big);
    let poses = dir.path().join("p.jsonl");
    std::fs::write(
        &poses,
        r#"{"t": 0, "lat": 60.17085, "lon": 24.94235, "heading": 120}"#,
    )
    .unwrap();
    let out = dir.path().join("frames");
    let bg = format!("image:{}", big.display());
    let osm = sample();
    let (c, e, peak) = wayglass_peak_kib(&[
        "render",
        "--osm",
        &osm,
        "--from",
        "60.17100,24.94210",
        "--to",
        "Ateneum",
        "--poses",
        poses.to_str().unwrap(),
        "--layers",
        "",
        "--background",
        &bg,
        "--display",
        "custom:320,180,500,500,160,90",
        "--adapter",
        "cpu",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(c, 0, "{e}");
    assert!(peak < GIB_KIB, "peak {peak} KiB");
    // The picture's rows run from grey 0 (top) to 255 (bottom): averaged
    // to 180 rows, row y is about 256 * (y + 0.5) / 180 - 0.5.
    let img = image::open(out.join("frame_000000.png"))
        .unwrap()
        .to_rgba8();
    for y in [10u32, 90, 170] {
        let want = 256.0 * (y as f64 + 0.5) / 180.0 - 0.5;
        let got = img.get_pixel(5, y)[0] as f64;
        assert!((got - want).abs() <= 2.0, "row {y}: {got} vs {want}");
    }
}
