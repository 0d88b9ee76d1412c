//! A frame per pose: the whole pipeline kept warm for a sequence of poses.
//!
//! Takes a map, a route, panoramas (folders on disk or synthetic ones) and a
//! display configuration; gives a [`Session`] that turns each pose into a
//! rendered [`Frame`] (one image per eye), with the guidance and the layers
//! that drew. The map, the labelled clouds and the GPU resources stay loaded
//! between poses: this is what the glasses' display pipeline links against
//! and what `wayglass render` and `wayglass stream` run. Given the
//! panoramas behind the prepared ones ([`Session::enable_registration`]),
//! it also takes the glasses' camera frame with a pose
//! ([`Session::frame_with_camera`]) and draws with the heading the frame
//! measured.

use std::sync::Arc;

use glam::{DVec2, DVec3};

use crate::camera::{Camera, DisplayProfile, Eye, DEFAULT_IPD_M};
use crate::cloud::{camera_centre, cloud_from_panorama, CloudOptions};
use crate::guidance::{Guidance, Guide};
use crate::map::Map;
use crate::overlay::{
    build_frame, Background, FrameRequest, FrameState, Layers, OverlayScene, Style,
};
use crate::panorama::synth::{SynthOptions, SynthPanorama, SynthScene};
use crate::panorama::Panorama;
use crate::pose::register::{
    RegisterOptions, Registrar, RegistrarError, Registration, REGISTER_PANO_RADIUS_M,
};
use crate::pose::Pose;
use crate::render::text::Fonts;
use crate::render::{AdapterPreference, RenderError, Renderer};
use crate::route::{stations_along, Route};
use crate::segment::{SegmentOptions, Segmentation, Segmenter};

/// How frames are made.
#[derive(Debug, Clone)]
pub struct SessionConfig {
    /// The display.
    pub display: DisplayProfile,
    /// Stereo with this interpupillary distance (metres); mono if `None`.
    pub stereo_ipd_m: Option<f64>,
    /// The background.
    pub background: Background,
    /// The layers.
    pub layers: Layers,
    /// Largest distance from the pose to the panorama whose cloud is used.
    pub pano_radius_m: f64,
    /// Which adapter.
    pub adapter: AdapterPreference,
    /// The style.
    pub style: Style,
    /// Count the pixels the destination highlight covers (its
    /// [`crate::overlay::HighlightRecord::pixels`]): one more render of
    /// the highlight alone per frame that draws it.
    pub count_highlight_pixels: bool,
}

impl Default for SessionConfig {
    fn default() -> Self {
        Self {
            display: DisplayProfile::MoverioBt300,
            stereo_ipd_m: None,
            background: Background::Transparent,
            layers: Layers::ALL,
            pano_radius_m: 25.0,
            adapter: AdapterPreference::Gpu,
            style: Style::default(),
            count_highlight_pixels: false,
        }
    }
}

/// A panorama made ready: its camera centre, labelled cloud and sampling.
#[derive(Debug, Clone)]
pub struct PreparedPano {
    /// Camera centre (ENU metres).
    pub centre_enu: DVec3,
    /// The segmentation of its cloud.
    pub segmentation: Arc<Segmentation>,
    /// Cloud samples per full turn.
    pub samples_per_turn: f64,
}

/// Builds and segments a panorama's cloud.
pub fn prepare_panorama(
    pano: &Panorama,
    map: &Map,
    segmenter: &Segmenter<'_>,
    options: &CloudOptions,
) -> Result<PreparedPano, PrepareError> {
    let cloud =
        cloud_from_panorama(pano, &map.frame, options).map_err(|e| PrepareError(e.to_string()))?;
    let centre = camera_centre(pano, &map.frame);
    let seg = segmenter
        .segment(&cloud, Some(centre))
        .map_err(|e| PrepareError(e.to_string()))?;
    let (w, _) = (pano.image.width(), pano.image.height());
    let (dw, _) = pano.depth.size();
    let step = options.step.unwrap_or((w / dw.max(1)).max(1));
    Ok(PreparedPano {
        centre_enu: centre,
        segmentation: Arc::new(seg),
        samples_per_turn: w as f64 / step as f64,
    })
}

