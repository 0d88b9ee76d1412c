//! Command-line parsing and dispatch. Each subcommand lives in its own file
//! and only glues library calls together.

use std::path::PathBuf;

use clap::{Parser, Subcommand};

/// `println!` that returns the command's error instead of panicking when
/// stdout cannot be written (a closed pipe).
macro_rules! outln {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        writeln!(std::io::stdout(), $($arg)*).map_err($crate::cli::stdout_error)?;
    }};
}

/// `print!` as [`outln!`] is `println!`.
macro_rules! out {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        write!(std::io::stdout(), $($arg)*).map_err($crate::cli::stdout_error)?;
    }};
}

mod batch_cmd;
mod eval_cmd;
mod frame_out;
mod matrix_cmd;
mod map_cmd;
mod pano_cmd;
mod prepare_cmd;
mod render_cmd;
mod route_cmd;
mod segment_cmd;
#[cfg(feature = "viewer")]
mod view_cmd;

/// Exit status for bad input (missing or malformed files, bad arguments).
pub const EXIT_BAD_INPUT: i32 = 2;
/// Exit status for failures that are not the input's fault (an output that
/// cannot be written).
pub const EXIT_FAILURE: i32 = 1;

/// Exit status when stdout was closed under us (`wayglass map info | head`):
/// what a program killed by SIGPIPE gives, without a message.
pub const EXIT_STDOUT_CLOSED: i32 = 141;

/// Stdout was closed by its reader: the command ends quietly.
#[derive(Debug, thiserror::Error)]
#[error("stdout was closed")]
pub struct StdoutClosed;

/// A write to stdout's failure as the command's error: [`StdoutClosed`]
/// for a closed pipe, else [`Internal`].
pub fn stdout_error(e: std::io::Error) -> anyhow::Error {
    if e.kind() == std::io::ErrorKind::BrokenPipe {
        StdoutClosed.into()
    } else {
        Internal(format!("cannot write to stdout: {e}")).into()
    }
}

/// An error that is not the input's fault: exits with [`EXIT_FAILURE`].
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct Internal(pub String);

#[derive(Parser)]
#[command(
    name = "wayglass",
    version,
    about = "AR navigation overlays for smart glasses from OpenStreetMap"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Inspect or export the map model of an OSM extract.
    #[command(subcommand)]
    Map(MapCommand),
    /// Generate synthetic street-view panoramas from the map.
    #[command(subcommand)]
    Pano(PanoCommand),
    /// A walking route: computed from --from to a destination, or a given
    /// route (GPX, GeoJSON, OSRM) matched onto the street graph.
    Route(route_cmd::RouteArgs),
    /// Guidance per pose: one JSON line per pose line.
    Guide {
        /// The OSM extract: .osm.pbf, .osm, .osm.gz or .osm.bz2 (told by its content); default: the embedded Helsinki sample.
        #[arg(long)]
        osm: Option<PathBuf>,
        /// The route (GeoJSON as `wayglass route` writes it, GPX or OSRM).
        #[arg(long)]
        route: PathBuf,
        /// Poses as JSON Lines (default: stdin).
        #[arg(long)]
        poses: Option<PathBuf>,
    },
    /// Render one overlay frame per pose (PNG files and frames.jsonl).
    Render(render_cmd::RenderArgs),
    /// Stream frames for JSON Lines poses on stdin: raw RGBA (or PNG) on stdout, one per pose line.
    Stream(render_cmd::StreamArgs),
    /// Batch work for a cluster: plan a manifest into tasks, run a shard of them, reduce, status.
    #[command(subcommand)]
    Batch(batch_cmd::BatchCommand),
    /// Prepare panorama folders into a scene store, for --scenes.
    Prepare(prepare_cmd::PrepareArgs),
    /// Measure the overlays against ground truth under localiser noise.
    Eval(eval_cmd::EvalArgs),
    /// The demo: central Helsinki from the railway station to Ateneum, offline.
    Demo(render_cmd::DemoArgs),
    /// The designers' viewer: the map, a route, a timeline along it and the first-person preview, with a live style editor.
    #[cfg(feature = "viewer")]
    View(ViewCli),
    /// Label a point cloud with the map's building and intersection polygons.
    Segment(SegmentCli),
    /// Build the point cloud of a panorama folder, as PLY.
    Cloud {
        /// The panorama folder (pano.json, image, depth).
        #[arg(long)]
        pano: PathBuf,
        /// Which depth to use: the Street View string or the 16-bit PNG
        /// (default: the string if present).
        #[arg(long, value_parser = ["gsv", "png"])]
        depth: Option<String>,
        /// Sample every N image pixels (default: one point per depth cell).
        #[arg(long)]
        step: Option<u32>,
        /// Drop points farther than this from the camera, metres.
        #[arg(long, default_value_t = 100.0)]
        max_range: f64,
        /// The PLY file to write.
        #[arg(long)]
        out: PathBuf,
    },
}

