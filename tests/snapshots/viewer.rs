//! The viewer driven through its UI (egui_kittest): choose a destination
//! and the route appears; scrub and the pose moves; change a style colour
//! and the preview changes; panoramas arrive in the background. Window
//! snapshots follow the renderer's rules (tests/common/snapshot.rs).
#![cfg(feature = "viewer")]

use std::sync::Arc;

use crate::common::snapshot;
use egui_kittest::kittest::Queryable;
use egui_kittest::Harness;
use glam::DVec2;
use wayglass::frame::LatLon;
use wayglass::overlay::Layer;
use wayglass::render::AdapterPreference;
use wayglass::viewer::{ViewerApp, ViewerOptions};

const SIZE: [f32; 2] = [1280.0, 760.0];

fn app(destination: Option<&str>, synthesize: bool) -> ViewerApp {
    // As the overlay snapshots: the references are llvmpipe GL's.
    if std::env::var_os("WGPU_BACKEND").is_none() {
        std::env::set_var("WGPU_BACKEND", "gl");
    }
    let map = Arc::new(crate::common::helsinki());
    let mut app = ViewerApp::new(
        map,
        ViewerOptions {
            // Relative, as shown in the toolbar: the snapshots do not depend
            // on where the repository was cloned.
            osm_path: std::path::PathBuf::from("osm_samples/helsinki-center.osm.pbf"),
            start: Some(LatLon::new(60.17100, 24.94210)),
            destination: destination.map(str::to_owned),
            synthesize,
            adapter: AdapterPreference::Cpu,
            export_dir: std::env::temp_dir().join("wayglass-viewer-test"),
            ..ViewerOptions::default()
        },
    );
    app.show_timings = false;
    app
}

fn harness(app: ViewerApp) -> Harness<'static, ViewerApp> {
    Harness::builder()
        .with_size(SIZE)
        .wgpu()
        .build_ui_state(|ui, app: &mut ViewerApp| app.ui(ui), app)
}

fn preview_image(h: &Harness<'_, ViewerApp>) -> image::RgbaImage {
    h.state()
        .preview
        .last
        .as_ref()
        .expect("a preview frame")
        .image
        .clone()
}

#[test]
fn typing_a_destination_and_picking_it_shows_the_route_and_its_turns() {
    let mut h = harness(app(None, false));
    h.run_steps(2);
    assert!(h.state().model.route.is_none());
    assert!(h.query_by_label_contains("Choose a destination").is_some());
    h.get_by_label("Destination").focus();
    h.step();
    h.get_by_label("Destination").type_text("atene");
    h.run_steps(2);
    // The completion lists Ateneum; picking it routes at once.
    h.get_by_label("Ateneum").click();
    h.run_steps(3);
    let r = h.state().model.route.clone().expect("a route");
    // The demo route (see tests/route_guidance.rs): 204 m, right then left.
    assert!((r.length_m() - 204.0).abs() < 5.0, "{}", r.length_m());
    assert!(h.query_by_label_contains("1. Turn right at 34 m").is_some());
    // At the route's corner (137 m), not where it passes the junction's centre.
    assert!(h.query_by_label_contains("2. Turn left at 137 m").is_some());
    assert!(h.state().preview.last.is_some(), "the preview rendered");
    // The map zoomed to the new route: centred on its box, which fits.
    let (lo, hi) = r.points_enu.iter().fold(
        (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY)),
        |(lo, hi), p| (lo.min(*p), hi.max(*p)),
    );
    let v = &h.state().map_view;
    assert!((v.centre_enu - 0.5 * (lo + hi)).length() < 1e-6);
    assert!(
        v.m_per_px * 400.0 > (hi - lo).max_element(),
        "{}",
        v.m_per_px
    );
    let img = h.render().unwrap();
    snapshot::check("viewer_route", &img);
}

