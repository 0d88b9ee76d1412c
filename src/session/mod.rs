//! A frame per pose: the whole pipeline kept warm for a sequence of poses.
//!
//! Takes a map, a route, panoramas (folders on disk or synthetic ones) and a
//! display configuration; gives a [`Session`] that turns each pose into a
//! rendered [`Frame`] (one image per eye), with the guidance and the layers
//! that drew. The map, the labelled clouds and the GPU resources stay loaded
//! between poses: this is what the glasses' display pipeline links against,
//! and the one place a pose becomes a frame: `wayglass render`, `stream`
//! and `demo`, the viewer's preview ([`Session::resume`]) and `eval` all
//! drive it. [`frame_row`] is the `frames.jsonl` row of a frame. Given the
//! panoramas behind the prepared ones ([`Session::enable_registration`]),
//! it also takes the glasses' camera frame with a pose
//! ([`Session::frame_with_camera`]) and draws with the heading the frame
//! measured.

pub mod feed;
pub mod observe;
pub mod setup;

pub use observe::{FrameObserver, PixelCounts};

use std::sync::Arc;

use glam::{DVec2, DVec3};

use crate::camera::{DisplayProfile, Eye, DEFAULT_IPD_M};
use crate::cloud::{camera_centre, cloud_from_panorama, CloudOptions};
use crate::frame::bearing_diff_deg;
use crate::guidance::{Guidance, Guide, GuideMemory};
use crate::map::Map;
use crate::overlay::{
    build_frame, Background, FrameRequest, FrameState, Layers, OverlayScene, Style,
};
use crate::panorama::{Panorama, PanoramaPose};
use crate::pose::smooth::PoseSmoother;
use crate::pose::Pose;
use crate::register::{
    RegisterOptions, Registrar, RegistrarError, Registration, REGISTER_PANO_RADIUS_M,
};
use crate::render::text::Fonts;
use crate::render::{AdapterPreference, OutputTarget, RenderError, Renderer};
use crate::route::Route;
use crate::segment::{Segmentation, Segmenter};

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
    /// Render the images; `false` builds each frame (its guidance,
    /// instruction and [`Frame::records`]) without rendering it, and
    /// [`Frame::images`] is empty: for measuring the guidance without the
    /// GPU's time.
    pub render: bool,
    /// The panoramas' registration references kept built
    /// ([`Session::enable_registration`]): a stream keeps the one it walks
    /// by and the last; a walk that comes back to panoramas (eval's
    /// look-arounds) may keep them all.
    pub registration_references: usize,
    /// Time each pass of the renderer alone ([`Renderer::set_profiling`]):
    /// [`FrameTimings::render`]'s `passes`. Slower; for finding where the
    /// time goes.
    pub profile_passes: bool,
}

impl SessionConfig {
    /// The eyes a frame is drawn for, in the order a frame's images come:
    /// left then right in stereo, else the one.
    pub fn eyes(&self) -> &'static [Eye] {
        match self.stereo_ipd_m {
            Some(_) => &[Eye::Left, Eye::Right],
            None => &[Eye::Mono],
        }
    }
}

