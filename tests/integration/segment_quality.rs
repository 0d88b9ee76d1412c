//! Segmentation quality on synthetic truth, at three Helsinki locations
//! (one in the Kaivokatu / Keskuskatu intersection in front of the
//! station): exact geometry, and perturbed like real data (depth noise of
//! 0.3 m, every footprint shifted 1 m in a random direction, 5% clutter in
//! front of the surfaces).

use geo::Translate;
use glam::DVec2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use wayglass::cloud::{cloud_from_panorama, CloudOptions};
use wayglass::frame::LatLon;
use wayglass::map::buildings::overlap_groups;
use wayglass::map::Map;
use wayglass::panorama::folder::TruthImage;
use wayglass::panorama::{DepthGrid, DepthMap, Panorama};
use wayglass::segment::eval::{predicted_classes, score, truth_of_points, TruthScores};
use wayglass::segment::{segment, segment_with_buildings, SegmentOptions};
use wayglass::sim::folder::truth_classes;
use wayglass::sim::synth::{SynthOptions, SynthPanorama, SynthScene};

const PLACES: [(LatLon, f64); 3] = [
    (LatLon::new(60.17046, 24.94276), 180.0), // Kaivokatu x Keskuskatu
    (LatLon::new(60.16866, 24.94550), 80.0),  // Aleksanterinkatu
    (LatLon::new(60.16990, 24.94470), 300.0), // by Ateneum
];

/// The place's point, moved onto the nearest walkable street (a camera
/// stands on a street, not inside a building).
fn on_street(map: &Map, at: LatLon) -> DVec2 {
    map.index.nearest_edge(map.frame.to_enu(at)).unwrap().1
}

use crate::common::helsinki;

fn truth_image(synth: &SynthPanorama, scene: &SynthScene) -> TruthImage {
    TruthImage {
        width: synth.panorama.image.width(),
        height: synth.panorama.image.height(),
        values: synth.truth.clone(),
        legend: truth_classes(synth, scene),
    }
}

fn show(s: &TruthScores, what: &str) {
    eprintln!(
        "{what}: building P {:.3} R {:.3}; intersection P {:.3?} R {:.3?}; ground P {:.3} R {:.3}",
        s.building.precision.unwrap(),
        s.building.recall.unwrap(),
        s.intersection.precision,
        s.intersection.recall,
        s.ground.precision.unwrap(),
        s.ground.recall.unwrap()
    );
}

#[test]
fn exact_geometry() {
    let map = helsinki();
    let scene = SynthScene::from_map(&map);
    let mut at_intersection = false;
    for (at, heading) in PLACES {
        let synth = scene.render(
            &map.frame,
            on_street(&map, at),
            heading,
            &SynthOptions::default(),
        );
        // Street View's own depth: 512 x 256 planes, one point per cell.
        let cloud =
            cloud_from_panorama(&synth.panorama, &map.frame, &CloudOptions::default()).unwrap();
        let seg = segment(&cloud, &map, None, &SegmentOptions::default()).unwrap();
        let truth = truth_of_points(&seg.cloud, &truth_image(&synth, &scene));
        let s = score(&predicted_classes(&seg, &map), &truth, &map);
        show(&s, &format!("exact {at}"));
        assert!(s.building.precision.unwrap() >= 0.98, "{at}");
        assert!(s.building.recall.unwrap() >= 0.95, "{at}");
        if s.intersection.truth > 1000 {
            at_intersection = true;
            assert!(s.intersection.precision.unwrap() >= 0.95, "{at}");
            assert!(s.intersection.recall.unwrap() >= 0.9, "{at}");
        }
        assert!((seg.ground.c).abs() < 0.05, "ground at {}", seg.ground.c);
    }
    assert!(at_intersection);
}

/// The panorama with Gaussian noise along each ray, as a depth image.
fn noisy(synth: &SynthPanorama, sigma_m: f64, rng: &mut ChaCha8Rng) -> Panorama {
    let noise = Normal::new(0.0, sigma_m).unwrap();
    let g = &synth.depth_image;
    let depth_m = g
        .depth_m
        .iter()
        .map(|&d| {
            if d > 0.0 {
                (d as f64 + noise.sample(rng)).max(0.1) as f32
            } else {
                0.0
            }
        })
        .collect();
    Panorama::new(
        synth.panorama.pose,
        synth.panorama.image.clone(),
        DepthMap::Grid(DepthGrid {
            width: g.width,
            height: g.height,
            depth_m,
        }),
    )
    .unwrap()
}

