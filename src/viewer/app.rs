//! The viewer's window: a toolbar, the controls (route, timeline, head,
//! noise, panoramas, style), the 2D map and the first-person preview.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use egui::{Color32, RichText};
use glam::DVec2;

use crate::camera::DisplayProfile;
use crate::frame::LatLon;
use crate::map::{Map, MapOptions};
use crate::overlay::{Background, Style};
use crate::render::AdapterPreference;
use crate::route::io::route_to_geojson;
use crate::route::Route;
use crate::session::{PreparedPano, Session, SessionConfig};
use crate::viewer::map_view::{MapEvent, MapOverlay, MapView};
use crate::viewer::model::{Model, PreviewBackground};
use crate::viewer::panos::PanoJob;
use crate::viewer::preview::Preview;
use crate::viewer::style_editor::style_editor;

/// How the viewer starts.
#[derive(Debug, Clone)]
pub struct ViewerOptions {
    /// The OSM extract it opened (shown, and the default of "Open").
    pub osm_path: PathBuf,
    /// The route's start.
    pub start: Option<LatLon>,
    /// The destination building's name.
    pub destination: Option<String>,
    /// A route to show instead of computing one.
    pub route: Option<Route>,
    /// Panorama folders to load.
    pub pano_dirs: Vec<PathBuf>,
    /// Panoramas prepared already (a scene store's, `--scenes`), with the
    /// store's URL.
    pub prepared: Option<(String, Vec<PreparedPano>)>,
    /// Whether to generate synthetic panoramas along each route.
    pub synthesize: bool,
    /// The style.
    pub style: Style,
    /// Where the style was read from (the default of "Save" and "Load").
    pub style_path: Option<PathBuf>,
    /// The display.
    pub display: DisplayProfile,
    /// Which adapter renders the preview.
    pub adapter: AdapterPreference,
    /// Where exports go.
    pub export_dir: PathBuf,
}

impl Default for ViewerOptions {
    fn default() -> Self {
        Self {
            osm_path: PathBuf::from("osm_samples/helsinki-center.osm.pbf"),
            start: None,
            destination: None,
            route: None,
            pano_dirs: Vec::new(),
            prepared: None,
            synthesize: true,
            style: Style::default(),
            style_path: None,
            display: DisplayProfile::MoverioBt300,
            adapter: AdapterPreference::Gpu,
            export_dir: PathBuf::from("out/view"),
        }
    }
}

/// The displays the toolbar offers.
const DISPLAYS: [DisplayProfile; 3] = [
    DisplayProfile::MoverioBt300,
    DisplayProfile::VuzixM100,
    DisplayProfile::Phone,
];

/// The viewer app.
pub struct ViewerApp {
    /// The designer's choices.
    pub model: Model,
    /// The style being edited.
    pub style: Style,
    /// The map view.
    pub map_view: MapView,
    /// The preview.
    pub preview: Preview,
    synth_job: Option<PanoJob>,
    folder_job: Option<PanoJob>,
    /// Whether synthetic panoramas are generated along each route.
    pub synthesize: bool,
    /// The destination box's text.
    pub destination_text: String,
    osm_text: String,
    style_text: String,
    pano_text: String,
    export_text: String,
    /// The last message for the status line.
    pub status: String,
    /// Whether the status line shows the preview's render time (snapshot
    /// tests turn it off: a time is never the same twice).
    pub show_timings: bool,
    adapter: AdapterPreference,
    /// Route revision the synthetic job was started for.
    synth_for: u64,
    /// Route revision the map view was last fitted to.
    fitted_for: u64,
    /// Playback's wall clock: the last frame's instant.
    play_last: Option<std::time::Instant>,
    /// Playback's achieved frame rate (frames a second, smoothed).
    pub play_fps: f64,
    /// The custom display's text (`custom:W,H,FX,FY,CX,CY`).
    custom_display_text: String,
    /// Whether exports write a stereo pair.
    pub export_stereo: bool,
}

