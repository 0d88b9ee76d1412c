//! The first-person preview: the designer's pose through the same
//! [`Session`] as `wayglass render`, into an egui texture.
//!
//! Takes the map, the route, the prepared panoramas, the style and a pose;
//! gives an RGBA frame (kept for export) and its texture. A frame is only
//! rendered again when something it depends on changed. The session's
//! parts (its overlay scene, guide, filter and hysteresis) are kept between
//! frames and rebuilt when the route or the panoramas change; a pose
//! placed by hand starts the session afresh (what a first pose shows),
//! and playback feeds the poses through it as a stream.

use crate::camera::{DisplayProfile, Intrinsics};
use crate::guidance::Guidance;
use crate::map::Map;
use crate::overlay::{Background, Layers, Style};
use crate::pose::Pose;
use crate::render::text::Fonts;
use crate::render::{AdapterPreference, Renderer};
use crate::route::Route;
use crate::session::{PreparedPano, Session, SessionConfig, SessionParts};

/// Largest distance from the pose to the panorama whose cloud is used (as
/// the CLI's default).
pub const PANO_RADIUS_M: f64 = 25.0;

/// A rendered preview frame.
#[derive(Debug, Clone)]
pub struct PreviewFrame {
    /// The frame as the glasses get it (transparent where see-through).
    pub image: image::RgbaImage,
    /// Guidance for the pose.
    pub guidance: Guidance,
    /// The layers that drew.
    pub layers_drawn: crate::overlay::Layers,
    /// The HUD's instruction.
    pub instruction: Option<String>,
    /// The panorama used.
    pub pano: Option<usize>,
    /// Whether the position was too uncertain for world-anchored overlays.
    pub weak_position: bool,
    /// The pose drawn (after smoothing).
    pub pose: Pose,
    /// Time to build and render it, milliseconds.
    pub render_ms: f64,
}

/// Everything a frame depends on, to know when to render again.
#[derive(Debug, Clone, PartialEq)]
struct FrameKey {
    pose: Pose,
    size: (u32, u32),
    display: String,
    virtual_bg: bool,
    route_revision: u64,
    panos: usize,
    style: Style,
}

/// The preview: a renderer (its own device), the overlay scene and the
/// last frame.
pub struct Preview {
    renderer: Option<Renderer>,
    /// Why there is no renderer, if there is none.
    pub renderer_error: Option<String>,
    /// The session's parts, and the route revision and panorama count
    /// they were made for.
    parts: Option<(SessionParts, (u64, usize))>,
    system_fonts: bool,
    last_key: Option<FrameKey>,
    /// The last frame's texture.
    pub texture: Option<egui::TextureHandle>,
    /// The last frame.
    pub last: Option<PreviewFrame>,
    /// Why the last frame failed.
    pub error: Option<String>,
    /// The adapter, for the status line.
    pub adapter: String,
}

impl Preview {
    /// A preview; opens a device on the preferred adapter. Without one the
    /// viewer still works, showing why there is no preview.
    pub fn new(adapter: AdapterPreference) -> Self {
        let (renderer, renderer_error) = match Renderer::new(adapter, Fonts::shipped()) {
            Ok(r) => (Some(r), None),
            Err(e) => (None, Some(e.to_string())),
        };
        let adapter = renderer
            .as_ref()
            .map(|r| r.context().describe())
            .unwrap_or_default();
        Self {
            renderer,
            renderer_error,
            parts: None,
            system_fonts: false,
            last_key: None,
            texture: None,
            last: None,
            error: None,
            adapter,
        }
    }

    /// The display's intrinsics scaled to at most `max_width` pixels wide.
    pub fn preview_intrinsics(display: &DisplayProfile, max_width: u32) -> Intrinsics {
        let k = display.intrinsics();
        let s = (max_width.max(64) as f64 / k.width as f64).min(1.0);
        Intrinsics {
            width: ((k.width as f64 * s).round() as u32).max(1),
            height: ((k.height as f64 * s).round() as u32).max(1),
            fx: k.fx * s,
            fy: k.fy * s,
            cx: k.cx * s,
            cy: k.cy * s,
        }
    }

