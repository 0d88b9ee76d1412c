//! The overlays: per-frame draw data for the turn arrow, the intersection
//! contour, the off-view alarm arrow, the destination highlight and the
//! HUD.
//!
//! Takes the map, the route, the panoramas' labelled clouds (an
//! [`OverlayScene`], built once), and per frame a camera, the guidance for
//! its pose, the background and the layers asked for; gives a
//! [`FrameDraw`] for the renderer and the names of the layers that drew
//! something. Nothing here touches the GPU.

pub mod geometry;
pub mod style;

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use glam::{DVec2, DVec3};

use crate::camera::{Camera, Projection};
use crate::guidance::{Guidance, GuidanceState};
use crate::map::Map;
use crate::render::text::{Fonts, TextItem};
use crate::render::{quad, FrameDraw, Mesh, MeshVertex, PointInstance, PointSet, Vertex2d};
use crate::route::Route;
use crate::segment::{Label, Segmentation};
use geometry::{arrow_shape, bezier, c8, extrude, ribbon};
pub use style::Style;

static NEXT_KEY: AtomicU64 = AtomicU64::new(1);

fn new_key() -> u64 {
    NEXT_KEY.fetch_add(1, Ordering::Relaxed)
}

/// The overlay layers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layers {
    /// The turn arrow in the gap.
    pub arrow: bool,
    /// The intersection's contour.
    pub contour: bool,
    /// The off-view alarm arrow.
    pub alarm: bool,
    /// The destination highlight and its legend.
    pub highlight: bool,
    /// The instruction line.
    pub hud: bool,
}

impl Layers {
    /// Every layer.
    pub const ALL: Layers = Layers {
        arrow: true,
        contour: true,
        alarm: true,
        highlight: true,
        hud: true,
    };
    /// The layer names, in drawing order.
    pub const NAMES: [&'static str; 5] = ["arrow", "contour", "alarm", "highlight", "hud"];
}

impl std::str::FromStr for Layers {
    type Err = String;

    /// A comma list of layer names, or `all`.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let mut l = Layers {
            arrow: false,
            contour: false,
            alarm: false,
            highlight: false,
            hud: false,
        };
        for name in s.split(',').map(str::trim).filter(|n| !n.is_empty()) {
            match name {
                "all" => l = Layers::ALL,
                "arrow" => l.arrow = true,
                "contour" => l.contour = true,
                "alarm" => l.alarm = true,
                "highlight" => l.highlight = true,
                "hud" => l.hud = true,
                _ => {
                    return Err(format!(
                        "unknown layer {name:?}: use {}",
                        Layers::NAMES.join(", ")
                    ))
                }
            }
        }
        Ok(l)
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

/// A panorama's labelled cloud, ready to draw.
#[derive(Debug, Clone)]
pub struct PanoLayer {
    /// Its camera centre (ENU metres).
    pub centre_enu: DVec3,
    /// The segmentation.
    pub segmentation: Arc<Segmentation>,
    /// Every point with its colour (the virtual view).
    pub all: PointSet,
    /// Points that hide overlays: buildings but the destination, and
    /// other things above ground (not the ground the arrow lies on).
    pub occluders: PointSet,
    /// The destination building's own points.
    pub destination: PointSet,
}

/// Sky colour of the virtual view.
const SKY: [f32; 4] = [0.62, 0.75, 0.92, 1.0];

/// What the overlays draw on: built once per map, route and panoramas.
pub struct OverlayScene {
    /// The style.
    pub style: Style,
    /// Panoramas with their labelled clouds.
    pub panos: Vec<PanoLayer>,
    /// The destination building (index in the map).
    pub destination: Option<usize>,
    buildings_virtual: Mesh,
    buildings_occluders: Mesh,
    destination_mesh: Option<Mesh>,
}

impl std::fmt::Debug for OverlayScene {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OverlayScene")
            .field("panos", &self.panos.len())
            .field("destination", &self.destination)
            .finish()
    }
}

