//! The overlays in their cases on the demo route, and their stability
//! under localiser noise.

use glam::DVec2;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use wayglass::camera::{DisplayProfile, Eye};
use wayglass::guidance::{GuidanceState, Guide};
use wayglass::overlay::{build_frame, FrameRequest, FrameState, OverlayScene, Style};
use wayglass::pose::smooth::{PoseSmoother, SmoothingOptions};
use wayglass::pose::Pose;
use wayglass::render::text::Fonts;

use crate::common::{along, world};

struct Built {
    state: GuidanceState,
    layers: Vec<&'static str>,
    anchors: wayglass::overlay::Anchors,
    weak: bool,
    /// Whether its closed solids are drawn one-sided.
    one_sided: bool,
}

fn scene() -> &'static OverlayScene {
    static S: std::sync::OnceLock<OverlayScene> = std::sync::OnceLock::new();
    S.get_or_init(|| {
        let w = world();
        OverlayScene::new(
            &w.map,
            &w.route,
            Style::default(),
            w.panos
                .iter()
                .map(|p| (p.centre_enu, p.segmentation.clone(), p.samples_per_turn))
                .collect(),
        )
    })
}

/// The frame's overlays for a sequence of poses (the last one's).
fn frame(poses: &[Pose], display: DisplayProfile) -> Built {
    let w = world();
    let style = Style::default();
    let scene = scene();
    let fonts = Fonts::shipped();
    let mut guide = Guide::new(&w.map, &w.route, style.guidance);
    let mut state = FrameState::default();
    let mut last = None;
    for p in poses {
        let g = guide.update(p.pos_enu(), p.heading_deg());
        let req = FrameRequest::for_eye(p, display.intrinsics(), Eye::Mono, 0.063, g.clone());
        let b = build_frame(scene, &w.map, &w.route, &req, &mut state, &fonts);
        last = Some(Built {
            state: g.state,
            layers: b.layers_drawn.names(),
            anchors: b.anchors,
            weak: b.weak_position,
            one_sided: b.draw.one_sided,
        });
    }
    last.unwrap()
}

/// The bearing from the route at `s` to turn `k`'s gap (the route's point
/// 8 m past the turn, or 10 m ahead once nearer: the guidance's defaults),
/// relative to the route's bearing there.
fn to_mouth(s: f64, k: usize) -> f64 {
    let w = world();
    let t = &w.route.turns[k];
    let gap = w.route.point_at((t.distance_m + 8.0).max(s + 10.0));
    let b = wayglass::frame::bearing_deg(gap - w.route.point_at(s));
    wayglass::frame::bearing_diff_deg(w.route.bearing_at(s), b)
}

/// Walks the route up to `s`, then looks as asked.
fn walk_to(s: f64, turn_deg: f64, pitch: f64) -> Vec<Pose> {
    let r = &world().route;
    let mut v: Vec<Pose> = (0..(s as usize))
        .step_by(2)
        .map(|d| along(r, d as f64, 0.0, -4.0, d as f64))
        .collect();
    v.push(along(r, s, turn_deg, pitch, s + 1.0));
    v
}