#[test]
fn perturbed_like_real_data() {
    let map = helsinki();
    let scene = SynthScene::from_map(&map);
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    // OSM a metre off reality: shift every footprint 1 m in a random
    // direction; the panoramas still see the true buildings. Footprints
    // that overlap (a shopping centre and the building mapped inside it)
    // describe one structure and share one shift, as an error of the
    // imagery they were traced from would.
    let groups = overlap_groups(&map.buildings);
    let angles: Vec<f64> = (0..map.buildings.len())
        .map(|_| rng.random_range(0.0..std::f64::consts::TAU))
        .collect();
    let mut shifted = map.buildings.clone();
    for (i, b) in shifted.iter_mut().enumerate() {
        let a = angles[groups[i]];
        b.footprint.translate_mut(a.cos(), a.sin());
    }
    for (at, heading) in PLACES {
        let pos = on_street(&map, at);
        let synth = scene.render(&map.frame, pos, heading, &SynthOptions::default());
        let pano = noisy(&synth, 0.3, &mut rng);
        let mut cloud = cloud_from_panorama(
            &pano,
            &map.frame,
            &CloudOptions {
                step: Some(4),
                max_range_m: 100.0,
            },
        )
        .unwrap();
        let mut truth = truth_of_points(&cloud, &truth_image(&synth, &scene));
        // 5% clutter, as clutter is in a street-level cloud: things (cars,
        // trees, people, 0.3 to 6 m high) standing in front of the surfaces
        // the camera sees, on the line of sight at 20% to 95% of the range.
        // No truth (other).
        let cam = glam::DVec3::new(pos.x, pos.y, 2.5);
        let n = cloud.len();
        let mut added = 0;
        while added < n / 20 {
            let q = cloud.positions[rng.random_range(0..n)];
            let q = glam::DVec3::new(q[0] as f64, q[1] as f64, q[2] as f64);
            let c = cam + (q - cam) * rng.random_range(0.2..0.95);
            if !(0.3..6.0).contains(&c.z) {
                continue;
            }
            cloud.positions.push([c.x as f32, c.y as f32, c.z as f32]);
            cloud.colors.push([0, 128, 0]);
            cloud.pixels.push([u16::MAX, u16::MAX]);
            truth.push(None);
            added += 1;
        }
        let seg = segment_with_buildings(&cloud, &map, &shifted, None, &SegmentOptions::default())
            .unwrap();
        let truth: Vec<_> = truth.into_iter().collect();
        let s = score(&predicted_classes(&seg, &map), &truth, &map);
        show(&s, &format!("perturbed {at}"));
        assert!(s.building.precision.unwrap() >= 0.9, "{at}");
        assert!(s.building.recall.unwrap() >= 0.9, "{at}");
    }
}

/// A segmenter of a region (what a stream along a route builds) labels a
/// cloud as the whole map's does: one whose cloud lies inside it, and one
/// whose cloud reaches far outside it (labelled with indexes of its own
/// extent); a region that is not a box is refused.
#[test]
fn a_region_segmenter_labels_as_the_whole_maps() {
    use wayglass::segment::{SegmentError, Segmenter};
    let map = helsinki();
    let scene = SynthScene::from_map(&map);
    let (at, heading) = PLACES[0];
    let pos = on_street(&map, at);
    let synth = scene.render(&map.frame, pos, heading, &SynthOptions::default());
    let cloud = cloud_from_panorama(&synth.panorama, &map.frame, &CloudOptions::default()).unwrap();
    let options = SegmentOptions::default();
    let whole = Segmenter::new(&map, &map.buildings, &options)
        .unwrap()
        .segment(&cloud, None)
        .unwrap();
    // The cloud reaches 100 m: inside a region 110 m round the camera, far
    // outside one 20 m round it.
    for half_m in [110.0, 20.0] {
        let r = DVec2::splat(half_m);
        let region = Segmenter::for_region(&map, &map.buildings, &options, pos - r, pos + r)
            .unwrap()
            .segment_owned(cloud.clone(), None)
            .unwrap();
        assert_eq!(region.labels, whole.labels, "region of {half_m} m");
        assert_eq!(region.cloud, whole.cloud);
    }
    let labelled = |l| {
        whole
            .labels
            .labels
            .iter()
            .filter(|&&x| x == l as u8)
            .count()
    };
    use wayglass::segment::Label;
    // (Not a cloud of one class: buildings, streets and the intersection.)
    let (b, i) = (labelled(Label::Building), labelled(Label::Intersection));
    assert!(
        b > 3_000 && i > 3_000,
        "{b} building, {i} intersection points"
    );
    assert!(matches!(
        Segmenter::for_region(&map, &map.buildings, &options, pos, pos - DVec2::ONE),
        Err(SegmentError::BadOption(_))
    ));
}
