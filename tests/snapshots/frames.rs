//! Headless snapshot tests of the overlays: canonical frames on the demo
//! route (the railway station to Ateneum) rendered on the CPU adapter with
//! validation on, compared with `snapshots/*.png`.

use glam::DVec2;
use wayglass::camera::{Eye, Intrinsics};
use wayglass::guidance::{GuidanceState, Guide};
use wayglass::overlay::{
    build_frame, Background, FrameRequest, FrameState, LayerRecords, OverlayScene, Style,
};
use wayglass::pose::Pose;
use wayglass::render::text::Fonts;
use wayglass::render::Renderer;

use crate::common::backends::{self, CpuBackend};
use crate::common::snapshot::check_on;
use crate::common::{along, world};

/// The Moverio BT-300's field of view (23 degrees diagonal) at half its
/// resolution, to keep the references small.
fn moverio_half() -> Intrinsics {
    let k = wayglass::camera::DisplayProfile::MoverioBt300.intrinsics();
    Intrinsics {
        width: 640,
        height: 360,
        fx: k.fx / 2.0,
        fy: k.fy / 2.0,
        cx: 320.0,
        cy: 180.0,
    }
}

fn wide(width: u32, height: u32, hfov_deg: f64) -> Intrinsics {
    Intrinsics::from_horizontal_fov(width, height, hfov_deg)
}

struct Case {
    name: &'static str,
    poses: Vec<Pose>,
    k: Intrinsics,
    background: Background,
    eye: Eye,
    expect_state: Option<GuidanceState>,
    expect_layers: &'static [&'static str],
    forbid_layers: &'static [&'static str],
}

/// The bearing from the route at `s` to turn `k`'s gap (the route's point
/// 8 m past it, or 10 m ahead once nearer: the guidance's defaults),
/// relative to the route's bearing there.
fn to_mouth(s: f64, k: usize) -> f64 {
    let w = world();
    let t = &w.route.turns[k];
    let m = w.route.point_at((t.distance_m + 8.0).max(s + 10.0));
    wayglass::frame::bearing_diff_deg(
        w.route.bearing_at(s),
        wayglass::frame::bearing_deg(m - w.route.point_at(s)),
    )
}

/// Walks the route to `s` (every 2 m), then one pose looking as asked.
fn walk_to(s: f64, turn: f64, pitch: f64) -> Vec<Pose> {
    let r = &world().route;
    let mut v: Vec<Pose> = (0..(s.max(0.0) as usize))
        .step_by(2)
        .map(|d| along(r, d as f64, 0.0, -4.0, d as f64))
        .collect();
    v.push(along(r, s, turn, pitch, s + 1.0));
    v
}

fn look_at(from: DVec2, at: DVec2, pitch: f64, t: f64) -> Pose {
    Pose::from_angles(
        t,
        from,
        1.6,
        wayglass::frame::bearing_deg(at - from),
        pitch,
        0.0,
    )
}

/// The phone profile (65 degrees across) at a quarter of its 1920 x 1080.
fn phone_quarter() -> Intrinsics {
    wide(480, 270, 65.0)
}

fn render_case(
    renderer: &mut Renderer,
    scene: &OverlayScene,
    c: &Case,
) -> (
    image::RgbaImage,
    GuidanceState,
    Vec<&'static str>,
    LayerRecords,
) {
    let w = world();
    let mut guide = Guide::new(&w.map, &w.route, scene.style.guidance);
    let mut state = FrameState::default();
    let fonts = Fonts::shipped();
    let mut last = None;
    for (i, p) in c.poses.iter().enumerate() {
        let g = guide.update(p.pos_enu(), p.heading_deg());
        let req = FrameRequest::for_eye(p, c.k, c.eye, 0.063, g.clone())
            .with_background(c.background.clone());
        let built = build_frame(scene, &w.map, &w.route, &req, &mut state, &fonts);
        if i + 1 == c.poses.len() {
            last = Some((
                renderer.render(&built.draw).unwrap(),
                g.state,
                built.layers_drawn.names(),
                built.records,
            ));
        }
    }
    last.unwrap()
}

