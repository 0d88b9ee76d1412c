//! `wayglass render`, `wayglass stream` and `wayglass demo`.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use wayglass::camera::Intrinsics;
use wayglass::cloud::CloudOptions;
use wayglass::frame::LatLon;
use wayglass::map::Map;
use wayglass::overlay::{Background, Layer, Style};
use wayglass::panorama::Panorama;
use wayglass::pose::adapters::{read_poses, ModelTransform, PoseFormat, PoseLine};
use wayglass::pose::{read_pose_line, Pose};
use wayglass::register::RegisterOptions;
use wayglass::render::AdapterPreference;
use wayglass::route::Route;
use wayglass::session::{
    frame_file_name, frame_row, registration_row, Frame, PixelCounts, PreparedPano, Session,
    SessionConfig,
};
use wayglass::sim::synth::{prepare_synthetic, synth_along_route};
use wayglass::sim::synth::{SynthOptions, SynthScene};

use wayglass::session::setup;

use super::map_cmd::load_map;
use super::route_cmd::make_route;
use super::{write_output, Internal};

/// A walk along the route, made by the generator `eval` uses
/// (`sim::walk`), in place of a pose file.
#[derive(clap::Args, Clone, Copy)]
pub struct WalkArgs {
    /// Walk the route as a person does, looking ahead (see --walk-speed, --walk-hz; --look-arounds and --wrong-turns add eval's detours).
    #[arg(long)]
    pub walk: bool,
    /// With --walk, the walking speed, metres a second [default: 1.4].
    #[arg(long)]
    pub walk_speed: Option<f64>,
    /// With --walk, poses a second [default: 10].
    #[arg(long)]
    pub walk_hz: Option<f64>,
    /// With --walk, look around before and after each turn, glance back mid-stretch and look at the destination.
    #[arg(long)]
    pub look_arounds: bool,
    /// With --walk, pause at each turn and take a wrong turn into another arm and back.
    #[arg(long)]
    pub wrong_turns: bool,
}

impl WalkArgs {
    /// The walk's options, checked; `None` without `--walk` (its options
    /// without `--walk` are an error). A person's walk unless the detours
    /// are asked for.
    pub fn options(&self) -> Result<Option<wayglass::sim::walk::WalkOptions>> {
        walk_options(
            self.walk,
            (self.walk_speed, self.walk_hz),
            [
                (self.look_arounds, "--look-arounds"),
                (self.wrong_turns, "--wrong-turns"),
            ],
            wayglass::sim::walk::WalkOptions {
                look_arounds: self.look_arounds,
                wrong_turns: self.wrong_turns,
                ..Default::default()
            },
        )
    }

    /// The walk's poses along `route` (with whether each is measured),
    /// `None` without `--walk`.
    pub fn poses(
        &self,
        map: &wayglass::map::Map,
        route: &wayglass::route::Route,
    ) -> Result<Option<Vec<(wayglass::pose::Pose, bool)>>> {
        Ok(self.options()?.map(|options| {
            let centre = wayglass::sim::walk::destination_centre(map, route);
            wayglass::sim::walk::walk_poses_with(map, route, centre, &options)
        }))
    }
}

/// A walk's options: `base` with the pace and rate given, checked; `None`
/// without `--walk`, where any of its options (`flags`, each with whether
/// it was given) is an error.
pub fn walk_options(
    walk: bool,
    (speed_mps, rate_hz): (Option<f64>, Option<f64>),
    flags: [(bool, &str); 2],
    base: wayglass::sim::walk::WalkOptions,
) -> Result<Option<wayglass::sim::walk::WalkOptions>> {
    if !walk {
        let given = [
            (speed_mps.is_some(), "--walk-speed"),
            (rate_hz.is_some(), "--walk-hz"),
        ];
        if let Some((_, flag)) = given.into_iter().chain(flags).find(|(g, _)| *g) {
            bail!("{flag} needs --walk");
        }
        return Ok(None);
    }
    let options = wayglass::sim::walk::WalkOptions {
        speed_mps: speed_mps.unwrap_or(base.speed_mps),
        rate_hz: rate_hz.unwrap_or(base.rate_hz),
        ..base
    };
    options.validate().map_err(anyhow::Error::msg)?;
    Ok(Some(options))
}

/// The options `render`, `stream` and `demo` share.
#[derive(clap::Args)]
pub struct FrameArgs {
    /// Display profile: moverio-bt300, vuzix-m100, phone or custom:W,H,FX,FY,CX,CY.
    #[arg(long, default_value = "moverio-bt300")]
    pub display: String,
    /// One frame per eye, this interpupillary distance apart (metres; 0.063 if no value).
    #[arg(long, num_args = 0..=1, default_missing_value = "0.063")]
    pub stereo: Option<f64>,
    /// Background: see-through (alias transparent: the glasses' optics show the world), black (alias additive), virtual or image:PATH.
    #[arg(long, default_value = "see-through")]
    pub background: String,
    /// Layers to draw, comma-separated: arrow, contour, alarm, highlight, hud (or all).
    #[arg(long, default_value = "all")]
    pub layers: String,
    /// Style file (TOML or JSON).
    #[arg(long)]
    pub style: Option<PathBuf>,
    /// Adapter preference: gpu (a GPU if any, else the CPU's) or cpu.
    #[arg(long, default_value = "gpu")]
    pub adapter: String,
}

