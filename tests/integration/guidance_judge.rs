//! Guidance a walker can follow, checked by the judge (`eval::judge`),
//! which sees only the true pose and the route: the judge's own geometry
//! checked by hand on a plain crossing, then eval's walks (look-arounds
//! before and after every turn, a pause and a wrong turn at each, a glance
//! back mid-stretch) on four Helsinki routes and one in a second city (a
//! generated piece of Barcelona's Eixample), without noise and under
//! IMAGO's (0.5 m, 2 degrees) with the glasses' tracking fused in. The
//! targets are the issue's: the HUD's direction always the manoeuvre's, no
//! stale "now" 12 m past a completed turn, every alarm on the gap's side,
//! no alarm with the gap in view by more than 3 degrees, none missed with
//! it out of view by more than 10 (within 40 m, not behind). Then routes
//! nobody chose (`eval::routes`, seeded): ten in Helsinki and five in each
//! of two real extracts elsewhere (Bristol, Tempe), on the three display
//! profiles, against issue 42's targets (the way-ahead cue, the arrow seen
//! or its ghost behind a corner, and the alarm's rates).

use glam::DVec2;
use wayglass::camera::DisplayProfile;
use wayglass::eval::judge::{Direction, Judge};
use wayglass::eval::routes::random_routes;
use wayglass::eval::{evaluate, prepare, EvalOptions, GuidanceRates, Rate, Report};
use wayglass::frame::LatLon;
use wayglass::guidance::{GuidanceOptions, GuidanceState, Guide};
use wayglass::map::osm::OsmBuilder;
use wayglass::map::{Map, MapOptions};
use wayglass::pose::Pose;
use wayglass::render::text::Fonts;
use wayglass::render::{AdapterPreference, Renderer};
use wayglass::route::router::{route, Target};
use wayglass::route::Route;
use wayglass::sim::localiser::{Motion, Noise};
use wayglass::sim::walk::{destination_centre, walk_poses, walk_poses_with, WalkOptions};

use crate::common::{eixample, helsinki};

/// A plain crossing: streets 10 m wide along both axes through (0, 0),
/// 100 m each way; the route from 80 m south to 80 m east (a right turn).
fn crossing() -> (Map, Route) {
    let mut b = OsmBuilder::new(LatLon::new(60.0, 25.0));
    let c = b.node(0.0, 0.0);
    let tags = [("highway", "residential"), ("width", "10")];
    for (x, y) in [(0.0, -100.0), (100.0, 0.0), (0.0, 100.0), (-100.0, 0.0)] {
        let mid = b.node(0.5 * x, 0.5 * y);
        let end = b.node(x, y);
        b.way(&[c, mid, end], &tags);
    }
    b.building(10.0, 10.0, 40.0, 40.0, &[("name", "Corner")]);
    let map = Map::build(&b.finish(), &MapOptions::default(), "crossing").unwrap();
    let r = route(
        &map,
        DVec2::new(0.0, -80.0),
        &Target::Point(DVec2::new(80.0, 0.0)),
    )
    .unwrap();
    (map, r)
}

