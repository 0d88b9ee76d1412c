//! Routes and guidance on hand-made graphs (answers by construction) and on
//! Helsinki routes.

use glam::DVec2;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use wayglass::frame::LatLon;
use wayglass::guidance::{GuidanceOptions, GuidanceState, Guide};
use wayglass::map::osm::OsmBuilder;
use wayglass::map::{Map, MapOptions};
use wayglass::route::given::match_line;
use wayglass::route::router::{route, Target};
use wayglass::route::{Route, TurnClass};

const ORIGIN: LatLon = LatLon::new(60.17, 24.94);

/// A star of roads meeting at the origin, one per bearing, 100 m long, and
/// a building at the end of each.
fn star(bearings: &[f64]) -> Map {
    let mut b = OsmBuilder::new(ORIGIN);
    let c = b.node(0.0, 0.0);
    for (k, &br) in bearings.iter().enumerate() {
        let a = br.to_radians();
        let o = b.node(100.0 * a.sin(), 100.0 * a.cos());
        let name = format!("Arm{k}");
        b.way(&[c, o], &[("highway", "residential"), ("name", &name)]);
        let (e, n) = (110.0 * a.sin(), 110.0 * a.cos());
        b.building(
            e - 4.0,
            n - 4.0,
            e + 4.0,
            n + 4.0,
            &[("name", &format!("End{k}"))],
        );
    }
    Map::build(&b.finish(), &MapOptions::default(), "star").unwrap()
}

fn end_of(bearing: f64, d: f64) -> DVec2 {
    let a = bearing.to_radians();
    DVec2::new(d * a.sin(), d * a.cos())
}