#[test]
fn scrubbing_moves_the_pose_and_the_preview() {
    let mut h = harness(app(Some("Ateneum"), false));
    h.run_steps(2);
    let p0 = h.state().model.true_pose().pos_enu();
    let before = preview_image(&h);
    h.get_by_label("+10 m").click();
    h.run_steps(2);
    h.get_by_label("+10 m").click();
    h.run_steps(2);
    assert!((h.state().model.timeline_m - 20.0).abs() < 1e-9);
    let p1 = h.state().model.true_pose().pos_enu();
    // 20 m along a route whose first leg is straight for 34 m.
    assert!(
        ((p1 - p0).length() - 20.0).abs() < 1.0,
        "{}",
        (p1 - p0).length()
    );
    let shown = h.state().preview.last.as_ref().unwrap().pose.pos_enu();
    assert!(
        (shown - p1).length() < 1e-6,
        "the preview is of the new pose"
    );
    assert_ne!(before, preview_image(&h));
    // The slider scrubs too.
    h.get_by_role_and_label(egui::accesskit::Role::Slider, "along the route m")
        .set_value_accesskit(150.0);
    h.run_steps(2);
    assert!((h.state().model.timeline_m - 150.0).abs() < 0.5);
    // Playing walks on, in real time: by the wall-clock time between
    // frames at 1.4 m/s, however quickly the frames come.
    let at = h.state().model.timeline_m;
    h.get_by_label("Play").click();
    h.step();
    let t0 = std::time::Instant::now();
    for _ in 0..5 {
        std::thread::sleep(std::time::Duration::from_millis(60));
        h.step();
    }
    let walked = h.state().model.timeline_m - at;
    let wall = t0.elapsed().as_secs_f64();
    // The first frame after Play starts the clock: four sleeps of 60 ms
    // at least are walked, and never more than the wall clock allows.
    assert!(
        walked >= 1.4 * 0.24 && walked <= 1.4 * wall + 1e-6,
        "{walked} m in {wall} s"
    );
    assert!(h.state().play_fps > 0.0);
    h.get_by_label("Pause").click();
    h.step();
    assert!(!h.state().model.playing);
}

#[test]
fn dragging_in_the_preview_turns_the_head_until_the_alarm_goes() {
    let mut h = harness(app(Some("Ateneum"), false));
    // 15 m before the first (right) turn, looking along the route: its gap
    // (the route 8 m past the turn), down Rautatientori, is out of view.
    h.state_mut().model.scrub_to(19.0);
    h.run_steps(2);
    let f = h.state().preview.last.as_ref().unwrap();
    let mouth_deg = f.guidance.next_turn.as_ref().unwrap().gap_relative_deg;
    let fov = h.state().model.display.intrinsics().horizontal_fov_deg();
    assert!(
        mouth_deg > fov / 2.0,
        "mouth {mouth_deg} deg right, fov {fov}"
    );
    assert!(
        f.layers_drawn.contains(Layer::Alarm),
        "{:?}",
        f.layers_drawn
    );
    // Drag right (mouse-look) by the gap's angle: the head turns to it.
    let rect = h.get_by_label("Preview").rect();
    let from = rect.center();
    let to = from + egui::vec2((mouth_deg / fov) as f32 * rect.width(), 0.0);
    h.drag_at(from);
    h.run_steps(1);
    h.hover_at(to);
    h.run_steps(1);
    h.drop_at(to);
    h.run_steps(2);
    let yaw = h.state().model.head_yaw_deg;
    assert!(
        (yaw - mouth_deg).abs() < 1.0,
        "yaw {yaw}, mouth {mouth_deg}"
    );
    let f = h.state().preview.last.as_ref().unwrap();
    let now = f.guidance.next_turn.as_ref().unwrap().gap_relative_deg;
    assert!(now.abs() < 1.0, "the gap is ahead now: {now}");
    assert!(
        !f.layers_drawn.contains(Layer::Alarm),
        "{:?}",
        f.layers_drawn
    );
    assert!(
        f.layers_drawn.contains(Layer::Arrow),
        "{:?}",
        f.layers_drawn
    );
    // "Look ahead" undoes it.
    h.get_by_label("Look ahead").click();
    h.run_steps(2);
    assert_eq!(h.state().model.head_yaw_deg, 0.0);
}

