//! Overlay quality measured against ground truth, under localiser noise.
//!
//! Takes the map, a route and true poses; gives a [`Report`] of how right
//! the overlays are. The world is not the map: a "world" is made by
//! perturbing every building of the map ([`WorldError`]: shifted, turned,
//! taller or lower; buildings whose footprints overlap move together, as
//! one structure). Synthetic panoramas are taken in that world along the
//! route; the pipeline under test segments their clouds with the
//! unperturbed map, smooths the noisy poses the localiser would report
//! (with [`EvalOptions::register`], registers the glasses' camera frame,
//! simulated by [`simulate_camera_frame`], against the nearest panorama),
//! and draws the overlays from them. The truth is the world itself: each frame
//! is ray-cast from the true pose into the world's exact geometry (no
//! point cloud).
//!
//! Measured per frame: the destination highlight's overlap with the truth
//! (|highlight and truth| / |truth|, the thesis's measure) and its
//! precision, success when both reach 0.8, and IoU, for frames where the
//! destination covers at least 0.5% of the truth frame within the
//! highlight's distance; the same for a highlight from the OSM extrusion
//! alone. The guidance (the HUD's words, the alarm, the arrow's head, a
//! wrong turn) against the [`judge`], which knows only the true pose and
//! the route: nothing is measured against `build_frame` run on the true
//! pose, nor against the renderer's own projection.

use geo::{Centroid, Rotate, Translate};
use glam::{DVec2, DVec3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use rayon::prelude::*;
use serde::Serialize;

pub mod judge;

use crate::camera::{Camera, Eye, Intrinsics};
use crate::cloud::CloudOptions;
use crate::frame::{bearing_deg, bearing_diff_deg, rotate_cw_deg};
use crate::guidance::{GuidanceState, Guide};
use crate::map::buildings::overlap_groups;
use crate::map::{Building, Map};
use crate::overlay::{
    build_frame, Background, FrameRequest, FrameState, Layers, OverlayScene, Style,
};
use crate::panorama::synth::{SynthOptions, SynthScene, TruthLabel};
use crate::pose::register::{RegisterOptions, Registrar, RegistrarError, REGISTER_PANO_RADIUS_M};
use crate::pose::smooth::PoseSmoother;
use crate::pose::{Odometry, Pose};
use crate::render::{RenderError, Renderer};
use crate::route::Route;
use crate::segment::{SegmentOptions, Segmenter};
use crate::session::{prepare_panorama, synth_along_route, PreparedPano};

/// How far the world is from the map.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct WorldError {
    /// Largest shift, metres.
    pub shift_m: f64,
    /// Largest rotation, degrees.
    pub rotate_deg: f64,
    /// Largest relative height error.
    pub height_fraction: f64,
}

impl Default for WorldError {
    fn default() -> Self {
        Self {
            shift_m: 1.5,
            rotate_deg: 2.0,
            height_fraction: 0.2,
        }
    }
}

/// Localiser noise: Gaussian, per axis, metres and degrees.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Noise {
    /// Position sigma, metres.
    pub sigma_m: f64,
    /// Heading sigma, degrees.
    pub sigma_deg: f64,
}

/// `A,B` as two numbers, for the presets' custom values: an unknown
/// `kind` (with its `usage`) without a comma, a bad `what` where a part is
/// not a number.
fn number_pair(s: &str, kind: &str, usage: &str, what: &str) -> Result<(f64, f64), String> {
    let (a, b) = s
        .split_once(',')
        .ok_or_else(|| format!("unknown {kind} {s:?}: use {usage}"))?;
    let number = |x: &str| {
        x.trim()
            .parse::<f64>()
            .map_err(|_| format!("bad {what} {x:?}"))
    };
    Ok((number(a)?, number(b)?))
}

impl std::str::FromStr for Noise {
    type Err = String;

    /// `none`, `imago` (0.5 m, 2 deg), `thesis` (3 m, 5 deg), `gps` (10 m,
    /// 20 deg) or `SIGMA_M,SIGMA_DEG`.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (m, d) = match s {
            "none" => (0.0, 0.0),
            "imago" => (0.5, 2.0),
            "thesis" => (3.0, 5.0),
            "gps" => (10.0, 20.0),
            _ => number_pair(
                s,
                "noise",
                "none, imago, thesis, gps or SIGMA_M,SIGMA_DEG",
                "sigma",
            )?,
        };
        if !(m.is_finite()
            && d.is_finite()
            && (0.0..=100.0).contains(&m)
            && (0.0..=180.0).contains(&d))
        {
            return Err(format!("noise {m} m, {d} deg is out of range"));
        }
        Ok(Noise {
            sigma_m: m,
            sigma_deg: d,
        })
    }
}

/// The glasses' own motion tracking, simulated beside the localiser: its
/// drift, as random walks (the pipeline fuses it with the fixes,
/// [`crate::pose::fuse`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Motion {
    /// Yaw drift, degrees per square root of a second.
    pub heading_drift_deg_per_sqrt_s: f64,
    /// Position drift, metres per square root of a metre walked.
    pub position_drift_m_per_sqrt_m: f64,
}

impl Motion {
    /// Visual-inertial odometry of a phone or glasses (ARCore, ARKit):
    /// about 1% of the distance walked (0.1 m per square root of a metre:
    /// 1 m after 100 m) and 0.05 degrees per square root of a second (0.4
    /// degrees after a minute).
    pub const VIO: Motion = Motion {
        heading_drift_deg_per_sqrt_s: 0.05,
        position_drift_m_per_sqrt_m: 0.1,
    };
}

impl std::str::FromStr for Motion {
    type Err = String;

    /// `vio` or `DEG_PER_SQRT_S,M_PER_SQRT_M` (`none` is no tracking:
    /// parse it as `Option<Motion>` with [`parse_motion`]).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (d, m) = match s {
            "vio" => (
                Motion::VIO.heading_drift_deg_per_sqrt_s,
                Motion::VIO.position_drift_m_per_sqrt_m,
            ),
            _ => number_pair(
                s,
                "motion",
                "none, vio or DEG_PER_SQRT_S,M_PER_SQRT_M",
                "drift",
            )?,
        };
        if !(d.is_finite()
            && m.is_finite()
            && (0.0..=10.0).contains(&d)
            && (0.0..=10.0).contains(&m))
        {
            return Err(format!(
                "motion drift {d} deg/sqrt(s), {m} m/sqrt(m) is out of range 0..=10"
            ));
        }
        Ok(Motion {
            heading_drift_deg_per_sqrt_s: d,
            position_drift_m_per_sqrt_m: m,
        })
    }
}

/// `none` (no tracking) or a [`Motion`].
pub fn parse_motion(s: &str) -> Result<Option<Motion>, String> {
    if s == "none" {
        Ok(None)
    } else {
        s.parse().map(Some)
    }
}