#[test]
fn the_judge_by_hand_on_a_crossing() {
    let (_, r) = crossing();
    assert_eq!(r.turns.len(), 1, "{:?}", r.turns);
    assert!((r.turns[0].distance_m - 80.0).abs() < 0.5);
    let k = DisplayProfile::MoverioBt300.intrinsics();
    let mut judge = Judge::new(&r, k);
    let m = judge.manoeuvres()[0];
    assert_eq!(m.direction, Direction::Right);
    assert!((m.angle_deg - 90.0).abs() < 1.0, "{m:?}");
    // 30 m before the turn, looking north, level: the gap is the route's
    // point 8 m past the turn, (8, 0) at 1 m, seen from (0, -30) at 1.6 m:
    // azimuth atan(8 / 30) = 14.93 degrees right, elevation
    // -atan(0.6 / 31.05) = -1.11. The Moverio's 23-degree diagonal at
    // 1280 x 720 has fx = 734.3 / tan(11.5) = 3609 px, half-angles 10.06
    // degrees across and 5.70 up and down: 4.87 degrees out of view.
    let v = judge.judge(&Pose::from_angles(
        0.0,
        DVec2::new(0.0, -30.0),
        1.6,
        0.0,
        0.0,
        0.0,
    ));
    let n = v.next.unwrap();
    assert!((v.progress_m - 50.0).abs() < 0.5 && v.off_route_m < 1e-6);
    assert!((n.to_go_m - 30.0).abs() < 0.5);
    assert!((n.gap_azimuth_deg - 14.93).abs() < 0.05, "{n:?}");
    assert!((n.gap_elevation_deg + 1.11).abs() < 0.05, "{n:?}");
    assert!((n.in_view_by_deg + 4.87).abs() < 0.05, "{n:?}");
    // Turned 15 degrees right: in view, by the vertical margin (5.70 -
    // 1.11 = 4.59) as the nearer edge.
    let v = judge.judge(&Pose::from_angles(
        0.1,
        DVec2::new(0.0, -30.0),
        1.6,
        15.0,
        0.0,
        0.0,
    ));
    assert!(
        (v.next.unwrap().in_view_by_deg - 4.59).abs() < 0.05,
        "{v:?}"
    );
    // Looking back: the gap 165 degrees to the left.
    let v = judge.judge(&Pose::from_angles(
        0.2,
        DVec2::new(0.0, -30.0),
        1.6,
        180.0,
        0.0,
        0.0,
    ));
    assert!(
        (v.next.unwrap().gap_azimuth_deg + 165.07).abs() < 0.05,
        "{v:?}"
    );
    // Inside the crossing the gap leads by 10 m: from (3, 0) facing east
    // it is (13, 0), straight ahead.
    let v = judge.judge(&Pose::from_angles(
        0.3,
        DVec2::new(3.0, 0.0),
        1.6,
        90.0,
        0.0,
        0.0,
    ));
    let n = v.next.unwrap();
    assert!(n.gap_azimuth_deg.abs() < 0.05 && (n.gap_enu[0] - 13.0).abs() < 0.05);
    assert!(v.completed.is_none());
    // 8 m down the outgoing street the turn is completed.
    let v = judge.judge(&Pose::from_angles(
        0.4,
        DVec2::new(9.0, 0.0),
        1.6,
        90.0,
        0.0,
        0.0,
    ));
    assert!(v.next.is_none());
    assert!((v.completed.unwrap().1 - 9.0).abs() < 0.5);
}

/// The guidance on the crossing: the turn done once across, a look-around
/// does not bring it back, the wrong arm is off route with the way back.
#[test]
fn the_turn_completes_and_a_wrong_arm_is_off_route() {
    let (map, r) = crossing();
    let mut g = Guide::new(&map, &r, GuidanceOptions::default());
    let at = |g: &mut Guide, x: f64, y: f64, h: f64| g.update(DVec2::new(x, y), h);
    for y in (0..=7).map(|i| -80.0 + 10.0 * i as f64) {
        at(&mut g, 0.0, y, 0.0);
    }
    // 5 m before the centre: at the turn (the crossing's kerbs end 5 + 3
    // m out).
    assert_eq!(at(&mut g, 0.0, -5.0, 0.0).state, GuidanceState::AtTurn);
    // A look back there changes nothing.
    assert_eq!(at(&mut g, 0.0, -5.0, 180.0).state, GuidanceState::AtTurn);
    // The wrong arm: 15 m north of the centre, 15 m off the route; one
    // pose there is not enough (a noisy fix), the third in a row is.
    assert_eq!(at(&mut g, 0.0, 14.0, 0.0).state, GuidanceState::AtTurn);
    at(&mut g, 0.0, 14.5, 0.0);
    let wrong = at(&mut g, 0.0, 15.0, 0.0);
    assert_eq!(wrong.state, GuidanceState::OffRoute, "{wrong:?}");
    let back = wrong.back_to_route.unwrap();
    assert!((back.relative_deg.abs() - 180.0).abs() < 30.0, "{back:?}");
    assert!(wrong.wrong_arm_at.is_some());
    // Back at the crossing: at the turn again.
    assert_eq!(at(&mut g, 0.0, 1.0, 180.0).state, GuidanceState::AtTurn);
    // Across: exit 8 m + 3 m: done at 11 m; the destination is the next
    // thing.
    let done = at(&mut g, 12.0, 0.0, 90.0);
    assert_ne!(done.state, GuidanceState::AtTurn, "{done:?}");
    assert!(done.next_turn.is_none());
    // Looking round and even stepping 5 m back does not undo it.
    for h in [0.0, 180.0, 270.0] {
        assert!(at(&mut g, 7.0, 0.0, h).next_turn.is_none());
    }
}

