//! `wayglass eval`.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use wayglass::camera::DisplayProfile;
use wayglass::eval::routes::{random_routes, Resampled};
use wayglass::eval::{evaluate, prepare, table, EvalOptions, GuidanceRates, Rate};
use wayglass::render::Renderer;
use wayglass::sim::localiser::{parse_faults, parse_motion, Noise};
use wayglass::sim::realistic::Realism;
use wayglass::sim::walk::{destination_centre, walk_poses_with, WalkOptions};
use wayglass::sim::world::WorldError;

use super::map_cmd::load_map;
use super::render_cmd::{load_route, load_style, RouteSource};
use super::write_output;

/// Eval's walk: the detours (look-arounds, wrong turns) on unless turned
/// off, where `render --walk` and `stream --walk` walk as a person does.
#[derive(clap::Args, Clone, Copy)]
pub struct EvalWalkArgs {
    /// Walk the route (the default without --poses): at every turn a look-around before and after it, a pause and a wrong turn into another arm and back, a glance back mid-stretch, and looks at the destination (see --walk-speed, --walk-hz, --no-look-arounds, --no-wrong-turns).
    #[arg(long)]
    pub walk: bool,
    /// With --walk, the walking speed, metres a second [default: 1.4].
    #[arg(long)]
    pub walk_speed: Option<f64>,
    /// With --walk, poses a second [default: 10].
    #[arg(long)]
    pub walk_hz: Option<f64>,
    /// With --walk, no look-arounds, glances back or looks at the destination.
    #[arg(long)]
    pub no_look_arounds: bool,
    /// With --walk, no pause and no wrong turn at the turns.
    #[arg(long)]
    pub no_wrong_turns: bool,
}

impl EvalWalkArgs {
    /// The walk's options, checked; `None` without `--walk`.
    pub fn options(&self) -> Result<Option<WalkOptions>> {
        super::render_cmd::walk_options(
            self.walk,
            (self.walk_speed, self.walk_hz),
            [
                (self.no_look_arounds, "--no-look-arounds"),
                (self.no_wrong_turns, "--no-wrong-turns"),
            ],
            WalkOptions {
                look_arounds: !self.no_look_arounds,
                wrong_turns: !self.no_wrong_turns,
                ..WalkOptions::eval()
            },
        )
    }
}