#[cfg(feature = "viewer")]
#[derive(clap::Args)]
struct ViewCli {
    /// The OSM extract: .osm.pbf, .osm, .osm.gz or .osm.bz2 (told by its content); default: the embedded Helsinki sample, opened on the demo's route.
    #[arg(long)]
    osm: Option<PathBuf>,
    #[command(flatten)]
    route: render_cmd::RouteSource,
    /// Panorama folders to load (or folders of pano_* folders).
    #[arg(long = "pano")]
    panos: Vec<PathBuf>,
    /// Load prepared panoramas from this scene store (a folder, file:///ABS/PATH or s3://BUCKET/PREFIX): those near the --route, else within 1 km of --from.
    #[arg(long, conflicts_with = "panos")]
    scenes: Option<String>,
    /// Do not generate synthetic panoramas along the route.
    #[arg(long)]
    no_synth: bool,
    /// Style file to load and save (TOML or JSON).
    #[arg(long)]
    style: Option<PathBuf>,
    /// Display profile: moverio-bt300, vuzix-m100, phone or custom:W,H,FX,FY,CX,CY.
    #[arg(long, default_value = "moverio-bt300")]
    display: String,
    /// Adapter preference for the preview: gpu or cpu.
    #[arg(long, default_value = "gpu")]
    adapter: String,
    /// Where "Export PNG" and "Export GeoJSON" write.
    #[arg(long, default_value = "out/view")]
    export_dir: PathBuf,
    /// Open at this many metres along the route.
    #[arg(long, default_value_t = 0.0)]
    at: f64,
    /// Head turn from the route's direction, degrees (positive right).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    turn: f64,
    /// The preview's background: virtual (the designer's stand-in for the
    /// camera) or see-through (alias transparent, as `render` names it).
    #[arg(long, default_value = "virtual", value_parser = ["see-through", "transparent", "virtual"])]
    background: String,
    /// Save a screenshot of the window here once the panoramas are in, then quit.
    #[arg(long)]
    screenshot: Option<PathBuf>,
    /// Window size, WIDTHxHEIGHT.
    #[arg(long, default_value = "1600x900", value_parser = pano_cmd::parse_window_size)]
    size: (u32, u32),
}

#[derive(clap::Args)]
struct SegmentCli {
    /// The OSM extract: .osm.pbf, .osm, .osm.gz or .osm.bz2 (told by its content); default: the embedded Helsinki sample.
    #[arg(long)]
    osm: Option<PathBuf>,
    /// The point cloud (PLY, as `wayglass cloud` writes it).
    #[arg(long)]
    cloud: PathBuf,
    /// The panorama folder the cloud came from (its camera centre scales
    /// outlier removal; its map origin places a cloud that states none).
    #[arg(long)]
    pano: Option<PathBuf>,
    /// A synthetic panorama folder whose truth image scores the result.
    #[arg(long)]
    truth: Option<PathBuf>,
    /// A point up to this far outside a footprint still belongs to it, metres.
    #[arg(long, default_value_t = 1.5, allow_negative_numbers = true)]
    tolerance: f64,
    /// Remove outliers first (IMAGO's double threshold).
    #[arg(long)]
    remove_outliers: bool,
    /// Use the footprints as mapped (do not move them onto the cloud's walls).
    #[arg(long)]
    no_align: bool,
    /// Colour the points by label in the output PLY.
    #[arg(long)]
    color_by_label: bool,
    /// The labelled PLY to write.
    #[arg(long)]
    out: PathBuf,
    /// The report JSON to write.
    #[arg(long)]
    report: PathBuf,
}

