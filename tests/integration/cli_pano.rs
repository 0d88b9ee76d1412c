//! `wayglass pano synth | synth-route` and `wayglass cloud` end to end, and
//! broken panorama folders: a clear message, exit status 2, no panic.

use std::path::{Path, PathBuf};
use std::process::Command;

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

fn synth(dir: &Path) {
    let (code, err) = wayglass(&[
        "pano",
        "synth",
        "--osm",
        &sample(),
        "--at",
        "60.16866,24.94550",
        "--heading",
        "80",
        "--size",
        "512x256",
        "--depth-size",
        "256x128",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
    }
}

fn cloud(dir: &Path, extra: &[&str]) -> (i32, String, PathBuf) {
    let out = dir.join("cloud.ply");
    let mut args = vec![
        "cloud",
        "--pano",
        dir.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    let (code, err) = wayglass(&args);
    (code, err, out)
}

fn assert_bad(code: i32, err: &str, expect: &str) {
    assert_eq!(code, 2, "{err}");
    assert!(err.contains(expect), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn synth_writes_a_folder_the_cloud_command_reads() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("p");
    synth(&dir);
    for f in [
        "pano.png",
        "depth.png",
        "depth.gsv.txt",
        "truth.png",
        "pano.json",
    ] {
        assert!(dir.join(f).exists(), "{f}");
    }
    let meta: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("pano.json")).unwrap()).unwrap();
    assert_eq!(meta["image_size"], serde_json::json!([512, 256]));
    assert_eq!(meta["depth_gsv_size"], serde_json::json!([256, 128]));
    assert_eq!(meta["truth_legend"]["0"], "sky");
    assert!(meta["map_origin"].is_array());
    let (code, err, out) = cloud(&dir, &[]);
    assert_eq!(code, 0, "{err}");
    let (c, _) = wayglass::cloud::ply::read_ply(&std::fs::read(out).unwrap()).unwrap();
    assert!(c.len() > 5000);
    let (code, err, _) = cloud(&dir, &["--depth", "png", "--step", "1"]);
    assert_eq!(code, 0, "{err}");
}

#[test]
fn synth_route_writes_one_folder_per_station() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("route");
    let (code, err) = wayglass(&[
        "pano",
        "synth-route",
        "--osm",
        &sample(),
        "--along",
        "60.16866,24.94550;60.16880,24.94650",
        "--every",
        "20",
        "--size",
        "256x128",
        "--depth-size",
        "128x64",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let index: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("panos.json")).unwrap()).unwrap();
    // About 57 m of polyline: stations at 0, 20 and 40 m.
    assert_eq!(index["panoramas"].as_array().unwrap().len(), 3);
    assert!(out.join("pano_002/pano.json").exists());
}

#[test]
fn broken_folders_are_clear_errors() {
    let tmp = tempfile::tempdir().unwrap();
    let good = tmp.path().join("good");
    synth(&good);
    let broken = |name: &str, f: &dyn Fn(&Path)| -> (i32, String) {
        let d = tmp.path().join(name);
        copy_dir(&good, &d);
        f(&d);
        let (code, err, _) = cloud(&d, &[]);
        (code, err)
    };
    let (c, e) = broken("nojson", &|d| {
        std::fs::remove_file(d.join("pano.json")).unwrap()
    });
    assert_bad(c, &e, "pano.json");
    let (c, e) = broken("badjson", &|d| {
        std::fs::write(d.join("pano.json"), "{ not json").unwrap()
    });
    assert_bad(c, &e, "pano.json");
    let (c, e) = broken("nolat", &|d| {
        std::fs::write(d.join("pano.json"), r#"{"lon": 24.9, "heading_deg": 0}"#).unwrap()
    });
    assert_bad(c, &e, "missing field `lat`");
    let (c, e) = broken("badlat", &|d| {
        std::fs::write(
            d.join("pano.json"),
            r#"{"lat": 123, "lon": 24.9, "heading_deg": 0}"#,
        )
        .unwrap()
    });
    assert_bad(c, &e, "bad panorama pose");
    let (c, e) = broken("notequirect", &|d| {
        image::RgbImage::new(300, 200)
            .save(d.join("pano.png"))
            .unwrap()
    });
    assert_bad(c, &e, "not 2:1");
    let (c, e) = broken("notimage", &|d| {
        std::fs::write(d.join("pano.png"), "hello").unwrap()
    });
    assert_bad(c, &e, "not a readable image");
    let (c, e) = broken("gsvbroken", &|d| {
        std::fs::write(d.join("depth.gsv.txt"), "eJ!!!").unwrap()
    });
    assert_bad(c, &e, "not base64");
    let (c, e) = broken("gsvtrunc", &|d| {
        let t = std::fs::read_to_string(d.join("depth.gsv.txt")).unwrap();
        std::fs::write(d.join("depth.gsv.txt"), &t[..t.len() / 3]).unwrap()
    });
    assert_bad(c, &e, "zlib");
    let (c, e) = broken("png8", &|d| {
        std::fs::remove_file(d.join("depth.gsv.txt")).unwrap();
        image::GrayImage::new(512, 256)
            .save(d.join("depth.png"))
            .unwrap()
    });
    assert_bad(c, &e, "not 16-bit grayscale");
    let (c, e) = broken("nodepth", &|d| {
        std::fs::remove_file(d.join("depth.gsv.txt")).unwrap();
        std::fs::remove_file(d.join("depth.png")).unwrap();
    });
    assert_bad(c, &e, "no depth");
    let (c, e) = broken("depthnot21", &|d| {
        std::fs::remove_file(d.join("depth.gsv.txt")).unwrap();
        let png = wayglass::panorama::depth::gray16_png(30, 20, &vec![1000; 600], &[]);
        std::fs::write(d.join("depth.png"), png).unwrap()
    });
    assert_bad(c, &e, "depth map is 30 x 20");
    let (c, e, _) = cloud(&tmp.path().join("missing"), &[]);
    assert_bad(c, &e, "no such panorama folder");
    let (c, e, _) = cloud(&good, &["--step", "0"]);
    assert_bad(c, &e, "step 0");
}

#[test]
fn bad_synth_arguments() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("x");
    let o = out.to_str().unwrap();
    let (c, e) = wayglass(&[
        "pano",
        "synth",
        "--osm",
        &sample(),
        "--at",
        "60.17,24.94",
        "--size",
        "100x100",
        "--out",
        o,
    ]);
    assert_bad(c, &e, "not 2:1");
    let (c, e) = wayglass(&[
        "pano",
        "synth",
        "--osm",
        &sample(),
        "--at",
        "10.0,10.0",
        "--out",
        o,
    ]);
    assert_bad(c, &e, "outside the extract");
    let (c, e) = wayglass(&[
        "pano",
        "synth",
        "--osm",
        &sample(),
        "--at",
        "60.17,24.94",
        "--camera-height",
        "-1",
        "--out",
        o,
    ]);
    assert_bad(c, &e, "camera-height");
}