#[test]
fn cases_on_the_demo_route() {
    let r = &world().route;
    let (t1, t2) = (r.turns[0].distance_m, r.turns[1].distance_m);
    assert_eq!(r.turns[0].class, wayglass::route::TurnClass::Right);
    assert_eq!(r.turns[1].class, wayglass::route::TurnClass::Left);
    let m = DisplayProfile::MoverioBt300;
    // Approaching the right turn, looking at its mouth (45 m off, nearly
    // level): the arrow, no alarm.
    let b = frame(&walk_to(t1 - 20.0, to_mouth(t1 - 20.0, 0), -1.0), m);
    assert_eq!(b.state, GuidanceState::ApproachingTurn);
    assert!(
        b.layers.contains(&"arrow") && !b.layers.contains(&"alarm"),
        "{:?}",
        b.layers
    );
    // Looking along the route instead: the mouth is off to the right of a
    // 20-degree display: the alarm arrow, on the right.
    let b = frame(&walk_to(t1 - 20.0, 0.0, -4.0), m);
    assert!(b.layers.contains(&"alarm"), "{:?}", b.layers);
    let [x, _] = b.anchors.alarm_px.unwrap();
    assert!(
        x > 0.5 * 1280.0 + 1280.0 / 6.0,
        "right of the centre third: {x}"
    );
    // The left turn: alarm on the left.
    let b = frame(&walk_to(t2 - 15.0, 0.0, -4.0), m);
    assert!(b.layers.contains(&"alarm"), "{:?}", b.layers);
    assert!(b.anchors.alarm_px.unwrap()[0] < 0.5 * 1280.0 - 1280.0 / 6.0);
    // Facing back: the mouth is behind; the alarm still shows.
    let b = frame(&walk_to(t2 - 15.0, 180.0, -4.0), m);
    assert!(b.layers.contains(&"alarm"));
    // Between the turns, on a straight stretch: no arrow (the documented
    // choice: no chevron), the HUD only.
    let b = frame(&walk_to(0.5 * (t1 + t2) - 5.0, 0.0, -4.0), m);
    assert_eq!(b.state, GuidanceState::OnRoute);
    assert!(
        !b.layers.contains(&"arrow") && !b.layers.contains(&"alarm"),
        "{:?}",
        b.layers
    );
    assert!(b.layers.contains(&"hud"));
    // At the second turn, looking at the mouth: at_turn, the arrow, no
    // alarm. 5 m before the turn the walker stands at the edge of the
    // junction's paved area (the carriageways' crossing, 8 by 9 m), all of
    // it nearer than the 8.6 m where the display's 13-degree view, tilted
    // 4 degrees down from 1.6 m up, meets the ground: no contour.
    let b = frame(&walk_to(t2 - 5.0, to_mouth(t2 - 5.0, 1), -4.0), m);
    assert_eq!(b.state, GuidanceState::AtTurn);
    assert!(
        b.layers.contains(&"arrow")
            && !b.layers.contains(&"contour")
            && !b.layers.contains(&"alarm"),
        "{:?}",
        b.layers
    );
    // Looking down at it from 9 m before (20 degrees down: the ground
    // from 3.2 to 6.7 m ahead): its contour, and the alarm's chevron for
    // the gap above the view.
    let b = frame(&walk_to(t2 - 9.0, to_mouth(t2 - 9.0, 1), -20.0), m);
    assert_eq!(b.state, GuidanceState::AtTurn);
    assert!(
        b.layers.contains(&"contour") && b.layers.contains(&"alarm"),
        "{:?}",
        b.layers
    );
    // In the junction itself: the arrow, no alarm (the outline is at the
    // feet, under the view).
    let b = frame(&walk_to(t2, to_mouth(t2, 1), -4.0), m);
    assert_eq!(b.state, GuidanceState::AtTurn);
    assert!(
        b.layers.contains(&"arrow") && !b.layers.contains(&"alarm"),
        "{:?}",
        b.layers
    );
    // Looking down at the feet there: the mouth is above the view: an
    // upward chevron at the top centre, not a side arrow.
    let b = frame(&walk_to(t2, to_mouth(t2, 1), -30.0), m);
    assert!(b.layers.contains(&"alarm"));
    let [x, y] = b.anchors.alarm_px.unwrap();
    assert!((x - 640.0).abs() < 1.0 && y < 200.0, "{x} {y}");
    // Near the end, facing Ateneum: the highlight.
    let b = frame(
        &walk_to(r.length_m() - 10.0, 0.0, 5.0),
        DisplayProfile::Phone,
    );
    assert!(b.layers.contains(&"highlight"), "{:?}", b.layers);
    // A weak position: no world-anchored overlays, the marker instead.
    let mut weak = walk_to(t1 - 20.0, to_mouth(t1 - 20.0, 0), -6.0);
    weak.last_mut().unwrap().accuracy_m = Some(25.0);
    let b = frame(&weak, m);
    assert!(b.weak && !b.layers.contains(&"arrow") && b.layers.contains(&"hud"));
    // Hysteresis: 15 m is still weak after 25 m, fine after 5 m.
    let mut p = weak.clone();
    p.push(Pose {
        t: 1000.0,
        accuracy_m: Some(15.0),
        ..*weak.last().unwrap()
    });
    assert!(frame(&p, m).weak);
    let mut p = walk_to(t1 - 20.0, to_mouth(t1 - 20.0, 0), -6.0);
    p.last_mut().unwrap().accuracy_m = Some(15.0);
    assert!(!frame(&p, m).weak, "15 m from a good start is not weak");
}

fn rms(v: &[[f64; 2]]) -> f64 {
    let n = v.len() as f64;
    let mx = v.iter().map(|p| p[0]).sum::<f64>() / n;
    let my = v.iter().map(|p| p[1]).sum::<f64>() / n;
    (v.iter()
        .map(|p| (p[0] - mx).powi(2) + (p[1] - my).powi(2))
        .sum::<f64>()
        / n)
        .sqrt()
}

