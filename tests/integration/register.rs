//! Registering the glasses' camera frame against a panorama
//! (`register`): in the Helsinki sample's synthetic street view, a
//! frame ray-cast from a known pose, reported with a known heading error,
//! is turned back by that error; and what cannot be matched is refused.

use std::sync::OnceLock;

use glam::DVec2;
use wayglass::camera::{Camera, DisplayProfile, Eye, Intrinsics};
use wayglass::pose::Pose;
use wayglass::register::{
    register_heading, register_pose, PanoramaReference, RegisterError, RegisterOptions,
    RegistrarError,
};
use wayglass::render::AdapterPreference;
use wayglass::session::{PanoramaCountError, Session, SessionConfig};
use wayglass::sim::synth::{SynthOptions, SynthScene};

use crate::common::{along, world};

struct Fixture {
    scene: SynthScene,
    reference: PanoramaReference,
}

/// A panorama 60 m along the demo route, facing along it, as the
/// reference.
fn fixture() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let w = world();
        let scene = SynthScene::from_map(&w.map);
        let at: DVec2 = w.route.point_at(60.0);
        let synth = scene.render(
            &w.map.frame,
            at,
            w.route.bearing_at(60.0),
            &SynthOptions {
                size: (1024, 512),
                ..SynthOptions::default()
            },
        );
        let reference = PanoramaReference::new(&synth.panorama, &w.map.frame).unwrap();
        Fixture { scene, reference }
    })
}

/// The options for this file's panoramas, which are exact (ray-cast in
/// the scene the frames are ray-cast in): survey-grade, not Street View's.
fn exact_panoramas() -> RegisterOptions {
    RegisterOptions::default().with_survey_grade_panoramas()
}

/// The Moverio's field of view at 320 pixels across, as `eval` uses it.
fn moverio_320() -> Intrinsics {
    DisplayProfile::MoverioBt300
        .intrinsics()
        .scaled_to_width(320)
}

/// The true pose 3 m past the panorama, turned `turn_deg` off the route.
fn true_pose(turn_deg: f64) -> Pose {
    along(&world().route, 63.0, turn_deg, 2.0, 0.0)
}

fn frame_of(pose: &Pose, k: Intrinsics) -> image::RgbImage {
    frame_of_in(&fixture().scene, pose, k)
}

fn frame_of_in(scene: &SynthScene, pose: &Pose, k: Intrinsics) -> image::RgbImage {
    let camera = Camera::new(pose, k, Eye::Mono, 0.063);
    scene.render_view(&camera, 300.0).image
}

/// `pose` with its heading turned by `error_deg`, claiming a 2 degree sigma
/// (IMAGO's).
fn reported(pose: &Pose, error_deg: f64) -> Pose {
    let mut p = Pose::from_angles(
        pose.t,
        pose.pos_enu(),
        pose.pos_enu.z,
        pose.heading_deg() + error_deg,
        pose.pitch_deg(),
        0.0,
    );
    p.heading_accuracy_deg = Some(2.0);
    p
}

/// The frame is the world itself (the panorama's scene), so the only error
/// left is resampling: a panorama pixel is 0.35 degrees, a grid cell 0.1.
/// Looking along the route and 8 degrees to either side.
#[test]
fn a_known_heading_error_is_measured_to_a_tenth_of_a_degree() {
    let k = moverio_320();
    let f = fixture();
    for turn in [-8.0, 0.0, 8.0] {
        let truth = true_pose(turn);
        let frame = frame_of(&truth, k);
        for error in [-5.0, -1.5, 0.0, 0.7, 3.0] {
            let r = register_heading(
                &frame,
                &k,
                &reported(&truth, error),
                &f.reference,
                &exact_panoramas(),
            )
            .unwrap_or_else(|e| panic!("turn {turn}, error {error}: {e}"));
            assert!(
                (r.heading_offset_deg + error).abs() <= 0.1,
                "turn {turn}, error {error}: offset {:.3}",
                r.heading_offset_deg
            );
            assert!(
                r.score > 0.8,
                "turn {turn}, error {error}: score {}",
                r.score
            );
            // Three sigmas of 2 degrees.
            assert!((r.search_deg - 6.0).abs() < 1e-9);
        }
    }
}

