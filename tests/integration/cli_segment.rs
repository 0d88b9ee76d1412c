//! `wayglass segment` end to end with a truth folder, and its bad input.

use std::path::{Path, PathBuf};
use std::process::Command;

use wayglass::cloud::{ply, PointCloud};
use wayglass::frame::LatLon;

fn sample() -> String {
    crate::common::helsinki_path().display().to_string()
}

fn wayglass(args: &[&str]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_wayglass"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn segment(cloud: &Path, extra: &[&str], dir: &Path) -> (i32, String, PathBuf) {
    let report = dir.join("report.json");
    let out = dir.join("labelled.ply");
    let osm = sample();
    let mut args = vec![
        "segment",
        "--osm",
        &osm,
        "--cloud",
        cloud.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--report",
        report.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    let (c, e) = wayglass(&args);
    (c, e, report)
}

fn write_cloud(path: &Path, cloud: &PointCloud) {
    let mut bytes = Vec::new();
    ply::write_ply(cloud, None, &mut bytes).unwrap();
    std::fs::write(path, bytes).unwrap();
}

#[test]
fn segments_a_synthetic_cloud_and_scores_it() {
    let tmp = tempfile::tempdir().unwrap();
    let pano = tmp.path().join("pano");
    let (c, e) = wayglass(&[
        "pano",
        "synth",
        "--osm",
        &sample(),
        "--at",
        "60.16866,24.94550",
        "--heading",
        "80",
        "--size",
        "1024x512",
        "--out",
        pano.to_str().unwrap(),
    ]);
    assert_eq!(c, 0, "{e}");
    let cloud = tmp.path().join("cloud.ply");
    let (c, e) = wayglass(&[
        "cloud",
        "--pano",
        pano.to_str().unwrap(),
        "--out",
        cloud.to_str().unwrap(),
    ]);
    assert_eq!(c, 0, "{e}");
    let (c, e, report) = segment(
        &cloud,
        &[
            "--pano",
            pano.to_str().unwrap(),
            "--truth",
            pano.to_str().unwrap(),
            "--color-by-label",
        ],
        tmp.path(),
    );
    assert_eq!(c, 0, "{e}");
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(report).unwrap()).unwrap();
    assert!(r["counts"]["building"].as_u64().unwrap() > 1000);
    assert!(r["counts"]["ground"].as_u64().unwrap() > 1000);
    let b = &r["buildings"][0];
    assert!(b["osm_id"].as_str().unwrap().starts_with(['w', 'r']));
    assert!(b["points"].as_u64().unwrap() > 100);
    assert!(r["intersections"][0]["area_covered_m2"].as_f64().unwrap() > 0.0);
    assert!(r["times_ms"]["label_ms"].is_number());
    let t = &r["truth"];
    assert!(t["building"]["precision"].as_f64().unwrap() > 0.98);
    assert!(t["building"]["recall"].as_f64().unwrap() > 0.95);
    assert!(t["intersection"]["recall"].is_number() && t["ground"]["precision"].is_number());
    assert!(t["per_building"][0]["osm_id"].is_string());
    // The labelled PLY carries labels and the label colours.
    let (lab, labels) =
        ply::read_ply(&std::fs::read(tmp.path().join("labelled.ply")).unwrap()).unwrap();
    let labels = labels.expect("labels");
    assert_eq!(labels.len(), lab.len());
    let i = labels.labels.iter().position(|&l| l == 4).unwrap();
    assert_eq!(lab.colors[i], wayglass::segment::Label::Building.colour());
    assert!(labels.instances[i] >= 0);
    // With outlier removal the report says what it did.
    let (c, e, report) = segment(
        &cloud,
        &["--pano", pano.to_str().unwrap(), "--remove-outliers"],
        tmp.path(),
    );
    assert_eq!(c, 0, "{e}");
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(report).unwrap()).unwrap();
    assert_eq!(r["outliers_enabled"], true);
    assert!(
        r["outliers_removed"].is_number() && r["times_ms"]["outliers_ms"].as_f64().unwrap() > 0.0
    );
}

fn assert_bad(c: i32, e: &str, expect: &str) {
    assert_eq!(c, 2, "{e}");
    assert!(e.contains(expect), "{e}");
    assert!(!e.contains("panicked"), "{e}");
}

#[test]
fn bad_clouds() {
    let tmp = tempfile::tempdir().unwrap();
    let f = tmp.path().join("c.ply");
    let origin = Some(LatLon::new(60.1716340, 24.9442954));
    write_cloud(
        &f,
        &PointCloud {
            origin,
            ..Default::default()
        },
    );
    let (c, e, _) = segment(&f, &[], tmp.path());
    assert_bad(c, &e, "the cloud is empty");
    // Far outside the map: 50 km away.
    let far = PointCloud {
        origin,
        positions: (0..100)
            .map(|i| [50_000.0 + i as f32, 0.0, (i % 10) as f32])
            .collect(),
        colors: vec![[0; 3]; 100],
        ..Default::default()
    };
    write_cloud(&f, &far);
    let (c, e, _) = segment(&f, &[], tmp.path());
    assert_bad(c, &e, "from the nearest street");
    // All NaN.
    let nan = PointCloud {
        origin,
        positions: vec![[f32::NAN; 3]; 20],
        colors: vec![[0; 3]; 20],
        ..Default::default()
    };
    write_cloud(&f, &nan);
    let (c, e, _) = segment(&f, &[], tmp.path());
    assert_bad(c, &e, "finite coordinates");
    // Some NaN among good points: skipped, labelled other, counted.
    let mut mixed = PointCloud {
        origin,
        ..Default::default()
    };
    for i in 0..2000 {
        let x = (i % 50) as f32 - 25.0;
        let y = (i / 50) as f32 - 20.0;
        mixed
            .positions
            .push([x, y, if i % 3 == 0 { 5.0 } else { 0.0 }]);
        mixed.colors.push([0; 3]);
    }
    mixed.positions[7] = [f32::NAN, 0.0, 0.0];
    mixed.positions[8] = [0.0, f32::INFINITY, 0.0];
    write_cloud(&f, &mixed);
    let (c, e, report) = segment(&f, &[], tmp.path());
    assert_eq!(c, 0, "{e}");
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(report).unwrap()).unwrap();
    assert_eq!(r["non_finite_skipped"], 2);
    // A PLY with missing properties, and one whose header lies.
    std::fs::write(&f, "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n1 2\n").unwrap();
    let (c, e, _) = segment(&f, &[], tmp.path());
    assert_bad(c, &e, "vertex property z");
    let mut bytes = Vec::new();
    ply::write_ply(&mixed, None, &mut bytes).unwrap();
    let lying = String::from_utf8_lossy(&bytes).replacen(
        "element vertex 2000",
        "element vertex 9000000",
        1,
    );
    std::fs::write(&f, lying.as_bytes()).unwrap();
    let (c, e, _) = segment(&f, &[], tmp.path());
    assert_bad(c, &e, "declares");
    let (c, e, _) = segment(&tmp.path().join("missing.ply"), &[], tmp.path());
    assert_bad(c, &e, "cannot read");
    write_cloud(&f, &mixed);
    let (c, e, _) = segment(&f, &["--tolerance", "-1"], tmp.path());
    assert_bad(c, &e, "tolerance -1 m");
}