/// Standing still with IMAGO-level noise (0.5 m, 2 degrees) at 10 Hz: the
/// arrow's tip and the highlight's centre jitter on screen; smoothing
/// calms them. Walking, smoothing lags behind by little.
#[test]
fn jitter_and_lag_with_and_without_smoothing() {
    let w = world();
    let r = &w.route;
    let d = DisplayProfile::Phone;
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let pos_noise = Normal::new(0.0, 0.5).unwrap();
    let head_noise = Normal::new(0.0, 2.0).unwrap();
    let measure = |still_at: f64, turn: f64, pitch: f64, smoothing: bool, rng: &mut ChaCha8Rng| {
        let truth = along(r, still_at, turn, pitch, 0.0);
        let mut smoother = PoseSmoother::new(SmoothingOptions {
            enabled: smoothing,
            ..Default::default()
        });
        let mut poses = walk_to(still_at, turn, pitch);
        let t0 = poses.last().unwrap().t;
        for i in 0..200 {
            let p = truth.pos_enu() + DVec2::new(pos_noise.sample(rng), pos_noise.sample(rng));
            let noisy = Pose::from_angles(
                t0 + 1.0 + i as f64 * 0.1,
                p,
                1.6,
                truth.heading_deg() + head_noise.sample(rng),
                pitch,
                0.0,
            );
            poses.push(smoother.smooth(&noisy));
        }
        // Anchors over the last 150 frames.
        let mut tips = Vec::new();
        let mut centres = Vec::new();
        for k in (poses.len() - 150)..poses.len() {
            let b = frame(&poses[..=k], d);
            if let Some(t) = b.anchors.arrow_tip_px {
                tips.push(t);
            }
            if let Some(c) = b.anchors.highlight_centre_px {
                centres.push(c);
            }
        }
        (tips, centres)
    };
    let t1 = r.turns[0].distance_m;
    let aim = to_mouth(t1 - 15.0, 0);
    let (tips_raw, _) = measure(t1 - 15.0, aim, -8.0, false, &mut rng);
    let (tips_smooth, _) = measure(t1 - 15.0, aim, -8.0, true, &mut rng);
    let (_, c_raw) = measure(r.length_m() - 20.0, 0.0, 5.0, false, &mut rng);
    let (_, c_smooth) = measure(r.length_m() - 20.0, 0.0, 5.0, true, &mut rng);
    assert!(
        tips_raw.len() > 100
            && tips_smooth.len() > 100
            && c_raw.len() > 100
            && c_smooth.len() > 100
    );
    let (a, b, c, e) = (
        rms(&tips_raw),
        rms(&tips_smooth),
        rms(&c_raw),
        rms(&c_smooth),
    );
    eprintln!("jitter, phone 1920 x 1080, IMAGO noise: arrow tip {a:.1} px raw, {b:.1} px smoothed; highlight centre {c:.1} px raw, {e:.1} px smoothed");
    // The heading filter is tuned for head turns (little lag at 60 deg/s),
    // which costs some of the calm at rest: a third off at least.
    assert!(
        b < 0.7 * a && e < 0.7 * c,
        "smoothing cuts the jitter by a third at least"
    );
    // Lag: walking at 1.4 m/s at 10 Hz with the same noise.
    let mut smoother = PoseSmoother::new(SmoothingOptions::default());
    let mut lag = Vec::new();
    for i in 0..600 {
        let s = 1.4 * i as f64 * 0.1;
        if s > r.length_m() {
            break;
        }
        let truth = along(r, s, 0.0, 0.0, i as f64 * 0.1);
        let p =
            truth.pos_enu() + DVec2::new(pos_noise.sample(&mut rng), pos_noise.sample(&mut rng));
        let o = smoother.smooth(&Pose::from_angles(
            truth.t,
            p,
            1.6,
            truth.heading_deg(),
            0.0,
            0.0,
        ));
        if i > 30 {
            let ahead = wayglass::frame::dir_from_bearing(truth.heading_deg());
            lag.push((truth.pos_enu() - o.pos_enu()).dot(ahead));
        }
    }
    let mean_lag = lag.iter().sum::<f64>() / lag.len() as f64;
    eprintln!("lag walking at 1.4 m/s: {mean_lag:.2} m behind on average");
    assert!(mean_lag < 1.0, "{mean_lag}");
}