/// (arms, from arm, to arm, expected turns as (class, out arm bearing)).
#[test]
fn turns_on_hand_made_junctions() {
    type Case = (&'static str, Vec<f64>, f64, f64, Vec<TurnClass>);
    let cases: Vec<Case> = vec![
        (
            "T left",
            vec![90.0, 270.0, 0.0],
            270.0,
            0.0,
            vec![TurnClass::Left],
        ),
        (
            "T right",
            vec![90.0, 270.0, 0.0],
            90.0,
            0.0,
            vec![TurnClass::Right],
        ),
        ("T through", vec![90.0, 270.0, 0.0], 270.0, 90.0, vec![]),
        (
            "four-way straight",
            vec![0.0, 90.0, 180.0, 270.0],
            180.0,
            0.0,
            vec![],
        ),
        (
            "four-way right",
            vec![0.0, 90.0, 180.0, 270.0],
            180.0,
            90.0,
            vec![TurnClass::Right],
        ),
        (
            "four-way left",
            vec![0.0, 90.0, 180.0, 270.0],
            180.0,
            270.0,
            vec![TurnClass::Left],
        ),
        // A fork beside straight on: going straight must be told.
        (
            "five-way keep straight",
            vec![0.0, 30.0, 120.0, 180.0, 270.0],
            180.0,
            0.0,
            vec![TurnClass::Straight],
        ),
        (
            "five-way bear right",
            vec![0.0, 30.0, 120.0, 180.0, 270.0],
            180.0,
            30.0,
            vec![TurnClass::SlightRight],
        ),
        // From the north (heading south), bearing 140 is a slight left;
        // from the south (heading north) it is a sharp right.
        (
            "five-way slight left",
            vec![0.0, 30.0, 140.0, 180.0, 270.0],
            0.0,
            140.0,
            vec![TurnClass::SlightLeft],
        ),
        (
            "five-way sharp right",
            vec![0.0, 30.0, 140.0, 180.0, 270.0],
            180.0,
            140.0,
            vec![TurnClass::SharpRight],
        ),
    ];
    for (name, arms, from, to, want) in cases {
        let map = star(&arms);
        assert_eq!(map.intersections.len(), 1, "{name}");
        let r = route(&map, end_of(from, 90.0), &Target::Point(end_of(to, 90.0))).unwrap();
        let got: Vec<TurnClass> = r.turns.iter().map(|t| t.class).collect();
        assert_eq!(got, want, "{name}: {:?}", r.turns);
        assert_eq!(r.passages.len(), 1, "{name}");
        assert!(
            (r.length_m() - 180.0).abs() < 1e-6,
            "{name}: {}",
            r.length_m()
        );
        for t in &r.turns {
            assert!(
                (t.out_arm_bearing_deg - to).abs() < 1.0
                    || (t.out_arm_bearing_deg - to).abs() > 359.0,
                "{name}"
            );
            // The turn is at the centre, 90 m along.
            assert!(
                (t.distance_m - 90.0).abs() < 1e-6,
                "{name}: {}",
                t.distance_m
            );
        }
    }
}

/// A dual carriageway (two one-way roads 10 m apart) crossed by a road: one
/// intersection; turning from the cross road onto it is one turn.
#[test]
fn dual_carriageway_is_one_turn() {
    let mut b = OsmBuilder::new(ORIGIN);
    let ws = b.node(-100.0, -5.0);
    let cs = b.node(0.0, -5.0);
    let es = b.node(100.0, -5.0);
    let wn = b.node(-100.0, 5.0);
    let cn = b.node(0.0, 5.0);
    let en = b.node(100.0, 5.0);
    b.way(
        &[ws, cs, es],
        &[("highway", "primary"), ("oneway", "yes"), ("lanes", "2")],
    );
    b.way(
        &[en, cn, wn],
        &[("highway", "primary"), ("oneway", "yes"), ("lanes", "2")],
    );
    let s = b.node(0.0, -100.0);
    let n = b.node(0.0, 100.0);
    b.way(&[s, cs, cn, n], &[("highway", "residential")]);
    b.building(200.0, 200.0, 210.0, 210.0, &[]);
    let map = Map::build(&b.finish(), &MapOptions::default(), "dual").unwrap();
    let r = route(
        &map,
        DVec2::new(0.0, -90.0),
        &Target::Point(DVec2::new(90.0, 5.0)),
    )
    .unwrap();
    assert_eq!(r.passages.len(), 1);
    assert_eq!(r.turns.len(), 1);
    assert_eq!(r.turns[0].class, TurnClass::Right);
    let r = route(
        &map,
        DVec2::new(0.0, -90.0),
        &Target::Point(DVec2::new(0.0, 90.0)),
    )
    .unwrap();
    assert_eq!(r.passages.len(), 1);
    assert!(r.turns.is_empty(), "{:?}", r.turns);
}

/// A given route that goes north through a four-way, turns round in the
/// street 50 m on, comes back through the four-way and turns east there.
#[test]
fn a_route_that_doubles_back() {
    let map = star(&[0.0, 90.0, 180.0, 270.0]);
    let pts = [
        DVec2::new(0.0, -80.0),
        DVec2::new(0.0, 50.0),
        DVec2::new(0.0, 0.0),
        DVec2::new(80.0, 0.0),
    ];
    let line: Vec<LatLon> = pts.iter().map(|p| map.frame.to_latlon(*p)).collect();
    let r = match_line(&map, &line, None).unwrap();
    assert!(
        (r.length_m() - (130.0 + 50.0 + 80.0)).abs() < 1.0,
        "{}",
        r.length_m()
    );
    assert_eq!(r.passages.len(), 2, "{:?}", r.passages);
    assert!(!r.passages[0].is_turn);
    assert_eq!(r.turns.len(), 1);
    assert_eq!(r.turns[0].class, TurnClass::Left);
    assert!((r.turns[0].distance_m - 180.0).abs() < 1.0);
    assert!(r.off_graph.is_empty());
    // Walking it, the guide follows the legs in order and does not jump to
    // the other leg where they overlap.
    let mut g = Guide::new(&map, &r, GuidanceOptions::default());
    let mut last = -1.0;
    let mut s = 0.0;
    while s <= r.length_m() {
        let p = r.point_at(s);
        let out = g.update(p, r.bearing_at(s));
        assert!(
            (out.progress_m - s).abs() < 1.0,
            "at {s}: {}",
            out.progress_m
        );
        assert!(out.progress_m >= last - 1e-6);
        last = out.progress_m;
        s += 2.0;
    }
}

#[test]
fn off_graph_stretches_are_kept_and_flagged() {
    let map = star(&[0.0, 90.0, 180.0, 270.0]);
    // Down the west arm, then across open ground far from any street.
    let pts = [
        DVec2::new(-90.0, 0.0),
        DVec2::new(-40.0, 0.0),
        DVec2::new(-40.0, 60.0),
        DVec2::new(-41.0, 90.0),
    ];
    let line: Vec<LatLon> = pts.iter().map(|p| map.frame.to_latlon(*p)).collect();
    let r = match_line(&map, &line, None).unwrap();
    assert_eq!(r.off_graph.len(), 1, "{:?}", r.off_graph);
    let [a, b] = r.off_graph[0];
    assert!(a > 45.0 && a < 75.0 && b > r.length_m() - 1.0, "{a} {b}");
    assert!(r.turns.is_empty());
}

use crate::common::helsinki;

#[test]
fn helsinki_routes() {
    let map = helsinki();
    // (from, to, the destination's name, fewest turns, a street the route
    // must turn onto or at).
    let cases = [
        (
            LatLon::new(60.17100, 24.94210),
            "Ateneum",
            "Ateneum",
            1,
            "Kaivokatu",
        ),
        (
            LatLon::new(60.16990, 24.94430),
            "kiasma",
            "Kiasma",
            2,
            "Mannerheimintie",
        ),
        (
            LatLon::new(60.16990, 24.94430),
            "Helsingin paarautatieasema",
            "Helsingin päärautatieasema",
            0,
            "",
        ),
    ];
    for (from, to, name, min_turns, street) in cases {
        let start = map.frame.to_enu(from);
        let r = route(&map, start, &Target::Name(to.into())).unwrap();
        let d = r.destination.as_ref().unwrap();
        assert_eq!(d.name.as_deref(), Some(name));
        let b = &map.buildings[d.building.unwrap()];
        // The route ends on a street beside the building.
        use geo::{Distance, Euclidean};
        let end = r.points_enu.last().unwrap();
        let gap = Euclidean.distance(&geo::Point::new(end.x, end.y), &b.footprint);
        assert!(gap < 30.0, "{to}: ends {gap} m from it");
        // Not absurdly longer than the straight line.
        let straight = (*end - start).length();
        assert!(
            r.length_m() < 2.0 * straight + 100.0,
            "{to}: {} vs {straight}",
            r.length_m()
        );
        assert!(r.turns.len() >= min_turns, "{to}: {:?}", r.turns);
        if !street.is_empty() {
            assert!(
                r.turns.iter().any(|t| map.intersections[t.intersection]
                    .street_names()
                    .contains(&street)),
                "{to}: no turn at {street}"
            );
        }
        for t in &r.turns {
            assert_eq!(t.class, TurnClass::of_angle(t.angle_deg));
            assert!(t.distance_m > 0.0 && t.distance_m < r.length_m());
        }
        // The route round-trips through its GeoJSON file.
        let f = wayglass::route::io::route_to_geojson(&r, &map);
        let text = serde_json::to_string(&f).unwrap();
        let back =
            wayglass::route::io::read_route(&text, wayglass::route::io::RouteFormat::GeoJson, &map)
                .unwrap();
        assert!((back.length_m() - r.length_m()).abs() < 1.0);
        assert_eq!(back.turns.len(), r.turns.len(), "{to}");
        assert_eq!(back.destination.unwrap().osm_id, d.osm_id);
    }
}

fn states(map: &Map, r: &Route, noise_m: f64, seed: u64) -> Vec<GuidanceState> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = Normal::new(0.0, noise_m.max(1e-9)).unwrap();
    let mut g = Guide::new(map, r, GuidanceOptions::default());
    let mut out = Vec::new();
    let mut s = 0.0;
    while s <= r.length_m() {
        let p = r.point_at(s)
            + if noise_m > 0.0 {
                DVec2::new(n.sample(&mut rng), n.sample(&mut rng))
            } else {
                DVec2::ZERO
            };
        out.push(g.update(p, r.bearing_at(s)).state);
        s += 1.0;
    }
    out
}