/// Where a route comes from.
#[derive(clap::Args)]
pub struct RouteSource {
    /// The route (GeoJSON as `wayglass route` writes it, GPX or OSRM).
    #[arg(long, conflicts_with_all = ["from", "to"])]
    pub route: Option<PathBuf>,
    /// Start of a computed route, LAT,LON.
    #[arg(long)]
    pub from: Option<wayglass::frame::LatLon>,
    /// Destination building of a computed route.
    #[arg(long)]
    pub to: Option<String>,
}

/// `--adapter`: gpu or cpu.
pub fn parse_adapter(s: &str) -> Result<AdapterPreference> {
    Ok(setup::parse_adapter(s)?)
}

pub fn load_style(path: Option<&Path>) -> Result<Style> {
    Ok(setup::load_style(path)?)
}

impl FrameArgs {
    /// The options as the library's [`setup::FrameSpec`].
    pub fn spec(&self) -> setup::FrameSpec {
        setup::FrameSpec {
            display: self.display.clone(),
            stereo: self.stereo,
            background: self.background.clone(),
            layers: self.layers.clone(),
            style: self.style.clone(),
            adapter: self.adapter.clone(),
        }
    }
}

pub fn session_config(a: &FrameArgs) -> Result<SessionConfig> {
    Ok(a.spec().config()?)
}

pub fn load_route(map: &Map, src: &RouteSource) -> Result<Route> {
    Ok(setup::load_route(
        map,
        src.route.as_deref(),
        src.from,
        src.to.as_deref(),
    )?)
}

/// Panorama folders: each given folder, or its `pano_*` subfolders.
fn pano_dirs(dirs: &[PathBuf]) -> Result<Vec<PathBuf>> {
    Ok(setup::pano_dirs(dirs)?)
}

/// The panoramas prepared and, with `keep`, the panoramas themselves (to
/// register camera frames against), in the same order.
fn load_panos(
    map: &Map,
    dirs: &[PathBuf],
    keep: bool,
) -> Result<(Vec<PreparedPano>, Vec<Arc<Panorama>>)> {
    let loaded = setup::load_panos(map, dirs)?;
    for w in &loaded.warnings {
        eprintln!("wayglass: warning: {w}");
    }
    let kept = if keep { loaded.panoramas } else { Vec::new() };
    Ok((loaded.prepared, kept))
}

/// `render`'s and `stream`'s session: the panoramas of the scene store at
/// `scenes` (within the config's panorama radius of the route) where one
/// is given, else those of the folders `dirs`, prepared now ([`load_panos`],
/// keeping the panoramas themselves where `register` asks for the camera,
/// which is then registered against them).
fn open_session<'a>(
    (map, route): (&'a Map, &'a Route),
    config: SessionConfig,
    register: Option<RegisterOptions>,
    (scenes, osm, dirs): (Option<&str>, Option<&Path>, &[PathBuf]),
) -> Result<Session<'a>> {
    let (panos, panoramas) = match scenes {
        Some(url) => (
            scenes_near(url, osm, map, route, config.pano_radius_m)?,
            Vec::new(),
        ),
        None => load_panos(map, dirs, register.is_some())?,
    };
    let mut session = Session::new(map, route, &panos, config)?;
    if let Some(options) = register {
        session.enable_registration(panoramas, options)?;
    }
    Ok(session)
}

/// The prepared scenes of the store at `url` within `radius_m` of the
/// route, for the map read from `osm`.
pub fn scenes_near(
    url: &str,
    osm: Option<&Path>,
    map: &Map,
    route: &wayglass::route::Route,
    radius_m: f64,
) -> Result<Vec<PreparedPano>> {
    let store = wayglass::store::Store::open(url)?;
    let sha = setup::map_sha256(osm)?;
    wayglass::scenes::io::load_near(&store, map, &sha, &route.points_enu, radius_m)
        .map_err(scenes_error)
}

/// A scene store's error: one that may pass on retry (the store
/// unreachable) exits 1, the others (stale, corrupt, missing) 2.
pub fn scenes_error(e: wayglass::scenes::io::LoadError) -> anyhow::Error {
    match e {
        wayglass::scenes::io::LoadError::Store(s) => super::prepare_cmd::store_error(s),
        e => e.into(),
    }
}

/// A pose file's poses (in its format, through the model transform if one
/// is given).
fn read_pose_input(path: &Path, map: &Map, transform: Option<&Path>) -> Result<Vec<PoseLine>> {
    let text = wayglass::limits::read_text(path, wayglass::limits::MAX_POSES_BYTES, "poses")?;
    let t = match transform {
        Some(p) => Some(
            ModelTransform::from_json(&wayglass::limits::read_text(
                p,
                wayglass::limits::MAX_TRANSFORM_BYTES,
                "a model transform",
            )?)
            .with_context(|| p.display().to_string())?,
        ),
        None => None,
    };
    read_poses(&text, PoseFormat::of_path(path), &map.frame, t.as_ref())
        .with_context(|| path.display().to_string())
}

fn save_frame(dir: &Path, index: usize, f: &Frame) -> Result<Vec<String>> {
    let mut names = Vec::new();
    for (eye, img) in &f.images {
        let name = frame_file_name(index, *eye);
        img.save(dir.join(&name))
            .map_err(|e| Internal(format!("cannot write {}: {e}", dir.join(&name).display())))?;
        names.push(name);
    }
    Ok(names)
}

