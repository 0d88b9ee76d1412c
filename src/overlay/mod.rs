//! The overlays: per-frame draw data for the turn arrow, the intersection
//! contour, the off-view alarm arrow, the destination highlight and the
//! HUD.
//!
//! Takes the map, the route, the panoramas' labelled clouds (an
//! [`OverlayScene`], built once), and per frame a camera, the guidance for
//! its pose, the background and the layers asked for; gives a
//! [`FrameDraw`] for the renderer, the names of the layers that drew
//! something and a record of each one's screen geometry
//! ([`LayerRecords`]). Nothing here touches the GPU.
//!
//! The scene's analysis, done once per panorama (the clouds split for
//! drawing, the buildings placed, the destination's seen tops and sparse
//! walls), is [`scene`]. Per frame, [`build_frame`] works out the frame's
//! context once (the panorama used, its ground, the confidence, the turn)
//! and calls the layers in their drawing order, each in its own file:
//! `background`, `occluders`, `alarm` (decided before the arrow, drawn
//! after the contour), `arrow`, `contour`, `highlight`, `hud`. The draw data they
//! give is [`crate::draw`]'s. A frame stands on one ground plane (its
//! panorama's, see `frame_ground`): the eye and the overlays on the ground
//! are placed on it here, the buildings' meshes carry heights above it
//! and the renderer lifts them ([`crate::draw::MeshVertex::ground`]).

mod alarm;
mod arrow;
mod background;
mod contour;
pub mod geometry;
mod highlight;
mod hud;
mod occluders;
pub mod scene;
pub mod seen;
pub mod style;

pub use scene::{alone_buildings, OverlayScene, PanoLayer, SeenTop, MIN_DESTINATION_POINTS};

use std::sync::Arc;

use glam::{DVec2, DVec3};

use crate::camera::{Camera, Projection};
use crate::draw::text::{Fonts, TextItem};
use crate::draw::{FrameDraw, Vertex2d};
use crate::guidance::{Guidance, GuidanceState, NextTurn};
use crate::map::Map;
use crate::route::{Route, Turn};
pub use style::Style;

/// An overlay layer. This table is the one place a layer is named: the
/// `--layers` option, frame records and the layers themselves take their
/// names from [`Layer::name`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Layer {
    /// The turn arrow in the gap.
    Arrow,
    /// The intersection's contour.
    Contour,
    /// The off-view alarm arrow.
    Alarm,
    /// The destination highlight and its legend.
    Highlight,
    /// The instruction line.
    Hud,
}

impl Layer {
    /// Every layer, in drawing order.
    pub const ALL: [Layer; 5] = [
        Layer::Arrow,
        Layer::Contour,
        Layer::Alarm,
        Layer::Highlight,
        Layer::Hud,
    ];

    /// The layer's name, as `--layers` takes it and frame records write it.
    pub const fn name(self) -> &'static str {
        match self {
            Layer::Arrow => "arrow",
            Layer::Contour => "contour",
            Layer::Alarm => "alarm",
            Layer::Highlight => "highlight",
            Layer::Hud => "hud",
        }
    }

    const fn bit(self) -> u8 {
        1 << self as u8
    }
}

impl std::fmt::Display for Layer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Layer {
    type Err = String;

    /// A layer's name.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Layer::ALL
            .into_iter()
            .find(|l| l.name() == s)
            .ok_or_else(|| format!("unknown layer {s:?}: use {}", Layers::ALL))
    }
}

/// A set of overlay layers: those asked for, or those that drew something.
///
/// ```
/// use wayglass::overlay::{Layer, Layers};
/// let l: Layers = "hud, arrow".parse().unwrap();
/// assert!(l.contains(Layer::Arrow) && !l.contains(Layer::Alarm));
/// // Listed in drawing order, whatever order they were asked in.
/// assert_eq!(l.to_string(), "arrow, hud");
/// assert_eq!(Layers::only(Layer::Highlight).names(), ["highlight"]);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Layers(u8);

impl Layers {
    /// Every layer.
    pub const ALL: Layers = Layers((1 << Layer::ALL.len()) - 1);
    /// No layer.
    pub const NONE: Layers = Layers(0);

    /// One layer alone.
    pub const fn only(layer: Layer) -> Layers {
        Layers(layer.bit())
    }

    /// Whether the set holds `layer`.
    pub const fn contains(self, layer: Layer) -> bool {
        self.0 & layer.bit() != 0
    }

    /// Whether the set is empty.
    pub const fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// Adds `layer`.
    pub fn insert(&mut self, layer: Layer) {
        self.0 |= layer.bit();
    }

    /// The set with `other`'s layers too.
    pub const fn union(self, other: Layers) -> Layers {
        Layers(self.0 | other.0)
    }

    /// The layers, in drawing order.
    pub fn iter(self) -> impl Iterator<Item = Layer> {
        Layer::ALL.into_iter().filter(move |&l| self.contains(l))
    }

    /// The layers' names, in drawing order.
    pub fn names(self) -> Vec<&'static str> {
        self.iter().map(Layer::name).collect()
    }
}

impl std::fmt::Display for Layers {
    /// The names, comma-separated, in drawing order.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.names().join(", "))
    }
}

impl std::str::FromStr for Layers {
    type Err = String;

    /// A comma list of layer names, or `all`.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let mut l = Layers::NONE;
        for name in s.split(',').map(str::trim).filter(|n| !n.is_empty()) {
            if name == "all" {
                l = Layers::ALL;
            } else {
                l.insert(name.parse()?);
            }
        }
        Ok(l)
    }
}

impl serde::Serialize for Layers {
    /// A list of names, in drawing order.
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.iter().map(Layer::name))
    }
}