fn changes(s: &[GuidanceState]) -> usize {
    s.windows(2).filter(|w| w[0] != w[1]).count()
}

#[test]
fn guidance_states_along_a_walk_and_under_noise() {
    let map = helsinki();
    let start = map.frame.to_enu(LatLon::new(60.16990, 24.94430));
    let r = route(&map, start, &Target::Name("Kiasma".into())).unwrap();
    let clean = states(&map, &r, 0.0, 0);
    // Every turn is approached, then reached; the walk ends arrived.
    use GuidanceState::*;
    assert_eq!(
        clean[0],
        if r.turns[0].distance_m <= 30.0 {
            ApproachingTurn
        } else {
            OnRoute
        }
    );
    assert_eq!(*clean.last().unwrap(), Arrived);
    let at_turns = clean
        .windows(2)
        .filter(|w| w[0] != AtTurn && w[1] == AtTurn)
        .count();
    assert_eq!(at_turns, r.turns.len(), "{clean:?}");
    assert!(!clean.contains(&OffRoute));
    // Under IMAGO-level and thesis-level noise (0.5 m, 3 m per axis), the
    // states change hardly more often than on the clean walk: no flicker.
    for (sigma, slack) in [(0.5, 0), (3.0, 4)] {
        for seed in 1..4 {
            let noisy = states(&map, &r, sigma, seed);
            if std::env::var("DBG").is_ok() {
                let tr = |v: &[GuidanceState]| {
                    v.windows(2)
                        .enumerate()
                        .filter(|(_, w)| w[0] != w[1])
                        .map(|(i, w)| format!("{i}:{:?}->{:?}", w[0], w[1]))
                        .collect::<Vec<_>>()
                };
                eprintln!("clean {:?}\nnoisy {:?}", tr(&clean), tr(&noisy));
            }
            assert!(
                changes(&noisy) <= changes(&clean) + slack,
                "sigma {sigma}: {} vs {}",
                changes(&noisy),
                changes(&clean)
            );
            assert!(!noisy.contains(&OffRoute));
        }
    }
}

