//! The realistic world (`--world realistic`): that it differs from the map
//! the ways the issue lists, that its panoramas are Street View's kind,
//! that the pipeline's pose refinement finds their errors, and the figures
//! it gets there as regression floors (one draw each).

use glam::{DVec2, DVec3};
use wayglass::eval::matrix::{Matrix, NoisePreset, Sensors};
use wayglass::eval::{evaluate, prepare, EvalOptions};
use wayglass::render::text::Fonts;
use wayglass::render::{AdapterPreference, Renderer};
use wayglass::sim::clutter::ClutterKind;
use wayglass::sim::realistic::{depth_map_fidelity, realistic_world, PanoramaKnobs, Realism};
use wayglass::sim::synth::{Station, TruthLabel};
use wayglass::sim::walk::{destination_centre, walk_poses};

use crate::common::helsinki as map;
use crate::eval::station_to_ateneum as ateneum;

#[test]
fn the_realistic_world_differs_from_the_map() {
    let map = map();
    let r = ateneum(&map);
    let dest = r.destination.as_ref().and_then(|d| d.building).unwrap();
    let w = realistic_world(&map, &r, &Realism::default(), Some(dest), 1);
    let mapped: Vec<usize> = w.stands_for.iter().flatten().copied().collect();
    // Some mapped buildings are absent (3% of them, never the
    // destination), some unmapped ones present, some carry set-back tops.
    let absent = (0..map.buildings.len())
        .filter(|i| !mapped.contains(i))
        .count();
    // A binomial draw: within four of its standard deviations.
    let n = map.buildings.len() as f64;
    let (expected, sd) = (0.03 * n, (n * 0.03 * 0.97).sqrt());
    assert!(
        (absent as f64 - expected).abs() <= 4.0 * sd,
        "{absent} absent of {n}"
    );
    assert!(mapped.contains(&dest));
    let unmapped = w.stands_for.iter().filter(|s| s.is_none()).count();
    assert!(unmapped >= 5, "{unmapped} unmapped");
    let parts = mapped.len() - (map.buildings.len() - absent);
    assert!(parts > 10, "{parts} set-back parts");
    // Outlines have bays and recesses: more vertices than mapped.
    let verts = |b: &wayglass::map::Building| {
        b.footprint
            .0
            .iter()
            .map(|p| p.exterior().0.len())
            .sum::<usize>()
    };
    let (mut more, mut n) = (0, 0);
    for (b, s) in w.buildings.iter().zip(&w.stands_for) {
        if let Some(i) = s {
            n += 1;
            more += (verts(b) > verts(&map.buildings[*i])) as usize;
        }
    }
    assert!(more * 4 > n, "{more} of {n} outlines detailed");
    // A graded terrain: a few per cent, with kerbs.
    let t = w.terrain.unwrap();
    let grade = t.grade[0].hypot(t.grade[1]);
    assert!((grade - 0.03).abs() < 1e-9 && t.kerb_m > 0.1);
    // Clutter of every kind, and the days apart: some cars are there on
    // one day only.
    for kind in [
        ClutterKind::Tree,
        ClutterKind::Pole,
        ClutterKind::Sign,
        ClutterKind::Car,
        ClutterKind::Person,
    ] {
        assert!(w.clutter.iter().any(|c| c.kind == kind), "no {kind:?}");
    }
    assert!(w
        .clutter
        .iter()
        .any(|c| c.kind == ClutterKind::Car && c.days == wayglass::sim::clutter::days::PANORAMA));
    // The world's streets are not where the map's are: somewhere near the
    // route the ground classes differ.
    let scene = w.scene();
    let differ = (0..400)
        .filter(|i| {
            let p = r.points_enu[0]
                + DVec2::new((i % 20) as f64 * 3.0 - 30.0, (i / 20) as f64 * 3.0 - 30.0);
            map.ground_index().classify(p) != w.ground.classify(p)
        })
        .count();
    assert!(differ > 0, "streets exactly as mapped");
    // A ray down onto the carriageway meets it a kerb below the pavement.
    let street = (0..400)
        .map(|i| {
            r.points_enu[0] + DVec2::new((i % 20) as f64 * 3.0 - 30.0, (i / 20) as f64 * 3.0 - 30.0)
        })
        .find(|p| {
            !matches!(
                w.ground.classify(*p),
                wayglass::map::ground::GroundClass::Plain
            )
        });
    let p = street.expect("a street near the route's start");
    let top = t.height_at(p) + 5.0;
    // Straight down, and a little aslant.
    for dir in [-DVec3::Z, DVec3::new(0.01, 0.0, -1.0).normalize()] {
        let (label, range) = scene.label_along(DVec3::new(p.x, p.y, top), dir, 20.0);
        assert!(
            matches!(label, TruthLabel::Street | TruthLabel::Intersection(_)),
            "{label:?}"
        );
        // 5 m above the pavement's plane, the kerb lower; aslant, the
        // grade tilts it by at most 0.01 x 3% of 5 m.
        assert!((range * -dir.z - (5.0 + t.kerb_m)).abs() < 2e-3, "{range}");
    }
}