/// The poses the localiser reports, one per true pose: the true pose plus
/// `options.noise` (seeded; independent from fix to fix, or correlated over
/// `options.noise_correlation_s`), each claiming the noise's sigma as its
/// accuracy, and with the simulated tracker's odometry when
/// `options.motion` asks for it. Without noise, the true poses claiming
/// zero error. With `options.fix_interval_s`, frames between fixes get the
/// last fix at the current pitch: claiming [`crate::pose::fuse::NO_FIX_SIGMA`]
/// when tracking carries them, else as it was (the display holds it).
pub fn reported_poses(true_poses: &[(Pose, bool)], options: &EvalOptions) -> Vec<Pose> {
    let mut rng = ChaCha8Rng::seed_from_u64(options.seed);
    let n = options.noise;
    let noisy_on = n.sigma_m > 0.0 || n.sigma_deg > 0.0;
    let odometry = match &options.motion {
        Some(m) => simulate_odometry(true_poses, m, options.seed),
        None => Vec::new(),
    };
    let mut last_error: Option<(f64, DVec2, f64)> = None;
    let mut last_fix: Option<Pose> = None;
    let mut out = Vec::with_capacity(true_poses.len());
    for (fi, (tp, _)) in true_poses.iter().enumerate() {
        let due = options.fix_interval_s <= 0.0
            || last_fix.is_none_or(|f| tp.t - f.t >= options.fix_interval_s - 1e-9);
        if let (false, Some(last)) = (due, last_fix) {
            // No fix this frame: the localiser's last one, at the wearer's
            // current pitch (the glasses' own attitude). With tracking it
            // says it brings nothing new; without, the display holds it.
            let mut p = Pose::from_angles(
                tp.t,
                last.pos_enu(),
                tp.pos_enu.z,
                last.heading_deg(),
                tp.pitch_deg(),
                0.0,
            );
            p.odometry = odometry.get(fi).copied();
            (p.accuracy_m, p.heading_accuracy_deg) = match p.odometry {
                Some(_) => (
                    Some(crate::pose::fuse::NO_FIX_SIGMA),
                    Some(crate::pose::fuse::NO_FIX_SIGMA),
                ),
                None => (last.accuracy_m, last.heading_accuracy_deg),
            };
            out.push(p);
            continue;
        }
        let mut reported = if noisy_on {
            let z = |rng: &mut ChaCha8Rng| -> f64 { rng.sample(StandardNormal) };
            let mut d = DVec2::new(z(&mut rng), z(&mut rng)) * n.sigma_m;
            let mut h = z(&mut rng) * n.sigma_deg;
            // Correlated noise: a first-order Gauss-Markov process of the
            // same sigma (the last error decays by rho, fresh noise fills
            // the variance back up).
            if let (Some((t0, d0, h0)), true) = (last_error, options.noise_correlation_s > 0.0) {
                let rho = (-(tp.t - t0).max(0.0) / options.noise_correlation_s).exp();
                let fresh = (1.0 - rho * rho).sqrt();
                d = d0 * rho + d * fresh;
                h = h0 * rho + h * fresh;
            }
            last_error = Some((tp.t, d, h));
            let mut p = Pose::from_angles(
                tp.t,
                tp.pos_enu() + d,
                tp.pos_enu.z,
                tp.heading_deg() + h,
                tp.pitch_deg(),
                0.0,
            );
            p.accuracy_m = Some(n.sigma_m);
            p.heading_accuracy_deg = Some(n.sigma_deg);
            p
        } else {
            // A perfect localiser, and it says so.
            let mut p = *tp;
            p.accuracy_m = Some(0.0);
            p.heading_accuracy_deg = Some(0.0);
            p
        };
        reported.odometry = odometry.get(fi).copied();
        last_fix = Some(reported);
        out.push(reported);
    }
    out
}

/// Simulates a tracker: the true poses seen from a frame of its own
/// (turned and moved by a seeded offset) that drifts as `motion` says.
fn simulate_odometry(poses: &[(Pose, bool)], motion: &Motion, seed: u64) -> Vec<Odometry> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x0d0_3e7e_5eed);
    // World heading minus tracker heading, and where the tracker's origin
    // lies: unknown to the pipeline.
    let mut yaw_deg: f64 = rng.random_range(0.0..360.0);
    let mut pos_m = DVec2::new(
        rng.random_range(-100.0..100.0),
        rng.random_range(-100.0..100.0),
    );
    let mut out = Vec::with_capacity(poses.len());
    let mut prev: Option<&Pose> = None;
    for (p, _) in poses {
        if let Some(q) = prev {
            let dt = (p.t - q.t).max(0.0);
            let step = p.pos_enu() - q.pos_enu();
            let len = step.length();
            // The step as the tracker sees it: turned by its current yaw,
            // with its own error.
            let sigma = motion.position_drift_m_per_sqrt_m * len.sqrt();
            let error = DVec2::new(rng.sample(StandardNormal), rng.sample(StandardNormal));
            pos_m += rotate_cw_deg(step, -yaw_deg) + error * sigma;
            let e: f64 = rng.sample(StandardNormal);
            yaw_deg += e * motion.heading_drift_deg_per_sqrt_s * dt.sqrt();
        } else {
            pos_m += rotate_cw_deg(p.pos_enu(), -yaw_deg);
        }
        prev = Some(p);
        out.push(Odometry {
            pos_m,
            heading_deg: p.heading_deg() - yaw_deg,
        });
    }
    out
}

/// Options of an evaluation.
#[derive(Debug, Clone)]
pub struct EvalOptions {
    /// Localiser noise.
    pub noise: Noise,
    /// Seconds between the localiser's fixes: 0, one every frame; else
    /// frames in between get none (see [`reported_poses`]).
    pub fix_interval_s: f64,
    /// How long the localiser's errors last, seconds: 0, independent from
    /// fix to fix; else a first-order Gauss-Markov process with this time
    /// constant (same sigma).
    pub noise_correlation_s: f64,
    /// The glasses' own tracking, fused with the localiser's fixes; `None`:
    /// the fixes alone, smoothed.
    pub motion: Option<Motion>,
    /// Seed of the noise and the world.
    pub seed: u64,
    /// Seed of the world alone; `None`: `seed`. Evaluating one world under
    /// several noise seeds (or one noise under several worlds) tells what
    /// a figure owes to each.
    pub world_seed: Option<u64>,
    /// The world's error; `None`: the world is the map.
    pub world_error: Option<WorldError>,
    /// The display (its field of view; evaluated at `eval_width` pixels).
    pub intrinsics: Intrinsics,
    /// Width the frames are evaluated at.
    pub eval_width: u32,
    /// The style.
    pub style: Style,
    /// Panoramas every this many metres along the route.
    pub pano_every_m: f64,
    /// Register the glasses' camera frame (simulated, see
    /// [`simulate_camera_frame`]) against the nearest panorama and correct
    /// the drawn pose's heading by it; `None`: no camera.
    pub register: Option<RegisterOptions>,
    /// Measure the destination highlight (the truth ray-cast and the
    /// highlight rendered every measured frame); `false` measures the
    /// guidance alone, without rendering.
    pub destination: bool,
}

impl EvalOptions {
    /// The seed the world is perturbed with.
    pub fn world_seed(&self) -> u64 {
        self.world_seed.unwrap_or(self.seed)
    }
}

