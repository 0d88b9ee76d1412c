//! `wayglass eval`: the overlays against ground truth on Helsinki routes,
//! the world perturbed from the map (1.5 m, 2 degrees, 20% of height).
//!
//! The targets without noise (destination success 95%, arrows and
//! alarms 100%) are asserted on all three routes. The IMAGO target
//! (destination success 90%) is not met: its floor is what the pipeline
//! measurably does, so that it does not get worse. The figures are in the
//! README.

use wayglass::eval::{destination_centre, evaluate, prepare, walk_poses, EvalOptions, Noise};
use wayglass::frame::LatLon;
use wayglass::render::text::Fonts;
use wayglass::render::{AdapterPreference, Renderer};
use wayglass::route::router::{route, Target};

use crate::common::helsinki as map;

#[test]
fn three_routes_without_noise_and_one_with_imago_noise() {
    let map = map();
    let mut renderer = Renderer::new(AdapterPreference::Cpu, Fonts::shipped()).unwrap();
    // (from, to, destination success floor, arrow floor, alarm floor)
    let routes = [
        (LatLon::new(60.17100, 24.94210), "Ateneum", 0.95, 1.0, 1.0),
        (LatLon::new(60.16866, 24.94550), "Stockmann", 0.95, 1.0, 1.0),
        (
            LatLon::new(60.16866, 24.94550),
            "tuomiokirkko",
            0.95,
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
        // Each row says where its true pose stood and looked.
        for row in &rep.frames {
            let (p, _) = &poses[row.frame];
            assert_eq!(row.true_pos_enu, [p.pos_enu.x, p.pos_enu.y]);
            assert_eq!(row.true_heading_deg, p.heading_deg());
        }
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
            // frame. The pipeline meets the target there too (98%: in one
            // frame the building is a sliver 16 px wide at the frame's
            // edge, and its corner's splats reach 4 px past the corner).
            let exact = EvalOptions {
                world_error: None,
                ..EvalOptions::default()
            };
            let world = prepare(&map, &r, &exact).unwrap();
            let rep = evaluate(&map, &r, &world, &poses, &exact, &mut renderer).unwrap();
            let e = &rep.summary;
            assert_eq!(e.osm_only_success_rate, Some(1.0), "{e:?}");
            assert!(e.destination_success_rate.unwrap() >= 0.95, "{e:?}");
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

/// The panoramas place a misregistered destination for every pose: the
/// alignment that matched the most of its walls moves the map's footprint
/// towards the world's, and a pose near no panorama draws that aligned
/// extrusion; a request that uses no panorama draws the footprint as
/// mapped.
#[test]
fn the_best_alignment_places_the_destination_far_from_every_panorama() {
    use geo::Centroid;
    use wayglass::camera::{Camera, DisplayProfile, Eye};
    use wayglass::guidance::Guide;
    use wayglass::overlay::{
        build_frame, Background, FrameRequest, FrameState, HighlightSource, Layers, OverlayScene,
        Style,
    };
    use wayglass::pose::Pose;

    let map = map();
    let r = route(
        &map,
        map.frame.to_enu(LatLon::new(60.17100, 24.94210)),
        &Target::Name("Ateneum".into()),
    )
    .unwrap();
    let world = prepare(&map, &r, &EvalOptions::default()).unwrap();
    let d = r.destination.as_ref().unwrap().building.unwrap();
    let best = world
        .panos
        .iter()
        .filter_map(|p| p.segmentation.alignment_of(d))
        .max_by_key(|a| a.points)
        .expect("some panorama aligns Ateneum");
    let centre = |f: &geo::MultiPolygon<f64>| {
        let c = f.centroid().unwrap();
        glam::DVec2::new(c.x(), c.y())
    };
    let truth = centre(&world.world[d].footprint);
    let before = (centre(&map.buildings[d].footprint) - truth).length();
    let after = (centre(&best.apply_footprint(&map.buildings[d].footprint)) - truth).length();
    eprintln!("Ateneum: {before:.2} m off as mapped, {after:.2} m as aligned");
    assert!(
        after < 0.5 * before && after < 0.3,
        "{before:.2} m off as mapped, {after:.2} m as aligned"
    );

    let style = Style::default();
    let scene = OverlayScene::new(
        &map,
        &r,
        style.clone(),
        world
            .panos
            .iter()
            .map(|p| (p.centre_enu, p.segmentation.clone(), p.samples_per_turn))
            .collect(),
    );
    // 30 m before the end of the route, facing Ateneum.
    let p = r.point_at(r.length_m() - 30.0);
    let to = destination_centre(&map, &r).unwrap() - p;
    let pose = Pose::from_angles(0.0, p, 1.6, wayglass::frame::bearing_deg(to), 0.0, 0.0);
    let camera = Camera::new(
        &pose,
        DisplayProfile::MoverioBt300.intrinsics(),
        Eye::Mono,
        0.063,
    );
    let guidance = Guide::new(&map, &r, style.guidance).update(pose.pos_enu(), pose.heading_deg());
    let fonts = Fonts::shipped();
    let source = |pano_radius_m: f64| {
        let req = FrameRequest {
            camera,
            guidance: guidance.clone(),
            background: Background::Transparent,
            layers: Layers::ALL,
            pano_radius_m,
            accuracy_m: Some(0.0),
            heading_accuracy_deg: Some(0.0),
        };
        let built = build_frame(&scene, &map, &r, &req, &mut FrameState::default(), &fonts);
        (built.pano, built.anchors.highlight_source)
    };
    // A radius too small to reach any panorama, and none at all.
    assert_eq!(
        source(1e-3),
        (None, Some(HighlightSource::AlignedExtrusion))
    );
    assert_eq!(source(0.0), (None, Some(HighlightSource::Extrusion)));
}