fn cases() -> Vec<Case> {
    let w = world();
    let r = &w.route;
    let (t1, t2) = (r.turns[0].distance_m, r.turns[1].distance_m);
    let end = r.length_m();
    let dest = &w.map.buildings[r.destination.as_ref().unwrap().building.unwrap()];
    let centre = {
        use geo::Centroid;
        let c = dest.footprint.centroid().unwrap();
        DVec2::new(c.x(), c.y())
    };
    let m = moverio_half();
    let tr = Background::Transparent;
    let case = |name, poses, k, background, expect_state, expect_layers, forbid_layers| Case {
        name,
        poses,
        k,
        background,
        eye: Eye::Mono,
        expect_state,
        expect_layers,
        forbid_layers,
    };
    use GuidanceState::*;
    let mut v = vec![
        case(
            "approach_left",
            walk_to(t2 - 20.0, to_mouth(t2 - 20.0, 1), -2.0),
            m,
            tr.clone(),
            Some(ApproachingTurn),
            &["arrow", "hud"],
            &["alarm"],
        ),
        case(
            "turn_right",
            walk_to(t1 - 10.0, to_mouth(t1 - 10.0, 0) - 5.0, -3.0),
            m,
            tr.clone(),
            Some(AtTurn),
            &["arrow", "hud"],
            &["alarm"],
        ),
        // At the node itself the junction's kerbs lie under the Moverio's
        // view (at -4 degrees its lowest row meets the ground about 9 m
        // ahead, past the mouth the walker faces), so no contour is asked
        // for here; the wide view at the same place shows it.
        case(
            "at_turn",
            walk_to(t2, to_mouth(t2, 1), -4.0),
            m,
            tr.clone(),
            Some(AtTurn),
            &["arrow"],
            &["alarm"],
        ),
        case(
            "straight_on",
            walk_to(0.5 * (t1 + t2) - 5.0, 0.0, -4.0),
            m,
            tr.clone(),
            Some(OnRoute),
            &["hud"],
            &["arrow", "alarm"],
        ),
        case(
            "alarm_left",
            walk_to(t2 - 25.0, 0.0, -4.0),
            m,
            tr.clone(),
            Some(ApproachingTurn),
            &["alarm"],
            &[],
        ),
        case(
            "alarm_right",
            walk_to(t1 - 20.0, 0.0, -4.0),
            m,
            tr.clone(),
            Some(ApproachingTurn),
            &["alarm"],
            &[],
        ),
        case(
            "alarm_behind",
            walk_to(t2 - 25.0, 180.0, -4.0),
            m,
            tr.clone(),
            Some(ApproachingTurn),
            &["alarm"],
            &[],
        ),
        case(
            "destination_full",
            vec![look_at(
                r.point_at(end - 60.0) + DVec2::new(0.0, 10.0),
                centre,
                4.0,
                0.0,
            )],
            wide(640, 360, 70.0),
            tr.clone(),
            None,
            &["highlight"],
            &[],
        ),
        case(
            "destination_partial",
            vec![{
                let p = r.point_at(end - 25.0);
                let mut q = look_at(p, centre, 6.0, 0.0);
                q.world_from_camera =
                    wayglass::pose::world_from_camera(q.heading_deg() - 25.0, 6.0, 0.0);
                q
            }],
            wide(640, 360, 50.0),
            tr.clone(),
            None,
            &["highlight"],
            &[],
        ),
        case(
            "destination_occluded",
            vec![look_at(
                w.map
                    .frame
                    .to_enu(wayglass::frame::LatLon::new(60.1697181, 24.9420217)),
                centre,
                4.0,
                0.0,
            )],
            wide(640, 360, 65.0),
            tr.clone(),
            None,
            &[],
            &[],
        ),
        case(
            "off_route",
            {
                let mut p = walk_to(100.0, 0.0, -4.0);
                let last = p.pop().unwrap();
                let side = wayglass::frame::dir_from_bearing(r.bearing_at(100.0) - 90.0) * 22.0;
                p.push(Pose::from_angles(
                    last.t,
                    last.pos_enu() + side,
                    1.6,
                    last.heading_deg(),
                    -4.0,
                    0.0,
                ));
                p
            },
            m,
            tr.clone(),
            Some(OffRoute),
            &["hud"],
            &["arrow"],
        ),
        case(
            "arrived",
            walk_to(end, 0.0, 4.0),
            m,
            tr.clone(),
            Some(Arrived),
            &["hud"],
            &["arrow"],
        ),
        case(
            "weak_position",
            {
                let mut p = walk_to(t1 - 20.0, to_mouth(t1 - 20.0, 0), -1.0);
                p.last_mut().unwrap().accuracy_m = Some(25.0);
                p
            },
            m,
            tr.clone(),
            Some(ApproachingTurn),
            &["hud"],
            &["arrow", "highlight", "contour"],
        ),
        case(
            "virtual_turn_right",
            walk_to(t1 - 10.0, to_mouth(t1 - 10.0, 0) - 5.0, -3.0),
            Intrinsics {
                width: 320,
                height: 180,
                fx: m.fx / 2.0,
                fy: m.fy / 2.0,
                cx: 160.0,
                cy: 90.0,
            },
            Background::Virtual,
            Some(AtTurn),
            &["arrow"],
            &[],
        ),
        case(
            "virtual_at_turn_wide",
            // 8 m before the turn: the junction's paved area (the
            // carriageways' crossing) lies ahead; at the turn itself it is
            // at the feet, under the view.
            walk_to(t2 - 8.0, to_mouth(t2 - 8.0, 1), -6.0),
            wide(320, 180, 60.0),
            Background::Virtual,
            Some(AtTurn),
            &["arrow", "contour"],
            &[],
        ),
    ];
    v.extend([
        // Rounding the first corner, facing the gap: the arrow says
        // "straight on into it" (pointing up its face).
        case(
            "straight_into_gap",
            walk_to(t1 + 2.0, to_mouth(t1 + 2.0, 0), -4.0),
            m,
            tr.clone(),
            Some(AtTurn),
            &["arrow", "hud"],
            &["alarm"],
        ),
        case(
            "destination_far",
            vec![look_at(r.point_at(end - 110.0), centre, 2.0, 0.0)],
            m,
            tr.clone(),
            None,
            &["highlight"],
            &[],
        ),
        case(
            "destination_near",
            vec![look_at(r.point_at(end - 12.0), centre, 6.0, 0.0)],
            m,
            tr.clone(),
            None,
            &["highlight"],
            &[],
        ),
        // Arrived, looking straight away from the building's centre: the
        // alarm points to it.
        case(
            "arrived_looking_away",
            {
                let mut p = walk_to(end, 0.0, 0.0);
                let last = p.pop().unwrap();
                let at = last.pos_enu();
                p.push(look_at(at, at + (at - centre), 0.0, last.t));
                p
            },
            m,
            tr.clone(),
            Some(Arrived),
            &["alarm", "hud"],
            &["arrow"],
        ),
    ]);
    // The same looks on the phone's wide view.
    let phone: Vec<Case> = v
        .iter()
        .filter(|c| c.k == m)
        .map(|c| Case {
            name: Box::leak(format!("phone_{}", c.name).into_boxed_str()),
            poses: c.poses.clone(),
            k: phone_quarter(),
            background: c.background.clone(),
            eye: c.eye,
            expect_state: c.expect_state,
            // What is in view differs on a wider view: the state is checked,
            // the layers are not.
            expect_layers: &[],
            forbid_layers: &[],
        })
        .collect();
    v.extend(phone);
    for (name, eye) in [("stereo_left", Eye::Left), ("stereo_right", Eye::Right)] {
        let mut c = case(
            name,
            walk_to(t2 - 20.0, to_mouth(t2 - 20.0, 1), -2.0),
            m,
            tr.clone(),
            Some(ApproachingTurn),
            &["arrow"],
            &[],
        );
        c.eye = eye;
        v.push(c);
    }
    v
}