    /// Renders the frame for `pose` if anything changed since the last;
    /// `smooth` feeds the pose through the style's smoother (playback),
    /// else the smoother starts afresh. Returns whether it rendered.
    #[allow(clippy::too_many_arguments)]
    pub fn update(
        &mut self,
        ctx: &egui::Context,
        map: &Map,
        route: &Route,
        route_revision: u64,
        panos: &[PreparedPano],
        style: &Style,
        pose: &Pose,
        smooth: bool,
        display: &DisplayProfile,
        background_virtual: bool,
        max_width: u32,
    ) -> bool {
        let Some(renderer) = self.renderer.as_mut() else {
            return false;
        };
        let k = Self::preview_intrinsics(display, max_width);
        let key = FrameKey {
            pose: *pose,
            size: (k.width, k.height),
            display: display.name(),
            virtual_bg: background_virtual,
            route_revision,
            panos: panos.len(),
            style: style.clone(),
        };
        if self.last_key.as_ref() == Some(&key) {
            return false;
        }
        let t0 = std::time::Instant::now();
        if self.system_fonts != style.hud.system_fonts {
            self.system_fonts = style.hud.system_fonts;
            renderer.fonts = if style.hud.system_fonts {
                Fonts::with_system()
            } else {
                Fonts::shipped()
            };
        }
        let config = SessionConfig {
            display: DisplayProfile::Custom(k),
            stereo_ipd_m: None,
            background: if background_virtual {
                Background::Virtual
            } else {
                Background::Transparent
            },
            layers: Layers::ALL,
            pano_radius_m: PANO_RADIUS_M,
            style: style.clone(),
            ..SessionConfig::default()
        };
        // The scene follows the route and the panoramas; the style is
        // swapped in without a rebuild.
        let made_for = (route_revision, panos.len());
        let mut session = match self.parts.take() {
            Some((parts, f)) if f == made_for => {
                Session::resume(map, route, parts, config, renderer)
            }
            _ => Session::on_renderer(map, route, panos, config, renderer),
        };
        if !smooth || session.last_t().is_some_and(|t| pose.t < t) {
            session.reset();
        }
        let result = session.frame(pose);
        self.parts = Some((session.into_parts(), made_for));
        match result {
            Ok(frame) => {
                let Some((_, image)) = frame.images.into_iter().next() else {
                    return false;
                };
                let size = [image.width() as usize, image.height() as usize];
                let colour = egui::ColorImage::from_rgba_unmultiplied(size, image.as_raw());
                match &mut self.texture {
                    Some(t) => t.set(colour, egui::TextureOptions::LINEAR),
                    None => {
                        self.texture = Some(ctx.load_texture(
                            "wayglass-preview",
                            colour,
                            egui::TextureOptions::LINEAR,
                        ))
                    }
                }
                self.last = Some(PreviewFrame {
                    image,
                    guidance: frame.guidance,
                    layers_drawn: frame.layers_drawn,
                    instruction: frame.instruction,
                    pano: frame.pano,
                    weak_position: frame.weak_position,
                    pose: frame.pose,
                    render_ms: t0.elapsed().as_secs_f64() * 1e3,
                });
                self.error = None;
            }
            Err(e) => self.error = Some(e.to_string()),
        }
        self.last_key = Some(key);
        true
    }

    /// The preview's renderer, lent for an export.
    pub fn renderer_mut(&mut self) -> Option<&mut Renderer> {
        // An export's session draws other sizes: the preview's parts are
        // made again for its next frame.
        self.parts = None;
        self.last_key = None;
        self.renderer.as_mut()
    }

    /// Forgets the last frame (the route went away).
    pub fn clear(&mut self) {
        self.last = None;
        self.texture = None;
        self.last_key = None;
    }
}