/// What is under the overlay.
#[derive(Debug, Clone, PartialEq)]
pub enum Background {
    /// Transparent (optical see-through glasses).
    Transparent,
    /// Black (additive displays).
    Black,
    /// The panorama's cloud rendered from the pose with its own colours,
    /// the extruded OSM buildings where it has holes.
    Virtual,
    /// A picture (a camera frame), stretched to the frame.
    Image(Arc<image::RgbaImage>),
}

/// State kept between the frames of one stream (hysteresis).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FrameState {
    /// Whether the alarm arrow was shown in the last frame.
    pub alarm_shown: bool,
    /// Whether it was the turn-around cue (the gap behind the wearer).
    pub alarm_behind: bool,
    /// Which way the turn-around cue's hook turns (kept while it shows,
    /// so that it does not flip with small head movements): right.
    pub behind_right: bool,
    /// Whether the pose was too uncertain for world-anchored overlays.
    pub weak: bool,
}

/// One frame to build.
#[derive(Debug, Clone)]
pub struct FrameRequest {
    /// The camera.
    pub camera: Camera,
    /// Guidance for its pose.
    pub guidance: Guidance,
    /// The background.
    pub background: Background,
    /// The layers asked for.
    pub layers: Layers,
    /// Largest distance to a panorama whose cloud is used, metres. Zero
    /// uses no panorama at all: the highlight is the OSM extrusion as
    /// mapped, not as any panorama aligned it.
    pub pano_radius_m: f64,
    /// The pose's claimed position accuracy, metres.
    pub accuracy_m: Option<f64>,
    /// The pose's claimed heading accuracy, degrees.
    pub heading_accuracy_deg: Option<f64>,
    /// The camera's offset from the head's centre along its x axis, metres
    /// ([`crate::camera::Eye::offset_m`]; 0 for mono): in stereo the
    /// screen-anchored layers get the disparity of `hud.vergence_m`.
    pub eye_offset_m: f64,
}

/// The panorama radius a [`FrameRequest`] uses unless told otherwise:
/// clouds of panoramas within 25 m of the camera.
pub const DEFAULT_PANO_RADIUS_M: f64 = 25.0;

impl FrameRequest {
    /// A request for `camera` and its guidance, with the defaults a session
    /// uses: a transparent background, every layer, panoramas within
    /// [`DEFAULT_PANO_RADIUS_M`], no claimed accuracy and a mono eye. The
    /// `with_*` methods change one field each.
    ///
    /// ```
    /// # use wayglass::camera::{Camera, DisplayProfile, Eye};
    /// # use wayglass::guidance::Guidance;
    /// # use wayglass::overlay::{Background, FrameRequest, Layer, Layers};
    /// # use wayglass::pose::Pose;
    /// # fn doc(pose: &Pose, guidance: Guidance) {
    /// let k = DisplayProfile::MoverioBt300.intrinsics();
    /// let req = FrameRequest::for_eye(pose, k, Eye::Left, 0.063, guidance)
    ///     .with_background(Background::Black)
    ///     .with_layers(Layers::only(Layer::Highlight));
    /// assert!(req.eye_offset_m < 0.0);
    /// # }
    /// ```
    pub fn new(camera: Camera, guidance: Guidance) -> Self {
        Self {
            camera,
            guidance,
            background: Background::Transparent,
            layers: Layers::ALL,
            pano_radius_m: DEFAULT_PANO_RADIUS_M,
            accuracy_m: None,
            heading_accuracy_deg: None,
            eye_offset_m: 0.0,
        }
    }

    /// A request for one eye of a pose: its camera for the eye (the
    /// interpupillary distance `ipd_m`), the eye's offset and the pose's
    /// claimed accuracies, with [`FrameRequest::new`]'s other defaults.
    pub fn for_eye(
        pose: &crate::pose::Pose,
        intrinsics: crate::camera::Intrinsics,
        eye: crate::camera::Eye,
        ipd_m: f64,
        guidance: Guidance,
    ) -> Self {
        Self::new(Camera::new(pose, intrinsics, eye, ipd_m), guidance)
            .with_accuracy(pose.accuracy_m, pose.heading_accuracy_deg)
            .with_eye_offset_m(eye.offset_m(ipd_m))
    }

    /// The background.
    pub fn with_background(mut self, background: Background) -> Self {
        self.background = background;
        self
    }

    /// The layers asked for.
    pub fn with_layers(mut self, layers: Layers) -> Self {
        self.layers = layers;
        self
    }

    /// The largest distance to a panorama whose cloud is used, metres.
    pub fn with_pano_radius_m(mut self, pano_radius_m: f64) -> Self {
        self.pano_radius_m = pano_radius_m;
        self
    }

    /// The pose's claimed position (metres) and heading (degrees) accuracy.
    pub fn with_accuracy(mut self, accuracy_m: Option<f64>, heading_deg: Option<f64>) -> Self {
        self.accuracy_m = accuracy_m;
        self.heading_accuracy_deg = heading_deg;
        self
    }

    /// The camera's offset from the head's centre along its x axis, metres.
    pub fn with_eye_offset_m(mut self, eye_offset_m: f64) -> Self {
        self.eye_offset_m = eye_offset_m;
        self
    }
}

/// A built frame.
#[derive(Debug, Clone)]
pub struct BuiltFrame {
    /// What to draw.
    pub draw: FrameDraw,
    /// The layers that drew something.
    pub layers_drawn: Layers,
    /// The panorama whose cloud was used, if any.
    pub pano: Option<usize>,
    /// The HUD's instruction, if any.
    pub instruction: Option<String>,
    /// Whether the pose was too uncertain for world-anchored overlays.
    pub weak_position: bool,
    /// Where the arrow's tip and the highlight's centre landed (pixels),
    /// when drawn: for stability measurements.
    pub anchors: Anchors,
    /// What each layer drew, in screen pixels.
    pub records: LayerRecords,
}