impl Default for EvalOptions {
    fn default() -> Self {
        Self {
            noise: Noise {
                sigma_m: 0.0,
                sigma_deg: 0.0,
            },
            noise_correlation_s: 0.0,
            fix_interval_s: 0.0,
            motion: None,
            seed: 1,
            world_seed: None,
            world_error: Some(WorldError::default()),
            intrinsics: crate::camera::DisplayProfile::MoverioBt300.intrinsics(),
            eval_width: 320,
            style: Style::default(),
            pano_every_m: 12.0,
            register: None,
            destination: true,
        }
    }
}

/// The world: the map's buildings, perturbed.
pub fn perturb_world(buildings: &[Building], error: &WorldError, seed: u64) -> Vec<Building> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x05ee_d0f3_071d);
    let groups = overlap_groups(buildings);
    // One draw per group, in index order.
    let draws: Vec<(DVec2, f64, f64)> = (0..buildings.len())
        .map(|_| {
            let a: f64 = rng.random_range(0.0..std::f64::consts::TAU);
            let r: f64 = rng.random_range(0.0..=error.shift_m);
            let rot: f64 = rng.random_range(-error.rotate_deg..=error.rotate_deg);
            let h: f64 = rng.random_range(-error.height_fraction..=error.height_fraction);
            (DVec2::new(a.cos(), a.sin()) * r, rot, h)
        })
        .collect();
    let centre_of_group = |g: usize| -> geo::Point<f64> {
        let pts: Vec<geo::Point<f64>> = (0..buildings.len())
            .filter(|&i| groups[i] == g)
            .filter_map(|i| buildings[i].footprint.centroid())
            .collect();
        let n = pts.len().max(1) as f64;
        geo::Point::new(
            pts.iter().map(|p| p.x()).sum::<f64>() / n,
            pts.iter().map(|p| p.y()).sum::<f64>() / n,
        )
    };
    buildings
        .iter()
        .enumerate()
        .map(|(i, b)| {
            let g = groups[i];
            let (shift, rot, h) = draws[g];
            let mut out = b.clone();
            out.footprint = out.footprint.rotate_around_point(rot, centre_of_group(g));
            out.footprint.translate_mut(shift.x, shift.y);
            out.height_m = (b.height_m * (1.0 + h)).max(b.min_height_m + 0.5);
            out
        })
        .collect()
}

/// True poses for a walk at 10 Hz, as a localiser streams them: along the
/// route at 1.4 m/s looking along it, and at every turn
/// - a look-around 15 m before it (the head turning at 60 degrees per
///   second to 60 degrees either side and back),
/// - a pause of two seconds at its centre,
/// - a wrong turn: 22 m into the arm of its intersection nearest straight
///   on that the route does not take (where it has one), a half turn, and
///   back,
/// - a look-around 10 m after it;
///
/// on every stretch of 30 m or more between turns (and the start and the
/// end), a glance back at its middle (the head to 170 degrees, one side
/// then the other from stretch to stretch, and back); and over the last
/// 60 m, a look at the destination held for two seconds every 15 m.
/// Returns the poses and which of them are measured (one every 2 m walked,
/// every metre of a wrong turn, every 10 degrees turned, every half second
/// paused, every held look).
pub fn walk_poses(
    map: &Map,
    route: &Route,
    destination_centre: Option<DVec2>,
) -> Vec<(Pose, bool)> {
    const DT: f64 = 0.1;
    const SPEED: f64 = 1.4;
    const WRONG_TURN_M: f64 = 22.0;
    let mut out = Vec::new();
    let mut t = 0.0;
    let mut s = 0.0;
    let len = route.length_m();
    let n = route.turns.len();
    let (mut looked_before, mut paused, mut looked_after) =
        (vec![false; n], vec![false; n], vec![false; n]);
    // The middles of the stretches between turns, start and end.
    let mut marks: Vec<f64> = std::iter::once(0.0)
        .chain(route.turns.iter().map(|t| t.distance_m))
        .chain(std::iter::once(len))
        .collect();
    marks.dedup();
    let glances: Vec<f64> = marks
        .windows(2)
        .filter(|w| w[1] - w[0] >= 30.0)
        .map(|w| 0.5 * (w[0] + w[1]))
        .collect();
    let mut glanced = vec![false; glances.len()];
    let mut next_dest_look = len - 60.0;
    let mut since = f64::INFINITY;
    let pose = |t: f64, p: DVec2, h: f64, pitch: f64| Pose::from_angles(t, p, 1.6, h, pitch, 0.0);
    // The head from `from` by `by` degrees in steps of `step`, measured
    // every `every` steps.
    let turn_head = |out: &mut Vec<(Pose, bool)>,
                     t: &mut f64,
                     p: DVec2,
                     from: f64,
                     by: f64,
                     step: f64,
                     every: usize| {
        let k = (by.abs() / step).ceil().max(1.0) as usize;
        for i in 1..=k {
            let h = from + by * i as f64 / k as f64;
            out.push((pose(*t, p, h, -3.0), i % every == 0));
            *t += DT;
        }
    };
    while s <= len {
        let p = route.point_at(s);
        let h = route.bearing_at(s);
        let measure = since >= 2.0;
        if measure {
            since = 0.0;
        }
        out.push((pose(t, p, h, -3.0), measure));
        t += DT;
        for (k, turn) in route.turns.iter().enumerate() {
            let d = turn.distance_m;
            if !looked_before[k] && s >= d - 15.0 {
                looked_before[k] = true;
                // 0 -> -60 -> +60 -> 0 at 6 degrees per frame.
                turn_head(&mut out, &mut t, p, h, -60.0, 6.0, 2);
                turn_head(&mut out, &mut t, p, h - 60.0, 120.0, 6.0, 2);
                turn_head(&mut out, &mut t, p, h + 60.0, -60.0, 6.0, 2);
            }
            if !paused[k] && s >= d {
                paused[k] = true;
                let h_in = route.bearing_at(d - 1.0);
                for i in 0..20 {
                    out.push((pose(t, p, h_in, -3.0), i % 5 == 4));
                    t += DT;
                }
                // The wrong turn: the arm nearest straight on that the
                // route does not take.
                let isect = &map.intersections[turn.intersection];
                let wrong = isect
                    .arms
                    .iter()
                    .enumerate()
                    .filter(|(ai, _)| Some(*ai) != turn.in_arm && *ai != turn.out_arm)
                    .min_by(|a, b| {
                        bearing_diff_deg(h_in, a.1.bearing_deg)
                            .abs()
                            .total_cmp(&bearing_diff_deg(h_in, b.1.bearing_deg).abs())
                    })
                    .map(|(_, a)| a.bearing_deg);
                if let Some(b) = wrong {
                    turn_head(&mut out, &mut t, p, h_in, bearing_diff_deg(h_in, b), 9.0, 2);
                    let dir = crate::frame::dir_from_bearing(b);
                    let steps = (WRONG_TURN_M / (SPEED * DT)).ceil() as usize;
                    let every = (1.0 / (SPEED * DT)).round() as usize;
                    for i in 1..=steps {
                        let q = p + dir * (WRONG_TURN_M * i as f64 / steps as f64);
                        out.push((pose(t, q, b, -3.0), i % every == 0));
                        t += DT;
                    }
                    let end = p + dir * WRONG_TURN_M;
                    turn_head(&mut out, &mut t, end, b, 180.0, 18.0, 2);
                    for i in 1..=steps {
                        let q = end - dir * (WRONG_TURN_M * i as f64 / steps as f64);
                        out.push((pose(t, q, b + 180.0, -3.0), i % every == 0));
                        t += DT;
                    }
                    let h_out = route.bearing_at(d + 1.0);
                    turn_head(
                        &mut out,
                        &mut t,
                        p,
                        b + 180.0,
                        bearing_diff_deg(b + 180.0, h_out),
                        9.0,
                        2,
                    );
                }
            }
            if !looked_after[k] && s >= d + 10.0 && d + 10.0 < len {
                looked_after[k] = true;
                turn_head(&mut out, &mut t, p, h, 60.0, 6.0, 2);
                turn_head(&mut out, &mut t, p, h + 60.0, -120.0, 6.0, 2);
                turn_head(&mut out, &mut t, p, h - 60.0, 60.0, 6.0, 2);
            }
        }
        for (gi, &g) in glances.iter().enumerate() {
            if !glanced[gi] && s >= g {
                glanced[gi] = true;
                let by = if gi % 2 == 0 { 170.0 } else { -170.0 };
                turn_head(&mut out, &mut t, p, h, by, 12.0, 2);
                for i in 0..5 {
                    out.push((pose(t, p, h + by, -3.0), i == 4));
                    t += DT;
                }
                turn_head(&mut out, &mut t, p, h + by, -by, 12.0, 2);
            }
        }
        if let Some(c) = destination_centre {
            if s >= next_dest_look {
                next_dest_look += 15.0;
                for i in 0..20 {
                    out.push((pose(t, p, bearing_deg(c - p), 4.0), i == 19));
                    t += DT;
                }
            }
        }
        s += SPEED * DT;
        since += SPEED * DT;
    }
    out
}

