//! Frame speed through the library's loop (`Session::frame`): 1280 x 720
//! (Moverio BT-300), all layers, a ~131 k-point cloud, see-through and the
//! virtual view; the Vuzix M100 (428 x 240); 15 m before arrival, the
//! destination's highlight filling much of the frame (a walk's slowest
//! frames); on whatever adapter the
//! machine has (llvmpipe here: one sample a pixel and FXAA on the CPU).
//! Targets (issue 24): 1280 x 720 p50 <= 16 ms and p99 <= 25 ms including
//! read-back (issue 45: the stereo pair p50 <= 16.7 ms, p99 <= 25 ms), virtual view p50 <= 25 ms, M100 p50 <= 4 ms; CPU-side scene
//! building <= 2 ms. Criterion gives the medians; p50 and p99 over 300
//! frames, and the stages of the last frame, are printed after.
//! `bench/stream.py` measures the same end to end through `stream`.

use criterion::{criterion_group, criterion_main, Criterion};
use wayglass::camera::{Camera, DisplayProfile, Eye};
use wayglass::cloud::CloudOptions;
use wayglass::frame::LatLon;
use wayglass::map::{Map, MapOptions};
use wayglass::overlay::{build_frame, Background, FrameRequest, FrameState};
use wayglass::pose::Pose;
use wayglass::render::AdapterPreference;
use wayglass::route::router::{route, Target};
use wayglass::segment::{SegmentOptions, Segmenter};
use wayglass::session::{prepare_panorama, Session, SessionConfig};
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
    // Approaching the second turn, the destination ahead: every layer;
    // and 15 m before arrival, the destination's highlight filling much of
    // the frame (the slowest frames of a walk). A panorama at each.
    let s = r.turns[1].distance_m - 20.0;
    let p = r.point_at(s);
    let s_end = r.length_m() - 15.0;
    let p_end = r.point_at(s_end);
    let scene = SynthScene::from_map(&map);
    let segmenter = Segmenter::new(&map, &map.buildings, &SegmentOptions::default()).unwrap();
    let prepared: Vec<_> = [(p, r.bearing_at(s)), (p_end, r.bearing_at(s_end))]
        .into_iter()
        .map(|(at, heading)| {
            let synth = scene.render(
                &map.frame,
                at,
                heading,
                &SynthOptions {
                    size: (2816, 1408),
                    ..Default::default()
                },
            );
            prepare_panorama(
                &synth.panorama,
                &map,
                &segmenter,
                &CloudOptions {
                    step: Some(4),
                    max_range_m: 100.0,
                },
            )
            .unwrap()
        })
        .collect();
    eprintln!("cloud: {} points", prepared[0].segmentation.cloud.len());
    let config = SessionConfig {
        adapter: AdapterPreference::Gpu,
        ..SessionConfig::default()
    };
    let mut session = Session::new(&map, &r, &prepared, config).unwrap();
    eprintln!("adapter: {}", session.adapter());
    let sway = |at: glam::DVec2, heading: f64, i: usize| {
        Pose::from_angles(
            i as f64 * 0.1,
            at + glam::DVec2::new(0.02 * i as f64, 0.0),
            1.6,
            heading - 25.0 + i as f64,
            -4.0,
            0.0,
        )
    };
    let poses: Vec<Pose> = (0..20).map(|i| sway(p, r.bearing_at(s), i)).collect();
    // Facing the destination, the head sweeping 20 degrees across it.
    let building = r.destination.as_ref().and_then(|d| d.building).unwrap();
    let centre = geo::Centroid::centroid(&map.buildings[building].footprint).unwrap();
    let v = glam::DVec2::new(centre.x(), centre.y()) - p_end;
    let to_dest = 90.0 - v.y.atan2(v.x).to_degrees();
    let arrival: Vec<Pose> = (0..20).map(|i| sway(p_end, to_dest + 15.0, i)).collect();
    let first = session.frame(&poses[0]).unwrap();
    let pose3 = poses[3];
    eprintln!("layers drawn: {:?}", first.layers_drawn);
    let mut g = c.benchmark_group("frame");
    g.sample_size(40);
    // One clock for every case: a session refuses time going backwards.
    let clock = std::cell::Cell::new(0usize);
    let step = |list: &[Pose]| {
        let i = clock.get() + 1;
        clock.set(i);
        let mut p = list[i % list.len()];
        p.t = i as f64;
        p
    };
    let next = || step(&poses);
    for (name, background, display) in [
        (
            "frame_1280x720_all_layers",
            Background::Transparent,
            DisplayProfile::MoverioBt300,
        ),
        (
            "frame_1280x720_virtual_view",
            Background::Virtual,
            DisplayProfile::MoverioBt300,
        ),
        (
            "frame_428x240_vuzix_m100",
            Background::Transparent,
            DisplayProfile::VuzixM100,
        ),
    ] {
        session.config.background = background;
        session.config.display = display;
        g.bench_function(name, |b| {
            b.iter(|| {
                let f = session.frame(&next()).unwrap();
                session.recycle(f);
            })
        });
    }
    session.config.background = Background::Transparent;
    session.config.display = DisplayProfile::MoverioBt300;
    // Both eyes (issue 45: the pair at 1280 x 720 an eye, p50 <= 16.7 ms
    // and p99 <= 25 ms), beside the mono frame above: their ratio is what
    // the second eye costs.
    session.config.stereo_ipd_m = Some(0.063);
    g.bench_function("frame_1280x720_stereo_pair", |b| {
        b.iter(|| {
            let f = session.frame(&next()).unwrap();
            session.recycle(f);
        })
    });
    session.config.stereo_ipd_m = None;
    // 17 m before the first turn, looking 28 degrees right of the route
    // at its gap through the corner's building: the arrow wholly hidden,
    // drawn as its ghost (a walk's render there counts 0 pixels seen and
    // 49,707 of ghost). No panorama is near: the extruded buildings hide it.
    let behind = map.frame.to_enu(LatLon::new(60.171168668, 24.942388941));
    let corner: Vec<Pose> = (0..20)
        .map(|i| sway(behind, 108.2 + 25.0 - 0.5 * i as f64, i))
        .collect();
    for _ in 0..10 {
        let f = session.frame(&step(&corner)).unwrap();
        session.recycle(f);
    }
    let f = session.frame(&step(&corner)).unwrap();
    eprintln!("behind a corner: layers drawn {:?}", f.layers_drawn);
    session.recycle(f);
    g.bench_function("frame_1280x720_arrow_behind_a_corner", |b| {
        b.iter(|| {
            let f = session.frame(&step(&corner)).unwrap();
            session.recycle(f);
        })
    });
    // (A few frames first: the pose smoothing catches up with the jump.)
    for _ in 0..10 {
        let f = session.frame(&step(&arrival)).unwrap();
        session.recycle(f);
    }
    let f = session.frame(&step(&arrival)).unwrap();
    eprintln!(
        "arrival: layers drawn {:?}, guidance {:?}",
        f.layers_drawn, f.guidance.state
    );
    session.recycle(f);
    g.bench_function("frame_1280x720_arrival", |b| {
        b.iter(|| {
            let f = session.frame(&step(&arrival)).unwrap();
            session.recycle(f);
        })
    });
    session.config.background = Background::Transparent;
    session.config.display = DisplayProfile::MoverioBt300;
    // The CPU side alone: overlay draw data for one frame.
    let guidance = first.guidance.clone();
    let fonts = wayglass::render::text::Fonts::shipped();
    let k = DisplayProfile::MoverioBt300.intrinsics();
    g.bench_function("scene_building_cpu", |b| {
        let mut state = FrameState::default();
        b.iter(|| {
            let req = FrameRequest::new(Camera::new(&pose3, k, Eye::Mono, 0.063), guidance.clone());
            build_frame(&session.scene, &map, &r, &req, &mut state, &fonts)
        })
    });
    g.finish();
    let mut last = None;
    let mut times: Vec<f64> = (0..300)
        .map(|_| {
            let p = next();
            let t = std::time::Instant::now();
            let f = session.frame(&p).unwrap();
            let ms = t.elapsed().as_secs_f64() * 1e3;
            last = f.timings.first().cloned();
            session.recycle(f);
            ms
        })
        .collect();
    eprintln!("stages of the last frame: {last:?}");
    times.sort_by(|a, b| a.total_cmp(b));
    eprintln!(
        "frame over 300: p50 {:.2} ms, p99 {:.2} ms",
        times[150], times[296]
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