impl ViewerApp {
    /// A viewer on a loaded map.
    pub fn new(map: Arc<Map>, options: ViewerOptions) -> Self {
        let start = options
            .start
            .map(|ll| map.frame.to_enu(ll))
            .or_else(|| {
                options
                    .route
                    .as_ref()
                    .and_then(|r| r.points_enu.first().copied())
            })
            .unwrap_or_else(|| default_start(&map));
        let mut model = Model::new(map.clone(), start);
        model.display = options.display;
        let mut status = String::new();
        if let Some(r) = options.route {
            model.set_route(r);
        } else if let Some(name) = &options.destination {
            if let Err(e) = model.set_destination_by_name(name) {
                status = e;
            }
        }
        let destination_text = model
            .destination
            .and_then(|b| map.buildings[b].display_name().map(str::to_owned))
            .unwrap_or_default();
        let mut app = Self {
            map_view: MapView::new(&map, start),
            model,
            style: options.style,
            preview: Preview::new(options.adapter),
            synth_job: None,
            folder_job: None,
            synthesize: options.synthesize,
            destination_text,
            osm_text: options.osm_path.display().to_string(),
            style_text: options
                .style_path
                .map_or("style.toml".into(), |p| p.display().to_string()),
            pano_text: String::new(),
            export_text: options.export_dir.display().to_string(),
            status,
            show_timings: true,
            adapter: options.adapter,
            synth_for: 0,
            fitted_for: 0,
            play_last: None,
            play_fps: 0.0,
            custom_display_text: "custom:1920,1080,1400,1400,960,540".into(),
            export_stereo: false,
        };
        if let Some((url, panos)) = options.prepared {
            app.pano_text = url.clone();
            app.folder_job = Some(PanoJob::ready(panos, super::panos::PanoSource::Scenes(url)));
        } else if !options.pano_dirs.is_empty() {
            app.pano_text = options.pano_dirs[0].display().to_string();
            app.folder_job = Some(PanoJob::folders(map, options.pano_dirs, || {}));
        }
        app
    }

    /// The panoramas ready so far (folders, then synthetic).
    pub fn panos(&self) -> Vec<PreparedPano> {
        let mut v = Vec::new();
        for j in [&self.folder_job, &self.synth_job].into_iter().flatten() {
            v.extend(j.panos.iter().cloned());
        }
        v
    }

    /// Whether the panorama jobs have all finished.
    pub fn panos_finished(&self) -> bool {
        [&self.folder_job, &self.synth_job]
            .into_iter()
            .flatten()
            .all(|j| j.finished())
    }

    /// Blocks until the panorama jobs finish (tests, screenshots).
    pub fn wait_for_panos(&mut self) {
        for j in [&mut self.folder_job, &mut self.synth_job]
            .into_iter()
            .flatten()
        {
            j.wait();
        }
    }

    fn start_jobs(&mut self, ctx: &egui::Context) {
        if self.synthesize && self.synth_for != self.model.route_revision {
            self.synth_for = self.model.route_revision;
            self.synth_job = self.model.route.clone().map(|r| {
                let ctx = ctx.clone();
                PanoJob::synthetic(self.model.map.clone(), r, move || ctx.request_repaint())
            });
        }
        if !self.synthesize {
            self.synth_job = None;
            self.synth_for = 0;
        }
        for j in [&mut self.folder_job, &mut self.synth_job]
            .into_iter()
            .flatten()
        {
            j.poll();
        }
    }