#[test]
fn changing_a_style_colour_changes_the_preview() {
    let mut a = app(Some("Ateneum"), false);
    // Past the second turn, Ateneum ahead on the right.
    a.model.scrub_to(150.0);
    a.model.head_yaw_deg = 35.0;
    // See-through: the highlight's own colour, not blended with a view.
    a.model.background = wayglass::viewer::model::PreviewBackground::SeeThrough;
    let mut h = harness(a);
    h.run_steps(2);
    let before = preview_image(&h);
    assert!(h
        .state()
        .preview
        .last
        .as_ref()
        .unwrap()
        .layers_drawn
        .contains(Layer::Highlight));
    let edit = h.get_by_label("highlight colour");
    edit.focus();
    h.step();
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::A);
    h.step();
    h.get_by_label("highlight colour").type_text("#00ff0073");
    h.run_steps(3);
    let c = h.state().style.highlight.colour;
    assert_eq!(c, [0.0, 1.0, 0.0, 115.0 / 255.0]);
    let after = preview_image(&h);
    // Highlight pixels went from magenta to green.
    let greenish = |img: &image::RgbaImage| {
        img.pixels()
            .filter(|p| p[3] > 0 && p[1] > 150 && p[0] < 80 && p[2] < 80)
            .count()
    };
    assert!(greenish(&before) < 50, "{}", greenish(&before));
    assert!(greenish(&after) > 2000, "{}", greenish(&after));
    let img = h.render().unwrap();
    snapshot::check("viewer_style", &img);
}

#[test]
fn right_clicking_a_building_makes_it_the_destination_and_exports_work() {
    let mut h = harness(app(None, false));
    h.run_steps(2);
    // Centre the map on Ateneum and right-click the map's centre.
    let b = h.state().model.map.building_by_name("Ateneum").unwrap();
    let inside = {
        use geo::InteriorPoint;
        let p = h.state().model.map.buildings[b]
            .footprint
            .interior_point()
            .unwrap();
        DVec2::new(p.x(), p.y())
    };
    // (The view would recentre on the pose when the new route moves it.)
    h.state_mut().map_view.follow_pose = false;
    h.state_mut().map_view.centre_enu = inside;
    h.step();
    h.get_by_label("Map").click_secondary();
    h.run_steps(2);
    assert_eq!(h.state().model.destination, Some(b));
    assert!(h.state().model.route.is_some());
    // The new route zoomed the map to it; back to the building.
    h.state_mut().map_view.centre_enu = inside;
    h.step();
    // A primary click moves the start there and routes again.
    let rev = h.state().model.route_revision;
    h.get_by_label("Map").click();
    h.run_steps(2);
    let d = (h.state().model.start_enu - inside).length();
    assert!(
        d < 1.0,
        "start {:?} is {d} m from the click",
        h.state().model.start_enu
    );
    assert!(h.state().model.route_revision > rev);
    // Exports: the frame at the display's full size (not the preview's),
    // named by destination, distance and heading; a stereo pair; a walk.
    let pngs = h.state_mut().export_png().unwrap();
    assert_eq!(pngs.len(), 1);
    let img = image::open(&pngs[0]).unwrap();
    let k = h.state().model.display.intrinsics();
    assert_eq!((img.width(), img.height()), (k.width, k.height));
    assert!(img.width() > h.state().preview.last.as_ref().unwrap().image.width());
    let name = pngs[0].file_name().unwrap().to_string_lossy().into_owned();
    let stem = name.trim_end_matches(".png");
    let parts: Vec<&str> = stem.split('_').collect();
    assert_eq!(parts.len(), 3, "{name}");
    assert!(
        parts[1].ends_with('m') && parts[2].ends_with("deg"),
        "{name}"
    );
    h.state_mut().export_stereo = true;
    let pair = h.state_mut().export_png().unwrap();
    assert_eq!(pair.len(), 2);
    assert!(
        pair[0].to_string_lossy().ends_with("deg_left.png"),
        "{pair:?}"
    );
    assert!(
        pair[1].to_string_lossy().ends_with("deg_right.png"),
        "{pair:?}"
    );
    h.state_mut().export_stereo = false;
    // The walk, on a small display to keep the test quick.
    h.state_mut().model.display = "custom:160,90,180,180,80,45".parse().unwrap();
    let (dir, n) = h.state_mut().export_walk().unwrap();
    let rows = std::fs::read_to_string(dir.join("frames.jsonl")).unwrap();
    assert_eq!(rows.lines().count(), n);
    // The walk a person makes (no detours, as `render --walk`): the start
    // was clicked inside Ateneum, so the route is a few metres at most,
    // a frame every 0.7 m at 2 Hz.
    assert!((1..=20).contains(&n), "{n}");
    let first = image::open(dir.join("frame_000000.png")).unwrap();
    assert_eq!((first.width(), first.height()), (160, 90));
    let gj = h.state().export_geojson().unwrap();
    let text = std::fs::read_to_string(gj).unwrap();
    assert!(text.contains("\"LineString\"") && text.contains("Ateneum"));
}