/// One frame's measurements.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct FrameRow {
    /// Index.
    pub frame: usize,
    /// Time.
    pub t: f64,
    /// Where the true pose stands (ENU metres, x east, y north).
    pub true_pos_enu: [f64; 2],
    /// Which way the true pose looks, degrees clockwise from north.
    pub true_heading_deg: f64,
    /// Where the pose the overlay was drawn from stands: the reported
    /// pose after smoothing (ENU metres).
    pub pos_enu: [f64; 2],
    /// Which way that pose looks, degrees clockwise from north.
    pub heading_deg: f64,
    /// Guidance state from the true pose.
    pub true_state: String,
    /// Guidance state from the reported pose.
    pub state: String,
    /// Fraction of the truth frame the destination covers.
    pub destination_coverage: f64,
    /// Whether the frame counts for the destination measures.
    pub destination_eligible: bool,
    /// The panorama whose cloud the frame used, if any.
    pub pano: Option<usize>,
    /// What the highlight was drawn from (`cloud`, `cloud_and_patch`,
    /// `cloud_and_aligned_extrusion`, `aligned_extrusion`, `extrusion`),
    /// when drawn.
    pub highlight_source: Option<crate::overlay::HighlightSource>,
    /// |highlight and truth| / |truth|.
    pub overlap: Option<f64>,
    /// |highlight and truth| / |highlight|.
    pub precision: Option<f64>,
    /// Intersection over union.
    pub iou: Option<f64>,
    /// Overlap and precision both at least 0.8.
    pub success: Option<bool>,
    /// The same, highlighting the OSM extrusion alone.
    pub osm_only_overlap: Option<f64>,
    /// See `osm_only_overlap`.
    pub osm_only_precision: Option<f64>,
    /// See `osm_only_overlap`.
    pub osm_only_iou: Option<f64>,
    /// See `osm_only_overlap`.
    pub osm_only_success: Option<bool>,
    /// The instruction line the frame drew.
    pub instruction: Option<String>,
    /// What the frame drew, layer by layer (screen geometry).
    pub layers: crate::overlay::LayerRecords,
    /// The judge's verdict from the true pose and the route alone.
    pub judge: judge::Verdict,
    /// The instruction names a manoeuvre, and its direction agrees with
    /// the judge's next manoeuvre (when it names one and the walker is on
    /// the route).
    pub hud_direction_consistent: Option<bool>,
    /// 12 m or more past a completed turn, the frame still says "now" for
    /// it (when that far past one).
    pub stale_turn: Option<bool>,
    /// The frame counts for the alarm's measures: on the route (within
    /// 3 m), the next manoeuvre within 40 m ahead (or passed, while the
    /// frame's guidance is still about it), not at the end.
    pub alarm_judged: bool,
    /// A drawn alarm is on the side of the gap (when drawn and judged).
    pub alarm_side_correct: Option<bool>,
    /// An alarm drawn while the gap is in view by more than 3 degrees
    /// (when it is).
    pub false_alarm: Option<bool>,
    /// No alarm while the gap is out of view by more than 10 degrees and
    /// not behind (when it is).
    pub missed_alarm: Option<bool>,
    /// With the gap in view by 3 degrees or more: the arrow's head is on
    /// screen and nothing of the world stands between the true eye and it.
    pub arrow_head_visible: Option<bool>,
    /// Truly 16 m or more off the route (a wrong turn): the drawn state is
    /// `off_route`.
    pub off_route_detected: Option<bool>,
    /// With a camera: the heading correction registration applied (its
    /// measured offset weighed by the filter against its own heading),
    /// degrees; already in `heading_deg`.
    pub registration_offset_deg: Option<f64>,
    /// With a camera: the match's correlation.
    pub registration_score: Option<f64>,
    /// With a camera: the match's claimed sigma, degrees (its own error
    /// and the parallax of the pose's position error at
    /// `registration_range_m`).
    pub registration_sigma_deg: Option<f64>,
    /// With a camera: the median range of what the match compared, metres
    /// (none when all of it was sky).
    pub registration_range_m: Option<f64>,
    /// With a camera: why registration gave no correction.
    pub registration_refused: Option<String>,
}

