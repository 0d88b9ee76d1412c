//! Overlay quality measured against ground truth, under localiser noise.
//!
//! Takes the map, a route and true poses; gives a [`Report`] of how right
//! the overlays are ([`matrix`]: many of them, over routes, worlds, noise
//! and sensors; [`routes`]: routes nobody chose, sampled from any
//! extract). The world is not the map: the ideal world is made by
//! perturbing every building of the map ([`WorldError`]: shifted, turned,
//! taller or lower; buildings whose footprints overlap move together, as
//! one structure); the realistic one ([`EvalOptions::realism`],
//! [`crate::sim::realistic`]) differs from it as real cities differ from
//! OSM, and its panoramas and camera are Street View's and the glasses'.
//! Synthetic panoramas are taken in that world along the route; the
//! pipeline under test segments their clouds with the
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

use glam::DVec3;
use rayon::prelude::*;
use serde::Serialize;

pub mod judge;
pub mod legibility;
pub mod matrix;
pub mod routes;

use crate::camera::{Camera, DisplayProfile, Eye, Intrinsics, DEFAULT_IPD_M};
use crate::cloud::CloudOptions;
use crate::frame::bearing_diff_deg;
use crate::guidance::{GuidanceState, Guide};
use crate::map::{Building, Map};
use crate::overlay::{Background, Layer, Layers, Style};
use crate::pose::Pose;
use crate::register::RegisterOptions;
use crate::render::Renderer;
use crate::route::Route;
use crate::session::{
    Frame, FrameError, PanoramaCountError, PixelCounts, PreparedPano, Session, SessionConfig,
};
use crate::sim::camera_frame::simulate_camera_frame;
use crate::sim::localiser::{reported_poses, Faults, Localiser, Motion, Noise};
use crate::sim::realistic::{glasses_camera_frame, realistic_world, street_view_stations, Realism};
use crate::sim::synth::{prepare_synthetic, Station, SynthOptions, SynthScene, TruthLabel};
use crate::sim::world::{World, WorldError};

/// The camera's registration options for a world: the ideal world's
/// panoramas are exact, so it registers against them as survey-grade
/// ([`RegisterOptions::with_survey_grade_panoramas`]); the realistic
/// world's are Street View's, as the default has them.
pub fn register_options_for(realism: Option<&Realism>) -> RegisterOptions {
    match realism {
        None => RegisterOptions::default().with_survey_grade_panoramas(),
        Some(_) => RegisterOptions::default(),
    }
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
    /// How the localiser's errors depart from the Gaussian the filter
    /// assumes ([`Faults`]); `None`: they do not.
    pub faults: Option<Faults>,
    /// Seed of the noise and the world.
    pub seed: u64,
    /// Seed of the world alone; `None`: `seed`. Evaluating one world under
    /// several noise seeds (or one noise under several worlds) tells what
    /// a figure owes to each.
    pub world_seed: Option<u64>,
    /// The world's error; `None`: the world is the map. In the realistic
    /// world its geometry's own rigid part replaces it.
    pub world_error: Option<WorldError>,
    /// The realistic world ([`Realism`]: detailed outlines, terrain,
    /// streets, clutter, Street View's panoramas, the glasses' own
    /// camera); `None`: the ideal one (the map moved rigidly by
    /// `world_error`, panoramas exact and on the walking line).
    pub realism: Option<Realism>,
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
    /// How the world's panoramas are taken (1024 x 512 images).
    pub fn synth_options(&self) -> SynthOptions {
        SynthOptions {
            size: (1024, 512),
            ..SynthOptions::default()
        }
    }

    /// The localiser these options simulate.
    pub fn localiser(&self) -> Localiser {
        Localiser {
            noise: self.noise,
            noise_correlation_s: self.noise_correlation_s,
            fix_interval_s: self.fix_interval_s,
            motion: self.motion,
            seed: self.seed,
            faults: self.faults,
        }
    }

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
            faults: None,
            seed: 1,
            world_seed: None,
            world_error: Some(WorldError::default()),
            realism: None,
            intrinsics: crate::camera::DisplayProfile::MoverioBt300.intrinsics(),
            eval_width: 320,
            style: Style::default(),
            pano_every_m: 12.0,
            register: None,
            destination: true,
        }
    }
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
    /// With the gap in view by 3 degrees or more, 5-40 m from the eye: the
    /// arrow covers pixels of the rendered frame, seen or as its ghost
    /// (`visible_px` + `hidden_px` of its record).
    pub arrow_seen: Option<bool>,
    /// On the route with no manoeuvre within 45 m ([`judge::NEAR_TURN_M`])
    /// and not at the end, the way ahead ([`judge::Verdict::way_ahead`])
    /// out of view by more than 10 degrees: a cue (the alarm) is drawn
    /// (when that is so).
    pub way_ahead_cue: Option<bool>,
    /// With the gap in view by 3 degrees or more and the arrow drawn: its
    /// length on screen, pixels.
    pub arrow_length_px: Option<f64>,
    /// The same frames, rendered: the pixels the arrow covers after
    /// occlusion (the renderer's count).
    pub arrow_pixels: Option<u64>,
    /// The same frames: the arrow's whole head is in the frame.
    pub arrow_head_in_frame: Option<bool>,
    /// Rendered frames: the instruction's contrast against its plate over
    /// a white world ([`legibility::plate_contrast`]).
    pub hud_contrast: Option<f64>,
    /// The same for the destination's label.
    pub label_contrast: Option<f64>,
    /// The same for the alarm's name.
    pub alarm_label_contrast: Option<f64>,
    /// Rendered frames with the highlight: the fraction of the frame it
    /// covers and its largest alpha, from the highlight-alone render.
    pub highlight_cover: Option<f64>,
    /// See `highlight_cover`.
    pub highlight_max_alpha: Option<f64>,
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
#[derive(Debug, Clone, Default, PartialEq, Serialize, serde::Deserialize)]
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
    /// Frames on the route, no manoeuvre within 45 m and not at the end,
    /// with the way ahead out of view by more than 10 degrees.
    pub way_ahead_out_of_view_frames: usize,
    /// Of those, with a cue (the alarm) drawn (target 0.98 or more).
    pub way_ahead_cue_rate: Option<f64>,
    /// Judged frames with the gap in view by 3 degrees or more.
    pub arrow_head_frames: usize,
    /// Of those, the arrow's head on screen and unoccluded.
    pub arrow_head_visible_rate: Option<f64>,
    /// Judged frames with the gap in view by 3 degrees or more, 5-40 m
    /// from the eye.
    pub arrow_seen_frames: usize,
    /// Of those, the arrow seen or its ghost (target 0.98 or more).
    pub arrow_seen_rate: Option<f64>,
    /// Judged frames with the gap in view by 3 degrees or more and the
    /// arrow drawn.
    pub arrow_frames: usize,
    /// Of those, the median and smallest length of the arrow on screen,
    /// pixels of the evaluated frame (`resolution`).
    pub arrow_length_px_median: Option<f64>,
    /// See `arrow_length_px_median`.
    pub arrow_length_px_min: Option<f64>,
    /// Of those, the median pixels it covers after occlusion.
    pub arrow_pixels_median: Option<f64>,
    /// Of those, its whole head in the frame.
    pub arrow_head_in_frame_rate: Option<f64>,
    /// Rendered frames whose text was measured.
    pub contrast_frames: usize,
    /// The smallest contrast of the instruction against its plate over a
    /// white world, over those frames (target 4.5 or more).
    pub hud_contrast_min: Option<f64>,
    /// The same for the destination's label.
    pub label_contrast_min: Option<f64>,
    /// The same for the alarm's name.
    pub alarm_label_contrast_min: Option<f64>,
    /// The largest fraction of the frame the highlight covered.
    pub highlight_cover_max: Option<f64>,
    /// The highlight's largest alpha in the frame it covered most.
    pub highlight_alpha_at_cover_max: Option<f64>,
    /// The largest share of the street's view the highlight took: cover x
    /// largest alpha, over frames (the style's bounds: 0.3 x 0.45 = 0.135
    /// while its box covers less than the whole frame, 0.15 at the
    /// `min_alpha` floor).
    pub highlight_opacity_max: Option<f64>,
    /// The layers' depths in stereo (a second pass over the drawn poses,
    /// both eyes at the default IPD, not rendered): medians over frames.
    pub stereo: Option<StereoSummary>,
    /// Frames truly 16 m or more off the route.
    pub off_route_frames: usize,
    /// Of those, drawn as off route.
    pub off_route_detected_rate: Option<f64>,
    /// RMS of the drawn heading's error over the frames, degrees.
    pub heading_rms_error_deg: Option<f64>,
    /// With a camera: the fraction of frames registration corrected.
    pub registration_rate: Option<f64>,
}