#[test]
fn street_view_panoramas_have_real_ones_fidelity() {
    let map = map();
    let r = ateneum(&map);
    let options = EvalOptions {
        realism: Some(Realism::default()),
        ..EvalOptions::default()
    };
    let world = prepare(&map, &r, &options).unwrap();
    let k = PanoramaKnobs::default();
    // About every 10 m with gaps: fewer than the route's length / 10.
    let length = r.cum_m.last().copied().unwrap_or(0.0);
    let n = world.stations.len();
    assert!(
        (n as f64) < length / 10.0 + 1.0 && (n as f64) > 0.6 * length / 10.0,
        "{n} stations on {length:.0} m"
    );
    for s in &world.stations {
        // Beside the walking line, 1-5 m.
        let off = r
            .points_enu
            .windows(2)
            .map(|w| {
                let d = w[1] - w[0];
                let t = ((s.pos_enu - w[0]).dot(d) / d.length_squared()).clamp(0.0, 1.0);
                (w[0] + d * t - s.pos_enu).length()
            })
            .fold(f64::INFINITY, f64::min);
        assert!(off <= k.max_offset_m + 1e-6, "{off} m off the line");
    }
    // Depth maps: real ones at 512 x 256 carry 87-107 planes and 36-43%
    // sky; these are quantised to at most 100 planes.
    let mut planes = 0.0;
    let mut sky = 0.0;
    for p in &world.panoramas {
        let wayglass::panorama::DepthMap::Planes(m) = &p.depth else {
            panic!("not a plane map");
        };
        let (used, s) = depth_map_fidelity(m);
        assert!(used <= k.max_planes, "{used} planes");
        planes += used as f64;
        sky += s;
    }
    let (planes, sky) = (planes / n as f64, sky / n as f64);
    eprintln!("depth maps: {planes:.0} planes, {:.0}% sky", 100.0 * sky);
    assert!((70.0..=100.0).contains(&planes), "{planes:.0} planes");
    assert!((0.28..=0.45).contains(&sky), "{sky:.2} sky");
    // The pipeline refines the panoramas' poses by the buildings they
    // saw: closer to where they were taken than their metadata (measured
    // 1.37 m RMS as recorded, 0.63 m corrected: a regression check).
    let rms = |v: Vec<f64>| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
    let recorded = rms(world
        .stations
        .iter()
        .map(|s| (s.recorded_pos_enu - s.pos_enu).length())
        .collect());
    let corrected = rms(world
        .stations
        .iter()
        .zip(&world.panos)
        .map(|(s, p)| (map.frame.to_enu(p.pose.pos) - s.pos_enu).length())
        .collect());
    eprintln!("panorama position error: {recorded:.2} m recorded, {corrected:.2} m corrected");
    assert!(
        corrected < 0.7 * recorded,
        "{recorded:.2} -> {corrected:.2}"
    );
    // Clutter is in the images and the truth but not in the depth (as in
    // real depth maps): a panorama 6 m east of a tree, facing it, sees its
    // trunk in the middle of its image, while the depth there is what
    // stands behind it.
    let scene = &world.scene;
    let trunks: Vec<(DVec2, f64)> = world
        .world
        .clutter
        .iter()
        .filter_map(|c| match (c.kind, c.shape) {
            (ClutterKind::Tree, wayglass::sim::clutter::Shape::Cylinder { centre, z0, .. }) => {
                Some((centre, z0))
            }
            _ => None,
        })
        .collect();
    // A trunk with 6 m of clear view to it from one side.
    let (at, z, heading_deg) = trunks
        .iter()
        .flat_map(|&(c, z0)| {
            (0..8).map(move |k| {
                let a = k as f64 * std::f64::consts::FRAC_PI_4;
                (c, z0, DVec2::new(a.cos(), a.sin()))
            })
        })
        .find_map(|(c, z0, d)| {
            let at = c + d * 6.0;
            let eye = DVec3::new(at.x, at.y, z0 + 1.5);
            let (label, range) = scene.label_along(eye, DVec3::new(-d.x, -d.y, 0.0), 10.0);
            (label == TruthLabel::Clutter(ClutterKind::Tree) && range < 6.0).then(|| {
                (
                    at,
                    z0 + 1.5,
                    (-d.x).atan2(-d.y).to_degrees().rem_euclid(360.0),
                )
            })
        })
        .expect("a tree in clear view");
    let station = Station {
        pos_enu: at,
        camera_z_m: z,
        heading_deg,
        recorded_pos_enu: at,
        recorded_heading_deg: heading_deg,
    };
    let synth_options = PanoramaKnobs::default().synth_options((512, 256), 1);
    let pano = scene.render_station(&map.frame, &station, &synth_options);
    let mid = (128 * 512 + 256) as usize;
    assert_eq!(
        pano.label_of(pano.truth[mid]),
        Some(TruthLabel::Clutter(ClutterKind::Tree))
    );
    let wayglass::panorama::DepthMap::Planes(m) = &pano.panorama.depth else {
        panic!("not a plane map");
    };
    let grid = m.to_depth_grid();
    let depth = grid[(m.height / 2 * m.width + m.width / 2) as usize];
    assert!(
        depth == 0.0 || depth > 6.5,
        "the depth map has the trunk: {depth} m"
    );
}

