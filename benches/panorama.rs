//! Panorama and point-cloud speed. Targets: decode a 512 x 256 depth string
//! <= 2 ms; cloud from a 3328 x 1664 panorama at full resolution <= 150 ms
//! and at depth resolution <= 3 ms; synthetic 2048 x 1024 panorama from
//! Helsinki <= 1 s.

use criterion::{criterion_group, criterion_main, Criterion};
use wayglass::cloud::{cloud_from_panorama, CloudOptions};
use wayglass::frame::LatLon;
use wayglass::map::{Map, MapOptions};
use wayglass::panorama::{DepthMap, PlaneDepthMap};
use wayglass::sim::synth::{SynthOptions, SynthScene};

fn bench(c: &mut Criterion) {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("osm_samples/helsinki-center.osm.pbf");
    let map = Map::load(&path, &MapOptions::default()).unwrap();
    let scene = SynthScene::from_map(&map);
    let at = map.frame.to_enu(LatLon::new(60.16866, 24.94550));
    let mut g = c.benchmark_group("panorama");
    g.sample_size(10);
    g.bench_function("synth_2048x1024_helsinki", |b| {
        b.iter(|| scene.render(&map.frame, at, 80.0, &SynthOptions::default()))
    });
    g.bench_function("synth_scene_helsinki", |b| {
        b.iter(|| SynthScene::from_map(&map))
    });
    let big = scene.render(
        &map.frame,
        at,
        80.0,
        &SynthOptions {
            size: (3328, 1664),
            ..SynthOptions::default()
        },
    );
    let DepthMap::Planes(planes) = &big.panorama.depth else {
        unreachable!()
    };
    let text = planes.encode();
    g.bench_function("decode_depth_string_512x256", |b| {
        b.iter(|| PlaneDepthMap::decode(&text).unwrap())
    });
    let full = cloud_from_panorama(
        &big.panorama,
        &map.frame,
        &CloudOptions {
            step: Some(1),
            max_range_m: 100.0,
        },
    )
    .unwrap();
    eprintln!(
        "full-resolution cloud: {} points of {} pixels",
        full.len(),
        3328 * 1664
    );
    g.bench_function("cloud_3328x1664_full", |b| {
        b.iter(|| {
            cloud_from_panorama(
                &big.panorama,
                &map.frame,
                &CloudOptions {
                    step: Some(1),
                    max_range_m: 100.0,
                },
            )
            .unwrap()
        })
    });
    let coarse = cloud_from_panorama(&big.panorama, &map.frame, &CloudOptions::default()).unwrap();
    eprintln!("depth-resolution cloud: {} points", coarse.len());
    g.sample_size(50);
    g.bench_function("cloud_3328x1664_depth_res", |b| {
        b.iter(|| cloud_from_panorama(&big.panorama, &map.frame, &CloudOptions::default()).unwrap())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