/// What a frame records of its layers agrees with its pixels: the alarm's
/// box holds every pixel of the alarm's colour and its centre is on its
/// side; the arrow's box holds every arrow pixel, and pixels of it lie
/// near its recorded tip; the HUD's box holds the text's pixels at the
/// bottom; the highlight's counted pixels are the frame's highlight-
/// coloured ones, up to its outline. Through `Session` (the CPU adapter),
/// on the demo route at the Moverio's 1280 x 720.
/// On each of Mesa's CPU backends (`tests/common/backends.rs`).
#[test]
fn layer_records_agree_with_the_pixels() {
    for (backend, mut renderer) in crate::common::backends::renderers() {
        eprintln!("on {}", backend.name);
        layer_records_agree_on(&mut renderer);
    }
}

fn layer_records_agree_on(renderer: &mut wayglass::render::Renderer) {
    use wayglass::overlay::AlarmSide;
    use wayglass::session::{PixelCounts, Session, SessionConfig};
    let w = world();
    let r = &w.route;
    let mut counts = PixelCounts {
        keep_highlight: true,
        ..PixelCounts::all()
    };
    let config = SessionConfig::default();
    let mut session = Session::on_renderer(&w.map, r, &w.panos, config, renderer);
    let style = Style::default();
    let near = |p: &image::Rgba<u8>, c: [f32; 4]| {
        p[3] > 0 && (0..3).all(|i| (p[i] as f32 - 255.0 * c[i]).abs() <= 12.0)
    };
    let inside = |x: u32, y: u32, b: [f64; 4], slack: f64| {
        let (x, y) = (x as f64 + 0.5, y as f64 + 0.5);
        x >= b[0] - slack && x <= b[2] + slack && y >= b[1] - slack && y <= b[3] + slack
    };
    let (t1, t2) = (r.turns[0].distance_m, r.turns[1].distance_m);
    let mut checked = (0, 0, 0, 0);
    // (distance along, head turn): the right turn's gap ahead; looking
    // along the route before it (alarm right); looking back before the
    // left turn (the turn-around cue); the left turn's gap ahead; Ateneum
    // ahead near the end.
    for (s, turn) in [
        (t1 - 12.0, to_mouth(t1 - 12.0, 0)),
        (t1 - 20.0, 0.0),
        (t2 - 15.0, 180.0),
        (t2 - 12.0, to_mouth(t2 - 12.0, 1)),
        (r.length_m() - 25.0, 0.0),
    ] {
        session.reset();
        let mut f = None;
        for p in walk_to(s, turn, -4.0) {
            f = Some(session.frame_observed(&p, None, &mut counts).unwrap());
        }
        let f = f.unwrap();
        let img = &f.images[0].1;
        let rec = &f.records[0];
        if let Some(a) = &rec.alarm {
            let b = a.bbox_px.map(f64::from);
            let mut n = 0;
            for (x, y, p) in img.enumerate_pixels() {
                if near(p, style.alarm.colour) {
                    assert!(inside(x, y, b, 1.0), "alarm pixel {x},{y} outside {b:?}");
                    n += 1;
                }
            }
            assert!(n > 500, "{n} alarm pixels");
            let cx = a.centre_px[0];
            match a.side {
                AlarmSide::Right => assert!(cx > 0.8 * 1280.0, "{a:?}"),
                AlarmSide::Left => assert!(cx < 0.2 * 1280.0, "{a:?}"),
                AlarmSide::Behind => assert!((cx - 640.0).abs() < 1.0 && a.centre_px[1] > 360.0),
                _ => {}
            }
            checked.0 += 1;
        }
        if let Some(a) = &rec.arrow {
            let b = a.bbox_px.unwrap();
            let mut n = 0;
            let mut near_tip = 0;
            for (x, y, p) in img.enumerate_pixels() {
                // The fill (0, 0.9, 1) over its white rim: cyan, a little
                // paler (red up to 0.15).
                if p[3] > 100 && p[0] < 60 && p[1] > 200 && p[2] > 240 {
                    assert!(inside(x, y, b, 2.0), "arrow pixel {x},{y} outside {b:?}");
                    n += 1;
                    if let Some([tx, ty]) = a.tip_px {
                        if (x as f64 - tx).hypot(y as f64 - ty) < 25.0 {
                            near_tip += 1;
                        }
                    }
                }
            }
            assert!(n > 50, "{n} arrow pixels");
            if a.tip_px.is_some() {
                assert!(near_tip > 0, "no arrow pixel near its tip {a:?}");
            }
            checked.1 += 1;
        }
        if let Some(h) = &rec.hud {
            let b = h.bbox_px.map(f64::from);
            let arrow_box = rec.arrow.as_ref().and_then(|a| a.bbox_px);
            let mut n = 0;
            for (x, y, p) in img.enumerate_pixels() {
                // The text is white; in its rows nothing else is but the
                // arrow's rim and the alarm's label.
                let in_rows = (y as f64) > b[1] - 2.0 && (y as f64) < b[3] + 2.0;
                if in_rows && p[3] > 200 && p[0] > 240 && p[1] > 240 && p[2] > 240 {
                    if inside(x, y, b, 3.0) {
                        n += 1;
                    } else {
                        let label_box = rec.alarm.as_ref().map(|a| a.label.bbox_px.map(f64::from));
                        assert!(
                            arrow_box.is_some_and(|a| inside(x, y, a, 2.0))
                                || label_box.is_some_and(|a| inside(x, y, a, 3.0)),
                            "text pixel {x},{y} outside {b:?} ({})",
                            h.text
                        );
                    }
                }
            }
            assert!(n > 200, "{n} text pixels in {b:?}");
            assert_eq!(Some(&h.text), f.instruction.as_ref());
            checked.2 += 1;
        }
        if let Some(h) = &rec.highlight {
            // The text's plates (the label sits on the building) hide the
            // fill under them: both counts leave them out.
            let plates: Vec<[f64; 4]> = [rec.label.as_ref(), rec.hud.as_ref()]
                .into_iter()
                .flatten()
                .filter_map(|t| t.plate_px.map(|b| b.map(f64::from)))
                .collect();
            let open = |x: u32, y: u32| !plates.iter().any(|b| inside(x, y, *b, 1.0));
            let alone = counts.first_highlight_image().unwrap();
            assert_eq!(
                h.pixels,
                Some(alone.pixels().filter(|p| p[3] > 0).count() as u64)
            );
            let counted = alone
                .enumerate_pixels()
                .filter(|(x, y, p)| p[3] > 0 && open(*x, *y))
                .count() as f64;
            let fill = img
                .enumerate_pixels()
                .filter(|(x, y, p)| {
                    let a = p[3] as f32 / 255.0;
                    open(*x, *y)
                        && (a - h.fill_alpha).abs() < 0.03
                        && near(p, style.highlight.colour)
                })
                .count() as f64;
            // The outline (2.5 px) covers the fill along its edges.
            assert!(
                fill <= counted + 1.0 && fill >= 0.7 * counted,
                "{fill} of {counted}"
            );
            checked.3 += 1;
        }
    }
    assert!(
        checked.0 >= 2 && checked.1 >= 1 && checked.2 == 5 && checked.3 >= 1,
        "{checked:?}"
    );
}