/// What one frame drew, layer by layer, in the frame's pixels (x right,
/// y down, from the top-left corner): tools and tests check overlays from
/// these instead of from pixels. A box is `[x0, y0, x1, y1]`, clipped to
/// the frame.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct LayerRecords {
    /// The turn arrow, when drawn.
    pub arrow: Option<ArrowRecord>,
    /// The alarm, when drawn.
    pub alarm: Option<AlarmRecord>,
    /// The destination highlight, when drawn.
    pub highlight: Option<HighlightRecord>,
    /// The destination's label, when drawn.
    pub label: Option<TextRecord>,
    /// The instruction line, when drawn.
    pub hud: Option<TextRecord>,
}

/// The turn arrow as drawn.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ArrowRecord {
    /// The head's tip in the world (ENU metres, at the arrow's height).
    pub tip_enu: [f64; 3],
    /// The head's tip on screen, when in front of the eye and inside the
    /// frame.
    pub tip_px: Option<[f64; 2]>,
    /// The way the head points on screen (a unit vector), when both its
    /// base and tip are in front of the eye.
    pub direction_px: Option<[f64; 2]>,
    /// Whether the whole head (its tip and both barbs) lands in the frame.
    pub head_in_frame: bool,
    /// The raised arrow's length on screen, tail to tip, pixels (when both
    /// are in front of the eye).
    pub length_px: Option<f64>,
    /// The bounding box of its vertices in front of the eye, when any
    /// land in the frame (occlusion not accounted).
    pub bbox_px: Option<[f64; 4]>,
    /// The pixels where it is seen, nothing nearer hiding it, when counted
    /// (the renderer's arrow alone: see [`crate::session::PixelCounts`]).
    pub visible_px: Option<u64>,
    /// The pixels where something nearer hides it and its ghost is drawn
    /// (the style's `arrow.hidden_alpha` and `arrow.hidden_outline`),
    /// when counted (the renderer's ghost alone).
    pub hidden_px: Option<u64>,
}

/// The alarm as drawn.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct AlarmRecord {
    /// Which way the wearer must turn their head.
    pub side: AlarmSide,
    /// What it points to.
    pub target: AlarmTarget,
    /// Its centre.
    pub centre_px: [f32; 2],
    /// The way it points on screen (a unit vector); for the turn-around
    /// cue, the way its hook turns.
    pub direction_px: [f32; 2],
    /// Its bounding box.
    pub bbox_px: [f32; 4],
    /// The gap's bearing relative to the heading it was drawn for,
    /// degrees (positive right).
    pub gap_relative_deg: f64,
    /// What it points to, written under it: the outgoing street's name
    /// ("Next turn" without one), the way ahead's street ("Way ahead"
    /// without one), "Route" off route, the destination's name on
    /// arrival, "Turn around" behind.
    pub label: TextRecord,
}

/// The destination highlight as drawn.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct HighlightRecord {
    /// What it was drawn from.
    pub source: HighlightSource,
    /// The bounding box of its geometry in front of the eye, when any
    /// lands in the frame (occlusion not accounted).
    pub bbox_px: Option<[f64; 4]>,
    /// Its fill's alpha as drawn (the style's, scaled down where its box
    /// covers much of the frame).
    pub fill_alpha: f32,
    /// The pixels it covers after occlusion, when counted (the renderer's
    /// highlight alone: see [`crate::session::PixelCounts`]).
    pub pixels: Option<u64>,
}

/// A line of text as drawn.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TextRecord {
    /// The text.
    pub text: String,
    /// Its baseline's left end.
    pub origin_px: [f32; 2],
    /// Its box (advance width by size, ascent to descent).
    pub bbox_px: [f32; 4],
    /// The backing plate's box, when it has one.
    pub plate_px: Option<[f32; 4]>,
}

/// Grows `bbox` (`[x0, y0, x1, y1]`, or none yet) by the frame-clipped
/// projections of `points` in front of the camera.
fn screen_bbox(cam: &Camera, points: impl IntoIterator<Item = DVec3>) -> Option<[f64; 4]> {
    let k = cam.intrinsics;
    let (w, h) = (k.width as f64, k.height as f64);
    let mut b: Option<[f64; 4]> = None;
    for p in points {
        if let Projection::InFront { u, v, .. } = cam.project(p) {
            let (u, v) = (u.clamp(0.0, w), v.clamp(0.0, h));
            b = Some(match b {
                None => [u, v, u, v],
                Some([x0, y0, x1, y1]) => [x0.min(u), y0.min(v), x1.max(u), y1.max(v)],
            });
        }
    }
    b.filter(|[x0, y0, x1, y1]| x1 > x0 || y1 > y0)
}

/// The frame-clipped screen box of world segments, each first cut at a
/// plane 5 cm in front of the eye (a wall beside the walker, its far
/// corners behind them, still spans the frame).
fn segments_bbox(cam: &Camera, segs: &[(DVec3, DVec3)]) -> Option<[f64; 4]> {
    const NEAR_M: f64 = 0.05;
    let clipped = segs.iter().filter_map(|&(a, b)| {
        let (za, zb) = (cam.to_camera(a).z, cam.to_camera(b).z);
        let cut = |p: DVec3, q: DVec3, zp: f64, zq: f64| p + (q - p) * ((NEAR_M - zp) / (zq - zp));
        match (za >= NEAR_M, zb >= NEAR_M) {
            (true, true) => Some((a, b)),
            (true, false) => Some((a, cut(a, b, za, zb))),
            (false, true) => Some((cut(b, a, zb, za), b)),
            (false, false) => None,
        }
    });
    screen_bbox(cam, clipped.flat_map(|(a, b)| [a, b]))
}