/// The correlation is blind to gain and offset, so a darker, flatter
/// exposure of the same view gives the same answer (up to 8-bit rounding).
#[test]
fn exposure_does_not_move_the_match() {
    let k = moverio_320();
    let f = fixture();
    let truth = true_pose(0.0);
    let frame = frame_of(&truth, k);
    let mut dim = frame.clone();
    for p in dim.pixels_mut() {
        for c in p.0.iter_mut() {
            *c = (*c as f32 * 0.7 + 30.0).round() as u8;
        }
    }
    let pose = reported(&truth, 1.2);
    let o = exact_panoramas();
    let a = register_heading(&frame, &k, &pose, &f.reference, &o).unwrap();
    let b = register_heading(&dim, &k, &pose, &f.reference, &o).unwrap();
    assert!(
        (a.heading_offset_deg - b.heading_offset_deg).abs() < 0.02,
        "{} vs {}",
        a.heading_offset_deg,
        b.heading_offset_deg
    );
}

/// The search spans three claimed sigmas: an error beyond it is not found
/// there (the best match within the span is wrong or refused, never the
/// error), and a match at the span's end is searched again three times
/// wider, which finds it.
#[test]
fn the_search_spans_three_claimed_sigmas_and_widens_at_its_end() {
    let k = moverio_320();
    let f = fixture();
    let truth = true_pose(0.0);
    let frame = frame_of(&truth, k);
    let mut pose = reported(&truth, 1.5);
    pose.heading_accuracy_deg = Some(0.4);
    let once = RegisterOptions {
        edge_retry_factor: 1.0,
        ..exact_panoramas()
    };
    let r = register_heading(&frame, &k, &pose, &f.reference, &once);
    // 3 x 0.4 = 1.2 < 1.5: the true offset lies outside, and the best
    // match within is the end of the span, which says so.
    assert!(
        matches!(r, Err(RegisterError::AtSearchEdge(s)) if (s - 1.2).abs() < 1e-9),
        "{r:?}"
    );
    // Searched again over 3.6 degrees, as if the pose claimed 1.2: found,
    // and weighed against that larger prior.
    let r = register_heading(&frame, &k, &pose, &f.reference, &exact_panoramas()).unwrap();
    assert!((r.heading_offset_deg + 1.5).abs() <= 0.1, "{r:?}");
    assert!((r.search_deg - 3.6).abs() < 1e-9, "{r:?}");
    assert!((r.prior_sigma_deg - 1.2).abs() < 1e-9, "{r:?}");
    pose.heading_accuracy_deg = Some(0.6);
    let r = register_heading(&frame, &k, &pose, &f.reference, &once).unwrap();
    assert!((r.heading_offset_deg + 1.5).abs() <= 0.1, "{r:?}");
}

#[test]
fn what_cannot_be_matched_is_refused() {
    let k = moverio_320();
    let f = fixture();
    let truth = true_pose(0.0);
    let o = exact_panoramas();
    // A featureless frame (a lens cap, fog) correlates with nothing.
    let grey = image::RgbImage::from_pixel(k.width, k.height, image::Rgb([128, 128, 128]));
    let r = register_heading(&grey, &k, &truth, &f.reference, &o);
    assert!(matches!(r, Err(RegisterError::WeakMatch(..))), "{r:?}");
    // A frame of another size than its intrinsics.
    let small = image::RgbImage::new(100, 50);
    let r = register_heading(&small, &k, &truth, &f.reference, &o);
    assert!(matches!(r, Err(RegisterError::FrameSize { .. })), "{r:?}");
    // A pose that is not finite.
    let mut bad = truth;
    bad.pos_enu.x = f64::NAN;
    let frame = frame_of(&truth, k);
    let r = register_heading(&frame, &k, &bad, &f.reference, &o);
    assert!(matches!(r, Err(RegisterError::BadInput("pose"))), "{r:?}");
    // Intrinsics that are not.
    let mut kk = k;
    kk.fx = 0.0;
    let r = register_heading(&frame, &kk, &truth, &f.reference, &o);
    assert!(
        matches!(r, Err(RegisterError::BadInput("intrinsics"))),
        "{r:?}"
    );
    // Options out of range.
    for bad in [
        RegisterOptions { cell_deg: 0.0, ..o },
        RegisterOptions {
            max_search_deg: 0.5,
            ..o
        },
        RegisterOptions {
            min_overlap: 1.5,
            ..o
        },
        RegisterOptions {
            edge_retry_factor: 0.5,
            ..o
        },
    ] {
        let r = register_heading(&frame, &k, &truth, &f.reference, &bad);
        assert!(
            matches!(r, Err(RegisterError::BadOption(_))),
            "{bad:?}: {r:?}"
        );
    }
    // Looking at the sky: little of the panorama's sky differs, so the
    // frame is flat and nothing matches.
    let up = along(&world().route, 63.0, 0.0, 80.0, 0.0);
    let r = register_heading(&frame_of(&up, k), &k, &up, &f.reference, &o);
    assert!(r.is_err(), "{r:?}");
}