#[test]
fn off_route_leads_back_and_the_alarm_bearing_is_relative() {
    let map = star(&[0.0, 90.0, 180.0, 270.0]);
    let r = route(
        &map,
        end_of(180.0, 90.0),
        &Target::Point(end_of(90.0, 90.0)),
    )
    .unwrap();
    let mut g = Guide::new(&map, &r, GuidanceOptions::default());
    // On the south arm 40 m out, facing north: the turn is 40 m ahead; the
    // east arm's mouth is ahead and to the right.
    let out = g.update(DVec2::new(0.0, -40.0), 0.0);
    assert_eq!(out.state, GuidanceState::OnRoute);
    let t = out.next_turn.unwrap();
    assert_eq!(t.class, TurnClass::Right);
    assert!((t.distance_m - 40.0).abs() < 1e-6);
    let mouth = DVec2::new(t.mouth_enu[0], t.mouth_enu[1]);
    let want = wayglass::frame::bearing_deg(mouth - DVec2::new(0.0, -40.0));
    assert!((t.mouth_relative_deg - want).abs() < 1e-9 && want > 0.0 && want < 20.0);
    // Facing south instead: the mouth is behind, to the left (negative).
    let out = g.update(DVec2::new(0.0, -40.0), 180.0);
    assert!(out.next_turn.unwrap().mouth_relative_deg < -160.0);
    // 20 m off the route to the west: off route, lead east.
    let out = g.update(DVec2::new(-20.0, -40.0), 0.0);
    assert_eq!(out.state, GuidanceState::OffRoute);
    let back = out.back_to_route.unwrap();
    assert!((back.bearing_deg - 90.0).abs() < 1e-6 && (back.distance_m - 20.0).abs() < 1e-6);
    assert!((back.relative_deg - 90.0).abs() < 1e-6);
    // 12 m off: still off route (hysteresis: back on only within 10 m).
    assert_eq!(
        g.update(DVec2::new(-12.0, -38.0), 0.0).state,
        GuidanceState::OffRoute
    );
    assert_eq!(
        g.update(DVec2::new(-8.0, -36.0), 0.0).state,
        GuidanceState::OnRoute
    );
    // In the intersection: at the turn. At the end: arrived.
    assert_eq!(
        g.update(DVec2::new(0.0, -2.0), 0.0).state,
        GuidanceState::AtTurn
    );
    assert_eq!(
        g.update(end_of(90.0, 85.0), 90.0).state,
        GuidanceState::Arrived
    );
}

#[test]
fn bad_destinations() {
    let map = helsinki();
    let start = map.frame.to_enu(LatLon::new(60.16990, 24.94430));
    let e = route(&map, start, &Target::Name("Atenium".into()))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("no building is named") && e.contains("Ateneum"),
        "{e}"
    );
    let e = route(&map, start, &Target::Id("w1".parse().unwrap()))
        .unwrap_err()
        .to_string();
    assert!(e.contains("no building has the OSM id w1"), "{e}");
    let far = map.frame.to_enu(LatLon::new(60.30, 24.94));
    let e = route(&map, far, &Target::Name("Ateneum".into()))
        .unwrap_err()
        .to_string();
    assert!(e.contains("from the nearest walkable street"), "{e}");
}

#[test]
fn unreachable_destination() {
    // Two separate streets, no path between.
    let mut b = OsmBuilder::new(ORIGIN);
    b.way_at(&[(0.0, 0.0), (0.0, 100.0)], &[("highway", "residential")]);
    b.way_at(&[(50.0, 0.0), (50.0, 100.0)], &[("highway", "residential")]);
    b.building(60.0, 40.0, 70.0, 60.0, &[("name", "Island")]);
    let map = Map::build(&b.finish(), &MapOptions::default(), "t").unwrap();
    let e = route(&map, DVec2::new(0.0, 10.0), &Target::Name("Island".into())).unwrap_err();
    assert_eq!(e, wayglass::route::RouteError::Unreachable);
}
