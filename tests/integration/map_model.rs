//! The map model on hand-made junctions (answers known by construction) and
//! on the Helsinki sample (answers from libosmium).

use geo::{Area, Contains, Distance, Euclidean, Point};
use glam::DVec2;
use wayglass::frame::{bearing_diff_deg, LatLon};
use wayglass::map::osm::{Member, MemberKind, OsmBuilder};
use wayglass::map::{HeightSource, LookupError, Map, MapOptions, OsmId};

const ORIGIN: LatLon = LatLon::new(60.17, 24.94);

fn build(b: OsmBuilder) -> Map {
    Map::build(&b.finish(), &MapOptions::default(), "test").unwrap()
}

/// A builder with one building far away, so maps always have one.
fn builder() -> OsmBuilder {
    let mut b = OsmBuilder::new(ORIGIN);
    b.building(500.0, 500.0, 520.0, 520.0, &[]);
    b
}

fn bearings(map: &Map, i: usize) -> Vec<f64> {
    map.intersections[i]
        .arms
        .iter()
        .map(|a| a.bearing_deg)
        .collect()
}

/// Every wanted bearing has an arm within a degree (arms are sorted by
/// bearing, so 359.99 may come last where 0 was wanted first).
fn assert_bearings(got: &[f64], want: &[f64]) {
    assert_eq!(got.len(), want.len(), "{got:?} vs {want:?}");
    for w in want {
        assert!(
            got.iter().any(|g| bearing_diff_deg(*g, *w).abs() < 1.0),
            "{got:?} vs {want:?}"
        );
    }
}

/// Each junction of one node holds its centre, and every arm of one way
/// has its mouth on the polygon's outline (an arm of several ways opens
/// between their cut ends, a dual carriageway's in its median).
fn assert_mouths_on_outline(map: &Map) {
    for isect in &map.intersections {
        if isect.nodes.len() == 1 {
            assert!(
                isect
                    .polygon
                    .contains(&Point::new(isect.centre_enu.x, isect.centre_enu.y)),
                "intersection {} (nodes {:?}) does not hold its centre {:?}: {:?}",
                isect.id,
                isect.osm_node_ids,
                isect.centre_enu,
                isect.polygon
            );
        }
        for arm in isect.arms.iter().filter(|a| a.exits.len() == 1) {
            let m = Point::new(arm.mouth_enu.x, arm.mouth_enu.y);
            let d = isect
                .polygon
                .0
                .iter()
                .map(|p| Euclidean.distance(&m, p.exterior()))
                .fold(f64::INFINITY, f64::min);
            assert!(
                d < 0.5,
                "mouth {:?} is {d} m off the outline",
                arm.mouth_enu
            );
        }
    }
}

#[test]
fn t_junction_has_three_arms() {
    let mut b = builder();
    let c = b.node(0.0, 0.0);
    let w = b.node(-80.0, 0.0);
    let e = b.node(80.0, 0.0);
    let n = b.node(0.0, 80.0);
    b.way(&[w, c, e], &[("highway", "residential"), ("name", "Main")]);
    b.way(&[c, n], &[("highway", "residential"), ("name", "Stem")]);
    let map = build(b);
    assert_eq!(map.intersections.len(), 1);
    let isect = &map.intersections[0];
    assert_bearings(&bearings(&map, 0), &[0.0, 90.0, 270.0]);
    assert_eq!(isect.arms[0].name.as_deref(), Some("Stem"));
    assert_eq!(isect.arms[1].name.as_deref(), Some("Main"));
    assert!((isect.centre_enu - DVec2::ZERO).length() < 1e-6);
    // Residential, two-way: a 6 m carriageway (a 3 m lane each way);
    // perpendicular neighbours' kerbs meet 3 m out, plus the 0.5 m corner
    // radius: every way is cut back 3.5 m from the node.
    for arm in &isect.arms {
        assert!((arm.width_m - 6.0).abs() < 1e-6);
        assert!((arm.trim_m - 3.5).abs() < 1e-6, "{}", arm.trim_m);
    }
    // The polygon: Main's 7 x 6 m and the stem's 6 x 0.5 m beyond Main's
    // kerb (the corners where the kerbs cross cut the 0.5 m squares
    // beside it), centred on the node.
    let area = isect.polygon.unsigned_area();
    assert!((area - (7.0 * 6.0 + 6.0 * 0.5)).abs() < 1e-6, "{area}");
    assert_mouths_on_outline(&map);
}