/// The layers' stereo depths over an evaluation: each from its disparity
/// between the eyes ([`legibility::stereo_depths`]), medians over the
/// frames that drew it.
#[derive(Debug, Clone, Default, PartialEq, Serialize, serde::Deserialize)]
pub struct StereoSummary {
    /// Frames.
    pub frames: usize,
    /// The arrow: the median of |its disparity's depth - its true depth|
    /// over its true depth (0: true disparity).
    pub arrow_depth_error_rel_median: Option<f64>,
    /// The arrow's median true depth, metres.
    pub arrow_true_depth_m_median: Option<f64>,
    /// The HUD's depth, metres (the style's `hud.vergence_m`).
    pub hud_depth_m_median: Option<f64>,
    /// The alarm's.
    pub alarm_depth_m_median: Option<f64>,
    /// The destination label's.
    pub label_depth_m_median: Option<f64>,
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
    /// The localiser's faults, when simulated.
    pub faults: Option<Faults>,
    /// The seed.
    pub seed: u64,
    /// The world's seed (`seed` unless set apart).
    pub world_seed: u64,
    /// The world's error.
    pub world_error: Option<WorldError>,
    /// The realistic world's knobs, when it is the realistic one.
    pub realism: Option<Realism>,
    /// The panoramas' depth maps against real ones': the mean number of
    /// planes used and the mean fraction of sky.
    pub depth_planes_and_sky: Option<(f64, f64)>,
    /// The panoramas' pose errors, as taken and as the pipeline corrected
    /// them.
    pub pano_pose_errors: Option<PanoPoseErrors>,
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

/// A rate and the frames it is over.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Rate {
    /// The frames where the measure counts.
    pub frames: usize,
    /// The rate of `true` among them.
    pub rate: Option<f64>,
}

impl Rate {
    /// Pools rates over several evaluations: the frames added, the rate
    /// weighted by them.
    pub fn pooled(parts: impl IntoIterator<Item = Rate>) -> Rate {
        let (mut frames, mut hits) = (0usize, 0.0f64);
        for p in parts {
            if let Some(r) = p.rate {
                frames += p.frames;
                hits += r * p.frames as f64;
            }
        }
        Rate {
            frames,
            rate: (frames > 0).then(|| hits / frames as f64),
        }
    }
}

/// The judge's guidance rates of an evaluation, each with its frames.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct GuidanceRates {
    /// [`Summary::hud_direction_consistent_rate`] (target 1).
    pub hud_direction_consistent: Rate,
    /// [`Summary::stale_turn_rate`] (target 0).
    pub stale_turn: Rate,
    /// [`Summary::alarm_side_correct_rate`] (target 0.99 or more).
    pub alarm_side_correct: Rate,
    /// [`Summary::false_alarm_rate`] (target 0 without noise).
    pub false_alarm: Rate,
    /// [`Summary::missed_alarm_rate`] (target 0.01 or less without noise).
    pub missed_alarm: Rate,
    /// [`Summary::way_ahead_cue_rate`] (target 0.98 or more).
    pub way_ahead_cue: Rate,
    /// [`Summary::arrow_head_visible_rate`].
    pub arrow_head_visible: Rate,
    /// [`Summary::arrow_seen_rate`] (target 0.98 or more).
    pub arrow_seen: Rate,
    /// [`Summary::off_route_detected_rate`].
    pub off_route_detected: Rate,
}

impl GuidanceRates {
    /// A summary's.
    pub fn of(s: &Summary) -> Self {
        let r = |frames, rate| Rate { frames, rate };
        Self {
            hud_direction_consistent: r(s.hud_direction_frames, s.hud_direction_consistent_rate),
            stale_turn: r(s.stale_turn_frames, s.stale_turn_rate),
            alarm_side_correct: r(s.alarm_frames, s.alarm_side_correct_rate),
            false_alarm: r(s.gap_in_view_frames, s.false_alarm_rate),
            missed_alarm: r(s.gap_out_of_view_frames, s.missed_alarm_rate),
            way_ahead_cue: r(s.way_ahead_out_of_view_frames, s.way_ahead_cue_rate),
            arrow_head_visible: r(s.arrow_head_frames, s.arrow_head_visible_rate),
            arrow_seen: r(s.arrow_seen_frames, s.arrow_seen_rate),
            off_route_detected: r(s.off_route_frames, s.off_route_detected_rate),
        }
    }

