//! A new panorama made ready for the frame loop: read from its folder and
//! prepared (image and depth decoded, cloud, segmentation, layer), or
//! prepared from memory, against loaded from a scene file (read, checked,
//! decoded, layer). Target: with a cached scene, the work a
//! new panorama adds before its first frame is <= 20 ms, against some 50
//! ms preparing it (issue 46). The frame itself is drawn the same either
//! way (benches/frame.rs).

use std::collections::BTreeMap;

use criterion::{criterion_group, criterion_main, Criterion};
use wayglass::cloud::CloudOptions;
use wayglass::frame::LatLon;
use wayglass::map::{Map, MapOptions};
use wayglass::overlay::{alone_buildings, PanoLayer, Style};
use wayglass::route::router::{route, Target};
use wayglass::scenes::io::expected_for;
use wayglass::segment::{SegmentOptions, Segmenter};
use wayglass::session::prepare_panorama;
use wayglass::sim::synth::{SynthOptions, SynthScene};

fn bench(c: &mut Criterion) {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("osm_samples/helsinki-center.osm.pbf");
    let map = Map::load(&path, &MapOptions::default()).unwrap();
    let sha = wayglass::session::setup::sha256_hex(&std::fs::read(&path).unwrap());
    let from = map.frame.to_enu(LatLon::new(60.17100, 24.94210));
    let r = route(&map, from, &Target::Name("Ateneum".into())).unwrap();
    // A panorama as the demo and the README's walk have them (2048 x 1024,
    // a 512 x 256 depth map), at the route's first corner.
    let at = map.frame.to_enu(LatLon::new(60.17075, 24.94270));
    let scene = SynthScene::from_map(&map);
    let synth = scene.render(&map.frame, at, 180.0, &SynthOptions::default());
    let segmenter = Segmenter::new(&map, &map.buildings, &SegmentOptions::default()).unwrap();
    let alone = alone_buildings(&map);
    let style = Style::default();
    let options = CloudOptions::default();
    let layer = |p: &wayglass::session::PreparedPano| {
        PanoLayer::build(
            &map,
            &r,
            &style,
            (p.centre_enu, p.segmentation.clone(), p.samples_per_turn),
            &alone,
            false,
        )
    };
    let prepared = prepare_panorama(&synth.panorama, &map, &segmenter, &options).unwrap();
    let provenance = wayglass::scenes::Provenance {
        wayglass_version: wayglass::VERSION.into(),
        map_sha256: sha.clone(),
        inputs: BTreeMap::new(),
        options: wayglass::scenes::prepare_options(),
    };
    let bytes = wayglass::scenes::encode(&prepared, "corner", &provenance);
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("corner.wgscene");
    std::fs::write(&file, &bytes).unwrap();
    eprintln!(
        "scene: {} points, {} bytes",
        prepared.segmentation.cloud.len(),
        bytes.len()
    );
    let folder = dir.path().join("pano_corner");
    wayglass::sim::folder::write_synth_folder(&folder, &synth, &scene, &map.frame).unwrap();
    let expected = expected_for(&sha);
    let mut g = c.benchmark_group("scenes");
    g.sample_size(20);
    // What the feed does without a cache: the folder read (the image and
    // depth decoded), the cloud built and segmented, the layer made.
    g.bench_function("new_panorama_from_folder_2048x1024", |b| {
        b.iter(|| {
            let loaded = wayglass::panorama::folder::read_pano_folder(
                &folder,
                wayglass::panorama::folder::DepthChoice::Auto,
            )
            .unwrap();
            let p = prepare_panorama(&loaded.panorama, &map, &segmenter, &options).unwrap();
            layer(&p)
        })
    });
    // The same from the panorama in memory (no read).
    g.bench_function("new_panorama_prepared_2048x1024", |b| {
        b.iter(|| {
            let p = prepare_panorama(&synth.panorama, &map, &segmenter, &options).unwrap();
            layer(&p)
        })
    });
    g.bench_function("new_panorama_from_scene_file", |b| {
        b.iter(|| {
            let bytes = std::fs::read(&file).unwrap();
            let s = wayglass::scenes::decode(&bytes, "corner.wgscene").unwrap();
            s.check(&expected, map.buildings.len(), map.intersections.len(), "f")
                .unwrap();
            layer(&s.prepared)
        })
    });
    g.bench_function("scene_file_decode_only", |b| {
        b.iter(|| wayglass::scenes::decode(&bytes, "corner.wgscene").unwrap())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