/// The box of the screen-space triangles' vertices.
fn shapes_bbox(shapes: &[Vertex2d]) -> [f32; 4] {
    shapes.iter().fold(
        [
            f32::INFINITY,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NEG_INFINITY,
        ],
        |[x0, y0, x1, y1], v| {
            [
                x0.min(v.pos_px[0]),
                y0.min(v.pos_px[1]),
                x1.max(v.pos_px[0]),
                y1.max(v.pos_px[1]),
            ]
        },
    )
}

/// Where a world point lies from the camera: its azimuth (positive right)
/// and elevation (positive up) in the camera's frame, degrees.
fn camera_angles_deg(cam: &Camera, p: DVec3) -> (f64, f64) {
    let d = cam.world_from_camera.inverse() * (p - cam.centre_enu);
    (
        d.x.atan2(d.z).to_degrees(),
        (-d.y).atan2(d.x.hypot(d.z)).to_degrees(),
    )
}

/// Which way the alarm arrow points.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum AlarmSide {
    /// Turn left.
    Left,
    /// Turn right.
    Right,
    /// Look up.
    Up,
    /// Look down.
    Down,
    /// Turn around: the gap is behind (150 degrees or more from the
    /// heading; it stays until 140).
    Behind,
}

/// What the alarm points to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum AlarmTarget {
    /// The next turn's gap (a turn within `alarm.within_m`).
    Turn,
    /// The way ahead: the route's point `guidance.gap_lead_m` ahead of the
    /// wearer's progress (no turn near).
    WayAhead,
    /// Off route: the nearest point of the route.
    Route,
    /// Arrived: the destination's nearest wall.
    Destination,
}

/// From how far from the heading (degrees) the gap counts as behind the
/// wearer, and the alarm becomes the turn-around cue ...
pub const BEHIND_ENTER_DEG: f64 = 150.0;
/// ... and back under which it is a side alarm again.
pub const BEHIND_EXIT_DEG: f64 = 140.0;

/// What a frame's destination highlight was drawn from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum HighlightSource {
    /// The panorama's points of the destination.
    Cloud,
    /// Those, plus the extruded walls the panorama saw too sparsely.
    CloudAndPatch,
    /// The points, plus the extrusion of the footprint as the panoramas
    /// aligned it (for the walls the points miss).
    CloudAndAlignedExtrusion,
    /// The extruded OSM footprint alone (no panorama, or too few points).
    Extrusion,
    /// The extrusion of the footprint as a panorama's segmentation moved it
    /// onto the walls (too few points of the destination itself): the
    /// panorama that pins it best, else the pose's own.
    AlignedExtrusion,
}

/// Screen positions of the overlays' anchors.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Anchors {
    /// The turn arrow's tip in the world (ENU metres).
    pub arrow_tip_enu: Option<[f64; 2]>,
    /// The bearing of the arrow's head, degrees.
    pub arrow_bearing_deg: Option<f64>,
    /// Which way the alarm points.
    pub alarm_side: Option<AlarmSide>,
    /// The turn arrow's tip.
    pub arrow_tip_px: Option<[f64; 2]>,
    /// The centre of the destination's footprint at mid-height.
    pub highlight_centre_px: Option<[f64; 2]>,
    /// What the highlight was drawn from, when drawn.
    pub highlight_source: Option<HighlightSource>,
    /// The alarm arrow's centre.
    pub alarm_px: Option<[f32; 2]>,
}

/// The camera's horizontal field of view as a triangle on the ground
/// reaching `range_m` (ENU xy), from the image's left and right edges at
/// its middle row.
pub(crate) fn view_wedge(camera: &Camera, range_m: f64) -> Option<geo::Polygon<f64>> {
    let k = camera.intrinsics;
    let edge = |u: f64| {
        let ray = camera.world_from_camera * DVec3::new((u - k.cx) / k.fx, 0.0, 1.0);
        ray.truncate().try_normalize()
    };
    let (l, r) = (edge(0.0)?, edge(k.width as f64)?);
    let c = camera.centre_enu.truncate();
    let (a, b) = (c + l * range_m, c + r * range_m);
    Some(geo::Polygon::new(
        geo::LineString::from(vec![(c.x, c.y), (a.x, a.y), (b.x, b.y), (c.x, c.y)]),
        vec![],
    ))
}

fn project_in(camera: &Camera, p: DVec3) -> Option<(f64, f64)> {
    match camera.project(p) {
        Projection::InFront { u, v, .. } if camera.in_image(u, v) => Some((u, v)),
        _ => None,
    }
}

/// Rounds a distance for speech: whole metres below 20, fives below 100,
/// tens above.
pub fn spoken_distance(m: f64) -> String {
    let m = m.max(0.0);
    let r = if m < 20.0 {
        m.round()
    } else if m < 100.0 {
        (m / 5.0).round() * 5.0
    } else {
        (m / 10.0).round() * 10.0
    };
    format!("{r:.0} m")
}

/// The instruction line for a guidance.
pub fn instruction(g: &Guidance, route: &Route) -> String {
    let dest = route
        .destination
        .as_ref()
        .and_then(|d| d.name.clone())
        .unwrap_or_else(|| "the destination".into());
    let onto = |t: &crate::guidance::NextTurn| {
        t.out_street
            .as_ref()
            .map(|s| format!(" onto {s}"))
            .unwrap_or_default()
    };
    match (g.state, &g.next_turn) {
        (GuidanceState::Arrived, _) => format!("Arrived: {dest}"),
        (GuidanceState::OffRoute, _) => {
            let b = g.back_to_route;
            let (d, rel) = b.map_or((0.0, 0.0), |b| (b.distance_m, b.relative_deg));
            let dir = match rel {
                r if r.abs() <= 30.0 => "ahead",
                r if r.abs() >= 150.0 => "behind you",
                r if r > 0.0 => "to your right",
                _ => "to your left",
            };
            format!("Off route: the route is {} {dir}", spoken_distance(d))
        }
        (GuidanceState::AtTurn, Some(t)) => format!("{} now{}", t.class.words(), onto(t)),
        (GuidanceState::ApproachingTurn, Some(t)) => {
            format!(
                "{} in {}{}",
                t.class.words(),
                spoken_distance(t.distance_m),
                onto(t)
            )
        }
        (_, Some(t)) => format!(
            "Continue {}, then {}",
            spoken_distance(t.distance_m),
            t.class.words().to_lowercase()
        ),
        (_, None) => format!("Continue {} to {dest}", spoken_distance(g.remaining_m)),
    }
}