/// A panorama that could not be prepared.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("cannot use the panorama: {0}")]
pub struct PrepareError(pub String);

/// Synthetic panoramas every `every_m` along a route, facing along it.
pub fn synth_along_route(
    map: &Map,
    scene: &SynthScene,
    route: &Route,
    every_m: f64,
    options: &SynthOptions,
) -> Vec<SynthPanorama> {
    stations_along(&route.points_enu, every_m)
        .into_iter()
        .map(|(p, heading)| scene.render(&map.frame, p, heading, options))
        .collect()
}

/// Why a pose gave no frame.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FrameError {
    /// The pose has non-finite values.
    #[error("the pose at t = {0} is not finite")]
    NotFinite(f64),
    /// The pose is far outside the map.
    #[error("the pose at t = {t} is {distance_m:.0} m from the route and every street: outside the map?")]
    OutsideMap {
        /// Its time.
        t: f64,
        /// Its distance to the nearest street.
        distance_m: f64,
    },
    /// The pose's time is before the last one's.
    #[error("the pose at t = {t} comes after t = {last}: timestamps go backwards")]
    TimeBackwards {
        /// Its time.
        t: f64,
        /// The last pose's time.
        last: f64,
    },
    /// The renderer failed.
    #[error(transparent)]
    Render(#[from] RenderError),
}

/// One rendered frame.
#[derive(Debug, Clone)]
pub struct Frame {
    /// One image per eye (one for mono).
    pub images: Vec<(Eye, image::RgbaImage)>,
    /// Guidance for the pose.
    pub guidance: Guidance,
    /// The layers that drew something (in any eye).
    pub layers_drawn: Vec<&'static str>,
    /// The panorama used, if any.
    pub pano: Option<usize>,
    /// The HUD's instruction.
    pub instruction: Option<String>,
    /// Whether the pose was too uncertain for world-anchored overlays.
    pub weak_position: bool,
    /// Where the overlays' anchors landed, per eye.
    pub anchors: Vec<crate::overlay::Anchors>,
    /// What each layer drew (screen geometry), per eye in the order of
    /// `images`.
    pub records: Vec<crate::overlay::LayerRecords>,
    /// The pose drawn (after smoothing, and the camera's registration when
    /// one was taken in).
    pub pose: Pose,
    /// What the camera frame given with the pose did
    /// ([`Session::frame_with_camera`]): the registration the filter took
    /// in, or why there is none. `None` when no frame was given.
    pub registration: Option<Result<Registration, RegistrarError>>,
}

/// The panoramas given to [`Session::enable_registration`] are not the
/// session's.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{given} panoramas given to register against, for the session's {prepared}")]
pub struct PanoramaCountError {
    /// How many were given.
    pub given: usize,
    /// How many the session was made with.
    pub prepared: usize,
}

/// A stream keeps the references of this many panoramas: the one it walks
/// by and the last.
const STREAM_REFERENCES_KEPT: usize = 2;

/// Farthest a pose may be from every street and the route.
pub const MAX_POSE_DISTANCE_M: f64 = 500.0;

/// The pipeline, warm, for a sequence of poses.
pub struct Session<'a> {
    map: &'a Map,
    route: &'a Route,
    /// The overlay scene.
    pub scene: OverlayScene,
    renderer: Renderer,
    guide: Guide<'a>,
    states: [FrameState; 3],
    last_t: Option<f64>,
    smoother: crate::pose::smooth::PoseSmoother,
    /// The panoramas behind the prepared ones (same order) and the
    /// registrar, once [`Session::enable_registration`] was called.
    registration: Option<(Vec<Arc<Panorama>>, Registrar)>,
    /// The configuration.
    pub config: SessionConfig,
}

impl<'a> Session<'a> {
    /// A session; opens a device.
    pub fn new(
        map: &'a Map,
        route: &'a Route,
        panos: &[PreparedPano],
        config: SessionConfig,
    ) -> Result<Self, RenderError> {
        let fonts = if config.style.hud.system_fonts {
            Fonts::with_system()
        } else {
            Fonts::shipped()
        };
        let renderer = Renderer::new(config.adapter, fonts)?;
        Ok(Self::with_renderer(map, route, panos, config, renderer))
    }