/// Issue 23's minimal cases for the layout's clamps (`min > max` once
/// panicked): tiny custom displays, an alarm the frame's height, a HUD half
/// of it, in stereo too. Every frame of a walk along the route, with
/// look-arounds, builds.
#[test]
fn tiny_displays_and_huge_sizes_lay_out_without_a_panic() {
    let w = world();
    let fonts = Fonts::shipped();
    // The sizes, set on the struct: the style file now refuses
    // them, but a program that links the library may still build them, and
    // the layout must hold.
    let big_alarm = || {
        let mut s = Style::default();
        s.alarm.size_fraction = 1.0;
        s
    };
    let big_hud = || {
        let mut s = Style::default();
        s.hud.size_fraction = 0.5;
        s
    };
    let cases: [(&str, Style); 5] = [
        ("custom:16,9,15,15,8,4.5", Style::default()),
        ("custom:20,11,15,15,10,5.5", Style::default()),
        ("custom:1,1,1,1,0,0", Style::default()),
        ("moverio-bt300", big_alarm()),
        ("custom:64,36,60,60,32,18", big_hud()),
    ];
    for (display, style) in cases {
        let display: DisplayProfile = display.parse().unwrap();
        let mut scene = OverlayScene::new(&w.map, &w.route, Style::default(), Vec::new());
        scene.set_style(style.clone());
        let mut guide = Guide::new(&w.map, &w.route, style.guidance);
        let mut states = [FrameState::default(); 2];
        let len = w.route.length_m();
        for k in 0..(len / 4.0) as usize {
            let s = 4.0 * k as f64;
            for turn in [-120.0, 0.0, 120.0] {
                let p = along(&w.route, s, turn, -4.0, s);
                let g = guide.update(p.pos_enu(), p.heading_deg());
                for (i, eye) in [Eye::Left, Eye::Right].into_iter().enumerate() {
                    let req =
                        FrameRequest::for_eye(&p, display.intrinsics(), eye, 0.063, g.clone());
                    build_frame(&scene, &w.map, &w.route, &req, &mut states[i], &fonts);
                }
            }
        }
    }
}

