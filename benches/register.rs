//! Registering a camera frame against a panorama (`register`): one
//! Moverio frame at 320 pixels across against a 1024 x 512 synthetic
//! panorama 3 m behind it, as `eval --register` does per measured frame;
//! the heading alone (searching three sigmas of 2 degrees), and with the
//! ground position searched from a 0.4 m step; and the full pose (six
//! degrees of freedom) from the glasses' own 480 x 270 camera, 62 degrees
//! across, off by 1.5 degrees and 0.4 m. The full pose's target is 15 ms
//! median on one core (it uses no threads of its own); the heading's
//! figures say what it costs.

use criterion::{criterion_group, criterion_main, Criterion};
use glam::DVec2;
use wayglass::camera::Intrinsics;
use wayglass::camera::{Camera, DisplayProfile, Eye};
use wayglass::frame::LatLon;
use wayglass::map::{Map, MapOptions};
use wayglass::pose::Pose;
use wayglass::register::{register_heading, register_pose, PanoramaReference, RegisterOptions};
use wayglass::route::router::{route, Target};
use wayglass::sim::synth::{SynthOptions, SynthScene};

fn bench(c: &mut Criterion) {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("osm_samples/helsinki-center.osm.pbf");
    let map = Map::load(&path, &MapOptions::default()).unwrap();
    let r = route(
        &map,
        map.frame.to_enu(LatLon::new(60.17100, 24.94210)),
        &Target::Name("Ateneum".into()),
    )
    .unwrap();
    let scene = SynthScene::from_map(&map);
    let synth = scene.render(
        &map.frame,
        r.point_at(60.0),
        r.bearing_at(60.0),
        &SynthOptions {
            size: (1024, 512),
            ..SynthOptions::default()
        },
    );
    let reference = PanoramaReference::new(&synth.panorama, &map.frame).unwrap();
    let k = DisplayProfile::MoverioBt300
        .intrinsics()
        .scaled_to_width(320);
    let at: DVec2 = r.point_at(63.0);
    let truth = Pose::from_angles(0.0, at, 1.6, r.bearing_at(63.0), 2.0, 0.0);
    let frame = scene
        .render_view(&Camera::new(&truth, k, Eye::Mono, 0.063), 300.0)
        .image;
    let mut pose = Pose::from_angles(0.0, at, 1.6, r.bearing_at(63.0) + 1.5, 2.0, 0.0);
    pose.heading_accuracy_deg = Some(2.0);
    pose.accuracy_m = Some(0.5);
    let mut g = c.benchmark_group("register");
    g.sample_size(10);
    g.bench_function("reference_1024x512", |b| {
        b.iter(|| PanoramaReference::new(&synth.panorama, &map.frame).unwrap())
    });
    let heading = RegisterOptions::default();
    g.bench_function("heading_moverio_320", |b| {
        b.iter(|| register_heading(&frame, &k, &pose, &reference, &heading).unwrap())
    });
    let position = RegisterOptions {
        position_search_m: 0.4,
        ..RegisterOptions::default()
    };
    g.bench_function("heading_and_position_moverio_320", |b| {
        b.iter(|| register_heading(&frame, &k, &pose, &reference, &position).unwrap())
    });
    let kc = Intrinsics::from_horizontal_fov(480, 270, 62.0);
    let frame_c = scene
        .render_view(&Camera::new(&truth, kc, Eye::Mono, 0.063), 300.0)
        .image;
    let mut from = pose;
    from.pos_enu.x += 0.4;
    let full = RegisterOptions::default();
    g.bench_function("pose_glasses_480x270", |b| {
        b.iter(|| register_pose(&frame_c, &kc, &from, &reference, &full).unwrap())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