impl Default for SessionConfig {
    fn default() -> Self {
        Self {
            display: DisplayProfile::MoverioBt300,
            stereo_ipd_m: None,
            background: Background::Transparent,
            layers: Layers::ALL,
            pano_radius_m: crate::overlay::DEFAULT_PANO_RADIUS_M,
            adapter: AdapterPreference::Gpu,
            style: Style::default(),
            render: true,
            registration_references: STREAM_REFERENCES_KEPT,
            profile_passes: false,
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
    /// The pose its cloud was built from: the panorama's own, or that pose
    /// corrected by [`refine_panorama_poses`].
    pub pose: PanoramaPose,
    /// The panorama's pose error its buildings showed, when the cloud was
    /// rebuilt without it ([`refine_panorama_poses`]).
    pub pose_correction: Option<crate::segment::align::CommonMotion>,
}

/// Smallest motion of a panorama's buildings (its shift, or its turn's
/// reach at 20 m) worth rebuilding its cloud for, metres.
pub const POSE_FIX_MIN_M: f64 = 0.5;

/// Builds and segments a panorama's cloud, from the pose its metadata
/// gives.
pub fn prepare_panorama(
    pano: &Panorama,
    map: &Map,
    segmenter: &Segmenter<'_>,
    options: &CloudOptions,
) -> Result<PreparedPano, PrepareError> {
    let cloud = cloud_from_panorama(pano, &map.frame, options)?;
    let centre = camera_centre(pano, &map.frame);
    let seg = segmenter.segment_owned(cloud, Some(centre))?;
    let (w, _) = (pano.image.width(), pano.image.height());
    let (dw, _) = pano.depth.size();
    let step = options.step.unwrap_or((w / dw.max(1)).max(1));
    Ok(PreparedPano {
        centre_enu: centre,
        segmentation: Arc::new(seg),
        samples_per_turn: w as f64 / step as f64,
        pose: pano.pose,
        pose_correction: None,
    })
}

/// Corrects the panoramas' poses by the buildings they saw, together.
/// Street View's metadata is off by a metre and a degree or so, and a
/// cloud built from it is off by as much. Each building moves the same on
/// every cloud that sees it when it is off its footprint, while a
/// panorama off its pose moves every building it sees
/// ([`crate::segment::align::panorama_motions`]); a panorama whose
/// buildings moved by [`POSE_FIX_MIN_M`] or more has its pose corrected and
/// its cloud rebuilt and segmented again. Where the panoramas' poses are
/// exact (the ideal world) the solution takes some of the buildings' own
/// offsets for the panoramas' (a few tenths of a metre): docs/evaluation.md's
/// "The realistic world" gives what that costs there. `panos` are the panoramas
/// `prepared` was made from, in its order.
pub fn refine_panorama_poses(
    prepared: &mut [PreparedPano],
    panos: &[&Panorama],
    map: &Map,
    segmenter: &Segmenter<'_>,
    options: &CloudOptions,
) -> Result<(), PrepareError> {
    let panos: Vec<Option<&Panorama>> = panos.iter().map(|p| Some(*p)).collect();
    refine_poses_of(prepared, &panos, map, segmenter, options)
}

/// [`refine_panorama_poses`] where only the panoramas given (`Some`) may
/// be corrected; the others (`None`) count as they are (the feed corrects
/// each panorama as it arrives, with those it holds).
pub fn refine_poses_of(
    prepared: &mut [PreparedPano],
    panos: &[Option<&Panorama>],
    map: &Map,
    segmenter: &Segmenter<'_>,
    options: &CloudOptions,
) -> Result<(), PrepareError> {
    use crate::segment::align::{panorama_motions_with, PanoObservation};
    let centroid = |b: usize| {
        map.buildings
            .get(b)
            .and_then(|b| geo::Centroid::centroid(&b.footprint))
            .map(|c| DVec2::new(c.x(), c.y()))
    };
    let mut obs = Vec::new();
    for (p, pp) in prepared.iter().enumerate() {
        let seg = &pp.segmentation;
        for a in &seg.alignments {
            obs.push(PanoObservation {
                pano: p,
                building: a.building,
                pivot_enu: DVec2::from(a.pivot_enu),
                shift_enu: DVec2::from(a.shift_enu),
            });
        }
        for &b in &seg.confirmed {
            if let Some(c) = centroid(b) {
                obs.push(PanoObservation {
                    pano: p,
                    building: b,
                    pivot_enu: c,
                    shift_enu: DVec2::ZERO,
                });
            }
        }
    }
    let centres: Vec<DVec2> = prepared
        .iter()
        .map(|p| DVec2::new(p.centre_enu.x, p.centre_enu.y))
        .collect();
    let pairs = panorama_pairs(prepared, &centres, panos);
    let motions = panorama_motions_with(&obs, &pairs, &centres);
    for ((pp, pano), m) in prepared.iter_mut().zip(panos).zip(motions) {
        let (Some(m), Some(pano)) = (m, pano) else {
            continue;
        };
        let reach = DVec2::from(m.shift_enu)
            .length()
            .max(m.rotate_deg.to_radians().abs() * 20.0);
        if reach < POSE_FIX_MIN_M {
            continue;
        }
        // The cloud is the world moved by M (turned about the recorded
        // centre c, then shifted by t); the true centre is M^-1(c) = c -
        // R(-theta) t, and the true heading the recorded one turned back.
        let c = map.frame.to_enu(pano.pose.pos);
        let (s, co) = (-m.rotate_deg.to_radians()).sin_cos();
        let t = DVec2::from(m.shift_enu);
        let back = DVec2::new(co * t.x - s * t.y, s * t.x + co * t.y);
        let mut moved = (*pano).clone();
        moved.pose.pos = map.frame.to_latlon(c - back);
        moved.pose.heading_deg = (pano.pose.heading_deg + m.rotate_deg).rem_euclid(360.0);
        let mut fixed = prepare_panorama(&moved, map, segmenter, options)?;
        fixed.pose_correction = Some(m);
        *pp = fixed;
    }
    Ok(())
}

/// The prepared panoramas' clouds registered pairwise
/// ([`crate::segment::pairs::register_pair`]): every two within
/// [`crate::segment::pairs::MAX_PAIR_M`] of each other of which one at
/// least may be corrected (`Some` in `panos`), in parallel.
fn panorama_pairs(
    prepared: &[PreparedPano],
    centres: &[DVec2],
    panos: &[Option<&Panorama>],
) -> Vec<crate::segment::pairs::PanoPair> {
    use crate::segment::pairs::{register_pair, WallPoints, MAX_PAIR_M};
    use rayon::prelude::*;
    let correctable = |i: usize| panos.get(i).is_some_and(|p| p.is_some());
    let mut wanted = Vec::new();
    for i in 0..prepared.len() {
        for j in i + 1..prepared.len() {
            let near = (centres[i] - centres[j]).length() <= MAX_PAIR_M;
            if near && (correctable(i) || correctable(j)) {
                wanted.push((i, j));
            }
        }
    }
    let mut used = vec![false; prepared.len()];
    for &(i, j) in &wanted {
        used[i] = true;
        used[j] = true;
    }
    let walls: Vec<Option<WallPoints>> = prepared
        .par_iter()
        .zip(centres)
        .zip(used.par_iter())
        .map(|((p, &c), &u)| u.then(|| WallPoints::of(&p.segmentation, c)))
        .collect();
    wanted
        .par_iter()
        .filter_map(|&(i, j)| {
            let (a, b) = (walls[i].as_ref()?, walls[j].as_ref()?);
            register_pair((i, a, centres[i]), (j, b, centres[j]))
        })
        .collect()
}

/// A panorama that could not be prepared.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PrepareError {
    /// Its cloud cannot be built.
    #[error("cannot use the panorama")]
    Cloud(#[from] crate::cloud::CloudError),
    /// Its cloud cannot be segmented (or the segmenter made).
    #[error("cannot segment the panorama's cloud")]
    Segment(#[from] crate::segment::SegmentError),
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
    /// [`Session::frame_into`] was given a texture count other than the
    /// eyes'.
    #[error("{given} textures given to draw into, for {eyes} eyes")]
    Targets {
        /// How many were given.
        given: usize,
        /// How many eyes the session draws.
        eyes: usize,
    },
    /// The renderer failed.
    #[error(transparent)]
    Render(#[from] RenderError),
}

/// Where [`Session`]'s frames go: read back into images (kept in the
/// [`Frame`], or handed on as each eye is done), or drawn into the
/// caller's textures, one per eye.
enum Sink<'s, 't> {
    Images,
    Handed(&'s mut dyn FnMut(Eye, image::RgbaImage)),
    Textures(&'s [OutputTarget<'t>]),
}

impl Sink<'_, '_> {
    /// Gives an eye's read-back image where this sink sends it: handed
    /// on, or kept in `images` for the [`Frame`].
    fn deliver(
        &mut self,
        eye: Eye,
        img: image::RgbaImage,
        images: &mut Vec<(Eye, image::RgbaImage)>,
    ) {
        match self {
            Sink::Handed(hand) => hand(eye, img),
            _ => images.push((eye, img)),
        }
    }
}

/// An image to read a frame back into: one given back
/// ([`Session::recycle`]), else an empty one.
fn spare_image(spare: &mut Vec<image::RgbaImage>) -> image::RgbaImage {
    spare.pop().unwrap_or_else(|| image::RgbaImage::new(0, 0))
}

/// One rendered frame.
#[derive(Debug, Clone)]
pub struct Frame {
    /// One image per eye (one for mono); none without
    /// [`SessionConfig::render`].
    pub images: Vec<(Eye, image::RgbaImage)>,
    /// Guidance for the pose.
    pub guidance: Guidance,
    /// The layers that drew something (in any eye).
    pub layers_drawn: Layers,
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
    /// How far taking that registration in turned the drawn heading
    /// (degrees, clockwise positive; the filter's weighing of the measured
    /// offset against its own heading), when it did.
    pub heading_correction_deg: Option<f64>,
    /// Where the frame's time went, per eye in the order of `images`.
    pub timings: Vec<FrameTimings>,
}

/// Where one eye's frame's time went, milliseconds.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct FrameTimings {
    /// Building the overlays' draw data on the CPU
    /// ([`crate::overlay::build_frame`]).
    pub scene_ms: f64,
    /// The renderer's stages (zero without [`SessionConfig::render`]).
    pub render: crate::render::RenderTimings,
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

/// The renderer a session draws with: its own, or one lent for the
/// session's lifetime.
enum RendererSlot<'a> {
    Owned(Box<Renderer>),
    Lent(&'a mut Renderer),
}

impl RendererSlot<'_> {
    fn get(&mut self) -> &mut Renderer {
        match self {
            Self::Owned(r) => r,
            Self::Lent(r) => r,
        }
    }

    fn get_ref(&self) -> &Renderer {
        match self {
            Self::Owned(r) => r,
            Self::Lent(r) => r,
        }
    }
}

/// What a [`Session`] keeps between poses apart from the map, the route
/// and the renderer: the overlay scene, the guide's progress, the
/// filter, the layers' hysteresis, the clock and the registrar. A caller
/// that cannot keep the session itself (it borrows the map and route:
/// the viewer, whose route changes under it) keeps these
/// ([`Session::into_parts`]) and [`Session::resume`]s.
pub struct SessionParts {
    scene: OverlayScene,
    guide: GuideMemory,
    states: [FrameState; 3],
    last_t: Option<f64>,
    smoother: PoseSmoother,
    registration: Option<(Vec<Arc<Panorama>>, Registrar)>,
    pano_poses: Vec<PanoramaPose>,
}

/// The pipeline, warm, for a sequence of poses.
pub struct Session<'a> {
    map: &'a Map,
    route: &'a Route,
    /// The overlay scene.
    pub scene: OverlayScene,
    renderer: RendererSlot<'a>,
    guide: Guide<'a>,
    states: [FrameState; 3],
    last_t: Option<f64>,
    smoother: PoseSmoother,
    /// The panoramas behind the prepared ones (same order) and the
    /// registrar, once [`Session::enable_registration`] was called.
    registration: Option<(Vec<Arc<Panorama>>, Registrar)>,
    /// The poses the prepared panoramas' clouds were built from.
    pano_poses: Vec<PanoramaPose>,
    /// The configuration (change the style with [`Session::set_style`]).
    pub config: SessionConfig,
    /// Images of frames given back ([`Session::recycle`]), rendered into
    /// again instead of allocating.
    spare_images: Vec<image::RgbaImage>,
    /// The feed the panoramas come from ([`Session::with_feed`]), and the
    /// source's index of each of the scene's panoramas.
    feed: Option<(feed::PanoramaFeed, Vec<usize>)>,
}

impl<'a> Session<'a> {
    /// A session; opens a device.
    pub fn new(
        map: &'a Map,
        route: &'a Route,
        panos: &[PreparedPano],
        config: SessionConfig,
    ) -> Result<Self, RenderError> {
        let renderer = Self::open_renderer(&config)?;
        Ok(Self::with_renderer(map, route, panos, config, renderer))
    }

    /// The renderer [`Session::new`] opens for `config`: its adapter, and
    /// the fonts its style asks for.
    pub fn open_renderer(config: &SessionConfig) -> Result<Renderer, RenderError> {
        let fonts = if config.style.hud.system_fonts {
            Fonts::with_system()
        } else {
            Fonts::shipped()
        };
        Renderer::new(config.adapter, fonts)
    }

    /// A session on an existing renderer.
    pub fn with_renderer(
        map: &'a Map,
        route: &'a Route,
        panos: &[PreparedPano],
        config: SessionConfig,
        renderer: Renderer,
    ) -> Self {
        Self::build(
            map,
            route,
            panos,
            config,
            RendererSlot::Owned(Box::new(renderer)),
        )
    }

    /// A session whose panoramas come from `feed` as the walk reaches them
    /// (see [`feed`]): each frame takes in the newest scene the feed made
    /// and tells it where the walker is; [`Frame::pano`] is the source's
    /// index. It starts with none: [`Session::wait_for_panoramas`] waits
    /// for the first. Registration ([`Session::enable_registration`]) needs
    /// the panoramas prepared up front, as [`Session::new`] takes them.
    pub fn with_feed(
        map: &'a Map,
        route: &'a Route,
        feed: feed::PanoramaFeed,
        config: SessionConfig,
        renderer: Renderer,
    ) -> Self {
        let mut s = Self::with_renderer(map, route, &[], config, renderer);
        s.feed = Some((feed, Vec::new()));
        s
    }

    /// With a feed, waits up to `timeout` for its first scene and takes it
    /// in; whether one came (always `true` without a feed). A first scene
    /// that a frame already took in counts: then it takes in a newer one if
    /// there is one, and does not wait.
    pub fn wait_for_panoramas(&mut self, timeout: std::time::Duration) -> bool {
        let Some((f, _)) = &self.feed else {
            return true;
        };
        if f.has_given_a_scene() {
            if let Some(scene) = f.try_scene() {
                self.take_scene(scene);
            }
            return true;
        }
        match f.wait_scene(timeout) {
            Some(scene) => {
                self.take_scene(scene);
                true
            }
            None => false,
        }
    }

    /// What the feed has done so far, with one.
    pub fn feed_report(&self) -> Option<feed::FeedReport> {
        self.feed.as_ref().map(|(f, _)| f.report())
    }

    fn take_scene(&mut self, s: feed::FeedScene) {
        self.scene = s.scene;
        self.pano_poses = s.poses;
        if let Some((_, sites)) = &mut self.feed {
            *sites = s.sites;
        }
        // The feed made it with the style it was last given.
        let style = self.config.style.clone();
        if self.scene.style != style {
            self.scene.set_style(style);
        }
    }

    /// A session drawing with a renderer lent for its lifetime (one
    /// device for several sessions in turn: eval, the viewer).
    pub fn on_renderer(
        map: &'a Map,
        route: &'a Route,
        panos: &[PreparedPano],
        config: SessionConfig,
        renderer: &'a mut Renderer,
    ) -> Self {
        Self::build(map, route, panos, config, RendererSlot::Lent(renderer))
    }

    fn build(
        map: &'a Map,
        route: &'a Route,
        panos: &[PreparedPano],
        config: SessionConfig,
        mut renderer: RendererSlot<'a>,
    ) -> Self {
        renderer.get().clear_caches();
        let scene = OverlayScene::new(
            map,
            route,
            config.style.clone(),
            panos
                .iter()
                .map(|p| (p.centre_enu, p.segmentation.clone(), p.samples_per_turn))
                .collect(),
        );
        let parts = SessionParts {
            guide: GuideMemory::default(),
            smoother: PoseSmoother::new(config.style.smoothing),
            scene,
            states: [FrameState::default(); 3],
            last_t: None,
            registration: None,
            pano_poses: panos.iter().map(|p| p.pose).collect(),
        };
        Self::assemble(map, route, parts, config, renderer)
    }

    fn assemble(
        map: &'a Map,
        route: &'a Route,
        parts: SessionParts,
        config: SessionConfig,
        renderer: RendererSlot<'a>,
    ) -> Self {
        let guide = Guide::resume(map, route, config.style.guidance, parts.guide);
        let mut session = Self {
            map,
            route,
            scene: parts.scene,
            renderer,
            guide,
            states: parts.states,
            last_t: parts.last_t,
            smoother: parts.smoother,
            registration: parts.registration,
            pano_poses: parts.pano_poses,
            config: config.clone(),
            spare_images: Vec::new(),
            feed: None,
        };
        session.set_style(config.style);
        session
    }

    /// Goes on from `parts` (an earlier session's on the same map and
    /// route, with the same panoramas), drawing with `renderer` and
    /// `config`; its style is taken in as [`Session::set_style`] does.
    pub fn resume(
        map: &'a Map,
        route: &'a Route,
        parts: SessionParts,
        config: SessionConfig,
        renderer: &'a mut Renderer,
    ) -> Self {
        Self::assemble(map, route, parts, config, RendererSlot::Lent(renderer))
    }

    /// Ends the session, keeping what it remembers for
    /// [`Session::resume`].
    pub fn into_parts(self) -> SessionParts {
        SessionParts {
            scene: self.scene,
            guide: self.guide.memory(),
            states: self.states,
            last_t: self.last_t,
            smoother: self.smoother,
            registration: self.registration,
            pano_poses: self.pano_poses,
        }
    }

    /// Takes a new style: the scene restyled (no rebuild), the guide's
    /// options (keeping its progress) and, when they changed, a fresh
    /// filter. The renderer's fonts stay (they follow
    /// `hud.system_fonts` when the session opens its device).
    pub fn set_style(&mut self, style: Style) {
        if self.scene.style != style {
            self.scene.set_style(style.clone());
            if let Some((f, _)) = &self.feed {
                f.set_style(style.clone());
            }
        }
        self.guide.set_options(style.guidance);
        if self.smoother.options() != style.smoothing {
            self.smoother = PoseSmoother::new(style.smoothing);
        }
        self.config.style = style;
    }

    /// The time of the last pose drawn, if any since the start or
    /// [`Session::reset`].
    pub fn last_t(&self) -> Option<f64> {
        self.last_t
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
        // Registered against the poses the clouds were built from.
        let panoramas = panoramas
            .into_iter()
            .zip(&self.pano_poses)
            .map(|(p, pose)| {
                if p.pose == *pose {
                    p
                } else {
                    let mut moved = (*p).clone();
                    moved.pose = *pose;
                    Arc::new(moved)
                }
            })
            .collect();
        self.registration = Some((
            panoramas,
            Registrar::new(options, self.config.registration_references.max(1)),
        ));
        Ok(())
    }

    /// Ends the session, keeping its renderer (and device) for another;
    /// `None` when the renderer was lent ([`Session::on_renderer`]).
    pub fn into_renderer(self) -> Option<Renderer> {
        match self.renderer {
            RendererSlot::Owned(r) => Some(*r),
            RendererSlot::Lent(_) => None,
        }
    }

    /// The map the session draws on.
    pub fn map(&self) -> &'a Map {
        self.map
    }

    /// The renderer's adapter, for logs.
    pub fn adapter(&self) -> String {
        self.renderer.get_ref().context().describe()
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
        self.frame_inner(pose, None, None, Sink::Images)
    }

    /// The frame of the next pose drawn straight into the caller's
    /// textures, one per eye (left then right in stereo), with no
    /// read-back: [`Frame::images`] is empty and the rest is
    /// [`Session::frame`]'s. Each texture is the display's size, one of
    /// [`crate::render::OUTPUT_FORMATS`], on the renderer's device (a
    /// session [`Session::on_renderer`] of one made with
    /// [`crate::render::RenderContext::from_device`]), and says its alpha
    /// convention and blending ([`OutputTarget`]). The frames are
    /// submitted on the queue and not waited for. Drawn whatever
    /// [`SessionConfig::render`] says.
    ///
    /// Too few or too many textures for the eyes is
    /// [`FrameError::Targets`]; a texture that cannot take the frame,
    /// [`RenderError::BadTarget`].
    pub fn frame_into(
        &mut self,
        pose: &Pose,
        targets: &[OutputTarget<'_>],
    ) -> Result<Frame, FrameError> {
        let eyes = self.eyes().len();
        if targets.len() != eyes {
            return Err(FrameError::Targets {
                given: targets.len(),
                eyes,
            });
        }
        self.frame_inner(pose, None, None, Sink::Textures(targets))
    }

    /// The frame of the next pose (with the glasses' camera frame taken at
    /// it, where there is one), each eye's image handed to `on_eye` as
    /// soon as it is read back, before the next eye is drawn: a stream
    /// sends the left eye on while the right is drawn. [`Frame::images`]
    /// is empty; the rest is [`Session::frame`]'s. On an error no further
    /// eye is handed on (those handed stay handed).
    pub fn frame_handed(
        &mut self,
        pose: &Pose,
        camera_frame: Option<(&image::RgbImage, &crate::camera::Intrinsics)>,
        on_eye: &mut dyn FnMut(Eye, image::RgbaImage),
    ) -> Result<Frame, FrameError> {
        self.frame_inner(pose, camera_frame, None, Sink::Handed(on_eye))
    }

    /// The eyes a frame is drawn for ([`SessionConfig::eyes`]).
    fn eyes(&self) -> &'static [Eye] {
        self.config.eyes()
    }

    /// The frame of the next pose (with the glasses' camera frame taken at
    /// it, as [`Session::frame_with_camera`] takes one), showing each eye
    /// to `observer` once it is rendered: for measuring a frame (its
    /// layers' pixels, [`PixelCounts`]) outside the path that draws it.
    pub fn frame_observed(
        &mut self,
        pose: &Pose,
        camera_frame: Option<(&image::RgbImage, &crate::camera::Intrinsics)>,
        observer: &mut dyn FrameObserver,
    ) -> Result<Frame, FrameError> {
        self.frame_inner(pose, camera_frame, Some(observer), Sink::Images)
    }

    /// Gives a frame's images back to be rendered into by the next frames:
    /// a loop that is done with each frame before the next (a stream)
    /// allocates no images then.
    pub fn recycle(&mut self, frame: Frame) {
        self.recycle_images(frame.images.into_iter().map(|(_, img)| img));
    }

    /// Gives images back to be rendered into by the next frames, as
    /// [`Session::recycle`] does, for a loop that has taken a frame's
    /// images apart (a stream whose writer thread hands them back once
    /// written). At most 4 are kept: two frames in flight in stereo.
    pub fn recycle_images(&mut self, images: impl IntoIterator<Item = image::RgbaImage>) {
        for img in images {
            if self.spare_images.len() < 4 {
                self.spare_images.push(img);
            }
        }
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
        self.frame_inner(pose, Some((image, k)), None, Sink::Images)
    }

    fn frame_inner(
        &mut self,
        pose: &Pose,
        camera_frame: Option<(&image::RgbImage, &crate::camera::Intrinsics)>,
        mut observer: Option<&mut dyn FrameObserver>,
        mut sink: Sink<'_, '_>,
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
        if let Some((f, _)) = &self.feed {
            if let Some(scene) = f.try_scene() {
                self.take_scene(scene);
            }
        }
        let mut smoothed = self.smoother.smooth(pose);
        let mut heading_correction_deg = None;
        let registration = camera_frame.map(|(image, k)| -> Result<Registration, RegistrarError> {
            let (panoramas, registrar) = self
                .registration
                .as_mut()
                .ok_or(RegistrarError::NotEnabled)?;
            let near = self
                .scene
                .pano_near(smoothed.pos_enu(), REGISTER_PANO_RADIUS_M);
            let r = registrar.register(image, k, &smoothed, near, panoramas, &self.map.frame)?;
            let before = smoothed.heading_deg();
            smoothed = self
                .smoother
                .absorb(&smoothed, &r)
                .ok_or(RegistrarError::SetAside)?;
            heading_correction_deg = Some(bearing_diff_deg(before, smoothed.heading_deg()));
            Ok(r)
        });
        let pose = &smoothed;
        let ground = DVec2::new(pose.pos_enu.x, pose.pos_enu.y);
        let guidance = self.guide.update(ground, pose.heading_deg());
        if let Some((f, _)) = &self.feed {
            f.tell(ground);
        }
        if let Some(o) = observer.as_deref_mut() {
            o.begin_frame();
        }
        let eyes = self.eyes();
        let ipd = self.config.stereo_ipd_m.unwrap_or(DEFAULT_IPD_M);
        let intrinsics = self.config.display.intrinsics();
        let mut images = Vec::with_capacity(eyes.len());
        let mut layers = Layers::NONE;
        let mut pano = None;
        let mut instruction = None;
        let mut weak = false;
        let mut anchors = Vec::new();
        let mut records = Vec::new();
        let mut timings = Vec::new();
        // The eyes' draw data first (the CPU side), then their rendering:
        // a stereo pair read back goes to the GPU as two submissions
        // before either is waited for (`Renderer::render_pair`).
        let mut built_eyes = Vec::with_capacity(eyes.len());
        for &eye in eyes {
            let scene_started = std::time::Instant::now();
            let req = FrameRequest::for_eye(pose, intrinsics, eye, ipd, guidance.clone())
                .with_background(self.config.background.clone())
                .with_layers(self.config.layers)
                .with_pano_radius_m(self.config.pano_radius_m);
            let state = &mut self.states[eye as usize];
            let built = build_frame(
                &self.scene,
                self.map,
                self.route,
                &req,
                state,
                &self.renderer.get_ref().fonts,
            );
            let timing = FrameTimings {
                scene_ms: scene_started.elapsed().as_secs_f64() * 1e3,
                ..Default::default()
            };
            built_eyes.push((eye, built, timing));
        }
        let renderer = self.renderer.get();
        renderer.set_profiling(self.config.profile_passes);
        let paired = self.config.render
            && observer.is_none()
            && !matches!(sink, Sink::Textures(_))
            && built_eyes.len() == 2;
        if paired {
            let imgs = [(); 2].map(|_| spare_image(&mut self.spare_images));
            let (left, right) = built_eyes.split_at_mut(1);
            let (l, r) = (&mut left[0], &mut right[0]);
            let mut render_timings = [None, None];
            renderer.render_pair([&l.1.draw, &r.1.draw], imgs, &mut |i, img, t| {
                render_timings[i] = Some(t.clone());
                sink.deliver(eyes[i], img, &mut images);
            })?;
            let [tl, tr] = render_timings;
            l.2.render = tl.unwrap_or_default();
            r.2.render = tr.unwrap_or_default();
        } else {
            for (i, (eye, built, timing)) in built_eyes.iter_mut().enumerate() {
                let eye = *eye;
                if let Sink::Textures(targets) = &sink {
                    let target = targets.get(i).ok_or(FrameError::Targets {
                        given: targets.len(),
                        eyes: eyes.len(),
                    })?;
                    renderer.render_to_texture(&built.draw, target)?;
                    timing.render = renderer.last_timings().clone();
                    if let Some(o) = observer.as_deref_mut() {
                        o.rendered(eye, &built.draw, &mut built.records, renderer)?;
                    }
                } else if self.config.render {
                    let mut img = spare_image(&mut self.spare_images);
                    renderer.render_into(&built.draw, &mut img)?;
                    timing.render = renderer.last_timings().clone();
                    if let Some(o) = observer.as_deref_mut() {
                        o.rendered(eye, &built.draw, &mut built.records, renderer)?;
                    }
                    sink.deliver(eye, img, &mut images);
                }
            }
        }
        for (_, built, timing) in built_eyes {
            timings.push(timing);
            records.push(built.records);
            layers = layers.union(built.layers_drawn);
            pano = match &self.feed {
                Some((_, sites)) => built.pano.and_then(|i| sites.get(i).copied()),
                None => built.pano,
            };
            instruction = built.instruction;
            weak |= built.weak_position;
            anchors.push(built.anchors);
        }
        Ok(Frame {
            images,
            guidance,
            layers_drawn: layers,
            pano,
            instruction,
            weak_position: weak,
            anchors,
            records,
            pose: *pose,
            registration,
            heading_correction_deg,
            timings,
        })
    }
}

/// A frame's file name as `render` writes it: `frame_NNNNNN.png`, with
/// `_left` and `_right` in stereo ([`crate::camera::Eye::file_suffix`]).
pub fn frame_file_name(index: usize, eye: crate::camera::Eye) -> String {
    format!("frame_{index:06}{}.png", eye.file_suffix())
}

/// One row of `frames.jsonl` (what `wayglass render`, `stream` and `demo`
/// write per frame, and what a program linking wayglass writes the same
/// way): `frame` (`index`), `t`, `state`, `layers_drawn`, `instruction`,
/// `weak_position`, `pano`, the reported pose (`lat`, `lon`,
/// `heading_deg`), the pose drawn (`drawn`: `lat`, `lon`, `heading_deg`,
/// `accuracy_m`, `heading_accuracy_deg`), `progress_m`,
/// `next_turn_distance_m`, `mouth_relative_deg`, `gap_relative_deg` and
/// `layers` (each eye's [`crate::overlay::LayerRecords`]). The commands add
/// `registration` ([`registration_row`]) and `files`.
pub fn frame_row(
    index: usize,
    reported: &Pose,
    f: &Frame,
    frame: &crate::frame::LocalFrame,
) -> serde_json::Value {
    let ll = frame.to_latlon(reported.pos_enu());
    let drawn = frame.to_latlon(f.pose.pos_enu());
    serde_json::json!({
        "frame": index,
        "t": reported.t,
        "state": f.guidance.state.name(),
        "layers_drawn": f.layers_drawn,
        "instruction": f.instruction,
        "weak_position": f.weak_position,
        "pano": f.pano,
        "lat": ll.lat,
        "lon": ll.lon,
        "heading_deg": reported.heading_deg(),
        "drawn": {
            "lat": drawn.lat,
            "lon": drawn.lon,
            "heading_deg": f.pose.heading_deg(),
            "accuracy_m": f.pose.accuracy_m,
            "heading_accuracy_deg": f.pose.heading_accuracy_deg,
        },
        "progress_m": f.guidance.progress_m,
        "next_turn_distance_m": f.guidance.next_turn.as_ref().map(|t| t.distance_m),
        "mouth_relative_deg": f.guidance.next_turn.as_ref().map(|t| t.mouth_relative_deg),
        "gap_relative_deg": f.guidance.next_turn.as_ref().map(|t| t.gap_relative_deg),
        // Per eye (one for a mono frame; left, right in stereo).
        "layers": f.records,
    })
}

/// A frame's `registration` in `frames.jsonl`: null without a camera
/// frame; the match (`heading_offset_deg`, `score`, `sigma_deg`,
/// `position_offset_enu`); or `{"refused": why}`.
pub fn registration_row(f: &Frame) -> serde_json::Value {
    match &f.registration {
        None => serde_json::Value::Null,
        Some(Ok(r)) => serde_json::json!({
            "heading_offset_deg": r.heading_offset_deg,
            "score": r.score,
            "sigma_deg": r.sigma_deg,
            "position_offset_enu": r.position_offset_enu,
            "full": r.full,
        }),
        Some(Err(e)) => serde_json::json!({ "refused": e.to_string() }),
    }
}