#[test]
fn five_way_has_five_arms() {
    let mut b = builder();
    let c = b.node(0.0, 0.0);
    for k in 0..5 {
        let a = (k as f64 * 72.0).to_radians();
        let o = b.node(60.0 * a.sin(), 60.0 * a.cos());
        b.way(&[c, o], &[("highway", "tertiary")]);
    }
    let map = build(b);
    assert_eq!(map.intersections.len(), 1);
    assert_bearings(&bearings(&map, 0), &[0.0, 72.0, 144.0, 216.0, 288.0]);
    assert_mouths_on_outline(&map);
}

/// A four-way crossing of two 6 m roads, with sidewalks mapped as separate
/// footways 6 m off each road's centre line and zebra crossings joining them
/// across each arm, as in central Helsinki.
#[test]
fn four_way_with_separate_sidewalks_is_one_intersection() {
    let mut b = builder();
    let road = [("highway", "residential")];
    let c = b.node(0.0, 0.0);
    let mut road_mouth = Vec::new();
    for (dx, dy, name) in [
        (0.0, 1.0, "North"),
        (1.0, 0.0, "East"),
        (0.0, -1.0, "South"),
        (-1.0, 0.0, "West"),
    ] {
        let x = b.node(10.0 * dx, 10.0 * dy);
        let far = b.node(100.0 * dx, 100.0 * dy);
        b.way(&[c, x, far], &[road[0], ("name", name)]);
        road_mouth.push(x);
    }
    // Sidewalk corners at (+-6, +-6); sidewalks run out along every arm;
    // crossings at 10 m out join the two sidewalks of each arm through the
    // road's node there.
    for (k, (dx, dy)) in [(0.0, 1.0), (1.0, 0.0), (0.0, -1.0), (-1.0, 0.0)]
        .iter()
        .enumerate()
    {
        let (dx, dy) = (*dx, *dy);
        let left = (-dy, dx);
        let side = |s: f64| (10.0 * dx + 6.0 * s * left.0, 10.0 * dy + 6.0 * s * left.1);
        let l = side(1.0);
        let r = side(-1.0);
        let ln = b.node(l.0, l.1);
        let rn = b.node(r.0, r.1);
        b.way(
            &[ln, road_mouth[k], rn],
            &[("highway", "footway"), ("footway", "crossing")],
        );
        for (p, n) in [(l, ln), (r, rn)] {
            let far = b.node(p.0 + 90.0 * dx, p.1 + 90.0 * dy);
            b.way(
                &[n, far],
                &[("highway", "footway"), ("footway", "sidewalk")],
            );
            // Round the corner towards the centre.
            let corner = b.node(
                p.0 - 4.0 * dx + (p.0 - 10.0 * dx).signum() * 0.0,
                p.1 - 4.0 * dy,
            );
            b.way(
                &[n, corner],
                &[("highway", "footway"), ("footway", "sidewalk")],
            );
        }
    }
    let map = build(b);
    assert_eq!(
        map.intersections.len(),
        1,
        "{:#?}",
        map.intersections
            .iter()
            .map(|i| i.centre_enu)
            .collect::<Vec<_>>()
    );
    let isect = &map.intersections[0];
    assert_bearings(&bearings(&map, 0), &[0.0, 90.0, 180.0, 270.0]);
    let names: Vec<_> = isect.arms.iter().map(|a| a.name.clone().unwrap()).collect();
    assert_eq!(names, ["North", "East", "South", "West"]);
    // Each arm spans the road and both sidewalks: 12 m between the sidewalk
    // centre lines plus a footway's 2 m.
    for arm in &isect.arms {
        assert!((arm.width_m - 14.0).abs() < 1e-6, "{}", arm.width_m);
    }
    assert!((isect.centre_enu - DVec2::ZERO).length() < 1e-6);
    assert_mouths_on_outline(&map);
}

#[test]
fn mid_block_crossing_and_door_paths_are_not_intersections() {
    let mut b = builder();
    let r = b.node(0.0, 0.0);
    let rs = b.node(0.0, -100.0);
    let rn = b.node(0.0, 100.0);
    b.way(&[rs, r, rn], &[("highway", "residential")]);
    for s in [-6.0, 6.0] {
        let k = b.node(s, 0.0);
        let a = b.node(s, -100.0);
        let z = b.node(s, 100.0);
        b.way(
            &[a, k, z],
            &[("highway", "footway"), ("footway", "sidewalk")],
        );
        // A kerb node on the crossing between the sidewalk and the road.
        let kerb = b.node(s * 0.6, 0.0);
        b.tag_node(kerb, &[("barrier", "kerb")]);
        b.way(
            &[k, kerb, r],
            &[("highway", "footway"), ("footway", "crossing")],
        );
    }
    // A 5 m path from the east sidewalk to a door.
    let s = b.node(6.0, 40.0);
    let door = b.node(11.0, 40.0);
    b.way(&[s, door], &[("highway", "footway")]);
    let d = b
        .data()
        .ways
        .iter()
        .position(|w| w.node_ids.len() == 3 && w.tags.is("footway", "sidewalk"))
        .unwrap();
    let _ = d;
    let map = build(b);
    assert_eq!(
        map.intersections.len(),
        0,
        "{:?}",
        map.intersections
            .iter()
            .map(|i| (i.centre_enu, bearings(&map, i.id)))
            .collect::<Vec<_>>()
    );
}