    /// Several evaluations' rates pooled over their frames.
    pub fn pooled<'a>(all: impl IntoIterator<Item = &'a GuidanceRates> + Clone) -> Self {
        let p = |f: fn(&GuidanceRates) -> Rate| Rate::pooled(all.clone().into_iter().map(f));
        Self {
            hud_direction_consistent: p(|g| g.hud_direction_consistent),
            stale_turn: p(|g| g.stale_turn),
            alarm_side_correct: p(|g| g.alarm_side_correct),
            false_alarm: p(|g| g.false_alarm),
            missed_alarm: p(|g| g.missed_alarm),
            way_ahead_cue: p(|g| g.way_ahead_cue),
            arrow_head_visible: p(|g| g.arrow_head_visible),
            arrow_seen: p(|g| g.arrow_seen),
            off_route_detected: p(|g| g.off_route_detected),
        }
    }

    /// Its rates as named rows: (name, rate).
    pub fn rows(&self) -> [(&'static str, Rate); 9] {
        [
            ("hud_direction_consistent", self.hud_direction_consistent),
            ("stale_turn", self.stale_turn),
            ("alarm_side_correct", self.alarm_side_correct),
            ("false_alarm", self.false_alarm),
            ("missed_alarm", self.missed_alarm),
            ("way_ahead_cue", self.way_ahead_cue),
            ("arrow_head_visible", self.arrow_head_visible),
            ("arrow_seen", self.arrow_seen),
            ("off_route_detected", self.off_route_detected),
        ]
    }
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
    /// The world.
    pub world: World,
    /// Its ray-caster.
    pub scene: SynthScene,
    /// The panoramas taken in it, segmented with the map.
    pub panos: Vec<PreparedPano>,
    /// The same panoramas as taken (their images and depth), for
    /// registering camera frames against.
    pub panoramas: Vec<std::sync::Arc<crate::panorama::Panorama>>,
    /// Where each was truly taken, and where its metadata says.
    pub stations: Vec<Station>,
}

/// Makes the world and its panoramas along the route: the ideal world
/// with panoramas every `pano_every_m` on the walking line, or the
/// realistic one with Street View's stations.
pub fn prepare(
    map: &Map,
    route: &Route,
    options: &EvalOptions,
) -> Result<EvalWorld, crate::session::PrepareError> {
    let seed = options.world_seed();
    let (world, synth_options) = match &options.realism {
        None => (
            World::ideal(map, options.world_error.as_ref(), seed),
            options.synth_options(),
        ),
        Some(r) => {
            let dest = route.destination.as_ref().and_then(|d| d.building);
            let size = options.synth_options().size;
            (
                realistic_world(map, route, r, dest, seed),
                r.panoramas
                    .map_or(options.synth_options(), |k| k.synth_options(size, seed)),
            )
        }
    };
    let scene = world.scene();
    let stations: Vec<Station> = match options.realism.and_then(|r| r.panoramas) {
        None => crate::route::stations_along(&route.points_enu, options.pano_every_m)
            .into_iter()
            .map(|(p, heading)| Station {
                pos_enu: p,
                camera_z_m: scene.ground_height_at(p) + synth_options.camera_height_m,
                heading_deg: heading,
                recorded_pos_enu: p,
                recorded_heading_deg: heading,
            })
            .collect(),
        Some(k) => street_view_stations(&scene, route, &k, synth_options.camera_height_m, seed),
    };
    let synth: Vec<_> = stations
        .iter()
        .map(|s| scene.render_station(&map.frame, s, &synth_options))
        .collect();
    let panos = prepare_synthetic(map, &synth, &CloudOptions::default())?;
    Ok(EvalWorld {
        world,
        scene,
        panos,
        panoramas: synth
            .into_iter()
            .map(|s| std::sync::Arc::new(s.panorama))
            .collect(),
        stations,
    })
}

/// The panoramas' pose errors against where they were truly taken: RMS of
/// the position (metres) and the heading (degrees), as their metadata has
/// it and as the pipeline corrected it, and how many it corrected.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PanoPoseErrors {
    /// RMS position error of the metadata, metres.
    pub recorded_m: f64,
    /// RMS position error after the pipeline's correction, metres.
    pub corrected_m: f64,
    /// RMS heading error of the metadata, degrees.
    pub recorded_deg: f64,
    /// RMS heading error after the correction, degrees.
    pub corrected_deg: f64,
    /// Panoramas corrected.
    pub corrected: usize,
}

fn pano_pose_errors(map: &Map, world: &EvalWorld) -> Option<PanoPoseErrors> {
    let n = world.stations.len().min(world.panos.len());
    if n == 0 {
        return None;
    }
    let rms = |v: Vec<f64>| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
    let st = &world.stations[..n];
    let pp = &world.panos[..n];
    Some(PanoPoseErrors {
        recorded_m: rms(st
            .iter()
            .map(|s| (s.recorded_pos_enu - s.pos_enu).length())
            .collect()),
        corrected_m: rms(st
            .iter()
            .zip(pp)
            .map(|(s, p)| (map.frame.to_enu(p.pose.pos) - s.pos_enu).length())
            .collect()),
        recorded_deg: rms(st
            .iter()
            .map(|s| bearing_diff_deg(s.heading_deg, s.recorded_heading_deg))
            .collect()),
        corrected_deg: rms(st
            .iter()
            .zip(pp)
            .map(|(s, p)| bearing_diff_deg(s.heading_deg, p.pose.heading_deg))
            .collect()),
        corrected: pp.iter().filter(|p| p.pose_correction.is_some()).count(),
    })
}