/// The radius of the disc a cloud point stands for: its range times the
/// angle between samples, with overlap.
fn splat_radius(range_m: f64, samples_per_turn: f64) -> f32 {
    (0.7 * range_m * std::f64::consts::TAU / samples_per_turn.max(1.0)).max(0.02) as f32
}

impl OverlayScene {
    /// Prepares a scene. `panos` are the panoramas' camera centres with
    /// their segmentations and the number of samples their clouds have
    /// around a full turn (the panorama width over the sampling step).
    pub fn new(
        map: &Map,
        route: &Route,
        style: Style,
        panos: Vec<(DVec3, Arc<Segmentation>, f64)>,
    ) -> Self {
        let destination = route.destination.as_ref().and_then(|d| d.building);
        let mut layers = Vec::with_capacity(panos.len());
        for (centre, seg, samples) in panos {
            let c = &seg.cloud;
            let mut all = Vec::with_capacity(c.len());
            let mut occ = Vec::new();
            let mut dest = Vec::new();
            for i in 0..c.len() {
                let p = c.positions[i];
                if !p.iter().all(|v| v.is_finite()) {
                    continue;
                }
                let range = (DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64) - centre).length();
                let rgb = c.colors.get(i).copied().unwrap_or([200, 200, 200]);
                let inst = PointInstance {
                    pos: p,
                    radius_m: splat_radius(range, samples),
                    colour: [rgb[0], rgb[1], rgb[2], 255],
                };
                all.push(inst);
                let label = seg.label(i);
                let is_dest = label == Label::Building
                    && destination.is_some_and(|d| c.instances[i] == d as i32);
                if is_dest {
                    dest.push(inst);
                } else if matches!(label, Label::Building | Label::Other) {
                    occ.push(inst);
                }
            }
            let set = |v: Vec<PointInstance>| PointSet {
                key: new_key(),
                points: Arc::new(v),
            };
            layers.push(PanoLayer {
                centre_enu: centre,
                segmentation: seg,
                all: set(all),
                occluders: set(occ),
                destination: set(dest),
            });
        }
        // Extruded buildings.
        let (mut vv, mut vi, mut ov, mut oi) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let grey = [0.78, 0.76, 0.72, 1.0];
        for (i, b) in map.buildings.iter().enumerate() {
            extrude(
                &b.footprint,
                b.min_height_m,
                b.height_m,
                grey,
                true,
                &mut vv,
                &mut vi,
            );
            if Some(i) != destination {
                extrude(
                    &b.footprint,
                    b.min_height_m,
                    b.height_m,
                    grey,
                    false,
                    &mut ov,
                    &mut oi,
                );
            }
        }
        let keyed = |v: Vec<MeshVertex>, i: Vec<u32>| Mesh {
            key: Some(new_key()),
            vertices: Arc::new(v),
            indices: Arc::new(i),
        };
        let destination_mesh = destination.map(|d| {
            let b = &map.buildings[d];
            let (mut v, mut i) = (Vec::new(), Vec::new());
            extrude(
                &b.footprint,
                b.min_height_m,
                b.height_m,
                style.highlight.colour,
                false,
                &mut v,
                &mut i,
            );
            keyed(v, i)
        });
        Self {
            style,
            panos: layers,
            destination,
            buildings_virtual: keyed(vv, vi),
            buildings_occluders: keyed(ov, oi),
            destination_mesh,
        }
    }

    /// The panorama nearest a ground position within `radius_m`.
    pub fn pano_near(&self, p: DVec2, radius_m: f64) -> Option<usize> {
        self.panos
            .iter()
            .enumerate()
            .map(|(i, l)| (i, (DVec2::new(l.centre_enu.x, l.centre_enu.y) - p).length()))
            .filter(|(_, d)| *d <= radius_m)
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(i, _)| i)
    }
}

