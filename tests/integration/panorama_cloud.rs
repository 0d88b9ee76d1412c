//! Panoramas and point clouds end to end: synthetic panoramas of known
//! scenes, written to folders, read back through the real decoders, turned
//! into clouds whose points must land on the walls they came from.

use std::path::Path;

use geo::{Distance, Euclidean, Point};
use glam::DVec2;
use wayglass::cloud::{cloud_from_panorama, ply, CloudOptions};
use wayglass::frame::LatLon;
use wayglass::map::osm::OsmBuilder;
use wayglass::map::{Map, MapOptions, OsmId};
use wayglass::panorama::folder::{read_pano_folder, DepthChoice, TruthClass};
use wayglass::sim::folder::write_synth_folder;
use wayglass::sim::synth::{SynthOptions, SynthScene};

const ORIGIN: LatLon = LatLon::new(60.17, 24.94);

fn small() -> SynthOptions {
    SynthOptions {
        size: (1024, 512),
        depth_size: (512, 256),
        ..SynthOptions::default()
    }
}

/// One 20 m wide, 15 m tall building whose south face is 30 m due north of
/// the origin, and a street running east-west past the camera.
fn wall_north() -> Map {
    let mut b = OsmBuilder::new(ORIGIN);
    b.building(
        -10.0,
        30.0,
        10.0,
        45.0,
        &[("height", "15"), ("name", "North")],
    );
    b.way_at(&[(-60.0, 0.0), (60.0, 0.0)], &[("highway", "residential")]);
    Map::build(&b.finish(), &MapOptions::default(), "test").unwrap()
}

fn cloud_of(
    dir: &Path,
    depth: DepthChoice,
    map: &Map,
) -> (
    wayglass::cloud::PointCloud,
    wayglass::panorama::folder::LoadedPano,
) {
    let loaded = read_pano_folder(dir, depth).unwrap();
    let cloud =
        cloud_from_panorama(&loaded.panorama, &map.frame, &CloudOptions::default()).unwrap();
    (cloud, loaded)
}

#[test]
fn a_wall_due_north_lands_due_north_through_both_depth_files() {
    let map = wall_north();
    let scene = SynthScene::from_map(&map);
    let dir = tempfile::tempdir().unwrap();
    for heading in [0.0, 90.0, 233.0] {
        let synth = scene.render(&map.frame, DVec2::ZERO, heading, &small());
        write_synth_folder(dir.path(), &synth, &scene, &map.frame).unwrap();
        for depth in [DepthChoice::Gsv, DepthChoice::Png] {
            let (cloud, loaded) = cloud_of(dir.path(), depth, &map);
            let truth = loaded.truth.as_ref().unwrap();
            let mut wall = Vec::new();
            for (p, px) in cloud.positions.iter().zip(&cloud.pixels) {
                if truth.class_at(px[0] as u32, px[1] as u32)
                    == Some(TruthClass::Building(map.buildings[0].osm_id))
                {
                    wall.push(*p);
                }
            }
            assert!(
                wall.len() > 500,
                "{heading} {depth:?}: {} wall points",
                wall.len()
            );
            for p in &wall {
                // On the south face (y = 30) or, seen at a slant, the side
                // faces (x = +-10), never inside or behind.
                let on_south = (p[1] - 30.0).abs() < 0.05 && p[0].abs() <= 10.05;
                let on_side = (p[0].abs() - 10.0).abs() < 0.05 && (30.0..=45.05).contains(&p[1]);
                assert!(on_south || on_side, "{heading} {depth:?}: {p:?}");
                assert!(p[2] >= -0.01 && p[2] <= 15.01);
            }
        }
    }
}

/// One point per depth cell, along the ray through the cell's centre (the
/// ray the plane map was made for): every point is on the building or the
/// ground. A ray a quarter cell off met the plane of a cell that a wall's
/// edge crosses beyond the edge, in the air.
#[test]
fn each_point_lies_on_its_depth_cells_centre_ray_and_on_a_surface() {
    let map = wall_north();
    let scene = SynthScene::from_map(&map);
    let dir = tempfile::tempdir().unwrap();
    let heading = 233.0;
    let synth = scene.render(&map.frame, DVec2::ZERO, heading, &small());
    write_synth_folder(dir.path(), &synth, &scene, &map.frame).unwrap();
    let (cloud, loaded) = cloud_of(dir.path(), DepthChoice::Gsv, &map);
    let centre = wayglass::cloud::camera_centre(&loaded.panorama, &map.frame);
    let (dw, dh) = (512.0, 256.0);
    assert!(cloud.len() > 10_000, "{}", cloud.len());
    for p in &cloud.positions {
        let d = glam::DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64) - centre;
        let az = d.x.atan2(d.y).to_degrees();
        let el = (d.z / d.length()).asin().to_degrees();
        let u = (((az - heading) / 360.0 + 0.5).rem_euclid(1.0)) * dw;
        let v = (90.0 - el) / 180.0 * dh;
        for (what, c) in [("column", u), ("row", v)] {
            let off = c - c.floor() - 0.5;
            assert!(
                off.abs() < 1e-3,
                "{p:?}: {what} {c:.4} is not a cell centre"
            );
        }
        let on_ground = p[2].abs() < 0.05;
        let on_building = (-10.05..=10.05).contains(&p[0])
            && (29.95..=45.05).contains(&p[1])
            && (-0.01..=15.01).contains(&p[2]);
        assert!(on_ground || on_building, "{p:?} is in the air");
    }
}