#[derive(clap::Args)]
struct SynthArgsCli {
    /// Image size, WIDTHxHEIGHT (2:1).
    #[arg(long, default_value = "2048x1024", value_parser = pano_cmd::parse_size)]
    size: (u32, u32),
    /// Street View depth grid size (2:1).
    #[arg(long, default_value = "512x256", value_parser = pano_cmd::parse_size)]
    depth_size: (u32, u32),
    /// Camera height above ground, metres.
    #[arg(long, default_value_t = 2.5, allow_negative_numbers = true)]
    camera_height: f64,
}

impl SynthArgsCli {
    fn get(&self) -> pano_cmd::SynthArgs {
        pano_cmd::SynthArgs {
            size: self.size,
            depth_size: self.depth_size,
            camera_height_m: self.camera_height,
        }
    }
}

#[derive(Subcommand)]
enum PanoCommand {
    /// One synthetic panorama at a point.
    Synth {
        /// The OSM extract: .osm.pbf, .osm, .osm.gz or .osm.bz2 (told by its content); default: the embedded Helsinki sample.
        #[arg(long)]
        osm: Option<PathBuf>,
        /// Where the camera stands, LAT,LON.
        #[arg(long)]
        at: wayglass::frame::LatLon,
        /// Heading of the image's centre column, degrees clockwise from north.
        #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
        heading: f64,
        #[command(flatten)]
        synth: SynthArgsCli,
        /// The folder to write (pano.png, depth.png, depth.gsv.txt, truth.png, pano.json).
        #[arg(long)]
        out: PathBuf,
    },
    /// Synthetic panoramas every N metres along a polyline, facing along it.
    SynthRoute {
        /// The OSM extract: .osm.pbf, .osm, .osm.gz or .osm.bz2 (told by its content); default: the embedded Helsinki sample.
        #[arg(long)]
        osm: Option<PathBuf>,
        /// The polyline as a GeoJSON LineString (a route file).
        #[arg(long, conflicts_with = "along")]
        line: Option<PathBuf>,
        /// The polyline as "LAT,LON;LAT,LON;...".
        #[arg(long)]
        along: Option<String>,
        /// Distance between panoramas, metres.
        #[arg(long, default_value_t = 12.0)]
        every: f64,
        #[command(flatten)]
        synth: SynthArgsCli,
        /// The folder to write: one pano_NNN folder per panorama and panos.json.
        #[arg(long)]
        out: PathBuf,
    },
}