/// The name a building is shown by: in the style's language if the map has
/// it, else its `name`.
pub fn shown_name<'m>(b: &'m crate::map::Building, style: &Style) -> Option<&'m str> {
    style
        .hud
        .name_language
        .as_ref()
        .and_then(|l| b.names.get(l))
        .map(String::as_str)
        .or_else(|| b.display_name())
}

/// What every layer of one frame reads: the scene and the request, and
/// what was worked out once for the frame (the panorama used, the
/// confidence, the turn).
#[derive(Clone, Copy)]
struct FrameContext<'a> {
    scene: &'a OverlayScene,
    map: &'a Map,
    route: &'a Route,
    req: &'a FrameRequest,
    style: &'a Style,
    cam: &'a Camera,
    fonts: &'a Fonts,
    /// The frame's width and height, pixels.
    w: f32,
    h: f32,
    /// The pose on the ground (ENU xy).
    ground_pos: DVec2,
    /// The head's centre on the ground (ENU xy): the pose between the eyes,
    /// the same for both (what world-anchored layers turn to face).
    head_ground: DVec2,
    /// In stereo, how far the screen layers will be shifted for the eye's
    /// vergence, pixels (0 in mono): they are laid out this far inside the
    /// frame's sides, so that the shift keeps them in it in both eyes.
    stereo_margin_px: f32,
    /// The camera at the head's centre (the eye's in mono): the one view
    /// the screen-anchored layers are laid out from, so that both eyes lay
    /// them out alike before their vergence shift.
    head_cam: Camera,
    /// The panorama whose cloud the frame uses.
    pano_index: Option<usize>,
    pano: Option<&'a PanoLayer>,
    /// The frame's ground ([`frame_ground`]): what everything the frame
    /// places on the ground stands on.
    ground: Option<crate::segment::GroundPlane>,
    /// Whether the request uses panoramas at all (zero radius: the map as
    /// mapped).
    use_panoramas: bool,
    confidence: Confidence,
    /// The turn the guidance is about, while approaching or at it.
    turn: Option<(&'a NextTurn, &'a Turn)>,
}

/// Whether the pose is too uncertain for world-anchored overlays, with
/// slack between showing and hiding.
#[derive(Debug, Clone, Copy)]
struct Confidence {
    weak_pos: bool,
    weak_head: bool,
    /// The claimed position accuracy, metres (0 when none).
    acc: f64,
    /// The claimed heading accuracy, degrees (0 when none).
    hacc: f64,
}

impl Confidence {
    /// From the request's claimed accuracies and the last frame's state.
    fn of(req: &FrameRequest, style: &Style, state: &mut FrameState) -> Self {
        let c = &style.confidence;
        let (acc, hacc) = (
            req.accuracy_m.unwrap_or(0.0),
            req.heading_accuracy_deg.unwrap_or(0.0),
        );
        let weak_pos = if state.weak {
            acc > c.show_below_m
        } else {
            acc > c.hide_above_m
        };
        let weak_head = if state.weak {
            hacc > c.show_below_deg
        } else {
            hacc > c.hide_above_deg
        };
        state.weak = weak_pos || weak_head;
        Self {
            weak_pos,
            weak_head,
            acc,
            hacc,
        }
    }

    fn weak(&self) -> bool {
        self.weak_pos || self.weak_head
    }
}