#[derive(clap::Args)]
pub struct RenderArgs {
    /// The OSM extract: .osm.pbf, .osm, .osm.gz or .osm.bz2 (told by its content); default: the embedded Helsinki sample.
    #[arg(long)]
    pub osm: Option<PathBuf>,
    #[command(flatten)]
    pub route: RouteSource,
    /// Poses: JSON Lines, CSV, COLMAP images.txt or NVM (by file name); or --walk.
    #[arg(long, conflicts_with = "walk")]
    pub poses: Option<PathBuf>,
    #[command(flatten)]
    pub walk: WalkArgs,
    /// The model-to-map similarity (JSON) for COLMAP and NVM poses.
    #[arg(long)]
    pub model_transform: Option<PathBuf>,
    /// Panorama folders (or folders of pano_* folders).
    #[arg(long = "pano")]
    pub panos: Vec<PathBuf>,
    /// Load the panoramas prepared in this scene store (a folder, file:///ABS/PATH or s3://BUCKET/PREFIX, as `wayglass prepare` or `batch reduce` wrote it) instead of preparing them: those within the panorama radius of the route.
    #[arg(long, conflicts_with_all = ["panos", "camera"])]
    pub scenes: Option<String>,
    /// The glasses' camera frames: DIR/camera_NNNNNN.png for pose NNNNNN (numbered from 0 in the file), the camera calibrated to the display (its field of view at the image's size). Each is registered against the nearest --pano panorama, and the pose filter takes the heading it measures in. A pose without one is drawn as it is.
    #[arg(long)]
    pub camera: Option<PathBuf>,
    /// With --camera, the registration's parameters as JSON (RegisterOptions' fields, the full pose's under "pose"; a field left out keeps its default): '{"method": "pose"}' measures the full pose; '{"reference_sigma_m": 0.2, "reference_sigma_deg": 0.2}' says the panoramas are where they claim to be (survey grade; the default weighs them as Street View's, 0.6 m and 0.7 degrees); --register-position-step-m applies over it.
    #[arg(long)]
    pub register_options: Option<String>,
    /// With --camera, search the ground position too, from this step in metres down to a quarter of it (0: the position as the filter gives it; the default: --register-options' position_search_m, 0 unless it says).
    #[arg(long)]
    pub register_position_step_m: Option<f64>,
    #[command(flatten)]
    pub frame: FrameArgs,
    /// The folder to write.
    #[arg(long)]
    pub out: PathBuf,
}

/// The registration options `--camera`, `--register-options` and
/// `--register-position-step-m` ask for (`None` without `--camera`),
/// checked.
fn camera_options(
    camera: bool,
    options_json: Option<&str>,
    position_step_m: Option<f64>,
    panos: &[PathBuf],
) -> Result<Option<RegisterOptions>> {
    let options = registration_options(
        "--camera",
        camera,
        RegisterOptions::default(),
        options_json,
        position_step_m,
    )?;
    if options.is_some() && panos.is_empty() {
        bail!("--camera needs --pano panoramas to register its frames against");
    }
    Ok(options)
}

/// The registration's options a command's flags ask for, checked: `None`
/// unless `enabled` (by `flag`: `--register`, `--camera`); else `base`
/// with `--register-options`' JSON laid over it and
/// `--register-position-step-m` over that. Either flag without `flag`,
/// a step out of 0..=5 metres or an option out of its range is an error.
pub(super) fn registration_options(
    flag: &str,
    enabled: bool,
    base: RegisterOptions,
    options_json: Option<&str>,
    position_step_m: Option<f64>,
) -> Result<Option<RegisterOptions>> {
    if let Some(step_m) = position_step_m {
        if !(0.0..=5.0).contains(&step_m) {
            bail!("--register-position-step-m {step_m} is out of range 0..=5 metres");
        }
    }
    if !enabled {
        if position_step_m.is_some_and(|m| m > 0.0) {
            bail!("--register-position-step-m needs {flag}");
        }
        if options_json.is_some() {
            bail!("--register-options needs {flag}");
        }
        return Ok(None);
    }
    let mut options = base;
    if let Some(json) = options_json {
        options = over_options(options, json).context("--register-options")?;
    }
    if let Some(step_m) = position_step_m {
        options.position_search_m = step_m;
    }
    options.validate().context("--register-options")?;
    Ok(Some(options))
}

/// `base` with the fields `json` (an object of `RegisterOptions`' fields,
/// the full pose's under `pose`) sets, each one over the base's.
pub(super) fn over_options(base: RegisterOptions, json: &str) -> Result<RegisterOptions> {
    fn merge(into: &mut serde_json::Value, from: serde_json::Value) {
        match (into, from) {
            (serde_json::Value::Object(a), serde_json::Value::Object(b)) => {
                for (k, v) in b {
                    match a.get_mut(&k) {
                        Some(slot) => merge(slot, v),
                        None => {
                            a.insert(k, v);
                        }
                    }
                }
            }
            (slot, v) => *slot = v,
        }
    }
    let given: serde_json::Value = serde_json::from_str(json)?;
    if !given.is_object() {
        bail!("not a JSON object");
    }
    let mut value = serde_json::to_value(base)?;
    merge(&mut value, given);
    Ok(serde_json::from_value(value)?)
}

/// A camera frame read for registration, with the display's intrinsics at
/// its size, or why it cannot be used.
fn read_camera_frame(
    path: &Path,
    display_k: &Intrinsics,
) -> std::result::Result<(Intrinsics, image::RgbImage), String> {
    let img = wayglass::limits::read_image(path)
        .map_err(|e| e.to_string())?
        .into_rgb8();
    Ok((display_k.scaled_to_width(img.width()), img))
}