fn assert_targets(label: &str, rep: &Report) {
    let s = &rep.summary;
    eprintln!("{label}: {}", serde_json::to_string(s).unwrap());
    let bad = |f: &dyn Fn(&wayglass::eval::FrameRow) -> bool| {
        rep.frames
            .iter()
            .filter(|r| f(r))
            .map(|r| {
                format!(
                    "frame {} {:?} {:?} {:?}",
                    r.frame, r.instruction, r.layers.alarm, r.judge
                )
            })
            .take(3)
            .collect::<Vec<_>>()
    };
    assert!(
        s.hud_direction_frames >= 20 && s.gap_out_of_view_frames >= 10,
        "{label}: {s:?}"
    );
    assert!(s.stale_turn_frames >= 10, "{label}: {s:?}");
    // (measure, its rate, the target, a row that misses it)
    type Miss = fn(&wayglass::eval::FrameRow) -> bool;
    let targets: [(&str, Option<f64>, f64, Miss); 5] = [
        ("hud direction", s.hud_direction_consistent_rate, 1.0, |r| {
            r.hud_direction_consistent == Some(false)
        }),
        ("stale turn", s.stale_turn_rate, 0.0, |r| {
            r.stale_turn == Some(true)
        }),
        ("alarm side", s.alarm_side_correct_rate, 1.0, |r| {
            r.alarm_side_correct == Some(false)
        }),
        ("false alarm", s.false_alarm_rate, 0.0, |r| {
            r.false_alarm == Some(true)
        }),
        ("missed alarm", s.missed_alarm_rate, 0.0, |r| {
            r.missed_alarm == Some(true)
        }),
    ];
    for (name, rate, want, miss) in targets {
        assert_eq!(rate, Some(want), "{label}, {name}: {:?}", bad(&miss));
    }
}

#[test]
fn walks_meet_the_guidance_targets_in_two_cities() {
    let helsinki = helsinki();
    let eixample = eixample();
    let mut renderer = Renderer::new(AdapterPreference::Cpu, Fonts::shipped()).unwrap();
    let routes: [(&Map, LatLon, &str); 5] = [
        (&helsinki, LatLon::new(60.17100, 24.94210), "Ateneum"),
        (&helsinki, LatLon::new(60.16866, 24.94550), "Stockmann"),
        (&helsinki, LatLon::new(60.16866, 24.94550), "tuomiokirkko"),
        (&helsinki, LatLon::new(60.16990, 24.94430), "Kiasma"),
        (
            &eixample,
            eixample.frame.to_latlon(DVec2::new(-150.0, -113.3)),
            "Casa Milà",
        ),
    ];
    for (map, from, to) in routes {
        let r = route(map, map.frame.to_enu(from), &Target::Name(to.into())).unwrap();
        assert!(!r.turns.is_empty(), "{to}");
        let poses = walk_poses(map, &r, destination_centre(map, &r));
        let exact = EvalOptions {
            destination: false,
            ..EvalOptions::default()
        };
        let world = prepare(map, &r, &exact).unwrap();
        let rep = evaluate(map, &r, &world, &poses, &exact, &mut renderer).unwrap();
        assert_targets(&format!("{to}, no noise"), &rep);
        let s = &rep.summary;
        // The wrong turns: off route while 15 m or more into the wrong arm
        // (measured 100%).
        assert!(s.off_route_frames >= 5, "{to}: {s:?}");
        assert_eq!(s.off_route_detected_rate, Some(1.0), "{to}: {s:?}");
        let noisy = EvalOptions {
            noise: "imago".parse::<Noise>().unwrap(),
            motion: Some(Motion::VIO),
            ..exact.clone()
        };
        let rep = evaluate(map, &r, &world, &poses, &noisy, &mut renderer).unwrap();
        assert_targets(&format!("{to}, imago + vio"), &rep);
    }
}

