//! `wayglass route` and `wayglass guide` end to end, and their bad input.

use std::process::{Command, Stdio};

fn sample() -> String {
    crate::common::helsinki_path().display().to_string()
}

fn wayglass(args: &[&str], stdin: Option<&str>) -> (i32, String, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_wayglass"))
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    if let Some(s) = stdin {
        use std::io::Write;
        child.stdin.take().unwrap().write_all(s.as_bytes()).unwrap();
    } else {
        drop(child.stdin.take());
    }
    let out = child.wait_with_output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn assert_bad(r: (i32, String, String), expect: &str) {
    assert_eq!(r.0, 2, "{}", r.2);
    assert!(r.2.contains(expect), "{}", r.2);
    assert!(!r.2.contains("panicked"), "{}", r.2);
}

#[test]
fn route_then_guide() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("route.geojson");
    let osm = sample();
    let (c, _, e) = wayglass(
        &[
            "route",
            "--osm",
            &osm,
            "--from",
            "60.17100,24.94210",
            "--to",
            "Ateneum",
            "--out",
            out.to_str().unwrap(),
        ],
        None,
    );
    assert_eq!(c, 0, "{e}");
    let f: serde_json::Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    assert_eq!(f["type"], "Feature");
    assert_eq!(f["geometry"]["type"], "LineString");
    let p = &f["properties"];
    assert_eq!(p["destination"]["name"], "Ateneum");
    assert!(p["destination"]["osm_id"]
        .as_str()
        .unwrap()
        .starts_with('w'));
    assert!(p["length_m"].as_f64().unwrap() > 50.0);
    let t = &p["turns"][0];
    for k in [
        "intersection_id",
        "at",
        "distance_m",
        "angle_deg",
        "class",
        "out_arm_bearing_deg",
    ] {
        assert!(!t[k].is_null(), "{k}");
    }
    // Guide along two poses from stdin.
    let poses = "{\"t\": 0, \"lat\": 60.17100, \"lon\": 24.94210, \"heading\": 90}\n\n{\"t\": 1, \"lat\": 60.17098, \"lon\": 24.94215, \"heading\": 100}\n";
    let (c, o, e) = wayglass(
        &["guide", "--osm", &osm, "--route", out.to_str().unwrap()],
        Some(poses),
    );
    assert_eq!(c, 0, "{e}");
    let lines: Vec<serde_json::Value> = o
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 2);
    assert_eq!(lines[1]["t"], 1.0);
    assert!(lines[0]["state"].is_string());
    assert!(lines[0]["next_turn"]["mouth_relative_deg"].is_number());
    // The same route given back as GeoJSON, GPX and OSRM.
    let coords = f["geometry"]["coordinates"].as_array().unwrap();
    let gpx_pts: String = coords
        .iter()
        .map(|c| format!("<trkpt lat=\"{}\" lon=\"{}\"/>", c[1], c[0]))
        .collect();
    let gpx = format!("<?xml version=\"1.0\"?><gpx version=\"1.1\" creator=\"t\" xmlns=\"http://www.topografix.com/GPX/1/1\"><trk><trkseg>{gpx_pts}</trkseg></trk></gpx>");
    let gf = tmp.path().join("r.gpx");
    std::fs::write(&gf, gpx).unwrap();
    let osrm = serde_json::json!({"code": "Ok", "routes": [{"geometry": f["geometry"]}]});
    let of = tmp.path().join("osrm.json");
    std::fs::write(&of, osrm.to_string()).unwrap();
    for (flag, file) in [("--gpx", &gf), ("--geojson", &out), ("--osrm", &of)] {
        let o2 = tmp.path().join("again.geojson");
        let (c, _, e) = wayglass(
            &[
                "route",
                "--osm",
                &osm,
                flag,
                file.to_str().unwrap(),
                "--out",
                o2.to_str().unwrap(),
            ],
            None,
        );
        assert_eq!(c, 0, "{flag}: {e}");
        let g: serde_json::Value = serde_json::from_slice(&std::fs::read(&o2).unwrap()).unwrap();
        let (a, b) = (
            g["properties"]["length_m"].as_f64().unwrap(),
            p["length_m"].as_f64().unwrap(),
        );
        assert!((a - b).abs() < 2.0, "{flag}: {a} vs {b}");
        assert_eq!(
            g["properties"]["turns"].as_array().unwrap().len(),
            p["turns"].as_array().unwrap().len(),
            "{flag}"
        );
    }
}