/// State kept between the frames of one stream (hysteresis).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FrameState {
    /// Whether the alarm arrow was shown in the last frame.
    pub alarm_shown: bool,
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
    /// Largest distance to a panorama whose cloud is used, metres.
    pub pano_radius_m: f64,
}

/// A built frame.
#[derive(Debug, Clone)]
pub struct BuiltFrame {
    /// What to draw.
    pub draw: FrameDraw,
    /// The layers that drew something, in [`Layers::NAMES`] order.
    pub layers_drawn: Vec<&'static str>,
    /// The panorama whose cloud was used, if any.
    pub pano: Option<usize>,
    /// The HUD's instruction, if any.
    pub instruction: Option<String>,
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

/// Builds one frame's draw data.
pub fn build_frame(
    scene: &OverlayScene,
    map: &Map,
    route: &Route,
    req: &FrameRequest,
    state: &mut FrameState,
    fonts: &Fonts,
) -> BuiltFrame {
    let style = &scene.style;
    let cam = &req.camera;
    let k = cam.intrinsics;
    let (w, h) = (k.width as f32, k.height as f32);
    let g = &req.guidance;
    let mut draw = FrameDraw::new(*cam);
    let mut drawn: Vec<&'static str> = Vec::new();
    let ground_pos = DVec2::new(cam.centre_enu.x, cam.centre_enu.y);
    let pano = scene
        .pano_near(ground_pos, req.pano_radius_m)
        .map(|i| (i, &scene.panos[i]));
    let ground_z = |p: DVec2| pano.map_or(0.0, |(_, l)| l.segmentation.ground.z_at(p.x, p.y));

    // Background.
    match &req.background {
        Background::Transparent => {}
        Background::Black => draw.clear = [0.0, 0.0, 0.0, 1.0],
        Background::Image(img) => {
            draw.clear = [0.0, 0.0, 0.0, 1.0];
            draw.background_image = Some(img.clone());
        }
        Background::Virtual => {
            draw.clear = SKY;
            if let Some((_, l)) = pano {
                draw.colour_points.push(l.all.clone());
            }
            draw.colour_meshes.push(scene.buildings_virtual.clone());
            // The ground, 400 m round the camera.
            let z = ground_z(ground_pos) as f32;
            let c = c8([0.55, 0.54, 0.5, 1.0]);
            let (x, y) = (cam.centre_enu.x as f32, cam.centre_enu.y as f32);
            let v = |dx: f32, dy: f32| MeshVertex {
                pos: [x + dx, y + dy, z],
                colour: c,
            };
            draw.colour_meshes.push(Mesh::new(
                vec![
                    v(-400.0, -400.0),
                    v(400.0, -400.0),
                    v(400.0, 400.0),
                    v(-400.0, 400.0),
                ],
                vec![0, 1, 2, 0, 2, 3],
            ));
        }
    }
    // Occluders: the cloud near the pose, else the extruded buildings.
    match pano {
        Some((_, l)) => draw.occluder_points.push(l.occluders.clone()),
        None => draw.occluder_meshes.push(scene.buildings_occluders.clone()),
    }

    let turn = g
        .next_turn
        .as_ref()
        .filter(|_| {
            matches!(
                g.state,
                GuidanceState::ApproachingTurn | GuidanceState::AtTurn
            )
        })
        .map(|t| (t, &route.turns[t.index]));

    // The turn arrow.
    if req.layers.arrow {
        if let Some((_, turn)) = turn {
            let isect = &map.intersections[turn.intersection];
            let out = &isect.arms[turn.out_arm];
            let centre = isect.centre_enu;
            let start2 = match turn.in_arm {
                Some(a) => {
                    let arm = &isect.arms[a];
                    centre + arm.dir_enu() * (0.6 * arm.trim_m).min(8.0)
                }
                None => route.point_at(turn.distance_m - 6.0),
            };
            let lift = style.arrow.lift_m;
            let at = |p: DVec2| DVec3::new(p.x, p.y, ground_z(p) + lift);
            let path = bezier(at(start2), at(centre), at(out.mouth_enu), 20);
            let width = (style.arrow.width_fraction * out.width_m)
                .clamp(style.arrow.min_width_m, style.arrow.max_width_m);
            if let Some((shaft, head)) = arrow_shape(&path, width) {
                let (mut v, mut i) = (Vec::new(), Vec::new());
                ribbon(&shaft, width, c8(style.arrow.colour), false, &mut v, &mut i);
                let base = v.len() as u32;
                for p in head {
                    v.push(MeshVertex {
                        pos: [p.x as f32, p.y as f32, p.z as f32],
                        colour: c8(style.arrow.colour),
                    });
                }
                i.extend_from_slice(&[base, base + 1, base + 2]);
                // A crisp outline: the shaft's sides and the head's edges,
                // a little higher.
                let up = DVec3::new(0.0, 0.0, 0.01);
                let outline: Vec<DVec3> = head.iter().map(|p| *p + up).collect();
                ribbon(
                    &outline,
                    0.1 * width.max(1.0),
                    c8(style.arrow.outline),
                    false,
                    &mut v,
                    &mut i,
                );
                if path.iter().any(|p| project_in(cam, *p).is_some()) {
                    drawn.push("arrow");
                }
                draw.overlay_meshes.push(Mesh::new(v, i));
            }
        }
    }

    // The intersection contour.
    if req.layers.contour {
        if let Some((_, turn)) = turn {
            let isect = &map.intersections[turn.intersection];
            let ring: Vec<DVec3> = isect
                .polygon
                .exterior()
                .0
                .iter()
                .map(|c| DVec3::new(c.x, c.y, ground_z(DVec2::new(c.x, c.y)) + 0.03))
                .collect();
            let ring = if ring.len() > 1 && ring.first() == ring.last() {
                ring[..ring.len() - 1].to_vec()
            } else {
                ring
            };
            let (mut v, mut i) = (Vec::new(), Vec::new());
            ribbon(
                &ring,
                style.contour.width_m,
                c8(style.contour.colour),
                true,
                &mut v,
                &mut i,
            );
            if ring.iter().any(|p| project_in(cam, *p).is_some()) {
                drawn.push("contour");
            }
            draw.overlay_meshes.push(Mesh::new(v, i));
        }
    }

    // The off-view alarm arrow.
    let mut alarm_now = false;
    if let Some((t, turn)) = turn {
        let isect = &map.intersections[turn.intersection];
        let mouth = isect.arms[turn.out_arm].mouth_enu;
        let p = DVec3::new(mouth.x, mouth.y, ground_z(mouth) + 1.0);
        let margin = (k.fx * style.alarm.hysteresis_deg.to_radians().tan()) as f32;
        let inside = match cam.project(p) {
            Projection::InFront { u, v, .. } => {
                let m = if state.alarm_shown { margin } else { 0.0 };
                u as f32 >= m && v as f32 >= m && (u as f32) < w - m && (v as f32) < h - m
            }
            Projection::Behind => false,
        };
        alarm_now = !inside;
        if alarm_now && req.layers.alarm {
            let right = t.mouth_relative_deg > 0.0;
            let size = style.alarm.size_fraction * h;
            let cx = if right { w - 0.12 * w } else { 0.12 * w };
            let cy = 0.5 * h;
            let dir = if right { 1.0 } else { -1.0 };
            let c = c8(style.alarm.colour);
            let pt = |x: f32, y: f32| Vertex2d {
                pos_px: [cx + dir * x * size, cy + y * size],
                uv: [0.0, 0.0],
                colour: c,
            };
            // A chevron arrow: a head and a short shaft.
            draw.shapes.extend_from_slice(&[
                pt(0.5, 0.0),
                pt(0.0, -0.5),
                pt(0.0, 0.5),
                pt(0.0, -0.2),
                pt(-0.5, -0.2),
                pt(-0.5, 0.2),
                pt(0.0, -0.2),
                pt(-0.5, 0.2),
                pt(0.0, 0.2),
            ]);
            let label = format!("{:.0}°", t.mouth_relative_deg.abs());
            let size_px = style.hud.size_fraction * h;
            let tw = fonts.measure(&label, size_px, style.hud.weight);
            draw.texts.push(TextItem {
                text: label,
                origin_px: [cx - 0.5 * tw, cy + 0.5 * size + size_px * 1.1],
                size_px,
                colour: style.alarm.colour,
                weight: style.hud.weight,
            });
            drawn.push("alarm");
        }
    }
    state.alarm_shown = alarm_now;

    // The destination highlight.
    if req.layers.highlight {
        if let (Some(d), Some(mesh)) = (scene.destination, &scene.destination_mesh) {
            let b = &map.buildings[d];
            use geo::{Distance, Euclidean};
            let dist =
                Euclidean.distance(&geo::Point::new(ground_pos.x, ground_pos.y), &b.footprint);
            if dist <= style.highlight.max_distance_m {
                let corners_in_view = b
                    .footprint
                    .0
                    .iter()
                    .flat_map(|p| p.exterior().0.iter())
                    .any(|c| {
                        [
                            b.min_height_m,
                            0.5 * (b.min_height_m + b.height_m),
                            b.height_m,
                        ]
                        .iter()
                        .any(|&z| project_in(cam, DVec3::new(c.x, c.y, z)).is_some())
                    });
                if corners_in_view {
                    draw.highlight_meshes.push(mesh.clone());
                    drawn.push("highlight");
                    // The legend: a swatch, the name, the distance.
                    let size_px = 0.8 * style.hud.size_fraction * h;
                    let x0 = 0.03 * w;
                    let y0 = 0.04 * h;
                    draw.shapes.extend_from_slice(&quad(
                        [x0, y0],
                        [x0 + size_px, y0 + size_px],
                        [0.0, 0.0],
                        [0.0, 0.0],
                        c8([
                            style.highlight.colour[0],
                            style.highlight.colour[1],
                            style.highlight.colour[2],
                            1.0,
                        ]),
                    ));
                    let name = b.display_name().unwrap_or("Destination");
                    draw.texts.push(TextItem {
                        text: format!("{name}  {}", spoken_distance(dist)),
                        origin_px: [x0 + 1.4 * size_px, y0 + 0.85 * size_px],
                        size_px,
                        colour: style.hud.colour,
                        weight: style.hud.weight,
                    });
                }
            }
        }
    }

    // The instruction line.
    let mut instruction_text = None;
    if req.layers.hud {
        let text = instruction(g, route);
        let size_px = style.hud.size_fraction * h;
        let tw = fonts.measure(&text, size_px, style.hud.weight);
        let x = 0.5 * (w - tw);
        let y = h - 0.06 * h;
        if style.hud.backing[3] > 0.0 {
            draw.shapes.extend_from_slice(&quad(
                [x - 0.4 * size_px, y - 1.1 * size_px],
                [x + tw + 0.4 * size_px, y + 0.4 * size_px],
                [0.0, 0.0],
                [0.0, 0.0],
                c8(style.hud.backing),
            ));
        }
        draw.texts.push(TextItem {
            text: text.clone(),
            origin_px: [x, y],
            size_px,
            colour: style.hud.colour,
            weight: style.hud.weight,
        });
        instruction_text = Some(text);
        drawn.push("hud");
    }
    let mut layers_drawn: Vec<&'static str> = Layers::NAMES
        .iter()
        .copied()
        .filter(|n| drawn.contains(n))
        .collect();
    layers_drawn.dedup();
    BuiltFrame {
        draw,
        layers_drawn,
        pano: pano.map(|(i, _)| i),
        instruction: instruction_text,
    }
}