#[derive(clap::Args)]
pub struct EvalArgs {
    /// The OSM extract: .osm.pbf, .osm, .osm.gz or .osm.bz2 (told by its content); default: the embedded Helsinki sample.
    #[arg(long)]
    pub osm: Option<PathBuf>,
    #[command(flatten)]
    pub route: RouteSource,
    /// Routes nobody chose: random:N samples N origin/destination pairs from the extract with --seed (a building, named or not, as the destination where it has buildings, else a point; 150-700 m apart by the router, or as far as a small extract allows) and evaluates each with its walk; with --matrix, they replace the four Helsinki routes.
    #[arg(long, conflicts_with_all = ["route", "from", "to", "poses"])]
    pub routes: Option<String>,
    /// True poses (JSON Lines or CSV); default: a walk along the route.
    #[arg(long)]
    pub poses: Option<PathBuf>,
    /// The walk (the default when no --poses) and its options.
    #[command(flatten)]
    pub walk: EvalWalkArgs,
    /// Localiser noise: none, imago, thesis, gps or SIGMA_M,SIGMA_DEG.
    #[arg(long, default_value = "none")]
    pub noise: String,
    /// How long the localiser's errors last, seconds: 0 (independent from fix to fix) or a Gauss-Markov time constant.
    #[arg(long, default_value_t = 0.0)]
    pub noise_correlation_s: f64,
    /// Seconds between the localiser's fixes: 0 (one every frame) or more (frames between get none; the tracker carries them, or the display holds the last fix).
    #[arg(long, default_value_t = 0.0)]
    pub fix_interval_s: f64,
    /// The glasses' own tracking, simulated and fused with the localiser's fixes: none, vio (1% of the distance, 0.05 deg/sqrt(s)) or DEG_PER_SQRT_S,M_PER_SQRT_M.
    #[arg(long, default_value = "none")]
    pub motion: String,
    /// How the localiser's errors depart from the Gaussian the filter assumes: gaussian (they do not) or realistic (Student-t tails with 3 degrees of freedom, a heading bias of 4 degrees drifting over 60 s, accuracies claimed at half the true sigma, 5% of fixes missing, 1 degree of pitch and roll noise).
    #[arg(long, default_value = "gaussian")]
    pub noise_model: String,
    /// Seed of the noise and of the world.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Seed of the world alone (default: --seed), to tell the world's part from the noise's.
    #[arg(long)]
    pub world_seed: Option<u64>,
    /// Simulate the glasses' camera (the world seen from the true pose, with people, exposure and noise the panoramas lack) and register each frame against the nearest panorama, correcting the drawn pose.
    #[arg(long)]
    pub register: bool,
    /// With --register, what is measured: heading (the heading alone, by correlating brightness over azimuth; the default) or pose (six degrees of freedom: features matched against the panorama seen from the predicted pose, P3P in RANSAC, the heading alone where that is refused).
    #[arg(long, value_parser = ["pose", "heading"])]
    pub register_method: Option<String>,
    /// With --register-method heading, search the ground position too, from this step in metres down to a quarter of it (0: the position as the filter gives it).
    #[arg(long)]
    pub register_position_step_m: Option<f64>,
    /// With --register, the registration's parameters as JSON (RegisterOptions' fields, the full pose's under "pose"; a field left out keeps its default), for example '{"pose": {"cells": [20, 12]}}'; --register-method and --register-position-step-m apply over it.
    #[arg(long)]
    pub register_options: Option<String>,
    /// How the world differs from the map: default (1.5 m, 2 deg, 20%), none, or SHIFT_M,ROTATE_DEG,HEIGHT_FRACTION.
    #[arg(long, default_value = "default")]
    pub world_error: String,
    /// The world: ideal (the map moved rigidly by --world-error, exact panoramas on the walking line) or realistic (detailed outlines, missing and unmapped buildings, set-back tops, a graded terrain with kerbs, streets off the map's, trees, poles, signs, parked cars and people, Street View's panoramas and depth maps, the glasses' own camera; see docs/evaluation.md, "The realistic world").
    #[arg(long, default_value = "ideal")]
    pub world: String,
    /// With --world realistic: groups of the world's differences to switch off, comma-separated (geometry, terrain, streets, clutter, panoramas, camera), to measure what each costs.
    #[arg(long, value_delimiter = ',')]
    pub without: Vec<String>,
    /// Run the matrix instead of one evaluation: the four Helsinki routes x worlds (ideal, realistic) x world seeds 1 and 2 x noise (imago, imago with the realistic noise model, 1 Hz fixes and a tracker drifting twice as fast as the filter assumes) x sensors (fixes only, + tracking, + camera); prints one table and writes the JSON report to --out. Needs only --osm and --out.
    #[arg(long)]
    pub matrix: bool,
    /// With --matrix: only the rows whose route, world, noise or sensors contain one of these words (comma-separated), to run part of it.
    #[arg(long, value_delimiter = ',')]
    pub only: Vec<String>,
    /// Display profile (its field of view; frames are evaluated 320 pixels wide).
    #[arg(long, default_value = "moverio-bt300")]
    pub display: String,
    /// Style file (TOML or JSON).
    #[arg(long)]
    pub style: Option<PathBuf>,
    /// Adapter preference: gpu or cpu.
    #[arg(long, default_value = "gpu")]
    pub adapter: String,
    /// The report JSON to write.
    #[arg(long)]
    pub out: PathBuf,
}

