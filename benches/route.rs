//! Routing and guidance speed. Targets: a route across the Helsinki sample
//! <= 10 ms; guidance for one pose <= 20 microseconds.

use criterion::{criterion_group, criterion_main, Criterion};
use wayglass::frame::LatLon;
use wayglass::guidance::{GuidanceOptions, Guide};
use wayglass::map::{Map, MapOptions};
use wayglass::route::router::{route, Target};

fn bench(c: &mut Criterion) {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("osm_samples/helsinki-center.osm.pbf");
    let map = Map::load(&path, &MapOptions::default()).unwrap();
    // Corner to corner of the extract: Kamppi's edge to Kluuvi's east end.
    let from = map.frame.to_enu(LatLon::new(60.1660, 24.9370));
    let to = map.frame.to_enu(LatLon::new(60.1775, 24.9520));
    let mut g = c.benchmark_group("route");
    let r = route(&map, from, &Target::Point(to)).unwrap();
    eprintln!(
        "route across: {:.0} m, {} turns",
        r.length_m(),
        r.turns.len()
    );
    g.bench_function("route_across_helsinki", |b| {
        b.iter(|| route(&map, from, &Target::Point(to)).unwrap())
    });
    g.bench_function("route_to_named_building", |b| {
        b.iter(|| route(&map, from, &Target::Name("Kiasma".into())).unwrap())
    });
    // A walk along the route, one pose per metre, cycled.
    let poses: Vec<(glam::DVec2, f64)> = (0..r.length_m() as usize)
        .map(|s| {
            (
                r.point_at(s as f64) + glam::DVec2::new(1.0, -0.5),
                r.bearing_at(s as f64),
            )
        })
        .collect();
    let mut guide = Guide::new(&map, &r, GuidanceOptions::default());
    let mut i = 0;
    g.bench_function("guidance_one_pose", |b| {
        b.iter(|| {
            let (p, h) = poses[i % poses.len()];
            if i % poses.len() == 0 {
                guide.reset();
            }
            i += 1;
            guide.update(p, h)
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