impl<'a> FrameContext<'a> {
    /// The destination's footprint where the panoramas placed it (when the
    /// request uses them and one did), else as mapped.
    fn destination_footprint(&self, b: &'a crate::map::Building) -> &'a geo::MultiPolygon<f64> {
        self.scene
            .destination_placed
            .as_ref()
            .filter(|_| self.use_panoramas)
            .unwrap_or(&b.footprint)
    }

    /// The ground's height at `p`, on the frame's ground.
    fn ground_z(&self, p: DVec2) -> f64 {
        ground_z_on(self.ground.as_ref(), p)
    }
}

/// The frame's ground: the ground plane of the panorama the frame uses,
/// else of the panorama nearest the pose (a scene drawn from the map with
/// the panoramas' planes), else none (flat at 0; also for a plane that is
/// not finite). One plane for the whole
/// frame: the eye, the overlays on the ground and the buildings (lifted
/// by the renderer, [`crate::draw::MeshVertex::ground`]) stand on the same
/// ground. Each panorama's heights count from its own ground (its cloud
/// has no other datum), so that the planes of two panoramas do not agree
/// where a slope lies between them: a frame that took each building's
/// ground from the panorama nearest it would stand a building up a 3%
/// grade 3 m too low, 100 m off.
fn frame_ground(
    scene: &OverlayScene,
    pano: Option<&PanoLayer>,
    ground_pos: DVec2,
) -> Option<crate::segment::GroundPlane> {
    pano.map(|l| l.segmentation.ground)
        .or_else(|| scene.ground_plane_near(ground_pos))
        .filter(|g| g.a.is_finite() && g.b.is_finite() && g.c.is_finite())
}

/// The height at `p` of `ground` (bounded to 10 km either way), 0 where
/// there is none.
fn ground_z_on(ground: Option<&crate::segment::GroundPlane>, p: DVec2) -> f64 {
    ground.map_or(0.0, |g| g.z_at(p.x, p.y)).clamp(-1e4, 1e4)
}

/// What the layers give, each adding to it.
struct FrameOut {
    draw: FrameDraw,
    drawn: Layers,
    anchors: Anchors,
    records: LayerRecords,
}

/// Builds one frame's draw data: the layers in their drawing order, each
/// from the frame's context.
pub fn build_frame(
    scene: &OverlayScene,
    map: &Map,
    route: &Route,
    req: &FrameRequest,
    state: &mut FrameState,
    fonts: &Fonts,
) -> BuiltFrame {
    let g = &req.guidance;
    let ground_pos = DVec2::new(req.camera.centre_enu.x, req.camera.centre_enu.y);
    let pano_index = scene.pano_near(ground_pos, req.pano_radius_m);
    // The pose's height is above the ground under it: on a slope, the
    // panorama's ground plane is not at 0 there.
    let mut lifted = req.camera;
    let pano = pano_index.map(|i| &scene.panos[i]);
    let ground = frame_ground(scene, pano, ground_pos);
    lifted.centre_enu.z += ground_z_on(ground.as_ref(), ground_pos);
    let cam = &lifted;
    let mut head_cam = lifted;
    head_cam.centre_enu -= req.camera.world_from_camera * DVec3::new(req.eye_offset_m, 0.0, 0.0);
    let vergence_dx = vergence_shift_px(req, &scene.style);
    let f = FrameContext {
        scene,
        map,
        route,
        req,
        style: &scene.style,
        cam,
        fonts,
        w: cam.intrinsics.width as f32,
        h: cam.intrinsics.height as f32,
        ground_pos,
        head_ground: head_cam.centre_enu.truncate(),
        head_cam,
        stereo_margin_px: vergence_dx.abs(),
        pano_index,
        pano,
        ground,
        use_panoramas: req.pano_radius_m > 0.0,
        confidence: Confidence::of(req, &scene.style, state),
        turn: g
            .next_turn
            .as_ref()
            .filter(|t| match g.state {
                GuidanceState::ApproachingTurn | GuidanceState::AtTurn => true,
                // A gap in sight before the approach begins.
                GuidanceState::OnRoute => {
                    DVec2::from_array(t.gap_enu).distance(ground_pos) <= scene.style.arrow.within_m
                }
                GuidanceState::OffRoute | GuidanceState::Arrived => false,
            })
            .map(|t| (t, &route.turns[t.index])),
    };
    let mut draw = FrameDraw::new(*cam);
    draw.one_sided = !scene.inside_a_building(map, ground_pos);
    draw.ground_plane = ground.map_or([0.0; 3], |g| [g.a as f32, g.b as f32, g.c as f32]);
    let mut out = FrameOut {
        draw,
        drawn: Layers::NONE,
        anchors: Anchors::default(),
        records: LayerRecords::default(),
    };
    background::draw(&f, &mut out);
    occluders::draw(&f, &mut out);
    let alarm = alarm::decide(&f, state);
    arrow::draw(&f, alarm.drawn, &mut out);
    contour::draw(&f, &mut out);
    alarm::draw(&f, &alarm, state, &mut out);
    highlight::draw(&f, &mut out);
    let instruction = hud::draw(&f, &mut out);
    // In stereo, the screen-anchored layers (everything drawn in pixels)
    // get the disparity of a point `hud.vergence_m` ahead: in the left eye
    // (offset left) it lies right of the centre, in the right eye left.
    if vergence_dx != 0.0 {
        shift_screen_layers(&mut out, vergence_dx);
    }
    BuiltFrame {
        layers_drawn: out.drawn,
        draw: out.draw,
        pano: pano_index,
        instruction,
        weak_position: f.confidence.weak(),
        anchors: out.anchors,
        records: out.records,
    }
}

/// The shift of the screen-anchored layers in the request's eye, pixels:
/// the disparity of a point `hud.vergence_m` straight ahead (0 in mono).
fn vergence_shift_px(req: &FrameRequest, style: &Style) -> f32 {
    let dx = (-req.camera.intrinsics.fx * req.eye_offset_m / style.hud.vergence_m) as f32;
    if dx.is_finite() {
        dx
    } else {
        0.0
    }
}

/// Moves every screen-anchored layer (shapes, text and their records) by
/// `dx` pixels.
fn shift_screen_layers(out: &mut FrameOut, dx: f32) {
    for v in &mut out.draw.shapes {
        v.pos_px[0] += dx;
    }
    for t in &mut out.draw.texts {
        t.origin_px[0] += dx;
    }
    let shift_box = |b: &mut [f32; 4]| {
        b[0] += dx;
        b[2] += dx;
    };
    let shift_text = |t: &mut TextRecord| {
        t.origin_px[0] += dx;
        shift_box(&mut t.bbox_px);
        if let Some(p) = &mut t.plate_px {
            shift_box(p);
        }
    };
    let r = &mut out.records;
    if let Some(a) = &mut r.alarm {
        a.centre_px[0] += dx;
        shift_box(&mut a.bbox_px);
        shift_text(&mut a.label);
    }
    if let Some(a) = &mut out.anchors.alarm_px {
        a[0] += dx;
    }
    r.label.as_mut().map(shift_text);
    r.hud.as_mut().map(shift_text);
}

/// Where the destination is from the head: the nearest point of its
/// footprint (where the panoramas placed it, when the request uses them)
/// and that point's bearing relative to the camera's heading, degrees
/// (positive right).
fn destination_look_at(f: &FrameContext) -> Option<(DVec2, f64)> {
    use geo::{Closest, ClosestPoint};
    let b = &f.map.buildings[f.scene.destination?];
    let footprint = f.destination_footprint(b);
    let here = geo::Point::new(f.head_ground.x, f.head_ground.y);
    let p = match footprint.closest_point(&here) {
        Closest::Intersection(p) | Closest::SinglePoint(p) => DVec2::new(p.x(), p.y()),
        Closest::Indeterminate => return None,
    };
    let forward = (f.cam.world_from_camera * DVec3::Z).truncate();
    let to = p - f.head_ground;
    let rel = if to.length() < 0.5 {
        0.0
    } else {
        crate::frame::bearing_diff_deg(
            crate::frame::bearing_deg(forward),
            crate::frame::bearing_deg(to),
        )
    };
    Some((p, rel))
}

/// Draws a line of text on the style's backing plate (`hud.backing`: the
/// text's box grown by half its size across and a third down and
/// up), and gives its record with the plate's box.
fn push_plated_text(
    draw: &mut FrameDraw,
    fonts: &Fonts,
    text: String,
    origin_px: [f32; 2],
    size_px: f32,
    style: &Style,
) -> TextRecord {
    let mut record = text_record(fonts, &text, origin_px, size_px, style);
    if style.hud.backing[3] > 0.0 {
        let b = plate_box(&record.bbox_px, size_px);
        draw.shapes.extend_from_slice(&crate::draw::quad(
            [b[0], b[1]],
            [b[2], b[3]],
            [0.0, 0.0],
            [0.0, 0.0],
            geometry::c8(style.hud.backing),
        ));
        record.plate_px = Some(b);
    }
    draw.texts.push(TextItem {
        text,
        origin_px,
        size_px,
        colour: style.hud.colour,
        weight: style.hud.weight,
    });
    record
}

/// The backing plate about a text box of `size_px` text.
fn plate_box(b: &[f32; 4], size_px: f32) -> [f32; 4] {
    let (px, py) = (0.5 * size_px, 0.35 * size_px);
    [b[0] - px, b[1] - py, b[2] + px, b[3] + py]
}

/// How much two boxes overlap, square pixels.
fn overlap_px2(a: &[f32; 4], b: &[f32; 4]) -> f32 {
    let w = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let h = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    w * h
}

/// The record of a line of text drawn at `origin_px` (its baseline's left
/// end).
fn text_record(
    fonts: &Fonts,
    text: &str,
    origin_px: [f32; 2],
    size_px: f32,
    style: &Style,
) -> TextRecord {
    let tw = fonts.measure(text, size_px, style.hud.weight);
    TextRecord {
        text: text.to_string(),
        origin_px,
        bbox_px: [
            origin_px[0],
            origin_px[1] - 0.8 * size_px,
            origin_px[0] + tw,
            origin_px[1] + 0.25 * size_px,
        ],
        plate_px: None,
    }
}

#[cfg(test)]
mod tests {
    use super::scene::*;
    use super::*;