/// One evaluation (`eval` without `--matrix`; the matrix is
/// `matrix_cmd`'s, which takes the same arguments).
pub fn run(a: &EvalArgs) -> Result<()> {
    if !a.only.is_empty() {
        bail!("--only needs --matrix");
    }
    if let Some(spec) = &a.routes {
        let n = parse_random_routes(spec)?;
        return run_random(a, n);
    }
    let (options, adapter) = eval_options(a)?;
    let (map, _) = load_map(a.osm.as_deref())?;
    let route = load_route(&map, &a.route)?;
    let poses = match (&a.poses, a.walk.options()?) {
        (Some(_), Some(_)) => bail!("give --poses FILE or --walk, not both"),
        (Some(p), None) => {
            let text = wayglass::limits::read_text(p, wayglass::limits::MAX_POSES_BYTES, "poses")?;
            let lines = wayglass::pose::adapters::read_poses(
                &text,
                wayglass::pose::adapters::PoseFormat::of_path(p),
                &map.frame,
                None,
            )
            .with_context(|| p.display().to_string())?;
            let mut v = Vec::new();
            for (line, r) in lines {
                match r {
                    Ok(pose) => v.push((pose, true)),
                    Err(e) => eprintln!("wayglass: warning: {}:{line}: skipped: {e}", p.display()),
                }
            }
            v
        }
        // The walk is the default: as asked, or as it always goes.
        (None, walk) => walk_poses_with(
            &map,
            &route,
            destination_centre(&map, &route),
            &walk.unwrap_or_else(WalkOptions::eval),
        ),
    };
    if poses.is_empty() {
        bail!("no poses to evaluate");
    }
    let t0 = std::time::Instant::now();
    let world = prepare(&map, &route, &options)?;
    let mut renderer = Renderer::new(adapter, wayglass::render::text::Fonts::shipped())?;
    let report = evaluate(&map, &route, &world, &poses, &options, &mut renderer)?;
    write_output(&a.out, serde_json::to_string_pretty(&report)?.as_bytes())?;
    out!("{}", table(&report));
    eprintln!(
        "wrote {} ({:.1} s)",
        a.out.display(),
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}

/// `--world` and `--without`: the realistic world's knobs, or none.
pub fn parse_world(world: &str, without: &[String]) -> Result<Option<Realism>> {
    match world {
        "ideal" => {
            if !without.is_empty() {
                bail!("--without needs --world realistic");
            }
            Ok(None)
        }
        "realistic" => {
            let mut r = Realism::default();
            for g in without {
                r = r.without(g.trim()).map_err(anyhow::Error::msg)?;
            }
            Ok(Some(r))
        }
        s => bail!("unknown world {s:?}: use ideal or realistic"),
    }
}

/// The evaluation's options and adapter from the command line (all but
/// the map, the route and the poses).
fn eval_options(a: &EvalArgs) -> Result<(EvalOptions, wayglass::render::AdapterPreference)> {
    let realism = parse_world(&a.world, &a.without)?;
    let noise: Noise = a.noise.parse().map_err(anyhow::Error::msg)?;
    let motion = parse_motion(&a.motion).map_err(anyhow::Error::msg)?;
    let faults = parse_faults(&a.noise_model).map_err(anyhow::Error::msg)?;
    for (flag, seconds) in [
        ("--fix-interval-s", a.fix_interval_s),
        ("--noise-correlation-s", a.noise_correlation_s),
    ] {
        if !(seconds.is_finite() && (0.0..=3600.0).contains(&seconds)) {
            bail!("{flag} {seconds} is out of range 0..=3600 seconds");
        }
    }
    let world_error = match a.world_error.as_str() {
        "none" => None,
        "default" => Some(WorldError::default()),
        s => {
            let v: Vec<f64> = s.split(',').map(|x| x.trim().parse::<f64>()).collect::<Result<_, _>>().map_err(|_| {
                anyhow::anyhow!("--world-error {s:?}: use none, default or SHIFT_M,ROTATE_DEG,HEIGHT_FRACTION")
            })?;
            let [shift_m, rotate_deg, height_fraction] = v[..] else {
                bail!(
                    "--world-error {s:?}: use none, default or SHIFT_M,ROTATE_DEG,HEIGHT_FRACTION"
                );
            };
            if !(0.0..=20.0).contains(&shift_m)
                || !(0.0..=45.0).contains(&rotate_deg)
                || !(0.0..0.9).contains(&height_fraction)
            {
                bail!("--world-error {s:?} is out of range");
            }
            Some(WorldError {
                shift_m,
                rotate_deg,
                height_fraction,
            })
        }
    };
    let register = super::render_cmd::registration_options(
        "--register",
        a.register,
        wayglass::eval::register_options_for(realism.as_ref()),
        a.register_options.as_deref(),
        a.register_position_step_m,
    )?
    .map(|mut register| {
        if let Some(method) = &a.register_method {
            register.method = if method == "heading" {
                wayglass::register::RegisterMethod::Heading
            } else {
                wayglass::register::RegisterMethod::Pose
            };
        }
        register
    });
    let display: DisplayProfile = a.display.parse()?;
    let adapter = super::render_cmd::parse_adapter(&a.adapter)?;
    let options = EvalOptions {
        noise,
        noise_correlation_s: a.noise_correlation_s,
        fix_interval_s: a.fix_interval_s,
        motion,
        faults,
        seed: a.seed,
        world_seed: a.world_seed,
        register,
        world_error,
        realism,
        intrinsics: display.intrinsics(),
        style: load_style(a.style.as_deref())?,
        ..EvalOptions::default()
    };
    Ok((options, adapter))
}

/// `--routes random:N`: N, 1 to 1000.
pub(super) fn parse_random_routes(spec: &str) -> Result<usize> {
    let n = spec
        .strip_prefix("random:")
        .and_then(|n| n.trim().parse::<usize>().ok())
        .filter(|n| (1..=1000).contains(n));
    n.ok_or_else(|| anyhow::anyhow!("--routes {spec:?}: use random:N with N from 1 to 1000"))
}

/// `eval --routes random:N`: each sampled route evaluated with its walk;
/// a line each and the rates pooled over them.
fn run_random(a: &EvalArgs, n: usize) -> Result<()> {
    let (options, adapter) = eval_options(a)?;
    let (map, _) = load_map(a.osm.as_deref())?;
    let sampled = random_routes(&map, n, a.seed)?;
    // Each route is walked: the walk's options apply with --walk or without.
    let walk = EvalWalkArgs {
        walk: true,
        ..a.walk
    }
    .options()?
    .unwrap_or_else(WalkOptions::eval);
    let mut renderer = Renderer::new(adapter, wayglass::render::text::Fonts::shipped())?;
    let t0 = std::time::Instant::now();
    let mut rows = Vec::new();
    for r in &sampled.routes {
        let poses = walk_poses_with(&map, &r.route, destination_centre(&map, &r.route), &walk);
        let world = prepare(&map, &r.route, &options)?;
        let report = evaluate(&map, &r.route, &world, &poses, &options, &mut renderer)?;
        let from = map.frame.to_latlon(r.from_enu);
        let row = RandomRouteRow {
            name: r.name.clone(),
            from: [from.lat, from.lon],
            to: r
                .route
                .destination
                .as_ref()
                .and_then(|d| d.name.clone().or(d.osm_id.map(|i| i.to_string()))),
            length_m: r.route.length_m(),
            turns: r.route.turns.len(),
            guidance: GuidanceRates::of(&report.summary),
            pano_pose_errors: report.pano_pose_errors,
            summary: report.summary,
        };
        eprintln!(
            "{:>6.0} s  {}: {:.0} m, {} turns, to {}",
            t0.elapsed().as_secs_f64(),
            row.name,
            row.length_m,
            row.turns,
            row.to.as_deref().unwrap_or("a point")
        );
        rows.push(row);
    }
    let pooled = GuidanceRates::pooled(rows.iter().map(|r| &r.guidance));
    let report = RandomRoutesReport {
        seed: a.seed,
        resampled: sampled.resampled,
        small_extract: sampled.small_extract,
        pooled,
        routes: rows,
    };
    write_output(&a.out, serde_json::to_string_pretty(&report)?.as_bytes())?;
    out!("{}", random_table(&report));
    eprintln!(
        "wrote {} ({:.1} s)",
        a.out.display(),
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}

/// One sampled route's evaluation.
#[derive(serde::Serialize)]
struct RandomRouteRow {
    name: String,
    /// Its start, latitude and longitude.
    from: [f64; 2],
    /// The destination building's name or OSM id (none: a point).
    to: Option<String>,
    length_m: f64,
    turns: usize,
    guidance: GuidanceRates,
    /// The panoramas' pose errors, as their metadata has them and as the
    /// pipeline corrected them (none where there are no panoramas).
    pano_pose_errors: Option<wayglass::eval::PanoPoseErrors>,
    summary: wayglass::eval::Summary,
}

/// `eval --routes random:N`'s report.
#[derive(serde::Serialize)]
struct RandomRoutesReport {
    seed: u64,
    resampled: Resampled,
    small_extract: bool,
    /// The guidance rates pooled over the routes' frames.
    pooled: GuidanceRates,
    routes: Vec<RandomRouteRow>,
}

/// The guidance rates of each route, and pooled.
fn random_table(r: &RandomRoutesReport) -> String {
    let names = GuidanceRates::default().rows().map(|(n, _)| n);
    let pct = |x: Rate| x.rate.map_or("-".into(), |v| format!("{:.1}%", 100.0 * v));
    let mut out = format!(
        "{} routes (seed {}), {} draws resampled ({} no route, {} length){}\n{:<10}",
        r.routes.len(),
        r.seed,
        r.resampled.total(),
        r.resampled.no_route,
        r.resampled.length,
        if r.small_extract {
            ", a small extract: routes as long as it allows"
        } else {
            ""
        },
        "route"
    );
    for n in names {
        out.push_str(&format!(
            " {:>14}",
            n.replace('_', " ").chars().take(14).collect::<String>()
        ));
    }
    out.push('\n');
    let mut line = |name: &str, g: &GuidanceRates| {
        out.push_str(&format!("{name:<10}"));
        for (_, x) in g.rows() {
            out.push_str(&format!(" {:>8} {:>5}", pct(x), x.frames));
        }
        out.push('\n');
    };
    for row in &r.routes {
        line(&row.name, &row.guidance);
    }
    line("pooled", &r.pooled);
    out
}
