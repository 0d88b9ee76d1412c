//! Loading the Helsinki sample into the map model: read, decode, assemble
//! buildings, build the street graph, consolidate intersections, index.
//! Target: <= 150 ms release.

use criterion::{criterion_group, criterion_main, Criterion};
use wayglass::map::{pbf, Map, MapOptions};

fn bench(c: &mut Criterion) {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("osm_samples/helsinki-center.osm.pbf");
    let mut g = c.benchmark_group("map");
    g.sample_size(20);
    g.bench_function("load_helsinki", |b| {
        b.iter(|| Map::load(&path, &MapOptions::default()).unwrap())
    });
    let bytes = std::fs::read(&path).unwrap();
    g.bench_function("decode_pbf_helsinki", |b| {
        b.iter(|| pbf::parse_pbf(&bytes).unwrap())
    });
    let data = pbf::parse_pbf(&bytes).unwrap();
    g.bench_function("build_model_helsinki", |b| {
        b.iter(|| Map::build(&data, &MapOptions::default(), "helsinki").unwrap())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