    /// Draws the whole viewer into `ui` (the eframe window's, or a test
    /// harness's).
    pub fn ui(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        self.start_jobs(&ctx);
        if self.model.playing {
            // Real time: the walk moves by the wall-clock time since the
            // last frame, however long a frame takes (frames are dropped,
            // not the walker slowed); a stall of over a second (a
            // panorama arriving) counts as one second.
            let now = std::time::Instant::now();
            let dt = self
                .play_last
                .map_or(0.0, |t| now.duration_since(t).as_secs_f64())
                .min(1.0);
            self.play_last = Some(now);
            if dt > 0.0 {
                let fps = 1.0 / dt;
                self.play_fps = if self.play_fps > 0.0 {
                    0.8 * self.play_fps + 0.2 * fps
                } else {
                    fps
                };
                self.model.advance(dt);
            }
            ctx.request_repaint();
        } else {
            self.play_last = None;
        }
        if self.fitted_for != self.model.route_revision {
            self.fitted_for = self.model.route_revision;
            if let Some(r) = &self.model.route {
                self.map_view.fit(&r.points_enu);
            }
        }
        if !self.panos_finished() {
            ctx.request_repaint_after(std::time::Duration::from_millis(200));
        }
        egui::Panel::top("toolbar").show(ui, |ui| self.toolbar(ui));
        egui::Panel::bottom("status").show(ui, |ui| self.status_line(ui));
        egui::Panel::left("controls")
            .default_size(340.0)
            .show(ui, |ui| {
                egui::ScrollArea::vertical().show(ui, |ui| self.controls(ui));
            });
        // The preview takes half the window (the glasses' frame is what
        // the designer looks at), the controls a column, the map the rest.
        let half = (ui.available_width() * 0.5).max(320.0);
        egui::Panel::right("preview")
            .default_size(half)
            .min_size(320.0)
            .show(ui, |ui| self.preview_ui(ui));
        egui::CentralPanel::no_frame().show(ui, |ui| self.map_ui(ui));
    }

