//! `wayglass eval`: the overlays against ground truth on Helsinki routes,
//! the world perturbed from the map (1.5 m, 2 degrees, 20% of height).
//!
//! The targets (no noise: destination success 95%, arrows and
//! alarms 100%; IMAGO noise: destination success 90%): arrows and alarms
//! reach theirs on all three routes, the destination on the demo route;
//! the other floors are what the pipeline measurably does, so that it does
//! not get worse. The figures are in the README.

use wayglass::eval::{destination_centre, evaluate, prepare, walk_poses, EvalOptions, Noise};
use wayglass::frame::LatLon;
use wayglass::map::{Map, MapOptions};
use wayglass::render::text::Fonts;
use wayglass::render::{AdapterPreference, Renderer};
use wayglass::route::router::{route, Target};

fn map() -> Map {
    Map::load(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("osm_samples/helsinki-center.osm.pbf"),
        &MapOptions::default(),
    )
    .unwrap()
}

#[test]
fn three_routes_without_noise_and_one_with_imago_noise() {
    let map = map();
    let mut renderer = Renderer::new(AdapterPreference::Cpu, Fonts::shipped()).unwrap();
    // (from, to, destination success floor, arrow floor, alarm floor)
    let routes = [
        (LatLon::new(60.17100, 24.94210), "Ateneum", 0.95, 1.0, 1.0),
        (LatLon::new(60.16866, 24.94550), "Stockmann", 0.8, 1.0, 1.0),
        (
            LatLon::new(60.16866, 24.94550),
            "tuomiokirkko",
            0.8,
            1.0,
            1.0,
        ),
    ];
    for (from, to, dest_floor, arrow_floor, alarm_floor) in routes {
        let r = route(&map, map.frame.to_enu(from), &Target::Name(to.into())).unwrap();
        let options = EvalOptions::default();
        let world = prepare(&map, &r, &options).unwrap();
        let poses = walk_poses(&r, destination_centre(&map, &r));
        let rep = evaluate(&map, &r, &world, &poses, &options, &mut renderer).unwrap();
        let s = &rep.summary;
        eprintln!("{to}: {}", serde_json::to_string(s).unwrap());
        assert!(
            s.destination_eligible >= 20,
            "{to}: {} eligible frames",
            s.destination_eligible
        );
        assert!(s.arrow_frames >= 10 && s.alarm_frames >= 20, "{to}");
        assert!(
            s.destination_success_rate.unwrap() >= dest_floor,
            "{to}: {s:?}"
        );
        assert!(s.arrow_correct_rate.unwrap() >= arrow_floor, "{to}: {s:?}");
        assert!(s.alarm_correct_rate.unwrap() >= alarm_floor, "{to}: {s:?}");
        assert_eq!(s.arrows_on_straight, 0, "{to}");
        // What the point cloud buys over the OSM extrusion, on the demo
        // route: the cloud's highlight is at least as good.
        if to == "Ateneum" {
            assert!(
                s.destination_success_rate >= s.osm_only_success_rate,
                "{s:?}"
            );
            let noisy = EvalOptions {
                noise: "imago".parse::<Noise>().unwrap(),
                ..EvalOptions::default()
            };
            let rep = evaluate(&map, &r, &world, &poses, &noisy, &mut renderer).unwrap();
            let n = &rep.summary;
            eprintln!("{to} imago: {}", serde_json::to_string(n).unwrap());
            assert!(n.destination_success_rate.unwrap() >= 0.6, "{n:?}");
            assert!(
                n.arrow_correct_rate.unwrap() >= 0.95 && n.alarm_correct_rate.unwrap() >= 0.95,
                "{n:?}"
            );
            // Same seed, same report.
            let again = evaluate(&map, &r, &world, &poses, &noisy, &mut renderer).unwrap();
            assert_eq!(again.summary, rep.summary);
            // The measure itself: in a world that is the map, the OSM
            // extrusion is the truth's own geometry and scores every
            // frame, and so does the pipeline on this route.
            let exact = EvalOptions {
                world_error: None,
                ..EvalOptions::default()
            };
            let world = prepare(&map, &r, &exact).unwrap();
            let rep = evaluate(&map, &r, &world, &poses, &exact, &mut renderer).unwrap();
            let e = &rep.summary;
            assert_eq!(e.osm_only_success_rate, Some(1.0), "{e:?}");
            assert_eq!(e.destination_success_rate, Some(1.0), "{e:?}");
        }
    }
}

#[test]
fn noise_presets_and_bad_arguments() {
    assert_eq!(
        "imago".parse::<Noise>().unwrap(),
        Noise {
            sigma_m: 0.5,
            sigma_deg: 2.0
        }
    );
    assert_eq!(
        "thesis".parse::<Noise>().unwrap(),
        Noise {
            sigma_m: 3.0,
            sigma_deg: 5.0
        }
    );
    assert_eq!(
        "gps".parse::<Noise>().unwrap(),
        Noise {
            sigma_m: 10.0,
            sigma_deg: 20.0
        }
    );
    assert_eq!(
        "1.5,3".parse::<Noise>().unwrap(),
        Noise {
            sigma_m: 1.5,
            sigma_deg: 3.0
        }
    );
    assert!("loud".parse::<Noise>().is_err());
    assert!("-1,2".parse::<Noise>().is_err());
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_wayglass"))
        .args([
            "eval",
            "--osm",
            "osm_samples/helsinki-center.osm.pbf",
            "--from",
            "60.171,24.942",
            "--to",
            "Ateneum",
            "--noise",
            "loud",
            "--out",
            "/tmp/x.json",
        ])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown noise"));
}

#[test]
fn the_world_differs_from_the_map_by_at_most_the_error() {
    use geo::{Area, Centroid};
    let map = map();
    let e = wayglass::eval::WorldError::default();
    let w = wayglass::eval::perturb_world(&map.buildings, &e, 7);
    let mut moved = 0;
    for (a, b) in map.buildings.iter().zip(&w) {
        let (ca, cb) = (
            a.footprint.centroid().unwrap(),
            b.footprint.centroid().unwrap(),
        );
        let d = ((ca.x() - cb.x()).powi(2) + (ca.y() - cb.y()).powi(2)).sqrt();
        // Shift plus what a 2-degree turn about a group's centre moves it.
        assert!(d < 1.5 + 0.05 * 200.0, "{:?} moved {d}", a.osm_id);
        moved += (d > 0.01) as usize;
        assert!(
            (b.footprint.unsigned_area() - a.footprint.unsigned_area()).abs()
                < 1e-6 * a.footprint.unsigned_area().max(1.0)
        );
        let r = b.height_m / a.height_m;
        assert!((0.79..=1.21).contains(&r) || b.height_m == a.min_height_m + 0.5);
    }
    assert!(moved > 400);
    // Seeded: the same world again.
    let w2 = wayglass::eval::perturb_world(&map.buildings, &e, 7);
    assert!(w
        .iter()
        .zip(&w2)
        .all(|(a, b)| a.footprint == b.footprint && a.height_m == b.height_m));
}