#[derive(Subcommand)]
enum MapCommand {
    /// Counts of buildings, walkable ways and intersections.
    Info {
        /// The OSM extract: .osm.pbf, .osm, .osm.gz or .osm.bz2 (told by its content); default: the embedded Helsinki sample.
        #[arg(long)]
        osm: Option<PathBuf>,
        /// Print one JSON object instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Write buildings, streets and intersections as GeoJSON (WGS84).
    Export {
        /// The OSM extract: .osm.pbf, .osm, .osm.gz or .osm.bz2 (told by its content); default: the embedded Helsinki sample.
        #[arg(long)]
        osm: Option<PathBuf>,
        /// The GeoJSON file to write.
        #[arg(long)]
        out: PathBuf,
    },
}

/// Parses the arguments, runs the command, prints errors; returns the exit
/// status.
pub fn run() -> i32 {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() { EXIT_BAD_INPUT } else { 0 };
        }
    };
    let result = match cli.command {
        Command::Map(MapCommand::Info { osm, json }) => map_cmd::info(osm.as_deref(), json),
        Command::Map(MapCommand::Export { osm, out }) => map_cmd::export(osm.as_deref(), &out),
        Command::Pano(PanoCommand::Synth {
            osm,
            at,
            heading,
            synth,
            out,
        }) => pano_cmd::synth(osm.as_deref(), at, heading, &synth.get(), &out),
        Command::Pano(PanoCommand::SynthRoute {
            osm,
            line,
            along,
            every,
            synth,
            out,
        }) => pano_cmd::synth_route(
            osm.as_deref(),
            line.as_deref(),
            along.as_deref(),
            every,
            &synth.get(),
            &out,
        ),
        Command::Route(a) => route_cmd::run_route(&a),
        Command::Guide { osm, route, poses } => {
            route_cmd::run_guide(osm.as_deref(), &route, poses.as_deref())
        }
        Command::Prepare(a) => prepare_cmd::run(&a),
        Command::Batch(c) => batch_cmd::run(&c),
        Command::Render(a) => render_cmd::run_render(&a),
        Command::Stream(a) => render_cmd::run_stream(&a),
        Command::Eval(a) if a.matrix => matrix_cmd::run(&a),
        Command::Eval(a) => eval_cmd::run(&a),
        Command::Demo(a) => render_cmd::run_demo(&a),
        #[cfg(feature = "viewer")]
        Command::View(v) => view_cmd::run(&view_cmd::ViewArgs {
            osm: v.osm,
            route: v.route.route,
            from: v.route.from,
            to: v.route.to,
            panos: v.panos,
            scenes: v.scenes,
            no_synth: v.no_synth,
            style: v.style,
            display: v.display,
            adapter: v.adapter,
            export_dir: v.export_dir,
            screenshot: v.screenshot,
            size: v.size,
            at_m: v.at,
            turn_deg: v.turn,
            virtual_view: v.background == "virtual",
        }),
        Command::Segment(s) => segment_cmd::run(&segment_cmd::SegmentArgs {
            osm: s.osm,
            cloud: s.cloud,
            pano: s.pano,
            truth: s.truth,
            tolerance_m: s.tolerance,
            remove_outliers: s.remove_outliers,
            align: !s.no_align,
            color_by_label: s.color_by_label,
            out: s.out,
            report: s.report,
        }),
        Command::Cloud {
            pano,
            depth,
            step,
            max_range,
            out,
        } => {
            let choice = match depth.as_deref() {
                Some("gsv") => wayglass::panorama::folder::DepthChoice::Gsv,
                Some("png") => wayglass::panorama::folder::DepthChoice::Png,
                _ => wayglass::panorama::folder::DepthChoice::Auto,
            };
            pano_cmd::cloud(&pano, choice, step, max_range, &out)
        }
    };
    match result {
        Ok(()) => 0,
        Err(e) if e.downcast_ref::<StdoutClosed>().is_some() => EXIT_STDOUT_CLOSED,
        Err(e) => {
            eprintln!("wayglass: error: {}", error_line(&e));
            if e.downcast_ref::<Internal>().is_some() {
                EXIT_FAILURE
            } else {
                EXIT_BAD_INPUT
            }
        }
    }
}

/// An error and its causes on one line, each cause once (a cause that an
/// outer message already quotes is not repeated), values cut by
/// [`wayglass::limits::clip_message`].
pub fn error_line(e: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in e.chain() {
        let s = cause.to_string();
        if s.is_empty() || out.contains(&s) {
            continue;
        }
        if !out.is_empty() {
            out.push_str(": ");
        }
        out.push_str(&s);
    }
    wayglass::limits::clip_message(&out)
}

/// Writes `bytes` to `path`, as an [`Internal`] error if that fails.
pub fn write_output(path: &std::path::Path, bytes: &[u8]) -> anyhow::Result<()> {
    std::fs::write(path, bytes)
        .map_err(|e| Internal(format!("cannot write {}: {e}", path.display())).into())
}