#[test]
fn dual_carriageway_crossing_is_one_intersection_with_wide_arms() {
    let mut b = builder();
    // Two one-way carriageways 10 m apart, crossed by a road.
    let ws = b.node(-100.0, -5.0);
    let cs = b.node(0.0, -5.0);
    let es = b.node(100.0, -5.0);
    let wn = b.node(-100.0, 5.0);
    let cn = b.node(0.0, 5.0);
    let en = b.node(100.0, 5.0);
    b.way(
        &[ws, cs, es],
        &[
            ("highway", "primary"),
            ("oneway", "yes"),
            ("lanes", "2"),
            ("name", "Boulevard"),
        ],
    );
    b.way(
        &[en, cn, wn],
        &[
            ("highway", "primary"),
            ("oneway", "yes"),
            ("lanes", "2"),
            ("name", "Boulevard"),
        ],
    );
    let s = b.node(0.0, -100.0);
    let n = b.node(0.0, 100.0);
    b.way(
        &[s, cs, cn, n],
        &[("highway", "residential"), ("name", "Cross")],
    );
    let map = build(b);
    assert_eq!(map.intersections.len(), 1);
    let isect = &map.intersections[0];
    assert_bearings(&bearings(&map, 0), &[0.0, 90.0, 180.0, 270.0]);
    assert_eq!(isect.osm_node_ids.len(), 2);
    // East and west arms: both carriageways (10 m apart, 6 m each).
    assert!((isect.arms[1].width_m - 16.0).abs() < 1e-6);
    assert_eq!(isect.arms[1].name.as_deref(), Some("Boulevard"));
    assert!((isect.arms[0].width_m - 6.0).abs() < 1e-6);
    assert_mouths_on_outline(&map);
}

#[test]
fn multipolygon_buildings_with_holes_and_incomplete_relations() {
    let mut b = OsmBuilder::new(ORIGIN);
    b.way_at(&[(-50.0, -50.0), (50.0, -50.0)], &[("highway", "footway")]);
    // Outer ring from two ways, one reversed; an inner courtyard.
    let p: Vec<i64> = [(0.0, 0.0), (40.0, 0.0), (40.0, 30.0), (0.0, 30.0)]
        .iter()
        .map(|&(e, n)| b.node(e, n))
        .collect();
    let w1 = b.way(&[p[0], p[1], p[2]], &[]);
    let w2 = b.way(&[p[0], p[3], p[2]], &[]);
    let h: Vec<i64> = [(10.0, 10.0), (20.0, 10.0), (20.0, 20.0), (10.0, 20.0)]
        .iter()
        .map(|&(e, n)| b.node(e, n))
        .collect();
    let w3 = b.way(&[h[0], h[1], h[2], h[3], h[0]], &[]);
    let m = |id, role: &str| Member {
        kind: MemberKind::Way,
        id,
        role: role.into(),
    };
    let rel = b.relation(
        vec![m(w1, "outer"), m(w2, "outer"), m(w3, "inner")],
        &[
            ("type", "multipolygon"),
            ("building", "yes"),
            ("name", "Hovi"),
            ("height", "21 m"),
            ("name:sv", "Gården"),
        ],
    );
    // A relation with a member the extract does not hold.
    b.relation(
        vec![m(w1, "outer"), m(999_999, "outer")],
        &[("type", "multipolygon"), ("building", "yes")],
    );
    // building=no is not a building; a plain way with levels is.
    b.building(100.0, 0.0, 110.0, 10.0, &[("building", "no")]);
    let data = b.finish();
    let mut data = data;
    // Fix the tag of the building=no way (the builder adds building=yes first).
    let last = data.ways.len() - 1;
    data.ways[last].tags = wayglass::map::osm::Tags::from_pairs([("building", "no")]);
    let map = Map::build(&data, &MapOptions::default(), "test").unwrap();
    assert_eq!(map.buildings.len(), 1);
    assert_eq!(map.stats.buildings.from_relations, 1);
    assert_eq!(map.stats.buildings.skipped_incomplete, 1);
    let hovi = &map.buildings[0];
    assert_eq!(hovi.osm_id, OsmId::Relation(rel));
    assert!((hovi.footprint.unsigned_area() - (1200.0 - 100.0)).abs() < 0.5);
    assert_eq!(hovi.height_m, 21.0);
    assert_eq!(hovi.height_source, HeightSource::Height);
    // Looked up by any of its names, ignoring case and accents.
    assert_eq!(map.building_by_name("hovi").unwrap(), 0);
    assert_eq!(map.building_by_name("GARDEN").unwrap(), 0);
    assert_eq!(map.building_by_id(OsmId::Relation(rel)).unwrap(), 0);
    assert!(map.building_by_id(OsmId::Way(1)).is_err());
}