/// Summary of an evaluation.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Summary {
    /// Frames evaluated.
    pub frames: usize,
    /// Frames where the destination counts.
    pub destination_eligible: usize,
    /// Successes / eligible.
    pub destination_success_rate: Option<f64>,
    /// Median IoU over eligible frames.
    pub median_destination_iou: Option<f64>,
    /// Mean overlap over eligible frames.
    pub mean_destination_overlap: Option<f64>,
    /// Mean precision over eligible frames.
    pub mean_destination_precision: Option<f64>,
    /// The OSM extrusion alone: successes / eligible.
    pub osm_only_success_rate: Option<f64>,
    /// The OSM extrusion alone: median IoU.
    pub osm_only_median_iou: Option<f64>,
    /// Frames whose instruction names a manoeuvre, on the route.
    pub hud_direction_frames: usize,
    /// Of those, the instruction's left/right/straight agrees with the
    /// judge's manoeuvre (target 1).
    pub hud_direction_consistent_rate: Option<f64>,
    /// Frames 12 m or more past a completed turn.
    pub stale_turn_frames: usize,
    /// Of those, frames still saying "now" for it (target 0).
    pub stale_turn_rate: Option<f64>,
    /// Judged frames with an alarm drawn.
    pub alarm_frames: usize,
    /// Of those, on the side of the gap (target 1).
    pub alarm_side_correct_rate: Option<f64>,
    /// Judged frames with the gap in view by more than 3 degrees.
    pub gap_in_view_frames: usize,
    /// Of those, with an alarm drawn (target 0).
    pub false_alarm_rate: Option<f64>,
    /// Judged frames with the gap out of view by more than 10 degrees, not
    /// behind.
    pub gap_out_of_view_frames: usize,
    /// Of those, with no alarm drawn (target 0).
    pub missed_alarm_rate: Option<f64>,
    /// Judged frames with the gap in view by 3 degrees or more.
    pub arrow_head_frames: usize,
    /// Of those, the arrow's head on screen and unoccluded.
    pub arrow_head_visible_rate: Option<f64>,
    /// Frames truly 16 m or more off the route.
    pub off_route_frames: usize,
    /// Of those, drawn as off route.
    pub off_route_detected_rate: Option<f64>,
    /// RMS of the drawn heading's error over the frames, degrees.
    pub heading_rms_error_deg: Option<f64>,
    /// With a camera: the fraction of frames registration corrected.
    pub registration_rate: Option<f64>,
}

/// An evaluation's report.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// The noise.
    pub noise: Noise,
    /// Its time constant, seconds (0: independent from fix to fix).
    pub noise_correlation_s: f64,
    /// Seconds between fixes (0: every frame).
    pub fix_interval_s: f64,
    /// The glasses' tracking, when simulated and fused.
    pub motion: Option<Motion>,
    /// The seed.
    pub seed: u64,
    /// The world's seed (`seed` unless set apart).
    pub world_seed: u64,
    /// The world's error.
    pub world_error: Option<WorldError>,
    /// The evaluated resolution.
    pub resolution: [u32; 2],
    /// Panoramas along the route.
    pub panoramas: usize,
    /// Registration of the camera frame, when on.
    pub register: Option<RegisterOptions>,
    /// The summary.
    pub summary: Summary,
    /// Per frame.
    pub frames: Vec<FrameRow>,
}