pub fn run_render(a: &RenderArgs) -> Result<()> {
    let config = session_config(&a.frame)?;
    let register = camera_options(
        a.camera.is_some(),
        a.register_options.as_deref(),
        a.register_position_step_m,
        &a.panos,
    )?;
    if let Some(dir) = &a.camera {
        if !dir.is_dir() {
            bail!("--camera {}: no such folder", dir.display());
        }
    }
    let display_k = config.display.intrinsics();
    let (map, _) = load_map(a.osm.as_deref())?;
    let route = load_route(&map, &a.route)?;
    // The pose source's name in warnings: the file, or the walk.
    let (poses, source) = match (&a.poses, a.walk.poses(&map, &route)?) {
        (_, Some(walk)) => (
            walk.into_iter()
                .enumerate()
                .map(|(i, (p, _))| (i + 1, Ok(p)))
                .collect(),
            "the walk".to_owned(),
        ),
        (Some(file), None) => (
            read_pose_input(file, &map, a.model_transform.as_deref())?,
            file.display().to_string(),
        ),
        (None, None) => bail!("give --poses FILE or --walk"),
    };
    if poses.is_empty() {
        bail!("{source}: no poses");
    }
    let mut session = open_session(
        (&map, &route),
        config,
        register,
        (a.scenes.as_deref(), a.osm.as_deref(), &a.panos),
    )?;
    std::fs::create_dir_all(&a.out)
        .map_err(|e| Internal(format!("cannot create {}: {e}", a.out.display())))?;
    eprintln!("wayglass: rendering on {}", session.adapter());
    let bar = indicatif::ProgressBar::new(poses.len() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} frames ({per_sec}, eta {eta})",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let mut lines = String::new();
    let mut written = 0;
    for (index, (line, pose)) in poses.iter().enumerate() {
        bar.inc(1);
        let pose = match pose {
            Ok(p) => p,
            Err(e) => {
                bar.suspend(|| eprintln!("wayglass: warning: {source}:{line}: skipped: {e}"));
                lines.push_str(&format!(
                    "{}\n",
                    serde_json::json!({"frame": index, "line": line, "skipped": e})
                ));
                continue;
            }
        };
        // The camera's frame for this pose, if there is one: one that
        // cannot be read is a warning, and the pose is drawn without it.
        let camera_frame = match &a.camera {
            Some(dir) => {
                let path = dir.join(format!("camera_{index:06}.png"));
                path.exists().then(|| read_camera_frame(&path, &display_k))
            }
            None => None,
        };
        let camera = match &camera_frame {
            Some(Ok((k, img))) => Some((img, k)),
            _ => None,
        };
        // Offline: frames.jsonl says how many pixels the highlight and the
        // arrow cover.
        let result = session.frame_observed(pose, camera, &mut PixelCounts::all());
        match result {
            Ok(f) => {
                let mut v = frame_row(index, pose, &f, &map.frame);
                v["registration"] = match &camera_frame {
                    Some(Err(e)) => {
                        bar.suspend(|| eprintln!("wayglass: warning: {e}; drawn without it"));
                        serde_json::json!({ "refused": e })
                    }
                    _ => registration_row(&f),
                };
                v["files"] = serde_json::json!(save_frame(&a.out, index, &f)?);
                lines.push_str(&format!("{v}\n"));
                written += 1;
            }
            Err(wayglass::session::FrameError::Render(e)) => {
                return Err(Internal(e.to_string()).into())
            }
            Err(e) => {
                bar.suspend(|| eprintln!("wayglass: warning: {source}:{line}: skipped: {e}"));
                lines.push_str(&format!("{}\n", serde_json::json!({"frame": index, "line": line, "t": pose.t, "skipped": e.to_string()})));
            }
        }
    }
    bar.finish_and_clear();
    write_output(&a.out.join("frames.jsonl"), lines.as_bytes())?;
    eprintln!(
        "wrote {written} of {} frames to {}",
        poses.len(),
        a.out.display()
    );
    Ok(())
}