/// The eval's camera frame: its people, exposure and noise are drawn from
/// the seed, so one seed gives one frame and another seed another.
#[test]
fn the_simulated_camera_is_seeded() {
    let k = moverio_320();
    let truth = true_pose(0.0);
    let a = wayglass::sim::camera_frame::simulate_camera_frame(&fixture().scene, &truth, k, 5);
    let b = wayglass::sim::camera_frame::simulate_camera_frame(&fixture().scene, &truth, k, 5);
    let c = wayglass::sim::camera_frame::simulate_camera_frame(&fixture().scene, &truth, k, 6);
    assert_eq!(a, b);
    assert_ne!(a, c);
    // And it still registers: noise and people do not move the match.
    let r = register_heading(
        &a,
        &k,
        &reported(&truth, -2.5),
        &fixture().reference,
        &exact_panoramas(),
    )
    .unwrap();
    assert!((r.heading_offset_deg - 2.5).abs() <= 0.15, "{r:?}");
}

/// With the position searched, a pose 0.5 m to the side of the truth and
/// 1.5 degrees off is moved towards the truth, and its heading with it:
/// the parallax that a heading alone absorbs badly is the position's.
///
/// Whether a place shows enough near structure to see half a metre of
/// parallax depends on what is near it (a kerb, a corner, the edge of a
/// junction's paving), so this is asked of the route as a whole and not
/// of one place: every 10 m from 30 m to 200 m, each with its panorama
/// 3 m behind. (At 63 m alone, the search once passed only because an
/// oversized junction polygon's painted edge lay just ahead of the
/// camera; with the junctions at their real size there is nothing near
/// there, and the search moves the pose 0.1 m the wrong way.)
#[test]
fn the_position_search_moves_the_pose_towards_the_truth() {
    let k = moverio_320();
    let w = world();
    let scene = &fixture().scene;
    let (mut before, mut after, mut alone, mut with) = (vec![], vec![], vec![], vec![]);
    let mut claimed = vec![];
    let mut refused = 0;
    for d in (30..=200).step_by(10).map(f64::from) {
        let at: DVec2 = w.route.point_at(d - 3.0);
        let synth = scene.render(
            &w.map.frame,
            at,
            w.route.bearing_at(d - 3.0),
            &SynthOptions {
                size: (1024, 512),
                ..SynthOptions::default()
            },
        );
        let reference = PanoramaReference::new(&synth.panorama, &w.map.frame).unwrap();
        let truth = along(&w.route, d, 0.0, 2.0, 0.0);
        let frame = frame_of_in(scene, &truth, k);
        let h = truth.heading_deg().to_radians();
        let right = DVec2::new(h.cos(), -h.sin());
        let mut pose = Pose::from_angles(
            0.0,
            truth.pos_enu() + right * 0.5,
            truth.pos_enu.z,
            truth.heading_deg() + 1.5,
            truth.pitch_deg(),
            0.0,
        );
        pose.accuracy_m = Some(0.5);
        pose.heading_accuracy_deg = Some(2.0);
        let err = |p: &Pose| {
            wayglass::frame::bearing_diff_deg(truth.heading_deg(), p.heading_deg()).abs()
        };
        let o = RegisterOptions {
            position_search_m: 0.4,
            ..exact_panoramas()
        };
        let (Ok(heading_only), Ok(r)) = (
            register_heading(&frame, &k, &pose, &reference, &exact_panoramas()),
            register_heading(&frame, &k, &pose, &reference, &o),
        ) else {
            refused += 1;
            continue;
        };
        let moved = r.apply(&pose);
        before.push((pose.pos_enu() - truth.pos_enu()).length());
        after.push((moved.pos_enu() - truth.pos_enu()).length());
        alone.push(err(&heading_only.apply(&pose)));
        with.push(err(&moved));
        claimed.push(moved.accuracy_m.unwrap());
    }
    let n = after.len();
    assert!(refused <= 2, "{refused} of 18 places refused");
    let median = |v: &[f64]| {
        let mut v = v.to_vec();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let closer = (0..n).filter(|i| after[*i] < before[*i]).count();
    let m_after = median(&after);
    println!(
        "{n} places: median {:.2} -> {m_after:.2} m, {closer} closer; heading {:.3} alone, {:.3} with",
        median(&before),
        median(&alone),
        median(&with)
    );
    assert!(
        m_after < 0.7 * median(&before) && 4 * closer >= 3 * n,
        "median {m_after:.2} m after; {closer} of {n} moved closer: {after:.2?}"
    );
    assert!(
        median(&with) < median(&alone) && median(&with) < 0.1,
        "median heading error {:.3} alone, {:.3} with the position: {alone:.3?} / {with:.3?}",
        median(&alone),
        median(&with)
    );
    // It claims what the weighing gives.
    assert!(claimed.iter().all(|a| *a < 0.5), "{claimed:?}");
}

/// The glasses' display pipeline gives the camera's frame with each pose
/// (`Session::frame_with_camera`): the frame is drawn with the heading the
/// camera measured, and a session that cannot register says why and draws
/// as it would without the camera.
#[test]
fn a_session_draws_with_the_heading_its_camera_measured() {
    let w = world();
    let k = moverio_320();
    let config = SessionConfig {
        adapter: AdapterPreference::Cpu,
        ..SessionConfig::default()
    };
    let mut session = Session::new(&w.map, &w.route, &w.panos, config).unwrap();
    let truth = true_pose(0.0);
    let image = frame_of(&truth, k);
    let mut rep = reported(&truth, 1.5);
    rep.accuracy_m = Some(0.5);
    let heading_error =
        |p: &Pose| (p.heading_deg() - truth.heading_deg() + 540.0).rem_euclid(360.0) - 180.0;

    // Not enabled: drawn as reported (a first pose passes the filter as it
    // is), and the frame says why.
    let plain = session.frame_with_camera(&rep, &image, &k).unwrap();
    assert_eq!(plain.registration, Some(Err(RegistrarError::NotEnabled)));
    assert!((heading_error(&plain.pose) - 1.5).abs() < 1e-6);
    assert_eq!(session.frame(&rep).unwrap().registration, None);

    // The panoramas must be the session's.
    assert_eq!(
        session.enable_registration(w.panoramas[..1].to_vec(), exact_panoramas()),
        Err(PanoramaCountError {
            given: 1,
            prepared: w.panos.len()
        })
    );
    session
        .enable_registration(w.panoramas.clone(), exact_panoramas())
        .unwrap();
    session.reset();
    let registered = session.frame_with_camera(&rep, &image, &k).unwrap();
    let r = registered
        .registration
        .clone()
        .expect("a frame was given")
        .unwrap_or_else(|e| panic!("refused: {e}"));
    assert!(
        (r.heading_offset_deg + 1.5).abs() <= 0.1,
        "measured {:.3}",
        r.heading_offset_deg
    );
    // The pose claims IMAGO's 2 degrees and 0.5 m, so the match claims
    // 0.375 degrees (0.75 a metre of parallax): the heading drawn keeps
    // 0.14 / 4.14 = 3% of the error, and the match's own error, within 0.1.
    assert!(
        heading_error(&registered.pose).abs() < 0.15,
        "drawn {:.3} degrees off",
        heading_error(&registered.pose)
    );
    assert!(registered.pose.heading_accuracy_deg.unwrap() < 0.5);
    assert!(registered.pano.is_some());

    // A frame of the wrong size is refused, and the frame drawn anyway.
    let small = image::RgbImage::new(16, 9);
    let refused = session.frame_with_camera(&rep, &small, &k).unwrap();
    assert!(matches!(
        refused.registration,
        Some(Err(RegistrarError::Register(
            RegisterError::FrameSize { .. }
        )))
    ));
    assert_eq!(refused.images.len(), 1);
}

/// The glasses' own camera as `eval --world realistic` has it: 480 x 270,
/// 62 degrees across.
fn glasses_480() -> Intrinsics {
    Intrinsics::from_horizontal_fov(480, 270, 62.0)
}

/// `pose` moved by `error_m` (east, north) and turned by `error_deg`,
/// claiming IMAGO's sigmas (0.5 m, 2 degrees).
fn reported_6dof(pose: &Pose, error_deg: f64, error_m: DVec2) -> Pose {
    let mut p = reported(pose, error_deg);
    p.pos_enu.x += error_m.x;
    p.pos_enu.y += error_m.y;
    p.accuracy_m = Some(0.5);
    p
}

/// The full pose, measured: from a pose off the truth by IMAGO-sized
/// errors, the registration's poses lie within 0.3 m and 0.3 degrees of
/// the truth at the median (the target), each within 0.75 m and
/// 0.75 degrees (the frame ray-cast from the true pose in the scene the
/// panorama was ray-cast in, so the truth is the scene's own geometry).
#[test]
fn a_known_pose_error_is_measured_in_six_degrees_of_freedom() {
    let k = glasses_480();
    let f = fixture();
    let (mut heading_errs, mut pos_errs) = (Vec::new(), Vec::new());
    for turn in [-10.0, 0.0, 10.0] {
        let truth = true_pose(turn);
        let frame = frame_of(&truth, k);
        for (error_deg, error_m) in [
            (1.5, DVec2::new(0.4, 0.0)),
            (-2.0, DVec2::new(0.0, -0.4)),
            (0.5, DVec2::new(-0.3, 0.3)),
        ] {
            let from = reported_6dof(&truth, error_deg, error_m);
            let r = register_pose(&frame, &k, &from, &f.reference, &exact_panoramas())
                .unwrap_or_else(|e| panic!("turn {turn}, error {error_deg}, {error_m}: {e}"));
            let full = r.full.expect("a full pose");
            let heading_err = r.heading_offset_deg + error_deg;
            let pos_err = (DVec2::from(r.position_offset_enu) + error_m).length();
            assert!(
                heading_err.abs() <= 0.75 && pos_err <= 0.75,
                "turn {turn}, error {error_deg}, {error_m}: off by {heading_err:.3} deg, {pos_err:.3} m ({full:?})"
            );
            assert!(full.height_offset_m.abs() <= 0.3, "{full:?}");
            assert!(full.inliers >= 12 && full.inliers <= full.matches);
            // The covariance is symmetric and positive.
            let c = full.covariance;
            assert!(c[0][0] > 0.0 && c[1][1] > 0.0 && c[2][2] > 0.0);
            assert!((c[1][2] - c[2][1]).abs() < 1e-12 && (c[0][1] - c[1][0]).abs() < 1e-12);
            heading_errs.push(heading_err.abs());
            pos_errs.push(pos_err);
        }
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let (h, p) = (median(&mut heading_errs), median(&mut pos_errs));
    assert!(h <= 0.3 && p <= 0.3, "medians {h:.3} deg, {p:.3} m");
}

/// Bad camera frames are refused with a reason, never a panic: black,
/// saturated, one pixel, 8192 pixels wide, another size than the
/// intrinsics say, another aspect, and frames of noise.
#[test]
fn bad_camera_frames_are_refused_with_a_reason() {
    let f = fixture();
    let truth = true_pose(0.0);
    let from = reported_6dof(&truth, 1.0, DVec2::new(0.2, 0.0));
    let o = exact_panoramas();
    let k = glasses_480();
    let refuse = |frame: &image::RgbImage, k: &Intrinsics| {
        let r = register_pose(frame, k, &from, &f.reference, &o);
        assert!(r.is_err(), "{}x{}: {r:?}", frame.width(), frame.height());
        r.unwrap_err()
    };
    let black = image::RgbImage::new(480, 270);
    assert!(matches!(
        refuse(&black, &k),
        RegisterError::TooFewFeatures { found: 0, .. }
    ));
    let white = image::RgbImage::from_pixel(480, 270, image::Rgb([255, 255, 255]));
    assert!(matches!(
        refuse(&white, &k),
        RegisterError::TooFewFeatures { found: 0, .. }
    ));
    let one = image::RgbImage::new(1, 1);
    let k1 = Intrinsics::from_horizontal_fov(1, 1, 62.0);
    let e = refuse(&one, &k1);
    assert!(
        matches!(
            e,
            RegisterError::BadInput("intrinsics") | RegisterError::FrameTooSmall { .. }
        ),
        "{e:?}"
    );
    // 8192 pixels wide (8192 x 4608): downsampled to a view of at most
    // 640 across, black so refused for its lack of features.
    let wide = image::RgbImage::new(8192, 4608);
    let kw = Intrinsics::from_horizontal_fov(8192, 4608, 62.0);
    assert!(matches!(
        refuse(&wide, &kw),
        RegisterError::TooFewFeatures { .. }
    ));
    // Another size than the intrinsics'.
    let small = image::RgbImage::new(320, 180);
    assert!(matches!(
        refuse(&small, &k),
        RegisterError::FrameSize { .. }
    ));
    // Another aspect: a strip 8192 x 8, and a tall frame 40 x 900.
    let strip = image::RgbImage::new(8192, 8);
    let e = refuse(&strip, &Intrinsics::from_horizontal_fov(8192, 8, 62.0));
    assert!(matches!(e, RegisterError::FrameAspect { .. }), "{e:?}");
    let tall = image::RgbImage::new(40, 900);
    let e = refuse(&tall, &Intrinsics::from_horizontal_fov(40, 900, 62.0));
    assert!(matches!(e, RegisterError::FrameAspect { .. }), "{e:?}");
    // Noise matches nothing of the panorama.
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let noise = image::RgbImage::from_fn(480, 270, |_, _| {
        image::Rgb([rng.random(), rng.random(), rng.random()])
    });
    let _ = refuse(&noise, &k);
}