    /// A building 10 m wide whose south wall stands 20 m north of a
    /// panorama at 2.5 m, mapped 20 m tall.
    fn building() -> crate::map::Building {
        let ring = geo::LineString::from(vec![
            (-5.0, 20.0),
            (5.0, 20.0),
            (5.0, 30.0),
            (-5.0, 30.0),
            (-5.0, 20.0),
        ]);
        crate::map::Building {
            osm_id: crate::map::OsmId::Way(1),
            name: None,
            names: Default::default(),
            kind: "yes".into(),
            height_m: 20.0,
            height_source: crate::map::HeightSource::Height,
            min_height_m: 0.0,
            footprint: geo::MultiPolygon(vec![geo::Polygon::new(ring, vec![])]),
            entrances_enu: Vec::new(),
        }
    }

    /// Points on a wall at `y` over `x` and `z`, 0.2 m apart.
    fn wall(y: f32, x: (f32, f32), z: (f32, f32)) -> Vec<[f32; 3]> {
        let steps = |(a, b): (f32, f32)| {
            (0..=((b - a) / 0.2).round() as i32).map(move |i| a + 0.2 * i as f32)
        };
        steps(x)
            .flat_map(|px| steps(z).map(move |pz| [px, y, pz]))
            .collect()
    }

    /// Ground rising `north` metres a metre northward, 0 under the
    /// panorama.
    fn ground(north: f64) -> crate::segment::GroundPlane {
        crate::segment::GroundPlane {
            a: 0.0,
            b: north,
            c: 0.0,
            tolerance_m: 0.2,
            sigma_m: 0.02,
        }
    }

    fn top_on(points: &[[f32; 3]], others: &[[f32; 3]], north: f64) -> SeenTop {
        let centre = DVec3::new(0.0, 0.0, 2.5);
        let all: Vec<[f32; 3]> = points.iter().chain(others).copied().collect();
        // Cells of 1.4 degrees: the walls' points fill every one.
        let seen = seen::RangeGrid::new(&all, centre, 256.0);
        seen_top_m(&building(), points, &seen, (centre, &ground(north)), true)
    }

    fn top(points: &[[f32; 3]], others: &[[f32; 3]]) -> SeenTop {
        top_on(points, others, 0.0)
    }