    /// A session on an existing renderer.
    pub fn with_renderer(
        map: &'a Map,
        route: &'a Route,
        panos: &[PreparedPano],
        config: SessionConfig,
        mut renderer: Renderer,
    ) -> Self {
        renderer.clear_caches();
        let scene = OverlayScene::new(
            map,
            route,
            config.style.clone(),
            panos
                .iter()
                .map(|p| (p.centre_enu, p.segmentation.clone(), p.samples_per_turn))
                .collect(),
        );
        let guide = Guide::new(map, route, config.style.guidance);
        let smoother = crate::pose::smooth::PoseSmoother::new(config.style.smoothing);
        Self {
            smoother,
            map,
            route,
            scene,
            renderer,
            guide,
            states: [FrameState::default(); 3],
            last_t: None,
            registration: None,
            config,
        }
    }

    /// Lets [`Session::frame_with_camera`] register the glasses' camera
    /// frames against `panoramas`: the panoramas the session's prepared
    /// ones were made from, in the same order.
    pub fn enable_registration(
        &mut self,
        panoramas: Vec<Arc<Panorama>>,
        options: RegisterOptions,
    ) -> Result<(), PanoramaCountError> {
        let prepared = self.scene.panos.len();
        if panoramas.len() != prepared {
            return Err(PanoramaCountError {
                given: panoramas.len(),
                prepared,
            });
        }
        self.registration = Some((panoramas, Registrar::new(options, STREAM_REFERENCES_KEPT)));
        Ok(())
    }

    /// Ends the session, keeping its renderer (and device) for another.
    pub fn into_renderer(self) -> Renderer {
        self.renderer
    }

    /// The renderer's adapter, for logs.
    pub fn adapter(&self) -> String {
        self.renderer.context().describe()
    }

    /// Starts a new pose sequence (progress, hysteresis and clock reset).
    pub fn reset(&mut self) {
        self.guide.reset();
        self.states = [FrameState::default(); 3];
        self.last_t = None;
        self.smoother.reset();
    }

    /// The frame of the next pose.
    pub fn frame(&mut self, pose: &Pose) -> Result<Frame, FrameError> {
        self.frame_inner(pose, None)
    }

    /// The frame of the next pose, with the glasses' camera frame taken at
    /// it (`image`, through intrinsics `k`; the camera rigid with the
    /// display and calibrated to it, so that it shares the display's
    /// pose). After smoothing, the image is registered against the
    /// panorama nearest the pose (within [`REGISTER_PANO_RADIUS_M`]) and
    /// the filter takes the registration in, so this frame and the ones
    /// after it are drawn with the heading (and, with
    /// [`RegisterOptions::position_search_m`], the position) it measured.
    /// Without [`Session::enable_registration`] or where the match is
    /// refused, the frame is drawn as [`Session::frame`] would, and
    /// [`Frame::registration`] says why.
    pub fn frame_with_camera(
        &mut self,
        pose: &Pose,
        image: &image::RgbImage,
        k: &crate::camera::Intrinsics,
    ) -> Result<Frame, FrameError> {
        self.frame_inner(pose, Some((image, k)))
    }