#[derive(clap::Args)]
pub struct StreamArgs {
    /// The OSM extract: .osm.pbf, .osm, .osm.gz or .osm.bz2 (told by its content); default: the embedded Helsinki sample.
    #[arg(long)]
    pub osm: Option<PathBuf>,
    #[command(flatten)]
    pub route: RouteSource,
    /// Panorama folders (or folders of pano_* folders).
    #[arg(long = "pano")]
    pub panos: Vec<PathBuf>,
    /// Load the panoramas prepared in this scene store (a folder, file:///ABS/PATH or s3://BUCKET/PREFIX, as `wayglass prepare` or `batch reduce` wrote it) instead of preparing them: those within the panorama radius of the route.
    #[arg(long, conflicts_with_all = ["panos", "camera"])]
    pub scenes: Option<String>,
    /// Register the glasses' camera frames: a pose line may name its frame, "camera": "PATH" (PNG or JPEG; the camera calibrated to the display, its field of view at the image's size), registered against the nearest --pano panorama; the pose filter takes the heading it measures in.
    #[arg(long)]
    pub camera: bool,
    /// With --camera, the registration's parameters as JSON (RegisterOptions' fields, the full pose's under "pose"; a field left out keeps its default): '{"method": "pose"}' measures the full pose; '{"reference_sigma_m": 0.2, "reference_sigma_deg": 0.2}' says the panoramas are where they claim to be (survey grade; the default weighs them as Street View's, 0.6 m and 0.7 degrees); --register-position-step-m applies over it.
    #[arg(long)]
    pub register_options: Option<String>,
    /// With --camera, search the ground position too, from this step in metres down to a quarter of it (0: the position as the filter gives it; the default: --register-options' position_search_m, 0 unless it says).
    #[arg(long)]
    pub register_position_step_m: Option<f64>,
    #[command(flatten)]
    pub frame: FrameArgs,
    /// Draw the walk's poses instead of reading pose lines from stdin (for tests and previews: the frames come as fast as they are drawn).
    #[command(flatten)]
    pub walk: WalkArgs,
    /// PNG frames instead of raw RGBA.
    #[arg(long)]
    pub png: bool,
    /// Hand raw frames to the stdout pipe by reference (Linux: vmsplice) instead of copying them in: a 1280 x 720 frame passes in 0.4 ms instead of 2-3. The reader must read the pipe (`read`), not move its pages on (`splice`, as `pv` does): a frame's memory is drawn into again once the pipe's reader has read past it. Elsewhere (a file, another system, --png) frames are written.
    #[arg(long, conflicts_with = "png")]
    pub zero_copy: bool,
    /// Write where each frame's time went to this file, one JSON line per frame: `frame`, `frame_ms` (pose line read to frame handed to the writer thread, which writes it to stdout while the next is drawn), `pose_ms` (parsing the line), `write_ms` (waiting for the writer to take it: the frame before still being written), and per eye `scene_ms`, `upload_ms`, `encode_ms`, `gpu_ms`, `readback_ms` (and `passes` with --profile-passes).
    #[arg(long)]
    pub profile: Option<PathBuf>,
    /// With --profile, time each render pass alone (submitted and waited for one by one: slower frames, but each pass's cost).
    #[arg(long, requires = "profile")]
    pub profile_passes: bool,
    /// Prepare every --pano panorama before the first frame (as render does; --camera does so too). Without it, a worker thread prepares the panoramas as the walk reaches them, at most --resident at once, and frames never wait for one.
    #[arg(long)]
    pub all_panoramas: bool,
    /// Most panoramas held prepared at once (without --all-panoramas): those near the walker, then those along the route ahead.
    #[arg(long, default_value_t = 4, value_parser = clap::value_parser!(u32).range(1..=64))]
    pub resident: u32,
    /// How far along the route ahead of the walker panoramas are prepared before they are needed, metres (without --all-panoramas).
    #[arg(long, default_value_t = 40.0)]
    pub prefetch_m: f64,
}

pub fn run_stream(a: &StreamArgs) -> Result<()> {
    let mut config = session_config(&a.frame)?;
    config.profile_passes = a.profile_passes;
    let mut profile = match &a.profile {
        Some(path) => Some(std::io::BufWriter::new(
            std::fs::File::create(path)
                .with_context(|| format!("cannot write {}", path.display()))?,
        )),
        None => None,
    };
    let register = camera_options(
        a.camera,
        a.register_options.as_deref(),
        a.register_position_step_m,
        &a.panos,
    )?;
    let (map, _) = load_map(a.osm.as_deref())?;
    let route = load_route(&map, &a.route)?;
    let walk: Option<Vec<wayglass::pose::Pose>> = a
        .walk
        .poses(&map, &route)?
        .map(|v| v.into_iter().map(|(p, _)| p).collect());
    if !(a.prefetch_m.is_finite() && a.prefetch_m >= 0.0) {
        bail!("--prefetch-m {} is not a distance", a.prefetch_m);
    }
    let dirs = pano_dirs(&a.panos)?;
    if register.is_none() && !a.all_panoramas && (!dirs.is_empty() || a.scenes.is_some()) {
        // Panoramas as the walk reaches them, off the frame loop.
        let source: Box<dyn wayglass::session::feed::PanoramaSource + '_> = match &a.scenes {
            Some(url) => Box::new(
                wayglass::scenes::io::StoreSource::new(
                    wayglass::store::Store::open(url)?,
                    &map,
                    &setup::map_sha256(a.osm.as_deref())?,
                )
                .map_err(scenes_error)?,
            ),
            None => {
                let (source, warnings) = wayglass::session::feed::FolderSource::new(&map, dirs)?;
                for w in warnings {
                    eprintln!("wayglass: warning: {w}");
                }
                Box::new(source)
            }
        };
        let options = wayglass::session::feed::FeedOptions {
            resident: a.resident as usize,
            ahead_m: a.prefetch_m,
            radius_m: config.pano_radius_m,
            virtual_view: config.background == wayglass::overlay::Background::Virtual,
            ..wayglass::session::feed::FeedOptions::default()
        };
        let renderer = Session::open_renderer(&config)?;
        return std::thread::scope(|scope| {
            let feed = wayglass::session::feed::PanoramaFeed::start(
                scope,
                &map,
                &route,
                source.as_ref(),
                config.style.clone(),
                options,
            );
            let mut session = Session::with_feed(&map, &route, feed, config, renderer);
            // The first panoramas (at the route's start) before the first
            // frame, as a stream that starts with all its panoramas would.
            session.wait_for_panoramas(std::time::Duration::from_secs(60));
            let result = stream_frames(a, &map, walk.as_deref(), &mut session, profile.as_mut());
            if let Some(report) = session.feed_report() {
                let mut ms: Vec<f64> = report.prepared_ms.iter().map(|p| p.1).collect();
                ms.sort_by(f64::total_cmp);
                let mut scene_ms = report.scenes_ms.clone();
                scene_ms.sort_by(f64::total_cmp);
                let median = |v: &[f64]| v.get(v.len() / 2).copied().unwrap_or(0.0);
                eprintln!(
                    "wayglass: {} panoramas prepared off the frame loop (median {:.0} ms), {} scenes assembled (median {:.0} ms)",
                    ms.len(),
                    median(&ms),
                    scene_ms.len(),
                    median(&scene_ms)
                );
                for (i, why) in report.failed {
                    eprintln!("wayglass: warning: panorama {i} not used: {why}");
                }
            }
            result
        });
    }
    let mut session = open_session(
        (&map, &route),
        config,
        register,
        (a.scenes.as_deref(), a.osm.as_deref(), &a.panos),
    )?;
    stream_frames(a, &map, walk.as_deref(), &mut session, profile.as_mut())
}

