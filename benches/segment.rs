//! Segmentation speed. Targets: label a 131 k-point cloud against all
//! Helsinki polygons in <= 5 ms, a 5.5 M-point cloud in <= 200 ms. Measured
//! per cloud with a long-lived `Segmenter` (ground estimation and
//! labelling); building the map-wide indexes is measured on its own; and
//! two panoramas' clouds registered to each other (no target: it runs on
//! the feed's worker thread, off the frame loop).

use criterion::{criterion_group, criterion_main, Criterion};
use wayglass::cloud::{cloud_from_panorama, CloudOptions};
use wayglass::frame::LatLon;
use wayglass::map::{Map, MapOptions};
use wayglass::segment::pairs::{register_pair, WallPoints};
use wayglass::segment::{SegmentOptions, Segmenter};
use wayglass::sim::synth::{SynthOptions, SynthScene};

fn bench(c: &mut Criterion) {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("osm_samples/helsinki-center.osm.pbf");
    let map = Map::load(&path, &MapOptions::default()).unwrap();
    let scene = SynthScene::from_map(&map);
    // On Aleksanterinkatu; bench/peers/run.sh makes the same cloud with the CLI.
    let at = map.frame.to_enu(LatLon::new(60.16866, 24.94550));
    let render = |p| {
        scene.render(
            &map.frame,
            p,
            80.0,
            &SynthOptions {
                size: (3328, 1664),
                ..SynthOptions::default()
            },
        )
    };
    // 512 x 256 samples (131 k rays, sky dropped) and every pixel (5.5 M
    // rays) with a 200 m range so that few are dropped.
    let cloud = |pano: &wayglass::panorama::Panorama, step| {
        let options = CloudOptions {
            step: Some(step),
            max_range_m: 200.0,
        };
        cloud_from_panorama(pano, &map.frame, &options).unwrap()
    };
    let big = render(at);
    let small = cloud(&big.panorama, 6);
    let full = cloud(&big.panorama, 1);
    eprintln!("clouds: {} and {} points", small.len(), full.len());
    let o = SegmentOptions::default();
    let mut g = c.benchmark_group("segment");
    g.sample_size(10);
    // The map-wide indexes, built once per map (and tolerance).
    g.bench_function("segmenter_new_helsinki", |b| {
        b.iter(|| Segmenter::new(&map, &map.buildings, &o).unwrap())
    });
    let segmenter = Segmenter::new(&map, &map.buildings, &o).unwrap();
    g.sample_size(50);
    g.bench_function("segment_small_cloud", |b| {
        b.iter(|| segmenter.segment(&small, None).unwrap())
    });
    g.sample_size(10);
    g.bench_function("segment_full_cloud", |b| {
        b.iter(|| segmenter.segment(&full, None).unwrap())
    });
    // Two panoramas 10 m apart on Aleksanterinkatu, their clouds (as
    // `small`) registered to each other: the walls taken from
    // each segmentation, then the ICP (the feed does it for every
    // panorama within 25 m of a new one).
    let at2 = at + glam::DVec2::new(10.0, 0.0);
    let small2 = cloud(&render(at2).panorama, 6);
    let sa = segmenter.segment(&small, None).unwrap();
    let sb = segmenter.segment(&small2, None).unwrap();
    g.sample_size(20);
    g.bench_function("register_pair_10m", |b| {
        b.iter(|| {
            let wa = WallPoints::of(&sa, at);
            let wb = WallPoints::of(&sb, at2);
            register_pair((0, &wa, at), (1, &wb, at2)).unwrap()
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