/// Where the camera may stand inside a building the frame draws its closed
/// solids two-sided: under the station's canopy (OSM way 28908668,
/// `building=roof`, extruded from the ground) and inside the Citycenter
/// shopping centre; on the street in front of the station, one-sided.
#[test]
fn frames_inside_a_building_draw_two_sided() {
    use wayglass::frame::LatLon;
    let w = world();
    let s = scene();
    let at = |lat, lon| w.map.frame.to_enu(LatLon::new(lat, lon));
    let one_sided = |p: DVec2| {
        let pose = Pose::from_angles(0.0, p, 1.6, 180.0, -4.0, 0.0);
        frame(&[pose], DisplayProfile::MoverioBt300).one_sided
    };
    let canopy = at(60.1711672, 24.9423320);
    let mall = at(60.1697181, 24.9420217);
    let street = w.map.index.nearest_edge(at(60.17060, 24.94300)).unwrap().1;
    assert!(s.inside_a_building(&w.map, canopy) && s.inside_a_building(&w.map, mall));
    assert!(!s.inside_a_building(&w.map, street));
    assert!(!one_sided(canopy) && !one_sided(mall) && one_sided(street));
}

/// A frame stands on one ground: its panorama's plane, else (a scene of
/// the map alone with the panoramas' planes) the plane of the panorama
/// nearest the pose, whose datum the eye is in, never each point's
/// nearest; the renderer lifts the buildings onto the same plane.
#[test]
fn a_frame_stands_on_one_ground() {
    use wayglass::segment::GroundPlane;
    let w = world();
    let fonts = Fonts::shipped();
    let style = Style::default();
    let plane = |p: &GroundPlane| [p.a as f32, p.b as f32, p.c as f32];
    let built = |scene: &OverlayScene, at: DVec2| {
        let pose = Pose::from_angles(0.0, at, 1.6, 90.0, 0.0, 0.0);
        let g = Guide::new(&w.map, &w.route, style.guidance).update(pose.pos_enu(), 90.0);
        let req = FrameRequest::for_eye(
            &pose,
            DisplayProfile::MoverioBt300.intrinsics(),
            Eye::Mono,
            0.063,
            g,
        );
        build_frame(
            scene,
            &w.map,
            &w.route,
            &req,
            &mut FrameState::default(),
            &fonts,
        )
        .draw
    };
    // With its panoramas: the plane of the one the frame uses.
    let s = scene();
    let first = &s.panos[0];
    let at = DVec2::new(first.centre_enu.x, first.centre_enu.y) + DVec2::new(1.0, 0.5);
    let d = built(s, at);
    let own = first.segmentation.ground;
    assert_eq!(d.ground_plane, plane(&own));
    assert!((d.camera.centre_enu.z - (1.6 + own.z_at(at.x, at.y))).abs() < 1e-9);
    // The map alone, two panoramas' planes rising 3% northward, each at
    // 0 under its own panorama (their datums 3 m apart, 100 m apart).
    let (a, b) = (DVec2::new(0.0, 0.0), DVec2::new(0.0, 100.0));
    let rising_from = |c: DVec2| GroundPlane {
        a: 0.0,
        b: 0.03,
        c: -0.03 * c.y,
        tolerance_m: 0.2,
        sigma_m: 0.02,
    };
    let mut alone = OverlayScene::new(&w.map, &w.route, style.clone(), Vec::new());
    assert_eq!(built(&alone, a + DVec2::X).ground_plane, [0.0; 3]);
    alone.set_ground_planes(vec![(a, rising_from(a)), (b, rising_from(b))]);
    for (near, far) in [(a, b), (b, a)] {
        let at = near + DVec2::new(2.0, 4.0);
        let d = built(&alone, at);
        assert_eq!(d.ground_plane, plane(&rising_from(near)), "not {far}'s");
        // 4 m north of its panorama: the eye 0.12 m higher.
        assert!(
            (d.camera.centre_enu.z - 1.72).abs() < 1e-9,
            "{}",
            d.camera.centre_enu.z
        );
    }
}