/// `stream`'s loop: a frame per pose line on stdin, to stdout.
fn stream_frames(
    a: &StreamArgs,
    map: &Map,
    walk: Option<&[wayglass::pose::Pose]>,
    session: &mut Session<'_>,
    profile: Option<&mut std::io::BufWriter<std::fs::File>>,
) -> Result<()> {
    let display_k = session.config.display.intrinsics();
    let (w, h) = (display_k.width, display_k.height);
    let eyes = session.config.eyes().len();
    eprintln!(
        "wayglass: streaming {w} x {h} {} frames ({} per pose) on {}",
        if a.png { "PNG" } else { "RGBA" },
        eyes,
        session.adapter()
    );
    // Two frames in flight: a writer thread writes one frame to stdout
    // while this thread draws the next (when the next pose line is there:
    // a display pipeline that sends poses ahead), and hands the written
    // images back to be drawn into again.
    let png = a.png;
    let zero_copy = a.zero_copy;
    if zero_copy && !cfg!(target_os = "linux") {
        eprintln!("wayglass: warning: --zero-copy needs Linux; the frames are written");
    }
    std::thread::scope(|scope| -> Result<()> {
        let (to_writer, frames) = std::sync::mpsc::sync_channel::<Vec<image::RgbaImage>>(0);
        let (give_back, written) = std::sync::mpsc::channel::<Vec<image::RgbaImage>>();
        let writer =
            scope.spawn(move || super::frame_out::write_stream(frames, give_back, png, zero_copy));
        let drawn = draw_stream(a, map, walk, session, profile, &to_writer, &written, eyes);
        // The writer ends when its channel closes; a write error ended it
        // sooner (and so the frames' hand-off), and is the one to report.
        drop(to_writer);
        let wrote = writer
            .join()
            .map_err(|_| Internal("the stream's writer thread panicked".into()))?;
        wrote.and(drawn)
    })
}

/// `stream`'s frame loop: a frame per pose line, handed to the writer
/// (`to_writer`), whose written images come back on `written`. Stops
/// early, with `Ok`, when the writer has stopped (its error is the one to
/// report).
#[allow(clippy::too_many_arguments)]
fn draw_stream(
    a: &StreamArgs,
    map: &Map,
    walk: Option<&[wayglass::pose::Pose]>,
    session: &mut Session<'_>,
    mut profile: Option<&mut std::io::BufWriter<std::fs::File>>,
    to_writer: &std::sync::mpsc::SyncSender<Vec<image::RgbaImage>>,
    written: &std::sync::mpsc::Receiver<Vec<image::RgbaImage>>,
    eyes: usize,
) -> Result<()> {
    let display_k = session.config.display.intrinsics();
    let blank = image::RgbaImage::new(display_k.width, display_k.height);
    let blanks = || vec![blank.clone(); eyes];
    // Pose lines from stdin, or the walk's poses written as pose lines
    // (one loop for both).
    let stdin = std::io::stdin();
    let lines: Box<dyn Iterator<Item = std::io::Result<Result<String, String>>>> = match walk {
        Some(poses) => Box::new(poses.iter().map(|p| Ok(Ok(walk_line(p))))),
        None => Box::new(
            wayglass::limits::BoundedLines::new(stdin.lock(), wayglass::limits::MAX_LINE_BYTES)
                .map(|l| l.map(|l| l.into_text())),
        ),
    };
    for (i, line) in lines.enumerate() {
        let started = std::time::Instant::now();
        session.recycle_images(written.try_iter().flatten());
        // Blank lines are not pose lines: no frame. Every other line gives
        // one frame per eye, a blank one when the line cannot be used.
        let line = match line.context("cannot read stdin")? {
            Ok(t) if t.trim().is_empty() => continue,
            Ok(t) => t,
            Err(why) => {
                eprintln!(
                    "wayglass: warning: stdin:{}: {why}; sent a blank frame",
                    i + 1
                );
                if to_writer.send(blanks()).is_err() {
                    return Ok(());
                }
                continue;
            }
        };
        // The camera frame the line names, with --camera: one that cannot
        // be read is a warning, and the pose is drawn without it.
        let camera_frame = a
            .camera
            .then(|| serde_json::from_str::<serde_json::Value>(&line).ok())
            .flatten()
            .and_then(|v| v.get("camera")?.as_str().map(PathBuf::from))
            .and_then(|path| match read_camera_frame(&path, &display_k) {
                Ok(frame) => Some(frame),
                Err(e) => {
                    eprintln!("wayglass: warning: stdin:{}: {e}; drawn without it", i + 1);
                    None
                }
            });
        let pose = read_pose_line(&line, &map.frame).map_err(|e| e.to_string());
        let pose_ms = ms_since(started);
        // Each eye goes to the writer as soon as it is read back: in
        // stereo the left eye is written while the right is drawn.
        let mut handed = 0;
        let mut writer_gone = false;
        let mut hand = |_eye, img| {
            handed += 1;
            writer_gone |= to_writer.send(vec![img]).is_err();
        };
        let frame = pose.and_then(|p| {
            let camera = camera_frame.as_ref().map(|(k, img)| (img, k));
            session
                .frame_handed(&p, camera, &mut hand)
                .map_err(|e| e.to_string())
        });
        let handed_started = std::time::Instant::now();
        let timings = match frame {
            Ok(mut f) => std::mem::take(&mut f.timings),
            Err(e) => {
                // One frame per eye per pose line, always: transparent
                // ones for the eyes not sent.
                eprintln!(
                    "wayglass: warning: stdin:{}: {e}; sent a blank frame",
                    i + 1
                );
                let rest = vec![blank.clone(); eyes.saturating_sub(handed)];
                writer_gone |= to_writer.send(rest).is_err();
                Vec::new()
            }
        };
        if writer_gone {
            return Ok(());
        }
        if let Some(p) = profile.as_mut() {
            let row = serde_json::json!({
                "frame": i,
                "frame_ms": ms_since(started),
                "pose_ms": pose_ms,
                "write_ms": ms_since(handed_started),
                "eyes": timings,
            });
            writeln!(p, "{row}").context("cannot write the profile")?;
        }
    }
    if let Some(p) = profile {
        p.flush().context("cannot write the profile")?;
    }
    Ok(())
}