/// The mean planes used and sky fraction of the panoramas' depth maps.
fn depth_fidelity(world: &EvalWorld) -> Option<(f64, f64)> {
    let v: Vec<(usize, f64)> = world
        .panoramas
        .iter()
        .filter_map(|p| match &p.depth {
            crate::panorama::DepthMap::Planes(m) => {
                Some(crate::sim::realistic::depth_map_fidelity(m))
            }
            _ => None,
        })
        .collect();
    let n = v.len() as f64;
    (!v.is_empty()).then(|| {
        (
            v.iter().map(|x| x.0 as f64).sum::<f64>() / n,
            v.iter().map(|x| x.1).sum::<f64>() / n,
        )
    })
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

/// Whether the highlight covers at least half of each pixel, from the
/// highlight rendered alone in a fill of alpha `fill_alpha` (the resolve
/// averages its samples: a pixel covered by a fraction c has alpha about
/// 255 c `fill_alpha`; half a step of slack for the rounding).
/// The highlight's fill alpha as the frame drew it (scaled down where it
/// covers much of the frame), else the style's.
fn drawn_fill_alpha(frame: &Frame, style_alpha: f32) -> f32 {
    frame
        .records
        .first()
        .and_then(|r| r.highlight.as_ref())
        .map_or(style_alpha, |h| h.fill_alpha)
}

/// A row's legibility measures from its rendered frame: the arrow's
/// length, pixels and head (on frames where the judge put the gap in
/// view), the text's contrast against its plate, the highlight's cover and
/// alpha.
fn measure_legibility(
    row: &mut FrameRow,
    frame: &Frame,
    highlight_alone: Option<&image::RgbaImage>,
) {
    let rec = &row.layers;
    if row.arrow_head_visible.is_some() {
        if let Some(a) = &rec.arrow {
            row.arrow_length_px = a.length_px;
            row.arrow_pixels = a.visible_px;
            row.arrow_head_in_frame = Some(a.head_in_frame);
        }
    }
    let Some((_, img)) = frame.images.first() else {
        return;
    };
    row.hud_contrast = rec
        .hud
        .as_ref()
        .and_then(|t| legibility::plate_contrast(img, t));
    row.label_contrast = rec
        .label
        .as_ref()
        .and_then(|t| legibility::plate_contrast(img, t));
    row.alarm_label_contrast = rec
        .alarm
        .as_ref()
        .and_then(|a| legibility::plate_contrast(img, &a.label));
    if let Some(h) = highlight_alone {
        let (c, a) = legibility::highlight_cover_and_alpha(h);
        if c > 0.0 {
            row.highlight_cover = Some(c);
            row.highlight_max_alpha = Some(a);
        }
    }
}

/// The stereo pass: the drawn poses again through a session with both
/// eyes (not rendered), each frame's layers' depths from their disparity.
fn stereo_pass(
    map: &Map,
    route: &Route,
    world: &EvalWorld,
    drawn: &[(Pose, bool)],
    config: &SessionConfig,
    renderer: &mut Renderer,
) -> Result<Option<StereoSummary>, EvalError> {
    let mut style = config.style.clone();
    style.smoothing.enabled = false;
    let stereo_config = SessionConfig {
        stereo_ipd_m: Some(DEFAULT_IPD_M),
        render: false,
        style,
        ..config.clone()
    };
    let k = config.display.intrinsics();
    let mut s = Session::on_renderer(map, route, &world.panos, stereo_config, renderer);
    let mut depths = Vec::new();
    for (pose, _) in drawn {
        let f = s.frame(pose)?;
        if let [l, r] = &f.records[..] {
            let cam = Camera::new(&f.pose, k, Eye::Left, DEFAULT_IPD_M);
            depths.push(legibility::stereo_depths(l, r, &cam, DEFAULT_IPD_M));
        }
    }
    if depths.is_empty() {
        return Ok(None);
    }
    let of = |f: &dyn Fn(&legibility::StereoDepths) -> Option<f64>| {
        let mut v: Vec<f64> = depths.iter().filter_map(f).collect();
        median(&mut v)
    };
    Ok(Some(StereoSummary {
        frames: depths.len(),
        arrow_depth_error_rel_median: of(&|d| {
            let (a, t) = (d.arrow_m?, d.arrow_true_m?);
            Some((a - t).abs() / t)
        }),
        arrow_true_depth_m_median: of(&|d| d.arrow_true_m),
        hud_depth_m_median: of(&|d| d.hud_m),
        alarm_depth_m_median: of(&|d| d.alarm_m),
        label_depth_m_median: of(&|d| d.label_m),
    }))
}

fn mask_of(img: Option<&image::RgbaImage>, npx: usize, fill_alpha: f32) -> Vec<bool> {
    let half = 127.5 * f64::from(fill_alpha.clamp(0.0, 1.0));
    match img {
        Some(img) => img
            .pixels()
            .map(|p| f64::from(p[3]) + 0.5 >= half && p[3] > 0)
            .collect(),
        None => vec![false; npx],
    }
}

/// Why an evaluation stopped.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// A pose gave no frame.
    #[error(transparent)]
    Frame(#[from] FrameError),
    /// The world's panoramas are not the session's.
    #[error(transparent)]
    Panoramas(#[from] PanoramaCountError),
}

/// Runs an evaluation over true poses: the reported poses go through a
/// [`Session`] (the loop the glasses run, with the display at
/// `eval_width` pixels and the session's defaults for everything the
/// options do not set), and the frames it returns are measured. The
/// OSM-only highlight is a second session without panoramas, drawn at the
/// first one's drawn poses (its smoothing off: they are smoothed already).
/// Both sessions draw with `renderer` in turn.
pub fn evaluate(
    map: &Map,
    route: &Route,
    world: &EvalWorld,
    true_poses: &[(Pose, bool)],
    options: &EvalOptions,
    renderer: &mut Renderer,
) -> Result<Report, EvalError> {
    evaluate_with(map, route, world, true_poses, options, renderer, |_, _| {})
}

/// [`evaluate`], giving `on_frame` each pose's index and the frame the
/// session returned for it (rendered where the destination was measured,
/// [`Frame::images`] empty elsewhere).
///
/// Three stages: the walk through the session, measuring each frame
/// ([`walk`]); the OSM-only highlight and the stereo pass at the drawn
/// poses; the summary of the rows ([`summarise`]).
pub fn evaluate_with(
    map: &Map,
    route: &Route,
    world: &EvalWorld,
    true_poses: &[(Pose, bool)],
    options: &EvalOptions,
    renderer: &mut Renderer,
    on_frame: impl FnMut(usize, &Frame),
) -> Result<Report, EvalError> {
    let k = options.intrinsics.scaled_to_width(options.eval_width);
    let config = SessionConfig {
        display: DisplayProfile::Custom(k),
        stereo_ipd_m: None,
        background: Background::Transparent,
        layers: Layers::ALL,
        style: options.style.clone(),
        registration_references: world.panoramas.len().min(EVAL_REFERENCES_KEPT),
        ..SessionConfig::default()
    };
    let walk_inputs = (map, route, world, true_poses, options);
    let mut walked = walk(walk_inputs, &config, renderer, on_frame)?;
    measure_osm_only(walk_inputs, &config, &mut walked, renderer)?;
    let stereo = stereo_pass(map, route, world, &walked.drawn, &config, renderer)?;
    let summary = summarise(&walked.rows, stereo, options);
    Ok(Report {
        noise: options.noise,
        noise_correlation_s: options.noise_correlation_s,
        fix_interval_s: options.fix_interval_s,
        motion: options.motion,
        faults: options.faults,
        seed: options.seed,
        world_seed: options.world_seed(),
        world_error: options.world_error,
        realism: options.realism,
        depth_planes_and_sky: depth_fidelity(world),
        pano_pose_errors: pano_pose_errors(map, world),
        resolution: [k.width, k.height],
        panoramas: world.panos.len(),
        register: options.register,
        summary,
        frames: walked.rows,
    })
}

/// What an evaluation walks: the map, the route, the world, the true poses
/// (each with whether it is measured) and the options.
type WalkInputs<'a> = (
    &'a Map,
    &'a Route,
    &'a EvalWorld,
    &'a [(Pose, bool)],
    &'a EvalOptions,
);

/// What the walk gives the stages after it.
struct Walked {
    /// A row per measured frame.
    rows: Vec<FrameRow>,
    /// The frames whose destination is measured: their row and truth.
    truths: Vec<(usize, Vec<bool>)>,
    /// Each frame's drawn pose, and whether its highlight is measured.
    drawn: Vec<(Pose, bool)>,
    /// The panoramas' ground, which the OSM-only highlight stands on too.
    ground_planes: Vec<(glam::DVec2, crate::segment::GroundPlane)>,
}

/// The walk: the reported poses through a session (the loop the glasses
/// run), each measured frame judged against the true pose and its
/// destination highlight against the ray-cast truth.
fn walk(
    (map, route, world, true_poses, options): WalkInputs<'_>,
    config: &SessionConfig,
    renderer: &mut Renderer,
    mut on_frame: impl FnMut(usize, &Frame),
) -> Result<Walked, EvalError> {
    let k = config.display.intrinsics();
    let dest = route.destination.as_ref().and_then(|d| d.building);
    let reported_poses = reported_poses(true_poses, &options.localiser());
    let mut true_guide = Guide::new(map, route, options.style.guidance);
    let mut judge = judge::Judge::new(route, k);
    let mut rows = Vec::with_capacity(true_poses.len());
    let mut truths: Vec<(usize, Vec<bool>)> = Vec::new();
    let mut drawn: Vec<(Pose, bool)> = Vec::with_capacity(true_poses.len());
    // The arrow's pixels counted, the highlight rendered alone kept.
    let mut counts = PixelCounts {
        arrow: true,
        keep_highlight: true,
        ..PixelCounts::default()
    };
    let mut session = Session::on_renderer(map, route, &world.panos, config.clone(), renderer);
    if let Some(ro) = options.register {
        // The last EVAL_REFERENCES_KEPT references used are kept (the
        // walk's look-arounds come back to a panorama). Cannot fail: the
        // panoramas are the prepared ones'.
        session.enable_registration(world.panoramas.clone(), ro)?;
    }
    for (fi, ((tp, measured), reported)) in true_poses.iter().zip(&reported_poses).enumerate() {
        // The true eye: the pose's height is above the ground under it.
        let eye = world.scene.on_ground(tp);
        let ground_z = world
            .scene
            .ground_height_at(glam::DVec2::new(tp.pos_enu.x, tp.pos_enu.y));
        let tcam = Camera::new(&eye, k, Eye::Mono, DEFAULT_IPD_M);
        // The destination's truth is ray-cast, and the frame rendered,
        // only where it can be in view (elsewhere it covers nothing of the
        // frame); frames not measured are fed through the stream
        // (guidance, smoothing, hysteresis) without rendering.
        let seen = dest.filter(|&d| {
            *measured
                && options.destination
                && world.world.parts_of(d).any(|b| may_be_seen(&tcam, b))
        });
        // The judge sees the true pose alone; where the gap is in view the
        // frame is rendered too, for the arrow's pixels.
        let verdict = judge.judge(tp);
        let gap_in_view = verdict.next.is_some_and(|n| n.in_view_by_deg >= 3.0);
        session.config.render = seen.is_some() || (*measured && gap_in_view);
        let camera = (options.register.is_some() && *measured)
            .then(|| camera_frame_at(world, options, true_poses, fi, &eye, k));
        let camera = camera.as_ref().map(|(img, kc)| (img, kc));
        let frame = session.frame_observed(reported, camera, &mut counts)?;
        on_frame(fi, &frame);
        drawn.push((frame.pose, false));
        let tg = true_guide.update(tp.pos_enu(), tp.heading_deg());
        if !measured {
            continue;
        }
        let mut row = row_of(fi, tp, tg.state, &frame, verdict);
        if let Some(d) = seen {
            let alone = counts.first_highlight_image();
            if let Some(truth) = measure_destination(
                &mut row,
                (map, world, options),
                (&tcam, &eye),
                d,
                &frame,
                alone,
            ) {
                if let Some(last) = drawn.last_mut() {
                    last.1 = true;
                }
                truths.push((rows.len(), truth));
            }
        }
        judge_guidance(&mut row, &frame.guidance, &world.scene, &eye, ground_z);
        measure_legibility(&mut row, &frame, counts.first_highlight_image());
        rows.push(row);
    }
    Ok(Walked {
        rows,
        truths,
        drawn,
        ground_planes: session.scene.ground_planes.clone(),
    })
}

/// The glasses' camera frame at true pose `fi` (its eye `eye`): the
/// world seen from the true pose, which the session matches from the
/// drawn pose against the panorama nearest it. The measured frames alone
/// are registered (about one a second while walking, every other frame of
/// a head turn), as a camera with a registration budget of that rate
/// would.
fn camera_frame_at(
    world: &EvalWorld,
    options: &EvalOptions,
    true_poses: &[(Pose, bool)],
    fi: usize,
    eye: &Pose,
    k: Intrinsics,
) -> (image::RgbImage, Intrinsics) {
    let seed = options.seed ^ fi as u64;
    match options.realism.and_then(|r| r.camera) {
        None => (simulate_camera_frame(&world.scene, eye, k, seed), k),
        Some(ck) => {
            let tp = &true_poses[fi].0;
            let yaw_rate = fi
                .checked_sub(1)
                .map(|p| &true_poses[p].0)
                .filter(|p| tp.t > p.t)
                .map_or(0.0, |p| {
                    bearing_diff_deg(p.heading_deg(), tp.heading_deg()) / (tp.t - p.t)
                });
            glasses_camera_frame(&world.scene, eye, yaw_rate, &ck, seed)
        }
    }
}

/// A measured frame's row, before the destination and the judge's
/// measures: the true and drawn poses and states, the registration, the
/// layers' records.
fn row_of(
    fi: usize,
    tp: &Pose,
    true_state: GuidanceState,
    frame: &Frame,
    judge: judge::Verdict,
) -> FrameRow {
    let pose = frame.pose;
    let registered = frame
        .registration
        .as_ref()
        .and_then(|r| r.as_ref().ok())
        .zip(frame.heading_correction_deg);
    FrameRow {
        frame: fi,
        t: tp.t,
        true_pos_enu: [tp.pos_enu.x, tp.pos_enu.y],
        true_heading_deg: tp.heading_deg(),
        pos_enu: [pose.pos_enu.x, pose.pos_enu.y],
        heading_deg: pose.heading_deg(),
        true_state: true_state.name().into(),
        state: frame.guidance.state.name().into(),
        pano: frame.pano,
        highlight_source: frame.anchors.first().and_then(|a| a.highlight_source),
        registration_offset_deg: registered.map(|r| r.1),
        registration_score: registered.map(|r| r.0.score),
        registration_sigma_deg: registered.map(|r| r.0.sigma_deg),
        registration_range_m: registered
            .map(|r| r.0.median_range_m)
            .filter(|m| m.is_finite()),
        registration_refused: frame
            .registration
            .as_ref()
            .and_then(|r| r.as_ref().err())
            .map(|e| e.to_string()),
        instruction: frame.instruction.clone(),
        layers: frame.records.first().cloned().unwrap_or_default(),
        judge,
        ..Default::default()
    }
}

/// How many panoramas' registration references an evaluation keeps, the
/// most recently used: the walk's look-arounds and glances back come back
/// to the last few panoramas, never to one 80 m behind. A reference is
/// built again the same when it is needed again, so the frames do not
/// depend on it; keeping every one held 380 MB more at the peak on the
/// matrix's longest realistic route (Kiasma: 1.1 GiB a worker, over the
/// batch's 1 GB).
const EVAL_REFERENCES_KEPT: usize = 8;

/// The destination `d` in a measured frame: its truth ray-cast from the
/// true camera `tcam`, and where the frame is eligible (the building
/// covers enough of it, near enough) the drawn highlight (`alone`, the
/// highlight rendered alone) scored against it. Gives the truth of an
/// eligible frame, for the OSM-only highlight.
fn measure_destination(
    row: &mut FrameRow,
    (map, world, options): (&Map, &EvalWorld, &EvalOptions),
    (tcam, eye): (&Camera, &Pose),
    d: usize,
    frame: &Frame,
    alone: Option<&image::RgbaImage>,
) -> Option<Vec<bool>> {
    let k = tcam.intrinsics;
    let npx = (k.width * k.height) as usize;
    let truth = truth_mask(&world.scene, tcam, d);
    let cover = truth.iter().filter(|b| **b).count() as f64 / npx as f64;
    row.destination_coverage = cover;
    use geo::{Distance, Euclidean};
    let dist = Euclidean.distance(
        &geo::Point::new(row.true_pos_enu[0], row.true_pos_enu[1]),
        &map.buildings[d].footprint,
    );
    row.destination_eligible = cover >= 0.005 && dist <= options.style.highlight.max_distance_m;
    let fill_alpha = options.style.highlight.colour[3];
    let mask = mask_of(alone, npx, drawn_fill_alpha(frame, fill_alpha));
    if let Ok(dir) = std::env::var("WAYGLASS_EVAL_DEBUG_DIR") {
        // Truth in green, the highlight in magenta, both white.
        let mut img = image::RgbaImage::new(k.width, k.height);
        for (i, px) in img.pixels_mut().enumerate() {
            *px = match (truth[i], mask[i]) {
                (true, true) => image::Rgba([255, 255, 255, 255]),
                (true, false) => image::Rgba([0, 200, 0, 255]),
                (false, true) => image::Rgba([255, 0, 255, 255]),
                _ => image::Rgba([40, 40, 40, 255]),
            };
        }
        let name = format!("dest_{:05}.png", row.frame);
        let _ = img.save(std::path::Path::new(&dir).join(name));
        // What the walker sees: the world from the true eye, the frame
        // drawn over it (straight alpha).
        if let Some((_, over)) = frame.images.first() {
            let mut view = simulate_camera_frame(&world.scene, eye, k, 0);
            for (px, o) in view.pixels_mut().zip(over.pixels()) {
                px.0 = legibility::over(o, px.0);
            }
            let name = format!("view_{:05}.png", row.frame);
            let _ = view.save(std::path::Path::new(&dir).join(name));
        }
    }
    if !row.destination_eligible {
        return None;
    }
    let (o, p, i) = scores(&mask, &truth);
    row.overlap = Some(o);
    row.precision = Some(p);
    row.iou = Some(i);
    row.success = Some(o >= 0.8 && p >= 0.8);
    Some(truth)
}

/// The OSM-only highlight: a session without panoramas' clouds (their
/// ground planes alone, for the terrain), at the drawn poses (all of them:
/// the highlight's weak-position hysteresis follows the stream), its
/// smoothing off (they are smoothed already), scored against the truths
/// the walk kept.
fn measure_osm_only(
    (map, route, _, _, options): WalkInputs<'_>,
    config: &SessionConfig,
    walked: &mut Walked,
    renderer: &mut Renderer,
) -> Result<(), EvalError> {
    if walked.truths.is_empty() {
        return Ok(());
    }
    let k = config.display.intrinsics();
    let npx = (k.width * k.height) as usize;
    let fill_alpha = options.style.highlight.colour[3];
    let mut style = options.style.clone();
    style.smoothing.enabled = false;
    let baseline_config = SessionConfig {
        layers: Layers::only(Layer::Highlight),
        style,
        ..config.clone()
    };
    let mut baseline = Session::on_renderer(map, route, &[], baseline_config, renderer);
    baseline
        .scene
        .set_ground_planes(std::mem::take(&mut walked.ground_planes));
    let mut counts = PixelCounts {
        keep_highlight: true,
        ..PixelCounts::default()
    };
    // The measured drawn poses are the truths', in order.
    let mut truths = std::mem::take(&mut walked.truths).into_iter();
    for (pose, measure) in &walked.drawn {
        baseline.config.render = *measure;
        let frame = baseline.frame_observed(pose, None, &mut counts)?;
        let Some((ri, truth)) = measure.then(|| truths.next()).flatten() else {
            continue;
        };
        let alpha = drawn_fill_alpha(&frame, fill_alpha);
        let mask = mask_of(counts.first_highlight_image(), npx, alpha);
        let (o, p, i) = scores(&mask, &truth);
        let row = &mut walked.rows[ri];
        row.osm_only_overlap = Some(o);
        row.osm_only_precision = Some(p);
        row.osm_only_iou = Some(i);
        row.osm_only_success = Some(o >= 0.8 && p >= 0.8);
    }
    Ok(())
}

/// The summary of an evaluation's rows.
fn summarise(rows: &[FrameRow], stereo: Option<StereoSummary>, options: &EvalOptions) -> Summary {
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
    let (way_ahead_out_of_view_frames, way_ahead_cue_rate) = measure(|r| r.way_ahead_cue);
    let (arrow_seen_frames, arrow_seen_rate) = measure(|r| r.arrow_seen);
    let (off_route_frames, off_route_detected_rate) = measure(|r| r.off_route_detected);
    let (arrow_frames, arrow_head_in_frame_rate) = measure(|r| r.arrow_head_in_frame);
    let mut lengths: Vec<f64> = rows.iter().filter_map(|r| r.arrow_length_px).collect();
    let mut arrow_px: Vec<f64> = rows
        .iter()
        .filter_map(|r| r.arrow_pixels.map(|p| p as f64))
        .collect();
    let min_of = |f: fn(&FrameRow) -> Option<f64>| rows.iter().filter_map(f).reduce(f64::min);
    Summary {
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
        way_ahead_out_of_view_frames,
        way_ahead_cue_rate,
        arrow_head_frames,
        arrow_head_visible_rate,
        arrow_seen_frames,
        arrow_seen_rate,
        arrow_frames,
        arrow_length_px_median: median(&mut lengths),
        arrow_length_px_min: lengths.iter().copied().reduce(f64::min),
        arrow_pixels_median: median(&mut arrow_px),
        arrow_head_in_frame_rate,
        contrast_frames: rows
            .iter()
            .filter(|r| r.hud_contrast.is_some() || r.label_contrast.is_some())
            .count(),
        hud_contrast_min: min_of(|r| r.hud_contrast),
        label_contrast_min: min_of(|r| r.label_contrast),
        alarm_label_contrast_min: min_of(|r| r.alarm_label_contrast),
        highlight_cover_max: rows
            .iter()
            .filter_map(|r| r.highlight_cover)
            .reduce(f64::max),
        highlight_alpha_at_cover_max: rows
            .iter()
            .filter_map(|r| r.highlight_cover.zip(r.highlight_max_alpha))
            .reduce(|a, b| if b.0 > a.0 { b } else { a })
            .map(|(_, a)| a),
        highlight_opacity_max: rows
            .iter()
            .filter_map(|r| r.highlight_cover.zip(r.highlight_max_alpha))
            .map(|(c, a)| c * a)
            .reduce(f64::max),
        stereo,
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
    }
}

/// The pixels of `cam`'s frame where a part of the world standing for map
/// building `d` is the first thing a ray meets (to 300 m): the
/// destination's truth.
fn truth_mask(scene: &SynthScene, cam: &Camera, d: usize) -> Vec<bool> {
    let k = cam.intrinsics;
    (0..k.height)
        .into_par_iter()
        .flat_map_iter(|y| {
            (0..k.width).map(move |x| {
                let ray_cam = DVec3::new(
                    (x as f64 + 0.5 - k.cx) / k.fx,
                    (y as f64 + 0.5 - k.cy) / k.fy,
                    1.0,
                )
                .normalize();
                let dir = cam.world_from_camera * ray_cam;
                matches!(scene.label_along(cam.centre_enu, dir, 300.0).0,
                    TruthLabel::Building(b) if scene.stands_for(b) == Some(d))
            })
        })
        .collect()
}

/// Fills a row's guidance measures: the frame's guidance `g`, its records
/// (`row.layers`) and instruction against the judge's verdict
/// (`row.judge`); the world `scene` says whether the arrow's head is in
/// sight of the true eye (`tp`, on the world's ground; the arrow drawn on
/// the ground the pipeline takes as level with the walker's, `ground_z`
/// in the world).
fn judge_guidance(
    row: &mut FrameRow,
    g: &crate::guidance::Guidance,
    scene: &SynthScene,
    tp: &Pose,
    ground_z: f64,
) {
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
    judge_way_ahead(row, on_route);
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
        row.alarm_side_correct = Some(side_agrees(a.side, az, n.gap_elevation_deg));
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
                let tip = DVec3::from_array(a.tip_enu) + DVec3::Z * ground_z;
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
        // 5-40 m off: the arrow is seen, where nothing hides it or as its
        // ghost where something does, by the rendered frame's pixels.
        let range_m = (DVec3::from_array(n.gap_enu) - tp.pos_enu).length();
        if (5.0..=40.0).contains(&range_m) {
            row.arrow_seen = Some(row.layers.arrow.as_ref().is_some_and(|a| {
                match (a.visible_px, a.hidden_px) {
                    (Some(v), Some(h)) => v + h > 0,
                    _ => visible,
                }
            }));
        }
    }
}