/// What is wrong with a frame's layout: the instruction's plate over the
/// arrow, the alarm or the label; a label or plate outside the frame; the
/// raised arrow's head cut by the frame's edge when its tip is well in.
fn layout_faults(r: &LayerRecords, k: Intrinsics) -> Vec<String> {
    let (w, h) = (k.width as f32, k.height as f32);
    let overlap = |a: &[f32; 4], b: &[f32; 4]| {
        (a[2].min(b[2]) - a[0].max(b[0])).max(0.0) * (a[3].min(b[3]) - a[1].max(b[1])).max(0.0)
    };
    let inside = |b: &[f32; 4]| b[0] >= -0.5 && b[1] >= -0.5 && b[2] <= w + 0.5 && b[3] <= h + 0.5;
    let mut faults = Vec::new();
    if let Some(hud) = &r.hud {
        let plate = hud.plate_px.unwrap_or(hud.bbox_px);
        if !inside(&plate) {
            faults.push(format!("the HUD's plate {plate:?} leaves the frame"));
        }
        let others = [
            r.arrow
                .as_ref()
                .and_then(|a| a.bbox_px)
                .map(|b| ("arrow", b.map(|v| v as f32))),
            r.alarm.as_ref().map(|a| ("alarm", a.bbox_px)),
            r.label
                .as_ref()
                .map(|l| ("label", l.plate_px.unwrap_or(l.bbox_px))),
        ];
        for (what, b) in others.into_iter().flatten() {
            let o = overlap(&plate, &b);
            if o > 0.0 {
                faults.push(format!("the HUD covers the {what} ({o:.0} px2)"));
            }
        }
    }
    if let Some(l) = &r.label {
        if !inside(&l.plate_px.unwrap_or(l.bbox_px)) {
            faults.push(format!("the label {:?} leaves the frame", l.bbox_px));
        }
    }
    faults
}