use crate::common::helsinki;

/// libosmium (osmium's multipolygon assembler) builds 446 buildings from the
/// sample, 385 from ways and 61 from relations, 74 named, 512,420 m2 in all.
/// We assemble the same sets (closed ways and complete multipolygon
/// relations tagged building != no) and match the counts exactly; the area,
/// computed on the local tangent plane rather than libosmium's projection,
/// within 1%.
#[test]
fn helsinki_buildings_match_libosmium() {
    let map = helsinki();
    let s = map.stats.buildings;
    assert_eq!(map.buildings.len(), 446);
    assert_eq!(s.from_ways, 385);
    assert_eq!(s.from_relations, 61);
    assert_eq!(map.named_buildings(), 74);
    let area = map.footprint_area_m2();
    assert!(((area - 512_420.0) / 512_420.0).abs() < 0.01, "{area}");
    // Heights are positive and bottoms below tops.
    for b in &map.buildings {
        assert!(
            b.height_m > 0.0 && b.min_height_m < b.height_m,
            "{:?}",
            b.osm_id
        );
    }
}

#[test]
fn helsinki_names_and_lookups() {
    let map = helsinki();
    let ateneum = map.building_by_name("ateneum").unwrap();
    assert_eq!(map.buildings[ateneum].name.as_deref(), Some("Ateneum"));
    // Accent-insensitive: the station's name has two a-umlauts.
    let station = map.building_by_name("Helsingin paarautatieasema").unwrap();
    assert!(map.buildings[station]
        .name
        .as_deref()
        .unwrap()
        .contains("päärautatieasema"));
    match map.building_by_name("Atenium") {
        Err(LookupError::UnknownName { candidates, .. }) => {
            assert_eq!(candidates[0].1, "Ateneum", "{candidates:?}");
        }
        other => panic!("{other:?}"),
    }
    // Spatial lookups: the building containing Ateneum's first vertex is
    // among those near it.
    let c = map.buildings[ateneum].footprint.0[0].exterior().0[0];
    assert!(map
        .index
        .buildings_near(DVec2::new(c.x, c.y), 1.0)
        .contains(&ateneum));
}

#[test]
fn helsinki_intersections_are_consolidated() {
    let map = helsinki();
    // Without consolidation every junction node would be one.
    assert!(map.stats.junction_nodes > 1900);
    let n = map.intersections.len();
    assert!((450..700).contains(&n), "{n} intersections");
    assert_mouths_on_outline(&map);
    for isect in &map.intersections {
        assert!(isect.arms.len() >= 3);
        assert!(!isect.osm_node_ids.is_empty());
    }
    // Kaivokatu meets Keskuskatu in front of the station. Kaivokatu is a
    // dual carriageway there, 22 m between the carriageways, with
    // crossings and sidewalks around: consolidation leaves one place per
    // carriageway (a pedestrian crosses them one after the other), each
    // with both streets among its four to seven arms (the pedestrian part
    // of Keskuskatu forks into footways there), not the dozen
    // junction nodes that are there.
    let both: Vec<_> = map
        .intersections
        .iter()
        .filter(|i| {
            let names = i.street_names();
            names.contains(&"Kaivokatu") && names.contains(&"Keskuskatu")
        })
        .collect();
    assert_eq!(
        both.len(),
        2,
        "{:?}",
        both.iter().map(|i| i.centre_enu).collect::<Vec<_>>()
    );
    assert!((both[0].centre_enu - both[1].centre_enu).length() < 45.0);
    let nodes: usize = both.iter().map(|i| i.osm_node_ids.len()).sum();
    assert!(nodes >= 12, "{nodes}");
    for i in &both {
        assert!((4..=7).contains(&i.arms.len()), "{}", i.arms.len());
    }
}