#[test]
fn gsv_and_png_depths_agree_and_truth_names_the_building() {
    let map = wall_north();
    let scene = SynthScene::from_map(&map);
    let synth = scene.render(&map.frame, DVec2::ZERO, 0.0, &small());
    // The centre column at the horizon looks due north at the wall.
    let (w, h) = small().size;
    let centre = synth.truth[((h / 2) * w + w / 2) as usize];
    assert_eq!(
        synth.label_of(centre),
        Some(wayglass::sim::synth::TruthLabel::Building(0))
    );
    let d = synth.depth_image.depth_m[((h / 2) * w + w / 2) as usize];
    assert!((d - 30.0).abs() < 0.1, "{d}");
    // Straight down: the street, camera height away.
    let down = ((h - 1) * w + w / 2) as usize;
    assert_eq!(
        synth.label_of(synth.truth[down]),
        Some(wayglass::sim::synth::TruthLabel::Street)
    );
    assert!((synth.depth_image.depth_m[down] - 2.5).abs() < 0.01);
    // Up: sky, no depth.
    assert_eq!(synth.truth[(w / 2) as usize], 0);
    assert_eq!(synth.depth_image.depth_m[(w / 2) as usize], 0.0);

    let dir = tempfile::tempdir().unwrap();
    write_synth_folder(dir.path(), &synth, &scene, &map.frame).unwrap();
    let full = CloudOptions {
        step: Some(1),
        max_range_m: 100.0,
    };
    let gsv = read_pano_folder(dir.path(), DepthChoice::Gsv).unwrap();
    let png = read_pano_folder(dir.path(), DepthChoice::Png).unwrap();
    let a = cloud_from_panorama(&gsv.panorama, &map.frame, &full).unwrap();
    let b = cloud_from_panorama(&png.panorama, &map.frame, &full).unwrap();
    // Same pixels, same points (millimetres apart: the PNG's resolution),
    // except at plane edges where the 512 x 256 grid is coarser.
    let mut close = 0;
    let mut j = 0;
    for (i, px) in a.pixels.iter().enumerate() {
        while j < b.pixels.len() && (b.pixels[j][1], b.pixels[j][0]) < (px[1], px[0]) {
            j += 1;
        }
        if j < b.pixels.len() && b.pixels[j] == *px {
            let (p, q) = (a.positions[i], b.positions[j]);
            let d = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt();
            if d < 0.01 {
                close += 1;
            }
        }
    }
    assert!(
        close as f64 > 0.97 * a.len() as f64,
        "{close} of {}",
        a.len()
    );
}

use crate::common::helsinki;

/// In Helsinki, every facade point of a Street View-style cloud (512 x 256
/// planes) lies on the outline of the building the truth names.
#[test]
fn helsinki_facade_points_lie_on_their_footprints() {
    let map = helsinki();
    let scene = SynthScene::from_map(&map);
    let dir = tempfile::tempdir().unwrap();
    // In front of the station, on Aleksanterinkatu, near Ateneum.
    for (at, heading) in [
        (LatLon::new(60.17046, 24.94276), 180.0),
        (LatLon::new(60.16866, 24.94550), 80.0),
        (LatLon::new(60.16990, 24.94470), 300.0),
    ] {
        let synth = scene.render(&map.frame, map.frame.to_enu(at), heading, &small());
        write_synth_folder(dir.path(), &synth, &scene, &map.frame).unwrap();
        let (cloud, loaded) = cloud_of(dir.path(), DepthChoice::Gsv, &map);
        let truth = loaded.truth.unwrap();
        let mut n = 0;
        let mut off = 0;
        for (p, px) in cloud.positions.iter().zip(&cloud.pixels) {
            let Some(TruthClass::Building(id)) = truth.class_at(px[0] as u32, px[1] as u32) else {
                continue;
            };
            let b = &map.buildings[map.building_by_id(id).unwrap()];
            let pt = Point::new(p[0] as f64, p[1] as f64);
            let d = b
                .footprint
                .0
                .iter()
                .flat_map(|poly| std::iter::once(poly.exterior()).chain(poly.interiors()))
                .map(|r| Euclidean.distance(&pt, r))
                .fold(f64::INFINITY, f64::min);
            n += 1;
            // A point sampled at a plane's edge can take the neighbour
            // cell's plane: allow a few such points.
            if d > 0.05 {
                off += 1;
            }
        }
        assert!(n > 2000, "{at}: {n} facade points");
        assert!(
            (off as f64) < 0.03 * n as f64,
            "{at}: {off} of {n} off their footprint"
        );
    }
}

#[test]
fn ply_written_by_the_cloud_reads_back() {
    let map = wall_north();
    let scene = SynthScene::from_map(&map);
    let synth = scene.render(&map.frame, DVec2::ZERO, 0.0, &small());
    let cloud = cloud_from_panorama(&synth.panorama, &map.frame, &CloudOptions::default()).unwrap();
    let mut bytes = Vec::new();
    ply::write_ply(&cloud, None, &mut bytes).unwrap();
    let (back, labels) = ply::read_ply(&bytes).unwrap();
    assert_eq!(labels, None);
    assert_eq!(back, cloud);
    assert_eq!(back.origin, Some(map.frame.origin()));
    let _ = OsmId::Way(0);
}