    #[test]
    fn a_top_is_counted_from_the_ground_under_the_building() {
        // A 5% rise northward: the building's centroid (y = 25 m) stands
        // on ground 1.25 m above the panorama's. A wall 15 m tall there
        // reaches 16.25 m in the panorama's heights: 15 m above its ground.
        let wall_on_slope: Vec<[f32; 3]> = wall(20.0, (-5.0, 5.0), (0.0, 15.0))
            .into_iter()
            .map(|[x, y, z]| [x, y, z + 1.25])
            .collect();
        let t = top_on(&wall_on_slope, &[], 0.05).height_m().unwrap();
        assert!((t - 15.0).abs() < 0.25, "{t}");
        // Read on flat ground, the same points would be 16.25 m tall.
        let t = top(&wall_on_slope, &[]).height_m().unwrap();
        assert!((t - 16.25).abs() < 0.25, "{t}");
        // And a wall 19.5 m above a ground 1.25 m up is as mapped (within
        // half a metre of 20 m), not 20.75 m.
        let as_mapped: Vec<[f32; 3]> = wall(20.0, (-5.0, 5.0), (0.0, 19.8))
            .into_iter()
            .map(|[x, y, z]| [x, y, z + 1.25])
            .collect();
        assert_eq!(top_on(&as_mapped, &[], 0.05), SeenTop::AsMapped);
    }

    #[test]
    fn a_top_seen_against_the_sky_replaces_the_mapped_height() {
        // Shorter than mapped, with nothing above: 15 m.
        let t = top(&wall(20.0, (-5.0, 5.0), (0.0, 15.0)), &[])
            .height_m()
            .unwrap();
        assert!((t - 15.0).abs() < 0.25, "{t}");
        // Taller than mapped: the wall's points are the wall.
        let t = top(&wall(20.0, (-5.0, 5.0), (0.0, 24.0)), &[])
            .height_m()
            .unwrap();
        assert!((t - 24.0).abs() < 0.25, "{t}");
        // Not where the building overlaps another, whose points these may be.
        let points = wall(20.0, (-5.0, 5.0), (0.0, 24.0));
        let centre = DVec3::new(0.0, 0.0, 2.5);
        let seen = seen::RangeGrid::new(&points, centre, 256.0);
        assert_eq!(
            seen_top_m(&building(), &points, &seen, (centre, &ground(0.0)), false),
            SeenTop::Unknown
        );
        // Within half a metre of the map: as mapped.
        assert_eq!(
            top(&wall(20.0, (-5.0, 5.0), (0.0, 19.8)), &[]),
            SeenTop::AsMapped
        );
    }

    #[test]
    fn points_no_higher_than_the_base_say_nothing_of_the_top() {
        // A part 1.5 m thick, 18.5-20 m up (a bridge between wings): at 256
        // cells a turn the band read as mapped is 1.75 m deep there, down
        // past its base. The wall under it, up to 18.4 m, is not its.
        let mut part = building();
        part.min_height_m = 18.5;
        let points = wall(20.0, (-5.0, 5.0), (0.0, 18.4));
        let centre = DVec3::new(0.0, 0.0, 2.5);
        let seen = seen::RangeGrid::new(&points, centre, 256.0);
        let at =
            |b: &crate::map::Building| seen_top_m(b, &points, &seen, (centre, &ground(0.0)), true);
        assert_eq!(at(&part), SeenTop::Unknown);
        // The same points on the whole building: within the band, as mapped.
        assert_eq!(at(&building()), SeenTop::AsMapped);
    }

    #[test]
    fn a_finely_sampled_top_counts_from_two_cells_below_the_map() {
        let seen_with = |points: &[[f32; 3]], samples: f64| {
            let centre = DVec3::new(0.0, 0.0, 2.5);
            let seen = seen::RangeGrid::new(points, centre, samples);
            seen_top_m(&building(), points, &seen, (centre, &ground(0.0)), true)
        };
        // At 2048 cells a turn a cell is 3.07 mrad: 20 m out and 17.1 m up
        // (range 26.3 m, cos of the elevation 0.76) that is 0.106 m of
        // wall, so a top 0.4 m under the map's 20 m is seen (margin 0.26 m).
        let wall_19_6 = wall(20.0, (-5.0, 5.0), (0.0, 19.6));
        let t = seen_with(&wall_19_6, 2048.0).height_m().unwrap();
        assert!((t - 19.6).abs() < 0.01, "{t}");
        // At 256 a cell is 0.85 m there: the same top may be the points'
        // sampling, and the map stands.
        assert_eq!(seen_with(&wall_19_6, 256.0), SeenTop::AsMapped);
        // Within two cells and the slack of the map: as mapped.
        assert_eq!(
            seen_with(&wall(20.0, (-5.0, 5.0), (0.0, 19.8)), 2048.0),
            SeenTop::AsMapped
        );
    }

    #[test]
    fn the_top_comes_from_the_panorama_that_saw_most_of_it() {
        // Building 0: a near panorama has 900 of its points and its top
        // hidden; one further off has 300 and saw it at 17 m, another 200
        // and 27 m. Building 1: 500 points as mapped beat 400 at 15 m.
        let seen = [
            (0, 900, SeenTop::Unknown),
            (0, 300, SeenTop::At(17.0)),
            (0, 200, SeenTop::At(27.0)),
            (1, 400, SeenTop::At(15.0)),
            (1, 500, SeenTop::AsMapped),
            (2, 800, SeenTop::Unknown),
        ];
        let tops = best_tops(&seen);
        assert_eq!(tops[&0], (300, Some(17.0)));
        assert_eq!(tops[&1], (500, None));
        // Nothing said of building 2's top: the map's stands.
        assert!(!tops.contains_key(&2));
    }

    #[test]
    fn a_top_hidden_behind_something_nearer_says_nothing() {
        // A wall 10 m out hides the view above 15 m at 20 m (rays to
        // 17.5 m up the wall pass it at 10 m).
        let screen = wall(10.0, (-4.0, 4.0), (8.0, 12.0));
        assert_eq!(
            top(&wall(20.0, (-5.0, 5.0), (0.0, 15.0)), &screen),
            SeenTop::Unknown
        );
        // Too few points say nothing either.
        assert_eq!(
            top(&wall(20.0, (-1.0, 1.0), (0.0, 1.0)), &[]),
            SeenTop::Unknown
        );
    }
}