#[test]
fn realistic_world_figures_regression_floors() {
    let map = map();
    let r = ateneum(&map);
    let mut renderer = Renderer::new(AdapterPreference::Cpu, Fonts::shipped()).unwrap();
    let poses = walk_poses(&map, &r, destination_centre(&map, &r));
    let options = Matrix::options(
        Some(Realism::default()),
        1,
        NoisePreset::Imago,
        Sensors::Tracking,
    );
    let world = prepare(&map, &r, &options).unwrap();
    let rep = evaluate(&map, &r, &world, &poses, &options, &mut renderer).unwrap();
    let s = &rep.summary;
    eprintln!(
        "realistic, imago + tracking: {}",
        serde_json::to_string(s).unwrap()
    );
    let e = rep
        .pano_pose_errors
        .expect("the realistic world's panoramas have errors");
    eprintln!("panoramas' pose errors: {e:?}");
    // The panoramas' poses against the stations' truth. Regression
    // floors just over what was measured: the metadata 1.37 m and 1.14
    // degrees RMS off, corrected to 0.50 m and 0.84 degrees with the
    // clouds registered to each other (0.59 m and 0.94 degrees with the
    // buildings alone).
    assert!(e.recorded_m > 1.0 && e.recorded_deg > 0.8, "{e:?}");
    assert!(e.corrected_m <= 0.55, "{e:?}");
    assert!(e.corrected_deg <= 0.9, "{e:?}");
    // Regression floors, one draw, just under what was measured (56.7%
    // destination success on December 24, one ground a frame, the
    // clouds registered to each other or not; 35.9% before the ground;
    // the target, 80%, is not met: see docs/evaluation.md's "The
    // realistic world"). This draw is fragile: it was 57.8% before
    // pedestrian streets and roads closed to all stopped counting as
    // traffic in the junction model, which moved the junction polygons by
    // Ateneum, and with them this world's carriageway and kerbs (the world
    // reads the map's junction polygons); the overlaps at arrival fell 5-10
    // points. Seeds 2 and 3 (46.7%, 57.3%) did not move by a frame.
    assert!(s.destination_eligible >= 60, "{s:?}");
    assert!(s.destination_success_rate.unwrap() >= 0.53, "{s:?}");
    assert_eq!(s.stale_turn_rate, Some(0.0), "{s:?}");
    assert!(s.hud_direction_consistent_rate.unwrap() >= 0.99, "{s:?}");
    assert!(s.off_route_detected_rate.unwrap() >= 0.99, "{s:?}");
    assert!(s.missed_alarm_rate.unwrap() <= 0.01, "{s:?}");
}