/// Whether an alarm on `side` points to a point at azimuth `az_deg` and
/// elevation `el_deg` from the eye: its side (either, from 150 degrees
/// round), the turn-around cue from 130 degrees.
fn side_agrees(side: crate::overlay::AlarmSide, az_deg: f64, el_deg: f64) -> bool {
    use crate::overlay::AlarmSide;
    let behind = az_deg.abs() >= 150.0;
    match side {
        AlarmSide::Left => az_deg < 0.0 || behind,
        AlarmSide::Right => az_deg > 0.0 || behind,
        AlarmSide::Behind => az_deg.abs() >= 130.0,
        AlarmSide::Up => el_deg > 0.0,
        AlarmSide::Down => el_deg < 0.0,
    }
}

/// Fills a row's way-ahead measures: on the route (`on_route`), with no
/// manoeuvre within [`judge::NEAR_TURN_M`] and more than 15 m to go, the
/// judge's way ahead out of view by more than 10 degrees wants a cue (an
/// alarm, its side on the way ahead's); in view by more than 3 degrees it
/// wants none.
fn judge_way_ahead(row: &mut FrameRow, on_route: bool) {
    let v = row.judge;
    let no_turn_near = v.next.is_none_or(|n| n.to_go_m > judge::NEAR_TURN_M);
    let Some(a) = v
        .way_ahead
        .filter(|_| on_route && no_turn_near && v.remaining_m > 15.0)
    else {
        return;
    };
    let alarm = row.layers.alarm.as_ref();
    if a.in_view_by_deg < -10.0 {
        row.way_ahead_cue = Some(alarm.is_some());
        if let Some(al) = alarm {
            row.alarm_side_correct = Some(side_agrees(al.side, a.azimuth_deg, a.elevation_deg));
        }
    }
    if a.in_view_by_deg > 3.0 {
        row.false_alarm = Some(alarm.is_some());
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
    let mut out = conditions(r);
    out.push_str(&destination_rows(&r.summary));
    out.push_str(&guidance_rows(r));
    out.push_str(&legibility_rows(&r.summary));
    out
}

/// A percentage, or "-".
fn pct(v: Option<f64>) -> String {
    v.map_or("-".into(), |v| format!("{:.1}%", 100.0 * v))
}

/// A number to three places, or "-".
fn num(v: Option<f64>) -> String {
    v.map_or("-".into(), |v| format!("{v:.3}"))
}

/// The table's first lines: what was evaluated (noise, tracking, seeds,
/// world, frames, panoramas, faults).
fn conditions(r: &Report) -> String {
    let s = &r.summary;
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
    if let Some(w) = &r.realism {
        out.push_str(&format!("realistic world: {}\n", w.groups_on().join(", ")));
    }
    if let Some((planes, sky)) = r.depth_planes_and_sky {
        out.push_str(&format!(
            "panoramas' depth maps: {planes:.0} planes, {:.0}% sky on average\n",
            100.0 * sky
        ));
    }
    if let Some(e) = r
        .pano_pose_errors
        .filter(|e| e.recorded_m > 0.0 || e.corrected > 0)
    {
        out.push_str(&format!(
            "panoramas' pose error (RMS): {:.2} m / {:.2} deg as recorded, {:.2} m / {:.2} deg as corrected ({} of {} corrected)\n",
            e.recorded_m, e.recorded_deg, e.corrected_m, e.corrected_deg, e.corrected, r.panoramas
        ));
    }
    if let Some(f) = r.faults {
        out.push_str(&format!(
            "localiser faults: Student-t tails ({}), heading bias {} deg over {} s, accuracy claimed x{}, {:.0}% of fixes missing, attitude noise {} deg\n",
            f.student_t_dof.map_or("none".into(), |d| format!("{d} dof")),
            f.heading_bias_deg,
            f.heading_bias_s,
            f.claimed_factor,
            100.0 * f.dropout,
            f.attitude_deg
        ));
    }
    out
}

/// The destination's rows: the pipeline against the OSM-only highlight.
fn destination_rows(s: &Summary) -> String {
    let mut out = String::new();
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
    out
}

/// The judge's guidance rates, the drawn heading's error and the
/// registration rate.
fn guidance_rows(r: &Report) -> String {
    let s = &r.summary;
    let mut out = String::new();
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
            "way-ahead cue (no turn near)",
            s.way_ahead_cue_rate,
            s.way_ahead_out_of_view_frames,
        ),
        (
            "arrow head visible (gap in view)",
            s.arrow_head_visible_rate,
            s.arrow_head_frames,
        ),
        (
            "arrow seen, or its ghost (5-40 m)",
            s.arrow_seen_rate,
            s.arrow_seen_frames,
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

/// The legibility measures and the stereo depths.
fn legibility_rows(s: &Summary) -> String {
    let mut out = String::new();
    out.push_str("legibility (rendered frames)                        value   frames\n");
    let rows: [(&str, String, usize); 10] = [
        (
            "arrow length on screen, median px",
            num(s.arrow_length_px_median),
            s.arrow_frames,
        ),
        (
            "arrow length on screen, least px",
            num(s.arrow_length_px_min),
            s.arrow_frames,
        ),
        (
            "arrow pixels after occlusion, median",
            num(s.arrow_pixels_median),
            s.arrow_frames,
        ),
        (
            "arrow head wholly in frame",
            pct(s.arrow_head_in_frame_rate),
            s.arrow_frames,
        ),
        (
            "HUD contrast on white, least",
            num(s.hud_contrast_min),
            s.contrast_frames,
        ),
        (
            "label contrast on white, least",
            num(s.label_contrast_min),
            s.contrast_frames,
        ),
        (
            "alarm name contrast on white, least",
            num(s.alarm_label_contrast_min),
            s.contrast_frames,
        ),
        (
            "highlight cover of frame, most",
            pct(s.highlight_cover_max),
            s.destination_eligible,
        ),
        (
            "highlight alpha at that cover",
            num(s.highlight_alpha_at_cover_max),
            s.destination_eligible,
        ),
        (
            "highlight cover x alpha, most",
            num(s.highlight_opacity_max),
            s.destination_eligible,
        ),
    ];
    for (name, v, n) in rows {
        out.push_str(&format!("{name:<40} {v:>10} {n:>8}\n"));
    }
    if let Some(st) = &s.stereo {
        out.push_str(&format!(
            "stereo depth from disparity (m): arrow at true depth {} (error {}), HUD {}, alarm {}, label {} ({} frames)\n",
            num(st.arrow_true_depth_m_median),
            pct(st.arrow_depth_error_rel_median),
            num(st.hud_depth_m_median),
            num(st.alarm_depth_m_median),
            num(st.label_depth_m_median),
            st.frames
        ));
    }
    out
}