#[test]
fn bad_route_requests() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("r.geojson");
    let o = out.to_str().unwrap();
    let osm = sample();
    let run = |extra: &[&str]| {
        let mut a = vec!["route", "--osm", &osm, "--out", o];
        a.extend_from_slice(extra);
        wayglass(&a, None)
    };
    assert_bad(
        run(&["--from", "60.171,24.942", "--to", "Atenium"]),
        "no building is named",
    );
    // Latitude and longitude the wrong way round, where the swapped pair
    // is on the map: said so.
    assert_bad(
        run(&["--from", "24.942,60.171", "--to", "Ateneum"]),
        "--from 24.9420000,60.1710000 lies off the map, but 60.1710000,24.9420000 is on it: latitude and longitude swapped?",
    );
    assert_bad(
        run(&["--from", "60.171,24.942", "--to-point", "24.944,60.1714"]),
        "--to-point 24.9440000,60.1714000 lies off the map",
    );
    // Off the map whichever way round: the distance, as before.
    assert_bad(
        run(&["--from", "48.85,2.35", "--to", "Ateneum"]),
        "outside the map?",
    );
    assert_bad(
        run(&["--from", "60.171,24.942", "--to", "Atenium"]),
        "Ateneum (w",
    );
    assert_bad(
        run(&["--from", "60.171,24.942", "--to-id", "w1"]),
        "no building has the OSM id w1",
    );
    assert_bad(
        run(&["--from", "61.5,24.942", "--to", "Ateneum"]),
        "from the nearest walkable street",
    );
    assert_bad(run(&["--to", "Ateneum"]), "--from");
    assert_bad(run(&["--from", "60.171,24.942"]), "give the destination");
    let write = |name: &str, text: &str| {
        let f = tmp.path().join(name);
        std::fs::write(&f, text).unwrap();
        f
    };
    let empty = write("e.gpx", "<?xml version=\"1.0\"?><gpx version=\"1.1\" creator=\"t\" xmlns=\"http://www.topografix.com/GPX/1/1\"></gpx>");
    assert_bad(
        run(&["--gpx", empty.to_str().unwrap()]),
        "no track or route points",
    );
    let bad = write(
        "b.geojson",
        "{\"type\": \"LineString\", \"coordinates\": [[24.94, 60.17]",
    );
    assert_bad(run(&["--geojson", bad.to_str().unwrap()]), "not GeoJSON");
    let nol = write(
        "p.geojson",
        "{\"type\": \"Point\", \"coordinates\": [24.94, 60.17]}",
    );
    assert_bad(
        run(&["--geojson", nol.to_str().unwrap()]),
        "holds no LineString",
    );
    let osrm = write(
        "o.json",
        "{\"code\": \"NoRoute\", \"message\": \"Impossible route\"}",
    );
    assert_bad(run(&["--osrm", osrm.to_str().unwrap()]), "NoRoute");
    let osrm = write("o2.json", "{\"routes\": ");
    assert_bad(
        run(&["--osrm", osrm.to_str().unwrap()]),
        "not an OSRM route response",
    );
    assert_bad(run(&["--gpx", "/nonexistent.gpx"]), "cannot read");
}

#[test]
fn unreachable_in_a_disconnected_extract() {
    use wayglass::frame::LatLon;
    use wayglass::map::osm::OsmBuilder;
    let mut b = OsmBuilder::new(LatLon::new(60.17, 24.94));
    b.way_at(&[(0.0, 0.0), (0.0, 100.0)], &[("highway", "residential")]);
    b.way_at(&[(50.0, 0.0), (50.0, 100.0)], &[("highway", "residential")]);
    b.building(60.0, 40.0, 70.0, 60.0, &[("name", "Island")]);
    let tmp = tempfile::tempdir().unwrap();
    let f = tmp.path().join("two.osm.pbf");
    std::fs::write(&f, wayglass::map::pbf::encode_pbf(&b.finish())).unwrap();
    let from = {
        let frame = wayglass::frame::LocalFrame::new(LatLon::new(60.17, 24.94));
        frame.to_latlon(glam::DVec2::new(0.0, 10.0)).to_string()
    };
    let out = tmp.path().join("r.geojson");
    let r = wayglass(
        &[
            "route",
            "--osm",
            f.to_str().unwrap(),
            "--from",
            &from,
            "--to",
            "island",
            "--out",
            out.to_str().unwrap(),
        ],
        None,
    );
    assert_bad(r, "no walkable path");
}

#[test]
fn bad_poses_for_guide() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("route.geojson");
    let osm = sample();
    let (c, _, e) = wayglass(
        &[
            "route",
            "--osm",
            &osm,
            "--from",
            "60.17100,24.94210",
            "--to",
            "Ateneum",
            "--out",
            out.to_str().unwrap(),
        ],
        None,
    );
    assert_eq!(c, 0, "{e}");
    let r = wayglass(
        &["guide", "--osm", &osm, "--route", out.to_str().unwrap()],
        Some("{\"t\": 0, \"lat\": 60.171}\n"),
    );
    assert_bad(r, "stdin:1");
}