/// A walk's pose as a pose line (ENU, its rotation as a quaternion, so
/// that it reads back exactly).
fn walk_line(p: &wayglass::pose::Pose) -> String {
    let q = p.world_from_camera;
    serde_json::json!({
        "t": p.t,
        "e": p.pos_enu.x,
        "n": p.pos_enu.y,
        "height": p.pos_enu.z,
        "q_world_from_camera": [q.w, q.x, q.y, q.z],
    })
    .to_string()
}

fn ms_since(t: std::time::Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// The demo walk: along the route every 3 m, looking along it, with a
/// look-around (heading swept from 100 degrees left to 100 degrees right)
/// 10 m before the first turn.
pub fn demo_poses(route: &Route) -> Vec<Pose> {
    let mut poses = Vec::new();
    let mut t = 0.0;
    let first_turn = route.turns.first().map(|t| t.distance_m - 10.0);
    let mut s = 0.0;
    let mut looked = false;
    while s <= route.length_m() {
        let p = route.point_at(s);
        let h = route.bearing_at(s);
        poses.push(Pose::from_angles(t, p, 1.6, h, -4.0, 0.0));
        t += 1.0;
        if let Some(ft) = first_turn {
            if !looked && s >= ft {
                looked = true;
                for k in 0..=10 {
                    let dh = -100.0 + 20.0 * k as f64;
                    poses.push(Pose::from_angles(t, p, 1.6, h + dh, -4.0, 0.0));
                    t += 0.5;
                }
            }
        }
        s += 3.0;
    }
    poses
}

#[derive(clap::Args)]
pub struct DemoArgs {
    /// The folder to write.
    #[arg(long, default_value = "out/demo")]
    pub out: PathBuf,
    /// Load the route's panoramas from this scene store (as `wayglass prepare` or `batch reduce` wrote it) instead of ray-casting and preparing synthetic ones.
    #[arg(long)]
    pub scenes: Option<String>,
    #[command(flatten)]
    pub frame: FrameArgs,
}

pub const DEMO_FROM: LatLon = LatLon::new(60.17100, 24.94210);
pub const DEMO_TO: &str = "Ateneum";

pub fn run_demo(a: &DemoArgs) -> Result<()> {
    let t0 = Instant::now();
    let mut config = session_config(&a.frame)?;
    let (map, _) = load_map(None)?;
    let route = make_route(&map, Some(DEMO_FROM), Some(DEMO_TO), None, None)?;
    eprintln!(
        "demo: {:.0} m from the station ({DEMO_FROM}) to {DEMO_TO}, {} turns",
        route.length_m(),
        route.turns.len()
    );
    std::fs::create_dir_all(&a.out)
        .map_err(|e| Internal(format!("cannot create {}: {e}", a.out.display())))?;
    let panos = match &a.scenes {
        Some(url) => {
            let panos = scenes_near(url, None, &map, &route, config.pano_radius_m)?;
            eprintln!(
                "demo: {} prepared scenes from {url} ({:.1} s)",
                panos.len(),
                t0.elapsed().as_secs_f64()
            );
            panos
        }
        None => {
            // Synthetic street view every 12 m along the route.
            let scene = SynthScene::from_map(&map);
            let synth = synth_along_route(&map, &scene, &route, 12.0, &SynthOptions::default());
            let panos = prepare_synthetic(&map, &synth, &CloudOptions::default())?;
            eprintln!(
                "demo: {} synthetic panoramas ({:.1} s)",
                panos.len(),
                t0.elapsed().as_secs_f64()
            );
            panos
        }
    };
    let poses = demo_poses(&route);
    let mut sheet_tiles: Vec<(String, image::RgbaImage)> = Vec::new();
    let backgrounds = [
        ("see-through", Background::Transparent),
        ("virtual", Background::Virtual),
    ];
    let mut renderer = None;
    for (mode, bg) in backgrounds {
        config.background = bg;
        let mut session = match renderer.take() {
            Some(r) => Session::with_renderer(&map, &route, &panos, config.clone(), r),
            None => Session::new(&map, &route, &panos, config.clone())?,
        };
        if mode == "see-through" {
            eprintln!("demo: rendering on {}", session.adapter());
        }
        let dir = a.out.join(mode);
        for d in [dir.clone(), a.out.join("see-through-preview")] {
            std::fs::create_dir_all(&d)
                .map_err(|e| Internal(format!("cannot create {}: {e}", d.display())))?;
        }
        let mut lines = String::new();
        let pick = |i: usize| i % 6 == 0;
        for (i, pose) in poses.iter().enumerate() {
            let f = session.frame_observed(pose, None, &mut PixelCounts::all())?;
            let mut v = frame_row(i, pose, &f, &map.frame);
            v["files"] = serde_json::json!(save_frame(&dir, i, &f)?);
            if mode == "see-through" {
                // Beside them, each composited on grey: what a person can
                // look at.
                let preview = a.out.join("see-through-preview");
                for (eye, img) in &f.images {
                    let name = frame_file_name(i, *eye);
                    preview_on_grey(img)
                        .save(preview.join(&name))
                        .map_err(|e| {
                            Internal(format!(
                                "cannot write {}: {e}",
                                preview.join(&name).display()
                            ))
                        })?;
                }
            }
            lines.push_str(&format!("{v}\n"));
            let interesting =
                f.layers_drawn.contains(Layer::Alarm) || f.layers_drawn.contains(Layer::Highlight);
            if pick(i) || (interesting && i % 3 == 0) {
                sheet_tiles.push((
                    format!(
                        "#{i} {mode} · {}\n{}",
                        f.guidance.state.name(),
                        f.instruction.as_deref().unwrap_or("")
                    ),
                    f.images[0].1.clone(),
                ));
            }
        }
        write_output(&dir.join("frames.jsonl"), lines.as_bytes())?;
        renderer = session.into_renderer();
    }
    let sheet = contact_sheet(&sheet_tiles, 6, 320);
    sheet
        .save(a.out.join("contact_sheet.png"))
        .map_err(|e| Internal(format!("cannot write the contact sheet: {e}")))?;
    eprintln!(
        "demo: {} poses x 2 modes, contact sheet {} in {:.1} s",
        poses.len(),
        a.out.join("contact_sheet.png").display(),
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}

/// The neutral grey see-through frames are shown on (previews, the
/// contact sheet).
pub const PREVIEW_GREY: image::Rgba<u8> = image::Rgba([72, 76, 82, 255]);

/// A see-through frame as a person can look at it: composited over
/// [`PREVIEW_GREY`] (opened alone, white text on nothing is unreadable).
pub fn preview_on_grey(img: &image::RgbaImage) -> image::RgbaImage {
    let mut under = image::RgbaImage::from_pixel(img.width(), img.height(), PREVIEW_GREY);
    image::imageops::overlay(&mut under, img, 0, 0);
    under
}

/// Tiles on a neutral grey (so that see-through frames show), in rows of
/// `cols`, each `tile_w` wide, each with its caption's lines (split at
/// `\n`) under it in a dark band.
pub fn contact_sheet(
    tiles: &[(String, image::RgbaImage)],
    cols: usize,
    tile_w: u32,
) -> image::RgbaImage {
    let Some((_, first)) = tiles.first() else {
        return image::RgbaImage::new(1, 1);
    };
    let cols = cols.max(1);
    let tile_h =
        (tile_w as f64 * first.height() as f64 / first.width().max(1) as f64).round() as u32;
    let lines = tiles
        .iter()
        .map(|(c, _)| c.lines().count())
        .max()
        .unwrap_or(0) as u32;
    let line_h = 15u32;
    let band = lines * line_h + if lines > 0 { 6 } else { 0 };
    let cell_h = tile_h + band;
    let rows = tiles.len().div_ceil(cols);
    let mut sheet = image::RgbaImage::from_pixel(
        cols as u32 * tile_w,
        rows as u32 * cell_h,
        image::Rgba([28, 30, 34, 255]),
    );
    let fonts = wayglass::render::text::Fonts::shipped();
    for (k, (caption, img)) in tiles.iter().enumerate() {
        let small =
            image::imageops::resize(img, tile_w, tile_h, image::imageops::FilterType::Triangle);
        let (x, y) = (
            (k % cols) as i64 * tile_w as i64,
            (k / cols) as i64 * cell_h as i64,
        );
        image::imageops::replace(&mut sheet, &preview_on_grey(&small), x, y);
        let items: Vec<wayglass::render::text::TextItem> = caption
            .lines()
            .enumerate()
            .map(|(i, l)| wayglass::render::text::TextItem {
                text: l.to_string(),
                origin_px: [
                    x as f32 + 5.0,
                    (y as u32 + tile_h + 3 + (i as u32 + 1) * line_h - 3) as f32,
                ],
                size_px: 12.0,
                colour: [0.92, 0.93, 0.95, 1.0],
                weight: if i == 0 {
                    wayglass::render::text::Weight::Bold
                } else {
                    wayglass::render::text::Weight::Regular
                },
            })
            .collect();
        wayglass::render::text::paint(&mut sheet, &fonts, &items);
    }
    sheet
}