/// The judge's targets on pooled rates over routes nobody chose: the
/// alarm's (no false alarm and at most 1% missed without noise, at most
/// 2% of each under IMAGO with tracking; 99% on the gap's side), no stale
/// turn, the way-ahead cue in 98% of the frames that want it and the arrow
/// seen, or its ghost, in 98%. Each with its frame count, so that a rate
/// over nothing fails.
fn assert_random_targets(label: &str, g: &GuidanceRates, noisy: bool) {
    eprintln!("{label}: {}", serde_json::to_string(g).unwrap());
    let alarm_most = if noisy { 0.02 } else { 0.0 };
    let missed_most = if noisy { 0.02 } else { 0.01 };
    // (name, rate, least frames, lowest rate, highest rate)
    let checks: [(&str, Rate, usize, f64, f64); 7] = [
        ("stale turn", g.stale_turn, 100, 0.0, 0.0),
        ("alarm side", g.alarm_side_correct, 100, 0.99, 1.0),
        ("false alarm", g.false_alarm, 50, 0.0, alarm_most),
        ("missed alarm", g.missed_alarm, 50, 0.0, missed_most),
        ("way-ahead cue", g.way_ahead_cue, 50, 0.98, 1.0),
        ("arrow seen", g.arrow_seen, 10, 0.98, 1.0),
        ("off route detected", g.off_route_detected, 10, 0.99, 1.0),
    ];
    for (name, r, frames, lo, hi) in checks {
        let rate = r.rate.unwrap_or(f64::NAN);
        assert!(
            r.frames >= frames && (lo..=hi).contains(&rate),
            "{label}, {name}: {r:?}, want {lo}..={hi} over {frames} frames or more"
        );
    }
}

#[test]
fn random_routes_meet_the_guidance_targets_in_three_cities() {
    let data = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/osm-formats");
    let load = |name: &str| Map::load(&data.join(name), &MapOptions::default()).unwrap();
    // (the extract, how many routes, the display): each profile in one
    // city, the narrowest where the routes are longest (a 15 degree
    // display sees a gap 5-40 m off in few frames of a short route). Seed
    // 7 was not looked at while tuning (seed 1 was).
    let cities: [(&str, Map, usize, DisplayProfile); 3] = [
        ("Helsinki", helsinki(), 10, DisplayProfile::VuzixM100),
        (
            "Bristol",
            load("bristol_sausage_links.osm"),
            5,
            DisplayProfile::Phone,
        ),
        (
            "Tempe",
            load("tempe_light_rail.osm.gz"),
            5,
            DisplayProfile::MoverioBt300,
        ),
    ];
    let mut renderer = Renderer::new(AdapterPreference::Cpu, Fonts::shipped()).unwrap();
    // Five poses a second: the walk's head turns at the same speed in
    // degrees a second whatever the rate, so its look-arounds stay.
    let walk = WalkOptions {
        rate_hz: 5.0,
        ..WalkOptions::eval()
    };
    for (city, map, n, display) in cities {
        let sampled = random_routes(&map, n, 7).unwrap();
        assert_eq!(sampled.routes.len(), n, "{city}");
        eprintln!(
            "{city}: {n} routes, {} draws resampled ({:?})",
            sampled.resampled.total(),
            sampled.resampled
        );
        let exact = EvalOptions {
            destination: false,
            intrinsics: display.intrinsics(),
            ..EvalOptions::default()
        };
        let noisy = EvalOptions {
            noise: "imago".parse::<Noise>().unwrap(),
            motion: Some(Motion::VIO),
            ..exact.clone()
        };
        let (mut quiet, mut imago) = (Vec::new(), Vec::new());
        for r in &sampled.routes {
            let poses = walk_poses_with(&map, &r.route, destination_centre(&map, &r.route), &walk);
            let world = prepare(&map, &r.route, &exact).unwrap();
            for (options, into) in [(&exact, &mut quiet), (&noisy, &mut imago)] {
                let rep = evaluate(&map, &r.route, &world, &poses, options, &mut renderer).unwrap();
                into.push(GuidanceRates::of(&rep.summary));
            }
        }
        assert_random_targets(
            &format!("{city}, no noise"),
            &GuidanceRates::pooled(&quiet),
            false,
        );
        assert_random_targets(
            &format!("{city}, imago + vio"),
            &GuidanceRates::pooled(&imago),
            true,
        );
    }
}