fn median(v: &mut [f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    Some(v[v.len() / 2])
}

fn rate(n: usize, d: usize) -> Option<f64> {
    (d > 0).then(|| n as f64 / d as f64)
}

/// The prepared world of an evaluation.
pub struct EvalWorld {
    /// The world's buildings.
    pub world: Vec<Building>,
    /// Its ray-caster.
    pub scene: SynthScene,
    /// The panoramas taken in it, segmented with the map.
    pub panos: Vec<PreparedPano>,
    /// The same panoramas as taken (their images and depth), for
    /// registering camera frames against.
    pub panoramas: Vec<crate::panorama::Panorama>,
}

/// Makes the world and its panoramas along the route.
pub fn prepare(
    map: &Map,
    route: &Route,
    options: &EvalOptions,
) -> Result<EvalWorld, crate::session::PrepareError> {
    let world = match &options.world_error {
        Some(e) => perturb_world(&map.buildings, e, options.world_seed()),
        None => map.buildings.clone(),
    };
    let scene = SynthScene::new(&world, map);
    let synth = synth_along_route(
        map,
        &scene,
        route,
        options.pano_every_m,
        &SynthOptions {
            size: (1024, 512),
            ..SynthOptions::default()
        },
    );
    let segmenter = Segmenter::new(map, &map.buildings, &SegmentOptions::default())
        .map_err(|e| crate::session::PrepareError(e.to_string()))?;
    let panos = synth
        .iter()
        .map(|s| prepare_panorama(&s.panorama, map, &segmenter, &CloudOptions::default()))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(EvalWorld {
        world,
        scene,
        panos,
        panoramas: synth.into_iter().map(|s| s.panorama).collect(),
    })
}

fn mask_of(img: &image::RgbaImage) -> Vec<bool> {
    img.pixels().map(|p| p[3] > 127).collect()
}

fn scores(h: &[bool], t: &[bool]) -> (f64, f64, f64) {
    let (mut inter, mut hn, mut tn) = (0usize, 0usize, 0usize);
    for (a, b) in h.iter().zip(t) {
        inter += (*a && *b) as usize;
        hn += *a as usize;
        tn += *b as usize;
    }
    let overlap = if tn > 0 {
        inter as f64 / tn as f64
    } else {
        0.0
    };
    let precision = if hn > 0 {
        inter as f64 / hn as f64
    } else {
        0.0
    };
    let union = hn + tn - inter;
    let iou = if union > 0 {
        inter as f64 / union as f64
    } else {
        0.0
    };
    (overlap, precision, iou)
}

/// Runs an evaluation over true poses.
pub fn evaluate(
    map: &Map,
    route: &Route,
    world: &EvalWorld,
    true_poses: &[(Pose, bool)],
    options: &EvalOptions,
    renderer: &mut Renderer,
) -> Result<Report, RenderError> {
    let k = options.intrinsics.scaled_to_width(options.eval_width);
    let npx = (k.width * k.height) as usize;
    // The mask style: the highlight opaque, nothing else drawn.
    let mut mask_style = options.style.clone();
    mask_style.highlight.colour = [1.0, 0.0, 1.0, 1.0];
    let pano_list: Vec<_> = world
        .panos
        .iter()
        .map(|p| (p.centre_enu, p.segmentation.clone(), p.samples_per_turn))
        .collect();
    let overlay_scene = OverlayScene::new(map, route, options.style.clone(), pano_list.clone());
    let mask_scene = OverlayScene::new(map, route, mask_style, pano_list);
    let fonts = &crate::render::text::Fonts::shipped();
    let dest = route.destination.as_ref().and_then(|d| d.building);
    let reported_poses = reported_poses(true_poses, options);
    let mut true_guide = Guide::new(map, route, options.style.guidance);
    let mut guide = Guide::new(map, route, options.style.guidance);
    let mut smoother = PoseSmoother::new(options.style.smoothing);
    let (mut state, mut mask_state, mut osm_state) = (
        FrameState::default(),
        FrameState::default(),
        FrameState::default(),
    );
    let mut judge = judge::Judge::new(route, k);
    let mut rows = Vec::with_capacity(true_poses.len());
    // References built when a frame first registers against them, and all
    // kept (the walk's look-arounds come back to a panorama).
    let mut registrar = options
        .register
        .as_ref()
        .map(|ro| Registrar::new(*ro, world.panoramas.len()));
    for (fi, ((tp, measured), reported)) in true_poses.iter().zip(&reported_poses).enumerate() {
        let mut pose = smoother.smooth(reported);
        let mut registration = None;
        if let (Some(registrar), true) = (&mut registrar, *measured) {
            // The glasses' camera sees the world from the true pose; the
            // frame is matched from the drawn pose against the panorama
            // nearest it. The filter takes the registration in, so the
            // frames after it draw from it too; the measured frames alone
            // are registered (about one a second while walking, every
            // other frame of a head turn), as a camera with a registration
            // budget of that rate would.
            let frame = simulate_camera_frame(&world.scene, tp, k, options.seed ^ fi as u64);
            let near = overlay_scene.pano_near(pose.pos_enu(), REGISTER_PANO_RADIUS_M);
            let result = registrar
                .register(&frame, &k, &pose, near, &world.panoramas, &map.frame)
                .map_err(|e| e.to_string());
            let result = result.and_then(|r| {
                let before = pose;
                pose = smoother
                    .absorb(&pose, &r)
                    .ok_or_else(|| RegistrarError::SetAside.to_string())?;
                Ok((
                    r,
                    bearing_diff_deg(before.heading_deg(), pose.heading_deg()),
                ))
            });
            registration = Some(result);
        }
        let tcam = Camera::new(tp, k, Eye::Mono, 0.063);
        let cam = Camera::new(&pose, k, Eye::Mono, 0.063);
        let tg = true_guide.update(tp.pos_enu(), tp.heading_deg());
        let g = guide.update(pose.pos_enu(), pose.heading_deg());
        let verdict = judge.judge(tp);
        let req = |camera: Camera, guidance, layers, radius, p: &Pose| FrameRequest {
            camera,
            guidance,
            background: Background::Transparent,
            layers,
            pano_radius_m: radius,
            accuracy_m: p.accuracy_m,
            heading_accuracy_deg: p.heading_accuracy_deg,
        };
        let built = build_frame(
            &overlay_scene,
            map,
            route,
            &req(cam, g.clone(), Layers::ALL, 25.0, &pose),
            &mut state,
            fonts,
        );
        if !measured {
            // Fed through the stream (guidance, smoothing, hysteresis), not
            // measured.
            continue;
        }
        let registered = registration.as_ref().and_then(|r| r.as_ref().ok());
        let mut row = FrameRow {
            frame: fi,
            t: tp.t,
            true_pos_enu: [tp.pos_enu.x, tp.pos_enu.y],
            true_heading_deg: tp.heading_deg(),
            pos_enu: [pose.pos_enu.x, pose.pos_enu.y],
            heading_deg: pose.heading_deg(),
            true_state: tg.state.name().into(),
            state: g.state.name().into(),
            pano: built.pano,
            highlight_source: built.anchors.highlight_source,
            registration_offset_deg: registered.map(|r| r.1),
            registration_score: registered.map(|r| r.0.score),
            registration_sigma_deg: registered.map(|r| r.0.sigma_deg),
            registration_range_m: registered
                .map(|r| r.0.median_range_m)
                .filter(|m| m.is_finite()),
            registration_refused: registration.and_then(|r| r.err()),
            instruction: built.instruction.clone(),
            layers: built.records.clone(),
            judge: verdict,
            ..Default::default()
        };

        // The destination.
        // The destination's truth is ray-cast only where it can be in view
        // (elsewhere it covers nothing of the frame).
        let seen = |d: usize| may_be_seen(&tcam, &world.world[d]);
        if let (Some(d), true) = (dest, options.destination) {
            if seen(d) {
                let truth: Vec<bool> = (0..k.height)
                .into_par_iter()
                .flat_map_iter(|y| {
                    let tcam = &tcam;
                    let scene = &world.scene;
                    (0..k.width).map(move |x| {
                        let ray_cam = DVec3::new((x as f64 + 0.5 - k.cx) / k.fx, (y as f64 + 0.5 - k.cy) / k.fy, 1.0).normalize();
                        let dir = tcam.world_from_camera * ray_cam;
                        matches!(scene.label_along(tcam.centre_enu, dir, 300.0).0, TruthLabel::Building(b) if b == d)
                    })
                })
                .collect();
                let cover = truth.iter().filter(|b| **b).count() as f64 / npx as f64;
                row.destination_coverage = cover;
                use geo::{Distance, Euclidean};
                let dist = Euclidean.distance(
                    &geo::Point::new(tp.pos_enu.x, tp.pos_enu.y),
                    &map.buildings[d].footprint,
                );
                row.destination_eligible =
                    cover >= 0.005 && dist <= options.style.highlight.max_distance_m;
                let highlight_only = Layers {
                    arrow: false,
                    contour: false,
                    alarm: false,
                    highlight: true,
                    hud: false,
                };
                let mut masks = Vec::new();
                for (radius, st) in [(25.0, &mut mask_state), (0.0, &mut osm_state)] {
                    // The highlight has no hysteresis but the weak-position
                    // one, which follows the reported accuracy.
                    let b = build_frame(
                        &mask_scene,
                        map,
                        route,
                        &req(cam, g.clone(), highlight_only, radius, &pose),
                        st,
                        fonts,
                    );
                    masks.push(mask_of(&renderer.render(&b.draw.highlight_alone())?));
                }
                if let Ok(dir) = std::env::var("WAYGLASS_EVAL_DEBUG_DIR") {
                    // Truth in green, the highlight in magenta, both white.
                    let mut img = image::RgbaImage::new(k.width, k.height);
                    for (i, px) in img.pixels_mut().enumerate() {
                        *px = match (truth[i], masks[0][i]) {
                            (true, true) => image::Rgba([255, 255, 255, 255]),
                            (true, false) => image::Rgba([0, 200, 0, 255]),
                            (false, true) => image::Rgba([255, 0, 255, 255]),
                            _ => image::Rgba([40, 40, 40, 255]),
                        };
                    }
                    let _ = img.save(std::path::Path::new(&dir).join(format!("dest_{fi:05}.png")));
                }
                if row.destination_eligible {
                    let (o, p, i) = scores(&masks[0], &truth);
                    row.overlap = Some(o);
                    row.precision = Some(p);
                    row.iou = Some(i);
                    row.success = Some(o >= 0.8 && p >= 0.8);
                    let (o, p, i) = scores(&masks[1], &truth);
                    row.osm_only_overlap = Some(o);
                    row.osm_only_precision = Some(p);
                    row.osm_only_iou = Some(i);
                    row.osm_only_success = Some(o >= 0.8 && p >= 0.8);
                }
            }
        }

        judge_guidance(&mut row, &g, &world.scene, tp);
        rows.push(row);
    }
    let eligible: Vec<&FrameRow> = rows.iter().filter(|r| r.destination_eligible).collect();
    let mut ious: Vec<f64> = eligible.iter().filter_map(|r| r.iou).collect();
    let mut osm_ious: Vec<f64> = eligible.iter().filter_map(|r| r.osm_only_iou).collect();
    let mean = |v: Vec<f64>| (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64);
    // Rows where the measure counts, and the rate of `true` among them.
    let measure = |f: fn(&FrameRow) -> Option<bool>| {
        let n = rows.iter().filter_map(f).count();
        (
            n,
            rate(rows.iter().filter(|r| f(r) == Some(true)).count(), n),
        )
    };
    let (hud_direction_frames, hud_direction_consistent_rate) =
        measure(|r| r.hud_direction_consistent);
    let (stale_turn_frames, stale_turn_rate) = measure(|r| r.stale_turn);
    let (alarm_frames, alarm_side_correct_rate) = measure(|r| r.alarm_side_correct);
    let (gap_in_view_frames, false_alarm_rate) = measure(|r| r.false_alarm);
    let (gap_out_of_view_frames, missed_alarm_rate) = measure(|r| r.missed_alarm);
    let (arrow_head_frames, arrow_head_visible_rate) = measure(|r| r.arrow_head_visible);
    let (off_route_frames, off_route_detected_rate) = measure(|r| r.off_route_detected);
    let summary = Summary {
        frames: rows.len(),
        destination_eligible: eligible.len(),
        destination_success_rate: rate(
            eligible.iter().filter(|r| r.success == Some(true)).count(),
            eligible.len(),
        ),
        median_destination_iou: median(&mut ious),
        mean_destination_overlap: mean(eligible.iter().filter_map(|r| r.overlap).collect()),
        mean_destination_precision: mean(eligible.iter().filter_map(|r| r.precision).collect()),
        osm_only_success_rate: rate(
            eligible
                .iter()
                .filter(|r| r.osm_only_success == Some(true))
                .count(),
            eligible.len(),
        ),
        osm_only_median_iou: median(&mut osm_ious),
        hud_direction_frames,
        hud_direction_consistent_rate,
        stale_turn_frames,
        stale_turn_rate,
        alarm_frames,
        alarm_side_correct_rate,
        gap_in_view_frames,
        false_alarm_rate,
        gap_out_of_view_frames,
        missed_alarm_rate,
        arrow_head_frames,
        arrow_head_visible_rate,
        off_route_frames,
        off_route_detected_rate,
        heading_rms_error_deg: mean(
            rows.iter()
                .map(|r| bearing_diff_deg(r.true_heading_deg, r.heading_deg).powi(2))
                .collect(),
        )
        .map(f64::sqrt),
        // Every measured frame registers when the options say so.
        registration_rate: options.register.and_then(|_| {
            rate(
                rows.iter()
                    .filter(|r| r.registration_offset_deg.is_some())
                    .count(),
                rows.len(),
            )
        }),
    };
    Ok(Report {
        noise: options.noise,
        noise_correlation_s: options.noise_correlation_s,
        fix_interval_s: options.fix_interval_s,
        motion: options.motion,
        seed: options.seed,
        world_seed: options.world_seed(),
        world_error: options.world_error,
        resolution: [k.width, k.height],
        panoramas: world.panos.len(),
        register: options.register,
        summary,
        frames: rows,
    })
}

/// Fills a row's guidance measures: the frame's guidance `g`, its records
/// (`row.layers`) and instruction against the judge's verdict
/// (`row.judge`); the world `scene` says whether the arrow's head is in
/// sight of the true eye (`tp`).
fn judge_guidance(
    row: &mut FrameRow,
    g: &crate::guidance::Guidance,
    scene: &SynthScene,
    tp: &Pose,
) {
    use crate::overlay::AlarmSide;
    let v = row.judge;
    let on_route = v.off_route_m <= 3.0;
    if let (Some(n), Some(text), true) = (v.next, row.instruction.as_deref(), on_route) {
        if let Some(said) = judge::instruction_direction(text) {
            // Past a turn's vertex, a guide may already speak of the next;
            // until the turn is stale, it may still speak of the turn.
            let agree = judge::directions_agree(said, &n.manoeuvre)
                || n.following
                    .is_some_and(|f| judge::directions_agree(said, &f))
                || v.completed.is_some_and(|(m, past)| {
                    past < judge::COMPLETED_M + 12.0 && judge::directions_agree(said, &m)
                });
            row.hud_direction_consistent = Some(agree);
        }
    }
    if let Some((m, past)) = v.completed {
        if past >= judge::COMPLETED_M + 12.0 {
            let now_for_it = g.state == GuidanceState::AtTurn
                && g.next_turn.as_ref().is_some_and(|t| t.index == m.index);
            row.stale_turn = Some(now_for_it);
        }
    }
    if v.off_route_m >= 16.0 {
        row.off_route_detected = Some(g.state == GuidanceState::OffRoute);
    }
    // Past the turn's vertex, only while the frame's guidance is still
    // about it (a guide that has counted it done is about the next).
    let same_turn = |n: &judge::NextVerdict| {
        n.to_go_m >= 0.0
            || g.next_turn
                .as_ref()
                .is_some_and(|t| t.index == n.manoeuvre.index)
    };
    let Some(n) = v
        .next
        .filter(|n| on_route && n.to_go_m <= 40.0 && v.remaining_m > 15.0 && same_turn(n))
    else {
        return;
    };
    row.alarm_judged = true;
    let alarm = row.layers.alarm.as_ref();
    let az = n.gap_azimuth_deg;
    if let Some(a) = alarm {
        let behind = az.abs() >= 150.0;
        row.alarm_side_correct = Some(match a.side {
            AlarmSide::Left => az < 0.0 || behind,
            AlarmSide::Right => az > 0.0 || behind,
            AlarmSide::Behind => az.abs() >= 130.0,
            AlarmSide::Up => n.gap_elevation_deg > 0.0,
            AlarmSide::Down => n.gap_elevation_deg < 0.0,
        });
    }
    if n.in_view_by_deg > 3.0 {
        row.false_alarm = Some(alarm.is_some());
    }
    if n.in_view_by_deg < -10.0 && az.abs() < 150.0 {
        row.missed_alarm = Some(alarm.is_none());
    }
    if n.in_view_by_deg >= 3.0 {
        let visible = row.layers.arrow.as_ref().is_some_and(|a| {
            a.tip_px.is_some() && {
                let tip = DVec3::from_array(a.tip_enu);
                let to = tip - tp.pos_enu;
                let range = to.length();
                range > 0.0
                    && !matches!(
                        scene.label_along(tp.pos_enu, to / range, range),
                        (TruthLabel::Building(_), t) if t < range - 0.3
                    )
            }
        });
        row.arrow_head_visible = Some(visible);
    }
}

/// Whether any of building `b` can be in `cam`'s view: a corner of its
/// footprint, at its bottom or its top, in the frame, or its footprint in
/// the view's horizontal wedge (to 300 m, the truth's range). Its walls
/// stand on its footprint, so a building neither way in view has none of
/// its pixels in the frame.
fn may_be_seen(cam: &Camera, b: &Building) -> bool {
    let corner_in = b
        .footprint
        .0
        .iter()
        .flat_map(|p| p.exterior().0.iter())
        .any(|c| {
            [b.min_height_m, b.height_m].iter().any(|&z| {
                matches!(cam.project(DVec3::new(c.x, c.y, z)),
                crate::camera::Projection::InFront { u, v, .. } if cam.in_image(u, v))
            })
        });
    corner_in
        || crate::overlay::view_wedge(cam, 300.0)
            .is_some_and(|w| geo::Intersects::intersects(&w, &b.footprint))
}

/// A human-readable table of a report.
pub fn table(r: &Report) -> String {
    let s = &r.summary;
    let pct = |v: Option<f64>| v.map_or("-".into(), |v| format!("{:.1}%", 100.0 * v));
    let num = |v: Option<f64>| v.map_or("-".into(), |v| format!("{v:.3}"));
    let mut out = String::new();
    out.push_str(&format!(
        "noise {:.1} m / {:.1} deg (correlated over {} s), a fix every {}, tracking {}, seed {}, world error {} (seed {}), {} frames at {} x {}, {} panoramas\n",
        r.noise.sigma_m,
        r.noise.sigma_deg,
        r.noise_correlation_s,
        if r.fix_interval_s > 0.0 {
            format!("{} s", r.fix_interval_s)
        } else {
            "frame".into()
        },
        r.motion.map_or("none".into(), |m| format!(
            "{} deg/sqrt(s) / {} m/sqrt(m)",
            m.heading_drift_deg_per_sqrt_s, m.position_drift_m_per_sqrt_m
        )),
        r.seed,
        r.world_error.map_or("none".into(), |e| format!(
            "{} m / {} deg / {:.0}%",
            e.shift_m,
            e.rotate_deg,
            100.0 * e.height_fraction
        )),
        r.world_seed,
        s.frames,
        r.resolution[0],
        r.resolution[1],
        r.panoramas
    ));
    out.push_str(&format!(
        "{:<34} {:>10} {:>10}\n",
        "measure", "pipeline", "OSM only"
    ));
    out.push_str(&format!(
        "{:<34} {:>10} {:>10}\n",
        "destination frames (eligible)", s.destination_eligible, s.destination_eligible
    ));
    out.push_str(&format!(
        "{:<34} {:>10} {:>10}\n",
        "destination success (>= 0.8 both)",
        pct(s.destination_success_rate),
        pct(s.osm_only_success_rate)
    ));
    out.push_str(&format!(
        "{:<34} {:>10} {:>10}\n",
        "median destination IoU",
        num(s.median_destination_iou),
        num(s.osm_only_median_iou)
    ));
    out.push_str(&format!(
        "{:<34} {:>10}\n",
        "mean overlap / precision",
        format!(
            "{} / {}",
            num(s.mean_destination_overlap),
            num(s.mean_destination_precision)
        )
    ));
    out.push_str("guidance, judged from the true pose and the route    rate   frames\n");
    for (name, v, n) in [
        (
            "HUD direction consistent",
            s.hud_direction_consistent_rate,
            s.hud_direction_frames,
        ),
        (
            "stale \"now\" past a turn",
            s.stale_turn_rate,
            s.stale_turn_frames,
        ),
        (
            "alarm on the gap's side",
            s.alarm_side_correct_rate,
            s.alarm_frames,
        ),
        (
            "false alarm (gap in view)",
            s.false_alarm_rate,
            s.gap_in_view_frames,
        ),
        (
            "missed alarm (gap out of view)",
            s.missed_alarm_rate,
            s.gap_out_of_view_frames,
        ),
        (
            "arrow head visible (gap in view)",
            s.arrow_head_visible_rate,
            s.arrow_head_frames,
        ),
        (
            "off route detected (wrong turn)",
            s.off_route_detected_rate,
            s.off_route_frames,
        ),
    ] {
        out.push_str(&format!("{name:<34} {:>10} {n:>8}\n", pct(v)));
    }
    out.push_str(&format!(
        "{:<34} {:>10}\n",
        "drawn heading RMS error (deg)",
        num(s.heading_rms_error_deg)
    ));
    if r.register.is_some() {
        out.push_str(&format!(
            "{:<34} {:>10}\n",
            "frames registered",
            pct(s.registration_rate)
        ));
    }
    out
}

/// The glasses' camera frame as `eval` simulates it, for `true_pose`.
///
/// The world ray-cast from the true pose through `k` (the display's field
/// of view: the camera is taken as calibrated to the display, and no
/// wider), and then what a panorama taken on another day did not see and a
/// small camera adds, drawn from `seed`:
///
/// - up to three people in view, 4-25 m off, 0.5 m wide and 1.6-1.9 m
///   tall, of any shade from dark to light;
/// - an exposure gain of 0.75-1.25 and an offset of up to 0.06 of full
///   scale;
/// - pixel noise of 0.02 of full scale.
pub fn simulate_camera_frame(
    scene: &SynthScene,
    true_pose: &Pose,
    k: Intrinsics,
    seed: u64,
) -> image::RgbImage {
    let camera = Camera::new(true_pose, k, Eye::Mono, 0.063);
    let mut view = scene.render_view(&camera, 300.0);
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x0ca3_e7af_7a3e);
    let eye = camera.centre_enu;
    let half_fov = 0.5 * k.horizontal_fov_deg();
    let count = if half_fov.is_finite() && half_fov > 0.0 {
        rng.random_range(0..=3)
    } else {
        0
    };
    let people: Vec<(DVec2, f64, f32)> = (0..count)
        .map(|_| {
            let bearing = true_pose.heading_deg() + rng.random_range(-half_fov..half_fov);
            let dist: f64 = rng.random_range(4.0..25.0);
            let at = DVec2::new(eye.x, eye.y) + crate::frame::dir_from_bearing(bearing) * dist;
            (at, rng.random_range(1.6..1.9), rng.random_range(0.1..0.8))
        })
        .collect();
    let gain: f32 = rng.random_range(0.75..1.25);
    let offset: f32 = rng.random_range(-0.06..0.06);
    let (w, h) = (k.width, k.height);
    for y in 0..h {
        for x in 0..w {
            let i = (y * w + x) as usize;
            let dir = camera.ray_enu(x as f64 + 0.5, y as f64 + 0.5);
            let px = view.image.get_pixel_mut(x, y);
            // The nearest person the ray meets, each a board facing the
            // camera.
            for (at, height, shade) in &people {
                let n = (*at - DVec2::new(eye.x, eye.y)).normalize();
                let along = n.dot(DVec2::new(dir.x, dir.y));
                if along <= 1e-9 {
                    continue;
                }
                let t = n.dot(*at - DVec2::new(eye.x, eye.y)) / along;
                let hit = eye + dir * t;
                let side = DVec2::new(-n.y, n.x).dot(DVec2::new(hit.x, hit.y) - *at);
                if t < view.range_m[i] as f64
                    && side.abs() <= 0.25
                    && (0.0..=*height).contains(&hit.z)
                {
                    view.range_m[i] = t as f32;
                    let v = (shade * 255.0) as u8;
                    *px = image::Rgb([v, v, v]);
                }
            }
            for c in px.0.iter_mut() {
                let noise: f32 = rng.sample::<f32, _>(StandardNormal) * 0.02;
                let v = gain * (*c as f32 / 255.0) + offset + noise;
                *c = (v.clamp(0.0, 1.0) * 255.0).round() as u8;
            }
        }
    }
    view.image
}

/// The centre of the route's destination building, if any.
pub fn destination_centre(map: &Map, route: &Route) -> Option<DVec2> {
    let b = route.destination.as_ref()?.building?;
    let c = map.buildings[b].footprint.centroid()?;
    Some(DVec2::new(c.x(), c.y()))
}