#[test]
fn style_files_round_trip_and_bad_ones_are_reported() {
    let mut a = app(None, false);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("style.toml");
    a.style.arrow.colour = [0.1, 0.2, 0.3, 0.4];
    a.save_style(&path).unwrap();
    let saved = a.style.clone();
    a.style = Default::default();
    a.load_style(&path).unwrap();
    assert_eq!(a.style, saved);
    // The CLI reads the same file.
    let text = std::fs::read_to_string(&path).unwrap();
    assert_eq!(wayglass::overlay::Style::parse(&text).unwrap(), saved);
    std::fs::write(&path, "[arrow]\ncolour = [2, 0, 0, 1]\n").unwrap();
    let e = a.load_style(&path).unwrap_err();
    assert!(e.contains("arrow.colour"), "{e}");
    assert_eq!(a.style, saved, "a bad file leaves the style as it was");
    assert!(a.load_style(&dir.path().join("missing.toml")).is_err());
}

#[test]
fn panoramas_arrive_in_the_background() {
    let mut h = harness(app(Some("Ateneum"), true));
    h.run_steps(2);
    // The UI is up while the job runs: the progress bar counts 18 stations.
    assert!(h.query_by_label_contains("of 18").is_some());
    h.state_mut().wait_for_panos();
    h.run_steps(2);
    assert_eq!(h.state().panos().len(), 18);
    assert!(h.query_by_label_contains("synthetic: 18 of 18").is_some());
    let f = h.state().preview.last.as_ref().unwrap();
    assert!(f.pano.is_some(), "the preview uses a panorama's cloud");
}

#[test]
fn with_the_glasses_tracking_playback_fuses_the_noisy_fixes() {
    let mut h = harness(app(Some("Ateneum"), false));
    h.run_steps(2);
    h.get_by_label("IMAGO").click();
    h.get_by_label("Play").click();
    h.run_steps(30);
    // From the fixes alone: smoothed, and as unsure as IMAGO says.
    let alone = h.state().preview.last.as_ref().unwrap().pose;
    assert_eq!(alone.odometry, None);
    assert_eq!(alone.heading_accuracy_deg, Some(2.0));
    // With the glasses' tracking, playback fuses: after 30 fixes of 2
    // degrees the heading is known to about 2 / sqrt(30) = 0.37 degrees.
    h.get_by_label("glasses tracking").click();
    h.run_steps(30);
    assert!(h.state().model.playing && h.state().model.noise.tracking);
    let fused = h.state().preview.last.as_ref().unwrap().pose;
    assert!(fused.odometry.is_some());
    let acc = fused.heading_accuracy_deg.unwrap();
    assert!(acc < 0.7, "{acc}");
    let truth = h.state().model.true_pose();
    let off = wayglass::frame::bearing_diff_deg(truth.heading_deg(), fused.heading_deg());
    assert!(
        off.abs() < 4.0 * acc.max(0.1) + 0.5,
        "{off} deg off, sigma {acc}"
    );
}