    fn toolbar(&mut self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            ui.strong("wayglass");
            ui.separator();
            let l = ui.label("OSM");
            ui.add(egui::TextEdit::singleline(&mut self.osm_text).desired_width(260.0))
                .labelled_by(l.id);
            if ui.button("Open").clicked() {
                self.open_osm(PathBuf::from(self.osm_text.trim()));
            }
            ui.separator();
            egui::ComboBox::from_label("display")
                .selected_text(self.model.display.name())
                .show_ui(ui, |ui| {
                    for d in DISPLAYS {
                        let name = d.name();
                        ui.selectable_value(&mut self.model.display, d, name);
                    }
                    // A display of one's own: its size and intrinsics.
                    ui.separator();
                    ui.horizontal(|ui| {
                        ui.add(
                            egui::TextEdit::singleline(&mut self.custom_display_text)
                                .desired_width(220.0),
                        );
                        if ui.button("use").clicked() {
                            match self.custom_display_text.trim().parse::<DisplayProfile>() {
                                Ok(d) => self.model.display = d,
                                Err(e) => self.status = format!("display: {e}"),
                            }
                        }
                    });
                    ui.small("custom:WIDTH,HEIGHT,FX,FY,CX,CY (pixels)");
                });
            ui.separator();
            ui.selectable_value(
                &mut self.model.background,
                PreviewBackground::SeeThrough,
                "see-through",
            );
            ui.selectable_value(
                &mut self.model.background,
                PreviewBackground::Virtual,
                "virtual view",
            );
            ui.separator();
            ui.checkbox(&mut self.map_view.follow_pose, "map follows pose");
            ui.checkbox(&mut self.map_view.legend, "legend");
        });
    }

    fn status_line(&mut self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            let ll = self
                .model
                .map
                .frame
                .to_latlon(self.model.true_pose().pos_enu());
            ui.label(format!("pose {:.6},{:.6}", ll.lat, ll.lon));
            ui.separator();
            if let Some(f) = &self.preview.last {
                let layers = if f.layers_drawn.is_empty() {
                    "no layers".to_owned()
                } else {
                    f.layers_drawn.to_string()
                };
                let mut line = format!("{} | {layers}", f.guidance.state.name());
                if self.show_timings {
                    line += &format!(" | {:.1} ms", f.render_ms);
                }
                ui.label(line);
                ui.separator();
            }
            ui.label(&self.preview.adapter);
            if !self.status.is_empty() {
                ui.separator();
                ui.label(&self.status);
            }
        });
    }

    fn controls(&mut self, ui: &mut egui::Ui) {
        ui.heading("Route");
        let ll = self.model.start_latlon();
        ui.label(format!("start {:.6},{:.6} (click the map)", ll.lat, ll.lon));
        ui.horizontal(|ui| {
            let label = ui.label("Destination");
            let resp = ui.add(
                egui::TextEdit::singleline(&mut self.destination_text)
                    .hint_text("a building's name")
                    .desired_width(180.0),
            );
            let resp = resp.labelled_by(label.id);
            if resp.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter)) {
                let name = self.destination_text.clone();
                self.choose_destination_by_name(&name);
            }
        });
        let typed = self.destination_text.clone();
        let current = self.model.destination.and_then(|b| {
            self.model.map.buildings[b]
                .display_name()
                .map(str::to_owned)
        });
        if current.as_deref() != Some(typed.as_str()) {
            for (b, name) in self.model.completions(&typed) {
                if ui.button(&name).clicked() {
                    self.destination_text = name;
                    self.model.set_destination(b);
                }
            }
        }
        ui.small("or right-click a building on the map");
        if let Some(e) = &self.model.route_error {
            ui.colored_label(Color32::from_rgb(200, 40, 40), e);
        }
        if let Some(r) = self.model.route.clone() {
            ui.label(format!("{:.0} m, {} turns", r.length_m(), r.turns.len()));
            for (k, t) in r.turns.iter().enumerate() {
                let isect = self.model.map.intersections.get(t.intersection);
                let street = isect
                    .and_then(|i| i.arms.get(t.out_arm))
                    .and_then(|a| a.name.clone())
                    .unwrap_or_default();
                let text = format!(
                    "{}. {} at {:.0} m {}",
                    k + 1,
                    t.class.words(),
                    t.distance_m,
                    if street.is_empty() {
                        String::new()
                    } else {
                        format!("onto {street}")
                    }
                );
                if ui.link(text).clicked() {
                    self.model.scrub_to(t.distance_m - 15.0);
                }
            }
        }
        ui.separator();
        ui.heading("Timeline");
        let len = self.model.timeline_len_m();
        ui.horizontal(|ui| {
            let play = if self.model.playing { "Pause" } else { "Play" };
            if self.model.playing && self.play_fps > 0.0 {
                ui.label(format!("real time, {:.1} frames/s", self.play_fps));
            }
            if ui.button(play).clicked() {
                if !self.model.playing && self.model.timeline_m >= len {
                    self.model.timeline_m = 0.0;
                }
                self.model.playing = !self.model.playing && len > 0.0;
            }
            if ui.button("-10 m").clicked() {
                self.model.scrub_to(self.model.timeline_m - 10.0);
            }
            if ui.button("+10 m").clicked() {
                self.model.scrub_to(self.model.timeline_m + 10.0);
            }
        });
        let mut s = self.model.timeline_m;
        if ui
            .add(
                egui::Slider::new(&mut s, 0.0..=len.max(0.1))
                    .text("along the route m")
                    .fixed_decimals(1),
            )
            .changed()
        {
            self.model.scrub_to(s);
            self.model.clock_s += 0.1;
        }
        ui.add(
            egui::Slider::new(&mut self.model.speed, 0.25..=8.0)
                .logarithmic(true)
                .text("speed x walking"),
        );
        ui.separator();
        ui.heading("Head");
        ui.add(egui::Slider::new(&mut self.model.head_yaw_deg, -180.0..=180.0).text("turn deg"));
        ui.add(egui::Slider::new(&mut self.model.head_pitch_deg, -45.0..=30.0).text("pitch deg"));
        if ui.button("Look ahead").clicked() {
            self.model.head_yaw_deg = 0.0;
            self.model.head_pitch_deg = -4.0;
        }
        ui.small("or drag in the preview");
        ui.separator();
        ui.heading("Pose noise");
        ui.add(
            egui::Slider::new(&mut self.model.noise.sigma_m, 0.0..=15.0).text("position sigma m"),
        );
        ui.add(
            egui::Slider::new(&mut self.model.noise.sigma_deg, 0.0..=30.0)
                .text("heading sigma deg"),
        );
        ui.horizontal(|ui| {
            if ui.button("IMAGO").clicked() {
                (self.model.noise.sigma_m, self.model.noise.sigma_deg) = (0.5, 2.0);
            }
            if ui.button("thesis").clicked() {
                (self.model.noise.sigma_m, self.model.noise.sigma_deg) = (3.0, 5.0);
            }
            if ui.button("GPS").clicked() {
                (self.model.noise.sigma_m, self.model.noise.sigma_deg) = (10.0, 20.0);
            }
            if ui.button("none").clicked() {
                (self.model.noise.sigma_m, self.model.noise.sigma_deg) = (0.0, 0.0);
            }
            if ui.button("New draw").clicked() {
                self.model.noise_tick += 1;
            }
        });
        ui.checkbox(&mut self.model.noise.tracking, "glasses tracking")
            .on_hover_text(
                "The glasses track their own motion; playing, it is fused with the noisy fixes",
            );
        ui.separator();
        self.panorama_controls(ui);
        ui.separator();
        ui.heading("Style");
        ui.horizontal(|ui| {
            let l = ui.label("file");
            ui.add(egui::TextEdit::singleline(&mut self.style_text).desired_width(130.0))
                .labelled_by(l.id);
            if ui.button("Load").clicked() {
                let path = PathBuf::from(self.style_text.trim());
                self.status = match self.load_style(&path) {
                    Ok(()) => format!("loaded {}", self.style_text.trim()),
                    Err(e) => e,
                };
            }
            if ui.button("Save").clicked() {
                self.status = match self.save_style(Path::new(self.style_text.trim())) {
                    Ok(()) => format!("saved {}", self.style_text.trim()),
                    Err(e) => e,
                };
            }
            if ui.button("Defaults").clicked() {
                self.style = Style::default();
            }
        });
        style_editor(ui, &mut self.style);
    }

    fn panorama_controls(&mut self, ui: &mut egui::Ui) {
        ui.heading("Panoramas");
        ui.checkbox(
            &mut self.synthesize,
            "synthetic street view along the route",
        );
        for (what, job) in [
            ("synthetic", &self.synth_job),
            ("folders", &self.folder_job),
        ] {
            if let Some(j) = job {
                let what = match j.source {
                    super::panos::PanoSource::Scenes(_) => "prepared scenes",
                    _ => what,
                };
                let text = format!("{what}: {} of {}", j.panos.len(), j.total);
                ui.add(egui::ProgressBar::new(j.progress()).text(text));
                for e in j.errors.iter().take(3) {
                    ui.colored_label(Color32::from_rgb(200, 40, 40), e);
                }
            }
        }
        ui.horizontal(|ui| {
            let l = ui.label("folder");
            ui.add(
                egui::TextEdit::singleline(&mut self.pano_text)
                    .hint_text("panorama folder")
                    .desired_width(150.0),
            )
            .labelled_by(l.id);
            if ui.button("Load folder").clicked() {
                let dir = PathBuf::from(self.pano_text.trim());
                if dir.is_dir() {
                    let ctx = ui.ctx().clone();
                    self.folder_job = Some(PanoJob::folders(
                        self.model.map.clone(),
                        vec![dir],
                        move || ctx.request_repaint(),
                    ));
                } else {
                    self.status = format!("{} is not a folder", dir.display());
                }
            }
        });
    }

    fn preview_ui(&mut self, ui: &mut egui::Ui) {
        // The panel keeps its width whatever it shows (the frame's size
        // follows the panel, not the other way round).
        ui.set_min_width(ui.available_width());
        let max_w = (ui.available_width() * ui.pixels_per_point()).max(64.0) as u32;
        if let Some(route) = self.model.route.clone() {
            let panos = self.panos();
            let pose = self.model.reported_pose();
            self.preview.update(
                ui.ctx(),
                &self.model.map,
                &route,
                self.model.route_revision,
                &panos,
                &self.style,
                &pose,
                self.model.playing,
                &self.model.display,
                self.model.background == PreviewBackground::Virtual,
                max_w,
            );
        } else {
            self.preview.clear();
        }
        if let Some(e) = &self.preview.renderer_error {
            ui.colored_label(Color32::from_rgb(200, 40, 40), format!("no preview: {e}"));
        }
        if let Some(e) = &self.preview.error {
            ui.colored_label(Color32::from_rgb(200, 40, 40), e);
        }
        match &self.preview.texture {
            Some(tex) => {
                let size = tex.size_vec2() / ui.pixels_per_point();
                let (rect, resp) = ui.allocate_exact_size(size, egui::Sense::drag());
                resp.widget_info(|| egui::WidgetInfo::labeled(egui::Role::Canvas, true, "Preview"));
                // See-through frames are shown over a neutral backdrop.
                ui.painter()
                    .rect_filled(rect, 0.0, Color32::from_rgb(96, 100, 104));
                ui.painter().image(
                    tex.id(),
                    rect,
                    egui::Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1.0, 1.0)),
                    Color32::WHITE,
                );
                if resp.dragged() {
                    let k = self.model.display.intrinsics();
                    let d = resp.drag_delta();
                    let deg_per_pt = k.horizontal_fov_deg() / size.x.max(1.0) as f64;
                    self.model.head_yaw_deg =
                        wrap_deg(self.model.head_yaw_deg + d.x as f64 * deg_per_pt);
                    self.model.head_pitch_deg =
                        (self.model.head_pitch_deg - d.y as f64 * deg_per_pt).clamp(-45.0, 30.0);
                }
            }
            None => {
                ui.label("Choose a destination: type its name or right-click a building.");
            }
        }
        if let Some(f) = &self.preview.last {
            ui.label(RichText::new(f.instruction.clone().unwrap_or_default()).strong());
            ui.label(format!(
                "{} | progress {:.0} m, {:.0} m to go | panorama {}",
                f.guidance.state.name(),
                f.guidance.progress_m,
                f.guidance.remaining_m,
                f.pano
                    .map_or("none (OSM extrusion)".to_owned(), |p| format!("#{p}")),
            ));
            if f.weak_position {
                ui.label("position too uncertain: world-anchored overlays hidden");
            }
        }
        ui.separator();
        self.export_ui(ui);
    }

    /// The export row under the preview: where to, stereo, and the three
    /// exports.
    fn export_ui(&mut self, ui: &mut egui::Ui) {
        ui.horizontal_wrapped(|ui| {
            let l = ui.label("export to");
            ui.add(egui::TextEdit::singleline(&mut self.export_text).desired_width(120.0))
                .labelled_by(l.id);
            ui.checkbox(&mut self.export_stereo, "stereo");
            if ui.button("Export PNG").clicked() {
                self.status = match self.export_png() {
                    Ok(p) => format!(
                        "wrote {} ({} at full size)",
                        p.iter()
                            .map(|p| p.display().to_string())
                            .collect::<Vec<_>>()
                            .join(", "),
                        self.model.display.name()
                    ),
                    Err(e) => e,
                };
            }
            if ui.button("Export walk").clicked() {
                self.status = match self.export_walk() {
                    Ok((dir, n)) => {
                        format!("wrote {n} frames and frames.jsonl to {}", dir.display())
                    }
                    Err(e) => e,
                };
            }
            if ui.button("Export GeoJSON").clicked() {
                self.status = match self.export_geojson() {
                    Ok(p) => format!("wrote {}", p.display()),
                    Err(e) => e,
                };
            }
        });
    }

    fn map_ui(&mut self, ui: &mut egui::Ui) {
        let truth = self.model.true_pose();
        let reported = self
            .preview
            .last
            .as_ref()
            .map_or(self.model.reported_pose(), |f| f.pose);
        let hfov = self.model.display.intrinsics().horizontal_fov_deg();
        let noisy = (reported.pos_enu() - truth.pos_enu()).length() > 0.05;
        let panos: Vec<DVec2> = self
            .panos()
            .iter()
            .map(|p| DVec2::new(p.centre_enu.x, p.centre_enu.y))
            .collect();
        let map = self.model.map.clone();
        let route = self.model.route.clone();
        let overlay = MapOverlay {
            route: route.as_deref(),
            start_enu: self.model.start_enu,
            destination: self.model.destination,
            pose: Some((reported.pos_enu(), reported.heading_deg(), hfov)),
            true_pos_enu: noisy.then_some(truth.pos_enu()),
            panos,
            destination_colour: {
                let c = self.style.highlight.colour;
                let b = |v: f32| (v.clamp(0.0, 1.0) * 255.0).round() as u8;
                Color32::from_rgb(b(c[0]), b(c[1]), b(c[2]))
            },
        };
        match self.map_view.show(ui, &map, &overlay) {
            Some(MapEvent::Click(p)) => self.model.set_start(p),
            Some(MapEvent::SecondaryClick(p)) => match self.model.building_at(p) {
                Some(b) => {
                    self.destination_text = map.buildings[b]
                        .display_name()
                        .map_or(format!("{}", map.buildings[b].osm_id), str::to_owned);
                    self.model.set_destination(b);
                }
                None => self.status = "no building there".into(),
            },
            None => {}
        }
    }

    /// Sets the destination by name, reporting a bad one in the status line.
    pub fn choose_destination_by_name(&mut self, name: &str) {
        match self.model.set_destination_by_name(name) {
            Ok(b) => {
                if let Some(n) = self.model.map.buildings[b].display_name() {
                    self.destination_text = n.to_owned();
                }
                self.status.clear();
            }
            Err(e) => self.status = e,
        }
    }

    fn open_osm(&mut self, path: PathBuf) {
        match Map::load(&path, &MapOptions::default()) {
            Ok(map) => {
                let map = Arc::new(map);
                let start = default_start(&map);
                self.map_view = MapView::new(&map, start);
                self.model = Model::new(map, start);
                self.synth_job = None;
                self.folder_job = None;
                self.synth_for = 0;
                self.destination_text.clear();
                self.preview = Preview::new(self.adapter);
                self.status = format!("opened {}", path.display());
            }
            Err(e) => self.status = format!("not opened: {e}"),
        }
    }

    /// Reads a style file (TOML or JSON) into the editor.
    pub fn load_style(&mut self, path: &Path) -> Result<(), String> {
        let text = crate::limits::read_text(path, crate::limits::MAX_STYLE_BYTES, "a style")
            .map_err(|e| e.to_string())?;
        self.style = Style::parse(&text).map_err(|e| format!("{}: {e}", path.display()))?;
        Ok(())
    }

    /// Writes the edited style as TOML, the file `--style` takes.
    pub fn save_style(&self, path: &Path) -> Result<(), String> {
        self.style
            .validate()
            .map_err(|e| format!("not saved: {e}"))?;
        write_creating_dirs(path, self.style.to_toml().as_bytes())
    }

    /// The name an export goes by: the destination, the distance along
    /// the route and the heading drawn (`ateneum_034.0m_087deg`).
    fn export_stem(&self, heading_deg: f64) -> String {
        let dest: String = self
            .model
            .destination
            .and_then(|b| self.model.map.buildings[b].display_name())
            .unwrap_or("route")
            .chars()
            .map(|c| {
                if c.is_alphanumeric() {
                    c.to_ascii_lowercase()
                } else {
                    '-'
                }
            })
            .collect();
        format!(
            "{}_{:05.1}m_{:03.0}deg",
            dest.trim_matches('-'),
            self.model.timeline_m,
            heading_deg.rem_euclid(360.0)
        )
    }

    /// What an export draws from: the map, the route (an error without
    /// one) and the panoramas ready.
    #[allow(clippy::type_complexity)]
    fn export_inputs(&self) -> Result<(Arc<Map>, Arc<Route>, Vec<PreparedPano>), String> {
        let route = self
            .model
            .route
            .clone()
            .ok_or("nothing to export: choose a destination")?;
        Ok((self.model.map.clone(), route, self.panos()))
    }

    /// The session config an export draws with: the display at its full
    /// size, stereo if asked, the preview's background and style.
    fn export_config(&self) -> SessionConfig {
        SessionConfig {
            display: self.model.display,
            stereo_ipd_m: self.export_stereo.then_some(0.063),
            background: if self.model.background == PreviewBackground::Virtual {
                Background::Virtual
            } else {
                Background::Transparent
            },
            pano_radius_m: crate::viewer::preview::PANO_RADIUS_M,
            style: self.style.clone(),
            ..SessionConfig::default()
        }
    }

    /// Writes the current pose's frame as PNG into the export folder, at
    /// the display's full size (a left and right eye with "stereo"),
    /// named by `export_stem` (destination, distance, heading).
    pub fn export_png(&mut self) -> Result<Vec<PathBuf>, String> {
        let (map, route, panos) = self.export_inputs()?;
        let pose = self.model.reported_pose();
        let config = self.export_config();
        let renderer = self
            .preview
            .renderer_mut()
            .ok_or("no renderer to export with")?;
        let mut session = Session::on_renderer(&map, &route, &panos, config, renderer);
        let frame = session.frame(&pose).map_err(|e| e.to_string())?;
        let stem = self.export_stem(frame.pose.heading_deg());
        let dir = PathBuf::from(self.export_text.trim());
        let mut out = Vec::new();
        for (eye, img) in &frame.images {
            let path = dir.join(format!("{stem}{}.png", eye.file_suffix()));
            write_creating_dirs(&path, &encode_png(img)?)?;
            out.push(path);
        }
        Ok(out)
    }

    /// Writes a walk of the route (the walk `render --walk` makes, at 2
    /// poses a second) into `EXPORT/walk_<destination>/`: one PNG per pose
    /// at the display's full size and `frames.jsonl`, as `render` writes
    /// them. Runs on the viewer's thread: the window waits.
    pub fn export_walk(&mut self) -> Result<(PathBuf, usize), String> {
        let (map, route, panos) = self.export_inputs()?;
        let config = self.export_config();
        let options = crate::sim::walk::WalkOptions {
            rate_hz: 2.0,
            ..Default::default()
        };
        let poses = crate::sim::walk::walk_poses_with(
            &map,
            &route,
            crate::sim::walk::destination_centre(&map, &route),
            &options,
        );
        let dir = PathBuf::from(self.export_text.trim()).join(format!(
            "walk_{}",
            self.export_stem(0.0).split('_').next().unwrap_or("route")
        ));
        let renderer = self
            .preview
            .renderer_mut()
            .ok_or("no renderer to export with")?;
        let mut session = Session::on_renderer(&map, &route, &panos, config, renderer);
        let mut lines = String::new();
        // frames.jsonl says how many pixels the highlight and arrow cover.
        let mut counts = crate::session::PixelCounts::all();
        for (index, (pose, _)) in poses.iter().enumerate() {
            let frame = session
                .frame_observed(pose, None, &mut counts)
                .map_err(|e| e.to_string())?;
            let mut row = crate::session::frame_row(index, pose, &frame, &map.frame);
            let mut files = Vec::new();
            for (eye, img) in &frame.images {
                let name = crate::session::frame_file_name(index, *eye);
                write_creating_dirs(&dir.join(&name), &encode_png(img)?)?;
                files.push(name);
            }
            row["files"] = serde_json::json!(files);
            lines.push_str(&format!("{row}\n"));
        }
        write_creating_dirs(&dir.join("frames.jsonl"), lines.as_bytes())?;
        Ok((dir, poses.len()))
    }

    /// Writes the route as GeoJSON (as `wayglass route` writes it) into
    /// the export folder.
    pub fn export_geojson(&self) -> Result<PathBuf, String> {
        let r = self
            .model
            .route
            .as_ref()
            .ok_or("no route to export: choose a destination")?;
        let path = Path::new(self.export_text.trim()).join("route.geojson");
        let text = route_to_geojson(r, &self.model.map).to_string();
        write_creating_dirs(&path, text.as_bytes())?;
        Ok(path)
    }
}

impl eframe::App for ViewerApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        ViewerApp::ui(self, ui);
    }
}

fn encode_png(img: &image::RgbaImage) -> Result<Vec<u8>, String> {
    let mut bytes = Vec::new();
    img.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )
    .map_err(|e| format!("cannot encode the frame: {e}"))?;
    Ok(bytes)
}

fn write_creating_dirs(path: &Path, bytes: &[u8]) -> Result<(), String> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    }
    std::fs::write(path, bytes).map_err(|e| format!("cannot write {}: {e}", path.display()))
}

fn wrap_deg(d: f64) -> f64 {
    (d + 180.0).rem_euclid(360.0) - 180.0
}

/// Where the viewer starts without a start: the map's walkable node
/// nearest its origin.
fn default_start(map: &Map) -> DVec2 {
    map.index
        .nearest_edge(DVec2::ZERO)
        .map_or(DVec2::ZERO, |(_, p)| p)
}