    fn frame_inner(
        &mut self,
        pose: &Pose,
        camera_frame: Option<(&image::RgbImage, &crate::camera::Intrinsics)>,
    ) -> Result<Frame, FrameError> {
        let finite =
            pose.t.is_finite() && pose.pos_enu.is_finite() && pose.world_from_camera.is_finite();
        if !finite {
            return Err(FrameError::NotFinite(pose.t));
        }
        if let Some(last) = self.last_t {
            if pose.t < last {
                return Err(FrameError::TimeBackwards { t: pose.t, last });
            }
        }
        let ground = DVec2::new(pose.pos_enu.x, pose.pos_enu.y);
        let street = self
            .map
            .index
            .nearest_edge(ground)
            .map_or(f64::INFINITY, |(_, q)| (q - ground).length());
        let on_route = self
            .route
            .project(ground, f64::NEG_INFINITY, f64::INFINITY)
            .map_or(f64::INFINITY, |p| p.1);
        let d = street.min(on_route);
        if d > MAX_POSE_DISTANCE_M {
            return Err(FrameError::OutsideMap {
                t: pose.t,
                distance_m: d,
            });
        }
        self.last_t = Some(pose.t);
        let mut smoothed = self.smoother.smooth(pose);
        let registration = camera_frame.map(|(image, k)| -> Result<Registration, RegistrarError> {
            let (panoramas, registrar) = self
                .registration
                .as_mut()
                .ok_or(RegistrarError::NotEnabled)?;
            let near = self
                .scene
                .pano_near(smoothed.pos_enu(), REGISTER_PANO_RADIUS_M);
            let r = registrar.register(image, k, &smoothed, near, panoramas, &self.map.frame)?;
            smoothed = self
                .smoother
                .absorb(&smoothed, &r)
                .ok_or(RegistrarError::SetAside)?;
            Ok(r)
        });
        let pose = &smoothed;
        let ground = DVec2::new(pose.pos_enu.x, pose.pos_enu.y);
        let guidance = self.guide.update(ground, pose.heading_deg());
        let eyes: &[Eye] = match self.config.stereo_ipd_m {
            Some(_) => &[Eye::Left, Eye::Right],
            None => &[Eye::Mono],
        };
        let ipd = self.config.stereo_ipd_m.unwrap_or(DEFAULT_IPD_M);
        let intrinsics = self.config.display.intrinsics();
        let mut images = Vec::with_capacity(eyes.len());
        let mut layers: Vec<&'static str> = Vec::new();
        let mut pano = None;
        let mut instruction = None;
        let mut weak = false;
        let mut anchors = Vec::new();
        let mut records = Vec::new();
        for &eye in eyes {
            let camera = Camera::new(pose, intrinsics, eye, ipd);
            let req = FrameRequest {
                camera,
                guidance: guidance.clone(),
                background: self.config.background.clone(),
                layers: self.config.layers,
                pano_radius_m: self.config.pano_radius_m,
                accuracy_m: pose.accuracy_m,
                heading_accuracy_deg: pose.heading_accuracy_deg,
            };
            let state = &mut self.states[eye as usize];
            let built = build_frame(
                &self.scene,
                self.map,
                self.route,
                &req,
                state,
                &self.renderer.fonts,
            );
            let img = self.renderer.render(&built.draw)?;
            let mut record = built.records;
            if let (true, Some(h)) = (
                self.config.count_highlight_pixels,
                record.highlight.as_mut(),
            ) {
                let mask = self.renderer.render(&built.draw.highlight_alone())?;
                h.pixels = Some(mask.pixels().filter(|p| p[3] > 0).count() as u64);
            }
            records.push(record);
            for l in built.layers_drawn {
                if !layers.contains(&l) {
                    layers.push(l);
                }
            }
            pano = built.pano;
            instruction = built.instruction;
            weak |= built.weak_position;
            anchors.push(built.anchors);
            images.push((eye, img));
        }
        let mut ordered: Vec<&'static str> = Layers::NAMES
            .iter()
            .copied()
            .filter(|n| layers.contains(n))
            .collect();
        ordered.dedup();
        Ok(Frame {
            images,
            guidance,
            layers_drawn: ordered,
            pano,
            instruction,
            weak_position: weak,
            anchors,
            records,
            pose: *pose,
            registration,
        })
    }
}

/// Prepares synthetic panoramas (segmented with the map's own buildings).
pub fn prepare_synthetic(
    map: &Map,
    synth: &[SynthPanorama],
    cloud: &CloudOptions,
) -> Result<Vec<PreparedPano>, PrepareError> {
    let segmenter = Segmenter::new(map, &map.buildings, &SegmentOptions::default())
        .map_err(|e| PrepareError(e.to_string()))?;
    synth
        .iter()
        .map(|s| prepare_panorama(&s.panorama, map, &segmenter, cloud))
        .collect()
}
