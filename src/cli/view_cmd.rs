//! `wayglass view`: the designers' viewer in a window.

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{bail, Context, Result};
use wayglass::camera::DisplayProfile;
use wayglass::frame::LatLon;
use wayglass::render::AdapterPreference;
use wayglass::route::io::read_route_file;
use wayglass::viewer::{ViewerApp, ViewerOptions};

use super::map_cmd::load_map;
use super::render_cmd::{load_style, DEMO_FROM, DEMO_TO};
use super::Internal;

pub struct ViewArgs {
    pub osm: Option<PathBuf>,
    pub route: Option<PathBuf>,
    pub from: Option<LatLon>,
    pub to: Option<String>,
    pub panos: Vec<PathBuf>,
    pub scenes: Option<String>,
    pub no_synth: bool,
    pub style: Option<PathBuf>,
    pub display: String,
    pub adapter: String,
    pub export_dir: PathBuf,
    pub screenshot: Option<PathBuf>,
    pub size: (u32, u32),
    pub at_m: f64,
    pub turn_deg: f64,
    pub virtual_view: bool,
}

pub fn run(a: &ViewArgs) -> Result<()> {
    let osm = a.osm.clone().unwrap_or_else(sample_osm);
    let (map, _) = load_map(a.osm.as_deref())?;
    let display: DisplayProfile = a.display.parse()?;
    let adapter = match a.adapter.as_str() {
        "gpu" => AdapterPreference::Gpu,
        "cpu" => AdapterPreference::Cpu,
        s => bail!("unknown adapter preference {s:?}: use gpu or cpu"),
    };
    let route = a
        .route
        .as_ref()
        .map(|p| read_route_file(p, &map))
        .transpose()?;
    // On the sample, with nothing chosen, open on the demo's route.
    let sample = a.osm.is_none();
    let (from, to) = match (a.from, a.to.clone()) {
        (None, None) if sample && route.is_none() => (Some(DEMO_FROM), Some(DEMO_TO.to_owned())),
        other => other,
    };
    if let Some(to) = &to {
        map.building_by_name(to)?;
    }
    for d in &a.panos {
        if !d.is_dir() {
            bail!("--pano {}: not a folder", d.display());
        }
    }
    // A store's scenes near the route given, else within a kilometre of
    // the start, else all of them.
    let prepared = match &a.scenes {
        Some(url) => {
            let store = wayglass::store::Store::open(url)?;
            let sha = wayglass::session::setup::map_sha256(a.osm.as_deref())?;
            let (near, radius_m) = match (&route, from) {
                (Some(r), _) => (
                    r.points_enu.clone(),
                    wayglass::overlay::DEFAULT_PANO_RADIUS_M,
                ),
                (None, Some(p)) => (vec![map.frame.to_enu(p)], 1000.0),
                (None, None) => (Vec::new(), 0.0),
            };
            let panos = wayglass::scenes::io::load_near(&store, &map, &sha, &near, radius_m)
                .map_err(super::render_cmd::scenes_error)?;
            Some((store.url().to_owned(), panos))
        }
        None => None,
    };
    let options = ViewerOptions {
        prepared,
        osm_path: osm,
        start: from,
        destination: to,
        route,
        pano_dirs: a.panos.clone(),
        synthesize: !a.no_synth,
        style: load_style(a.style.as_deref())?,
        style_path: a.style.clone(),
        display,
        adapter,
        export_dir: a.export_dir.clone(),
    };
    if !(a.at_m.is_finite() && a.at_m >= 0.0 && a.turn_deg.is_finite()) {
        bail!("--at must be a distance (metres, 0 or more) and --turn finite degrees");
    }
    let (at_m, turn_deg, virtual_view) = (a.at_m, a.turn_deg, a.virtual_view);
    let map = Arc::new(map);
    let screenshot = a.screenshot.clone();
    let native = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_title("wayglass")
            .with_inner_size([a.size.0 as f32, a.size.1 as f32]),
        renderer: eframe::Renderer::Wgpu,
        ..Default::default()
    };
    let result = eframe::run_native(
        "wayglass",
        native,
        Box::new(move |_cc| {
            let mut app = ViewerApp::new(map, options);
            app.model.scrub_to(at_m);
            app.model.head_yaw_deg = turn_deg;
            if virtual_view {
                app.model.background = wayglass::viewer::model::PreviewBackground::Virtual;
            }
            Ok(Box::new(Shell {
                app,
                screenshot,
                frames_ready: 0,
                requested: false,
                started: std::time::Instant::now(),
                panos_ready_s: None,
                said: false,
            }))
        }),
    );
    result.map_err(|e| Internal(format!("the viewer's window failed: {e}")))?;
    Ok(())
}

/// The app, plus the `--screenshot` flow: once the panoramas are in and
/// the preview has settled, grab the window, save it, close.
struct Shell {
    app: ViewerApp,
    screenshot: Option<PathBuf>,
    frames_ready: u32,
    requested: bool,
    started: std::time::Instant,
    /// When the panoramas were all in, seconds after the start.
    panos_ready_s: Option<f64>,
    /// Whether what it waits for was said.
    said: bool,
}

impl eframe::App for Shell {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.app.ui(ui);
        let Some(path) = self.screenshot.clone() else {
            return;
        };
        let ctx = ui.ctx().clone();
        if !self.said {
            self.said = true;
            eprintln!(
                "wayglass view: --screenshot waits for the panoramas along the route (synthetic ones are ray-cast now, on every core; --no-synth skips them), then for the preview to settle (3 frames)"
            );
        }
        if self.app.panos_finished() {
            let t = self.started.elapsed().as_secs_f64();
            self.panos_ready_s.get_or_insert(t);
            self.frames_ready += 1;
        }
        ctx.request_repaint();
        if self.frames_ready > 3 && !self.requested {
            self.requested = true;
            eprintln!(
                "wayglass view: panoramas in after {:.1} s, screenshot at {:.1} s",
                self.panos_ready_s.unwrap_or(0.0),
                self.started.elapsed().as_secs_f64()
            );
            let closer = ctx.clone();
            ctx.request_screenshot(move |image| {
                let [w, h] = image.size;
                let bytes: Vec<u8> = image.pixels.iter().flat_map(|c| c.to_array()).collect();
                let saved = image::RgbaImage::from_raw(w as u32, h as u32, bytes)
                    .context("screenshot size")
                    .and_then(|img| {
                        img.save(&path)
                            .with_context(|| format!("cannot write {}", path.display()))
                    });
                match saved {
                    Ok(()) => eprintln!("wayglass view: screenshot {}", path.display()),
                    Err(e) => eprintln!("wayglass view: {e:#}"),
                }
                closer.send_viewport_cmd(egui::ViewportCommand::Close);
            });
        }
    }
}

/// The name the viewer shows for the embedded sample: its file next to
/// the sources when they are there (so that "Open" reopens it), else the
/// file name under the working directory. The map itself comes from the
/// binary.
fn sample_osm() -> PathBuf {
    let osm = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("osm_samples/helsinki-center.osm.pbf");
    if osm.exists() {
        osm
    } else {
        PathBuf::from("osm_samples/helsinki-center.osm.pbf")
    }
}