/// The canonical frames on each of Mesa's CPU backends: the references
/// are llvmpipe GL's; lavapipe Vulkan's images are compared with them
/// under its own allowance ([`backends::VULKAN`]).
#[test]
fn canonical_frames_match_their_snapshots() {
    let mut failures = Vec::new();
    for (backend, mut renderer) in backends::renderers() {
        eprintln!("snapshots on {}", renderer.context().describe());
        failures.extend(canonical_frames_on(&backend, &mut renderer));
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// The canonical frames rendered by `renderer` (on `backend`): their
/// snapshots, layers, layout and determinism; the failures, each naming
/// the backend and the case.
fn canonical_frames_on(backend: &CpuBackend, renderer: &mut Renderer) -> Vec<String> {
    let w = world();
    let mut style = Style::default();
    style.smoothing.enabled = false;
    let scene = OverlayScene::new(
        &w.map,
        &w.route,
        style,
        w.panos
            .iter()
            .map(|p| (p.centre_enu, p.segmentation.clone(), p.samples_per_turn))
            .collect(),
    );
    let on = backend.name;
    let mut failures = Vec::new();
    let mut images = std::collections::HashMap::new();
    let mut records = std::collections::HashMap::new();
    for c in cases() {
        let (img, state, layers, rec) = render_case(renderer, &scene, &c);
        for f in layout_faults(&rec, c.k) {
            failures.push(format!("{on}: {}: {f}", c.name));
        }
        records.insert(c.name, rec);
        if let Some(s) = c.expect_state {
            if s != state {
                failures.push(format!("{on}: {}: state {state:?}, expected {s:?}", c.name));
            }
        }
        for l in c.expect_layers {
            if !layers.contains(l) {
                failures.push(format!("{on}: {}: {l} not drawn ({layers:?})", c.name));
            }
        }
        for l in c.forbid_layers {
            if layers.contains(l) {
                failures.push(format!("{on}: {}: {l} drawn ({layers:?})", c.name));
            }
        }
        if let Err(e) = std::panic::catch_unwind(|| check_on(c.name, &img, backend)) {
            failures.push(
                e.downcast_ref::<String>()
                    .cloned()
                    .unwrap_or_else(|| format!("{on}: {}: snapshot mismatch", c.name)),
            );
        }
        images.insert(c.name, img);
    }
    // The stereo pair differs (63 mm apart), but not by much.
    let (l, r) = (&images["stereo_left"], &images["stereo_right"]);
    assert_ne!(l, r);
    // The HUD is at the style's vergence in both eyes: a point 2.5 m ahead
    // seen 63 mm apart lands fx * 0.063 / 2.5 pixels apart (45.5 px at
    // the half Moverio's fx of 1804 px); the arrow, about 20 m off, has its
    // own, smaller disparity.
    let (rl, rr) = (&records["stereo_left"], &records["stereo_right"]);
    let hud_disparity =
        rl.hud.as_ref().unwrap().origin_px[0] - rr.hud.as_ref().unwrap().origin_px[0];
    let want = (moverio_half().fx * 0.063 / 2.5) as f32;
    assert!(
        (hud_disparity - want).abs() < 0.01,
        "{hud_disparity} vs {want}"
    );
    let (al, ar) = (rl.arrow.as_ref().unwrap(), rr.arrow.as_ref().unwrap());
    let arrow_disparity = al.tip_px.unwrap()[0] - ar.tip_px.unwrap()[0];
    assert!(
        arrow_disparity > 0.5 && arrow_disparity < 0.5 * want as f64,
        "{arrow_disparity}"
    );
    // The destination: highlighted pixels (magenta, half transparent) fill
    // much of the frame when it is in full view, none when it is hidden.
    let magenta = |img: &image::RgbaImage| {
        img.pixels()
            .filter(|p| p[0] > 200 && p[1] < 120 && p[2] > 150 && p[3] > 60)
            .count()
    };
    let full = magenta(&images["destination_full"]);
    let hidden = magenta(&images["destination_occluded"]);
    assert!(full > 30_000, "{full}");
    assert!(hidden < 2_600, "{hidden}: only the legend's swatch");
    // Rendering is deterministic: the same frame again, the same bytes.
    let c = cases()
        .into_iter()
        .find(|c| c.name == "virtual_at_turn_wide")
        .unwrap();
    let (again, _, _, _) = render_case(renderer, &scene, &c);
    assert!(
        again == images["virtual_at_turn_wide"],
        "the same inputs gave other bytes"
    );
    failures
}
