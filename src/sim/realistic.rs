//! The realistic world: a city that differs from its map the way real
//! cities differ from OpenStreetMap, panoramas taken in it the way Street
//! View takes them, and the glasses' camera apart from both.
//!
//! Takes the map, a route and a [`Realism`] (every knob with its value
//! and where it comes from; each group can be switched off to measure what
//! it costs); gives a [`World`] ([`realistic_world`]), the panoramas'
//! [`Station`]s ([`street_view_stations`]) and how they are rendered
//! ([`PanoramaKnobs::synth_options`]), and the glasses' camera's frames
//! ([`CameraKnobs`], [`glasses_camera_frame`]). Nothing here is read by
//! the pipeline: it meets this world only through panoramas, poses and
//! camera frames, as it meets a real one.
//!
//! Where a value is a measurement of the real thing it says so; the rest
//! are chosen as plausible for a European city centre and say "chosen".

use geo::{Area, BoundingRect, Centroid, Contains, Coord, LineString, Polygon, Scale, Validation};
use glam::{DVec2, DVec3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use rstar::{RTree, RTreeObject, AABB};
use serde::Serialize;

use super::clutter::{days, ClutterKind, ClutterPart, Shape};
use super::synth::{DepthFidelity, Shading, Station, SynthOptions, SynthScene, Terrain};
use super::world::{perturb_world, World, WorldError};
use crate::camera::{Camera, Eye, Intrinsics, DEFAULT_IPD_M};
use crate::map::ground::{GroundClass, GroundIndex};
use crate::map::{Building, HeightSource, Map, OsmId};
use crate::pose::Pose;
use crate::route::{stations_along, Route};

/// How the world departs from the map, group by group; `None` switches a
/// group off (the ideal world's behaviour for it).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Realism {
    /// Buildings: outlines, parts, missing and unmapped ones.
    pub geometry: Option<GeometryKnobs>,
    /// The ground: grade and kerbs.
    pub terrain: Option<TerrainKnobs>,
    /// Streets and junctions not where the map's widths put them.
    pub streets: Option<StreetKnobs>,
    /// Trees, poles, signs, parked cars and people.
    pub clutter: Option<ClutterKnobs>,
    /// Panoramas as Street View has them.
    pub panoramas: Option<PanoramaKnobs>,
    /// The glasses' camera apart from the panoramas.
    pub camera: Option<CameraKnobs>,
}

impl Default for Realism {
    /// Every group on, at its default.
    fn default() -> Self {
        Self {
            geometry: Some(GeometryKnobs::default()),
            terrain: Some(TerrainKnobs::default()),
            streets: Some(StreetKnobs::default()),
            clutter: Some(ClutterKnobs::default()),
            panoramas: Some(PanoramaKnobs::default()),
            camera: Some(CameraKnobs::default()),
        }
    }
}

/// The groups' names, as `--without` takes them.
pub const GROUPS: [&str; 6] = [
    "geometry",
    "terrain",
    "streets",
    "clutter",
    "panoramas",
    "camera",
];

impl Realism {
    /// The same with group `name` switched off; an unknown name is an
    /// error naming the groups.
    pub fn without(mut self, name: &str) -> Result<Self, String> {
        match name {
            "geometry" => self.geometry = None,
            "terrain" => self.terrain = None,
            "streets" => self.streets = None,
            "clutter" => self.clutter = None,
            "panoramas" => self.panoramas = None,
            "camera" => self.camera = None,
            _ => {
                return Err(format!(
                    "unknown realism group {name:?}: use {}",
                    GROUPS.join(", ")
                ))
            }
        }
        Ok(self)
    }

    /// The groups switched on, by name.
    pub fn groups_on(&self) -> Vec<&'static str> {
        let on = [
            self.geometry.is_some(),
            self.terrain.is_some(),
            self.streets.is_some(),
            self.clutter.is_some(),
            self.panoramas.is_some(),
            self.camera.is_some(),
        ];
        GROUPS
            .iter()
            .zip(on)
            .filter(|(_, o)| *o)
            .map(|(g, _)| *g)
            .collect()
    }
}

/// Buildings unlike their OSM outlines.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct GeometryKnobs {
    /// The rigid part, per structure, as the ideal world has it (1.5 m,
    /// 2 degrees, 20% of height: an imagery offset and a levels-based
    /// height estimate; chosen).
    pub rigid: WorldError,
    /// Each outline vertex moved by up to this much, metres (tracing
    /// error; chosen).
    pub vertex_jitter_m: f64,
    /// Chance that an edge of 8 m or more has a bay or a recess the
    /// generalised outline lacks (chosen: about every other facade).
    pub bay_probability: f64,
    /// Largest depth of a bay (out) or recess (in), metres (chosen: an oriel
    /// or an entrance recess, 0.4 m to this).
    pub bay_depth_m: f64,
    /// Fraction of mapped buildings absent from the world (demolished or
    /// mapped wrong; never the destination; chosen).
    pub absent_fraction: f64,
    /// Unmapped small structures (kiosks, sheds, 2.5-4 m wide and
    /// 2.6-3.5 m tall) per kilometre of street, by the pavement (chosen).
    pub unmapped_per_km: f64,
    /// Chance that a building of 9 m or more carries a set-back top
    /// storey or roof structure 2.5-4 m tall, 1.5-3 m in from its facades
    /// (a mansard or a penthouse; OSM has one height; chosen).
    pub setback_probability: f64,
}

impl Default for GeometryKnobs {
    fn default() -> Self {
        Self {
            rigid: WorldError::default(),
            vertex_jitter_m: 0.3,
            bay_probability: 0.5,
            bay_depth_m: 1.2,
            absent_fraction: 0.03,
            unmapped_per_km: 10.0,
            setback_probability: 0.35,
        }
    }
}

/// The ground's shape.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TerrainKnobs {
    /// The grade, rise per metre, in a seeded direction ("a few per cent":
    /// central Helsinki's streets climb 2-5%).
    pub grade: f64,
    /// The kerb: the carriageway this far below the pavement, metres (a
    /// standard kerb is 0.10-0.15 m).
    pub kerb_m: f64,
}

impl Default for TerrainKnobs {
    fn default() -> Self {
        Self {
            grade: 0.03,
            kerb_m: 0.12,
        }
    }
}

/// Streets and junctions off the map's.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StreetKnobs {
    /// Each street's width scaled by up to this fraction either way (the
    /// map's widths are estimates from the class or lane count; chosen).
    pub width_fraction: f64,
    /// Street nodes moved by a smooth field of this amplitude, metres, over
    /// about 150 m (an imagery offset that varies across town; chosen).
    pub shift_m: f64,
    /// The world's own junction corners ([`JUNCTION_CORNER_M`] past the
    /// widest street's kerb) scaled by up to this fraction either way
    /// (chosen).
    pub junction_fraction: f64,
}

impl Default for StreetKnobs {
    fn default() -> Self {
        Self {
            width_fraction: 0.25,
            shift_m: 1.0,
            junction_fraction: 0.15,
        }
    }
}

/// Street clutter.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ClutterKnobs {
    /// Fraction of street sides lined with trees, one every 10-14 m, 8-13 m
    /// tall with crowns 4-7 m across (lindens; chosen).
    pub tree_side_fraction: f64,
    /// Street lights, one every this many metres on each side (Helsinki's
    /// lamps stand 25-35 m apart).
    pub pole_every_m: f64,
    /// Signs per junction (a pole and a plate; chosen).
    pub signs_per_junction: f64,
    /// Chance a parking slot (every 6 m along both kerbs of streets 7 m
    /// wide or more) holds a car on a given day: the panoramas' day and
    /// the walk's are drawn apart (chosen).
    pub car_fill: f64,
    /// People per 100 m of street near the route, per day, on the pavement
    /// (a quiet weekday; chosen).
    pub people_per_100m: f64,
}

impl Default for ClutterKnobs {
    fn default() -> Self {
        Self {
            tree_side_fraction: 0.4,
            pole_every_m: 30.0,
            signs_per_junction: 1.5,
            car_fill: 0.5,
            people_per_100m: 3.0,
        }
    }
}

/// Panoramas as Street View has them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PanoramaKnobs {
    /// Spacing along the route, metres (Street View's are about 10 m
    /// apart).
    pub every_m: f64,
    /// Fraction of stations missing (gaps in the coverage; chosen).
    pub gap_fraction: f64,
    /// The car drives 1 m to this far beside the walking line, on the
    /// carriageway, metres.
    pub max_offset_m: f64,
    /// The metadata's position error, one sigma per axis, metres (chosen).
    pub position_sigma_m: f64,
    /// The metadata's heading error, one sigma, degrees (chosen).
    pub heading_sigma_deg: f64,
    /// Planes kept in the depth map (real ones at 512 x 256 carry 87-107).
    pub max_planes: usize,
    /// Depth beyond this range is missing, metres (chosen; with it about
    /// 40% of a depth map is sky, as real ones have 36-43%).
    pub depth_range_m: f64,
    /// Each plane's normal off by up to this many degrees, and its
    /// distance by up to `plane_distance_fraction` (a fit to noisy laser
    /// points; chosen).
    pub plane_tilt_deg: f64,
    /// See `plane_tilt_deg`.
    pub plane_distance_fraction: f64,
    /// JPEG quality of the image (Street View serves JPEG tiles; chosen).
    pub jpeg_quality: u8,
}

impl Default for PanoramaKnobs {
    fn default() -> Self {
        Self {
            every_m: 10.0,
            gap_fraction: 0.15,
            max_offset_m: 5.0,
            position_sigma_m: 1.0,
            heading_sigma_deg: 1.0,
            max_planes: 100,
            depth_range_m: 200.0,
            plane_tilt_deg: 1.0,
            plane_distance_fraction: 0.02,
            jpeg_quality: 75,
        }
    }
}

impl PanoramaKnobs {
    /// How the panoramas are rendered: `size` images, this fidelity of
    /// depth, the panoramas' day's light, JPEG.
    pub fn synth_options(&self, size: (u32, u32), seed: u64) -> SynthOptions {
        SynthOptions {
            size,
            depth: DepthFidelity {
                max_planes: self.max_planes,
                max_range_m: self.depth_range_m,
                plane_tilt_deg: self.plane_tilt_deg,
                plane_distance_fraction: self.plane_distance_fraction,
                seed,
            },
            jpeg_quality: Some(self.jpeg_quality),
            ..SynthOptions::default()
        }
    }
}

/// The glasses' camera, apart from the panoramas.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CameraKnobs {
    /// Its image width, pixels (a video mode of the glasses' 5 MP camera;
    /// chosen).
    pub width: u32,
    /// Its image height, pixels.
    pub height: u32,
    /// Its horizontal field of view, degrees (wider than the display's 23;
    /// chosen).
    pub hfov_deg: f64,
    /// Residual radial distortion k1 after calibration (barrel; chosen).
    pub k1: f64,
    /// The walk's day's light: the sun from the other side and lower.
    pub sun_enu: [f64; 3],
    /// Facades' hue moved by up to this many degrees from the panoramas'.
    pub facade_hue_deg: f32,
    /// Facades' saturation and value scaled by up to this fraction.
    pub facade_fraction: f32,
    /// Texture amplitude (facade courses, leaves, paving grain).
    pub texture: f32,
    /// Exposure gain drawn per frame within this factor either way.
    pub exposure: f32,
    /// White balance off by up to this fraction per channel per frame.
    pub white_balance: f32,
    /// Exposure time, seconds: the image is blurred along the head's yaw
    /// by its rate times this.
    pub exposure_s: f64,
    /// Pixel noise, fraction of full scale.
    pub noise: f32,
}

impl Default for CameraKnobs {
    fn default() -> Self {
        Self {
            width: 480,
            height: 270,
            hfov_deg: 62.0,
            k1: -0.06,
            sun_enu: [0.7, 0.35, 0.45],
            facade_hue_deg: 25.0,
            facade_fraction: 0.2,
            texture: 0.15,
            exposure: 1.3,
            white_balance: 0.1,
            exposure_s: 1.0 / 60.0,
            noise: 0.02,
        }
    }
}

impl CameraKnobs {
    /// Its intrinsics (a pinhole; the distortion is the lens's own).
    pub fn intrinsics(&self) -> Intrinsics {
        let fx = 0.5 * self.width as f64 / (0.5 * self.hfov_deg.to_radians()).tan();
        Intrinsics {
            width: self.width,
            height: self.height,
            fx,
            fy: fx,
            cx: 0.5 * self.width as f64,
            cy: 0.5 * self.height as f64,
        }
    }

    /// The walk's day's shading, the per-frame exposure aside.
    pub fn shading(&self, seed: u64) -> Shading {
        Shading {
            sun_enu: self.sun_enu,
            ambient: 0.5,
            direct: 0.5,
            facade_hue_deg: self.facade_hue_deg,
            facade_fraction: self.facade_fraction,
            palette_seed: seed ^ 0x00ca_3e7a,
            texture: self.texture,
            gain: [1.0; 3],
            ground_tint: [0.85, 0.86, 0.9],
        }
    }
}

struct Indexed {
    bbox: AABB<[f64; 2]>,
    index: usize,
}

impl RTreeObject for Indexed {
    type Envelope = AABB<[f64; 2]>;
    fn envelope(&self) -> Self::Envelope {
        self.bbox
    }
}

fn building_tree(buildings: &[Building]) -> RTree<Indexed> {
    RTree::bulk_load(
        buildings
            .iter()
            .enumerate()
            .filter_map(|(index, b)| {
                let r = b.footprint.bounding_rect()?;
                Some(Indexed {
                    bbox: AABB::from_corners([r.min().x, r.min().y], [r.max().x, r.max().y]),
                    index,
                })
            })
            .collect(),
    )
}

fn inside_any(tree: &RTree<Indexed>, buildings: &[Building], p: DVec2, pad: f64) -> bool {
    let env = AABB::from_corners([p.x - pad, p.y - pad], [p.x + pad, p.y + pad]);
    tree.locate_in_envelope_intersecting(env).any(|i| {
        let b = &buildings[i.index];
        [DVec2::ZERO, DVec2::X, DVec2::NEG_X, DVec2::Y, DVec2::NEG_Y]
            .iter()
            .any(|o| {
                let q = p + *o * pad;
                b.footprint.contains(&geo::Point::new(q.x, q.y))
            })
    })
}

fn seg_dist(p: DVec2, a: DVec2, b: DVec2) -> f64 {
    let d = b - a;
    let t = if d.length_squared() > 0.0 {
        ((p - a).dot(d) / d.length_squared()).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (a + d * t - p).length()
}

fn dist_to_route(route: &Route, p: DVec2) -> f64 {
    route
        .points_enu
        .windows(2)
        .map(|w| seg_dist(p, w[0], w[1]))
        .fold(f64::INFINITY, f64::min)
}

/// An outline generalised the other way: the world's outline has its
/// vertices moved by up to `jitter_m` and bays and recesses the map's
/// lacks. Falls back to the jittered outline, then the map's, should a
/// change make it invalid.
fn detail_polygon(poly: &Polygon<f64>, k: &GeometryKnobs, rng: &mut ChaCha8Rng) -> Polygon<f64> {
    let ring: Vec<DVec2> = poly
        .exterior()
        .0
        .iter()
        .map(|c| DVec2::new(c.x, c.y))
        .collect();
    if ring.len() < 4 {
        return poly.clone();
    }
    let open = &ring[..ring.len() - 1];
    let jittered: Vec<DVec2> = open
        .iter()
        .map(|p| {
            let a: f64 = rng.random_range(0.0..std::f64::consts::TAU);
            let r: f64 = k.vertex_jitter_m * rng.random::<f64>().sqrt();
            *p + DVec2::new(a.cos(), a.sin()) * r
        })
        .collect();
    let mut detailed = Vec::with_capacity(jittered.len() * 3);
    for i in 0..jittered.len() {
        let (a, b) = (jittered[i], jittered[(i + 1) % jittered.len()]);
        detailed.push(a);
        let len = (b - a).length();
        if len < 8.0 || rng.random::<f64>() >= k.bay_probability {
            continue;
        }
        let dir = (b - a) / len;
        // Exterior rings run counter-clockwise: outward is on the right.
        let out = DVec2::new(dir.y, -dir.x);
        let width = rng.random_range(2.0..(len - 3.0).min(6.0));
        let centre = rng.random_range((1.5 + 0.5 * width)..(len - 1.5 - 0.5 * width));
        let depth = rng.random_range(0.4..k.bay_depth_m.max(0.41))
            * if rng.random::<bool>() { 1.0 } else { -1.0 };
        let (e1, e2) = (
            a + dir * (centre - 0.5 * width),
            a + dir * (centre + 0.5 * width),
        );
        detailed.extend([e1, e1 + out * depth, e2 + out * depth, e2]);
    }
    let make = |pts: &[DVec2]| {
        let mut c: Vec<Coord<f64>> = pts.iter().map(|p| Coord { x: p.x, y: p.y }).collect();
        c.push(c[0]);
        Polygon::new(LineString::new(c), poly.interiors().to_vec())
    };
    [make(&detailed), make(&jittered)]
        .into_iter()
        .find(|p| p.is_valid() && p.unsigned_area() > 1.0)
        .unwrap_or_else(|| poly.clone())
}

/// A smooth displacement field of amplitude `amp_m` over about 150 m.
/// The paved area of each of `map`'s junctions as the world has it: at
/// each of its nodes a disc as wide as the widest street there, plus a
/// corner radius ([`JUNCTION_CORNER_M`], scaled by up to `spread` either
/// way), the discs of one junction joined. The streets' own buffers
/// (half their width each side of the centre line) do the rest of the
/// carriageway; this rounds their corners where they meet.
fn own_junctions(map: &mut Map, spread: Option<f64>, rng: &mut ChaCha8Rng) {
    let mut half_width = vec![0.0f64; map.graph.nodes.len()];
    for e in &map.graph.edges {
        let w = 0.5 * map.streets[e.street as usize].width_m;
        for n in [e.a, e.b] {
            if let Some(h) = half_width.get_mut(n as usize) {
                *h = h.max(w);
            }
        }
    }
    for x in &mut map.intersections {
        let mut paved: Option<geo::MultiPolygon<f64>> = None;
        for &n in &x.nodes {
            let Some(&hw) = half_width.get(n as usize) else {
                continue;
            };
            let f = spread.map_or(1.0, |s| 1.0 + rng.random_range(-s..=s));
            let r = hw + JUNCTION_CORNER_M * f;
            let c = map.graph.pos(n);
            let ring: Vec<Coord<f64>> = (0..=24)
                .map(|i| {
                    let a = std::f64::consts::TAU * f64::from(i % 24) / 24.0;
                    Coord {
                        x: c.x + r * a.cos(),
                        y: c.y + r * a.sin(),
                    }
                })
                .collect();
            let disc = geo::MultiPolygon(vec![Polygon::new(LineString::new(ring), vec![])]);
            paved = Some(match paved {
                None => disc,
                Some(p) => geo::BooleanOps::union(&p, &disc),
            });
        }
        if let Some(p) = paved {
            x.polygon = p;
        }
    }
}

/// The corner radius of the world's junctions, metres (kerb radii at
/// urban junctions are 2-6 m; the paving reaches about this far past the
/// widest street's kerb line at the node; chosen).
pub const JUNCTION_CORNER_M: f64 = 2.0;

fn field(p: DVec2, amp_m: f64, phase: [f64; 4]) -> DVec2 {
    let k = std::f64::consts::TAU / 150.0;
    DVec2::new(
        (k * p.x + phase[0]).sin() * (0.7 * k * p.y + phase[1]).cos(),
        (k * p.y + phase[2]).sin() * (0.8 * k * p.x + phase[3]).cos(),
    ) * amp_m
}

/// The realistic world about a route: the map's buildings with detailed
/// outlines, moved, some absent and some added, with set-back tops; on a
/// graded terrain with kerbs; its streets off the map's; with clutter
/// along the streets within 150 m of the route. `keep` (the destination)
/// is never absent. Deterministic in `seed`.
pub fn realistic_world(
    map: &Map,
    route: &Route,
    realism: &Realism,
    keep: Option<usize>,
    seed: u64,
) -> World {
    // Each group draws from a stream of its own, so that switching one
    // off leaves the others' draws as they were.
    let stream = |group: u64| ChaCha8Rng::seed_from_u64(seed ^ 0x0c17_7ea1_15e5 ^ (group << 56));
    // The ground: the map's streets, moved.
    let mut ground_map = map.clone();
    if let Some(k) = realism.streets {
        move_streets(&mut ground_map, &k, &mut stream(1));
    }
    // The junctions' paving, the world's own: not the pipeline's junction
    // polygons (`map::intersections`), which the pipeline segments with,
    // but a rounded corner at each junction node of the world's streets.
    let corner = realism.streets.map(|k| k.junction_fraction);
    own_junctions(&mut ground_map, corner, &mut stream(6));
    let ground = GroundIndex::for_map(&ground_map);

    // Buildings: detailed outlines, then moved as structures.
    let geometry = realism.geometry;
    let mut rng = stream(2);
    let (mut buildings, mut stands_for) =
        detailed_buildings(map, geometry.as_ref(), keep, &mut rng);
    let rigid = geometry.map_or(WorldError::default(), |k| k.rigid);
    buildings = perturb_world(&buildings, &rigid, seed);
    if let Some(k) = geometry {
        add_setback_tops(&mut buildings, &mut stands_for, &k, &mut rng);
    }
    let terrain = realism.terrain.map(|k| {
        let a: f64 = stream(3).random_range(0.0..std::f64::consts::TAU);
        Terrain {
            grade: [k.grade * a.cos(), k.grade * a.sin()],
            kerb_m: k.kerb_m,
        }
    });

    // Along the streets near the route: unmapped structures and clutter.
    let tree = building_tree(&buildings);
    let near = streets_near(&ground_map, route);
    let height_at =
        |p: DVec2, carriageway: bool| terrain.map_or(0.0, |t| t.surface_at(p, carriageway));
    let plain = |p: DVec2| matches!(ground.classify(p), GroundClass::Plain);
    if let Some(k) = geometry {
        let inside = |buildings: &[Building], c: DVec2, r: f64| inside_any(&tree, buildings, c, r);
        add_unmapped(
            &mut buildings,
            &mut stands_for,
            &k,
            &near,
            (&plain, &inside),
            &mut stream(4),
        );
    }
    if let Some(t) = terrain {
        onto_terrain(&mut buildings, &t);
    }

    let clutter = match realism.clutter {
        Some(k) => place_clutter(
            &k,
            &near,
            &ground_map,
            route,
            &mut stream(5),
            &|p| inside_any(&tree, &buildings, p, 0.4),
            &plain,
            &height_at,
        ),
        None => Vec::new(),
    };
    World {
        buildings,
        stands_for,
        ground,
        terrain,
        clutter,
    }
}

/// The world's streets: the map's nodes and junction centres moved by a
/// smooth field of `k.shift_m`, each street's width scaled by up to
/// `k.width_fraction`.
fn move_streets(ground_map: &mut Map, k: &StreetKnobs, rng: &mut ChaCha8Rng) {
    let phase = [0, 1, 2, 3].map(|_| rng.random_range(0.0..std::f64::consts::TAU));
    for n in &mut ground_map.graph.nodes {
        n.pos_enu += field(n.pos_enu, k.shift_m, phase);
    }
    for s in &mut ground_map.streets {
        s.width_m *= 1.0 + rng.random_range(-k.width_fraction..=k.width_fraction);
    }
    for x in &mut ground_map.intersections {
        x.centre_enu += field(x.centre_enu, k.shift_m, phase);
    }
}

/// The map's buildings with detailed outlines (some left out as absent,
/// never `keep`), each with the map building it stands for.
fn detailed_buildings(
    map: &Map,
    geometry: Option<&GeometryKnobs>,
    keep: Option<usize>,
    rng: &mut ChaCha8Rng,
) -> (Vec<Building>, Vec<Option<usize>>) {
    let mut stands_for: Vec<Option<usize>> = Vec::new();
    let mut buildings: Vec<Building> = Vec::new();
    for (i, b) in map.buildings.iter().enumerate() {
        if let Some(k) = geometry {
            if Some(i) != keep && rng.random::<f64>() < k.absent_fraction {
                continue;
            }
        }
        let mut out = b.clone();
        if let Some(k) = geometry {
            out.footprint = geo::MultiPolygon(
                b.footprint
                    .0
                    .iter()
                    .map(|p| detail_polygon(p, k, rng))
                    .collect(),
            );
        }
        buildings.push(out);
        stands_for.push(Some(i));
    }
    (buildings, stands_for)
}

/// Set-back tops on some buildings of 9 m or more: a smaller storey
/// inset by 1.5-3 m on the roof.
fn add_setback_tops(
    buildings: &mut Vec<Building>,
    stands_for: &mut Vec<Option<usize>>,
    k: &GeometryKnobs,
    rng: &mut ChaCha8Rng,
) {
    let mut tops = Vec::new();
    for (b, s) in buildings.iter().zip(stands_for.iter()) {
        if b.height_m < 9.0 || rng.random::<f64>() >= k.setback_probability {
            continue;
        }
        let Some(c) = b.footprint.centroid() else {
            continue;
        };
        let inset = rng.random_range(1.5..3.0);
        let size = b.footprint.unsigned_area().sqrt().max(1.0);
        let f = (1.0 - 2.0 * inset / size).clamp(0.4, 0.9);
        let mut top = b.clone();
        top.footprint = b.footprint.scale_around_point(f, f, c);
        top.min_height_m = b.height_m;
        top.height_m = b.height_m + rng.random_range(2.5..4.0);
        tops.push((top, *s));
    }
    for (t, s) in tops {
        buildings.push(t);
        stands_for.push(s);
    }
}

/// The world's streets within 150 m of the route: each edge's ends, its
/// half width and whether it is a footway.
fn streets_near(ground_map: &Map, route: &Route) -> Vec<(DVec2, DVec2, f64, bool)> {
    ground_map
        .graph
        .edges
        .iter()
        .filter_map(|e| {
            let (a, b) = (ground_map.graph.pos(e.a), ground_map.graph.pos(e.b));
            let s = &ground_map.streets[e.street as usize];
            ((a - b).length() > 1.0 && dist_to_route(route, 0.5 * (a + b)) <= 150.0).then_some((
                a,
                b,
                0.5 * s.width_m,
                s.is_footway,
            ))
        })
        .collect()
}

/// Unmapped structures (kiosks, 2.5-4 m) beside the streets near the
/// route, `k.unmapped_per_km` of them, on plain ground and clear of every
/// building.
#[allow(clippy::type_complexity)]
fn add_unmapped(
    buildings: &mut Vec<Building>,
    stands_for: &mut Vec<Option<usize>>,
    k: &GeometryKnobs,
    near: &[(DVec2, DVec2, f64, bool)],
    (plain, inside): (
        &dyn Fn(DVec2) -> bool,
        &dyn Fn(&[Building], DVec2, f64) -> bool,
    ),
    rng: &mut ChaCha8Rng,
) {
    let total_km: f64 = near
        .iter()
        .map(|(a, b, ..)| (*a - *b).length())
        .sum::<f64>()
        / 1000.0;
    let count = (k.unmapped_per_km * total_km).round() as usize;
    let mut added = 0;
    for _ in 0..count * 4 {
        if added >= count || near.is_empty() {
            break;
        }
        let (a, b, hw, _) = near[rng.random_range(0..near.len())];
        let dir = (b - a).normalize();
        let side = if rng.random::<bool>() { 1.0 } else { -1.0 };
        let (w, d): (f64, f64) = (rng.random_range(2.5..4.0), rng.random_range(2.5..3.5));
        let across = DVec2::new(-dir.y, dir.x) * side;
        let c = a + (b - a) * rng.random::<f64>() + across * (hw + 2.5 + 0.5 * d);
        if !plain(c) || inside(buildings, c, 0.5 * w.max(d) + 0.5) {
            continue;
        }
        let ax = dir * (0.5 * w);
        let ac = DVec2::new(-dir.y, dir.x) * (0.5 * d);
        let corners = [
            c - ax - ac,
            c + ax - ac,
            c + ax + ac,
            c - ax - ac + 2.0 * ac,
        ];
        let mut ring: Vec<Coord<f64>> = corners.iter().map(|p| Coord { x: p.x, y: p.y }).collect();
        ring.push(ring[0]);
        let poly = Polygon::new(LineString::new(ring), vec![]);
        let poly = geo::Orient::orient(&poly, geo::orient::Direction::Default);
        buildings.push(Building {
            osm_id: OsmId::Way(-1 - added as i64),
            name: None,
            names: Default::default(),
            kind: "kiosk".into(),
            height_m: rng.random_range(2.6..3.5),
            height_source: HeightSource::Default,
            min_height_m: 0.0,
            footprint: geo::MultiPolygon(vec![poly]),
            entrances_enu: Vec::new(),
        });
        stands_for.push(None);
        added += 1;
    }
}

/// Heights onto the terrain: a building's top and any raised bottom from
/// the ground at its centroid; a bottom on the ground sunk to the lowest
/// ground under its outline (and a kerb and 0.2 m more).
fn onto_terrain(buildings: &mut [Building], t: &Terrain) {
    for b in buildings.iter_mut() {
        let Some(c) = b.footprint.centroid() else {
            continue;
        };
        let g = t.height_at(DVec2::new(c.x(), c.y()));
        let low = b
            .footprint
            .0
            .iter()
            .flat_map(|p| p.exterior().0.iter())
            .map(|v| t.height_at(DVec2::new(v.x, v.y)))
            .fold(f64::INFINITY, f64::min)
            .min(g)
            - t.kerb_m
            - 0.2;
        b.height_m += g;
        b.min_height_m = if b.min_height_m > 0.0 {
            b.min_height_m + g
        } else {
            low
        };
    }
}

#[allow(clippy::too_many_arguments)]
fn place_clutter(
    k: &ClutterKnobs,
    near: &[(DVec2, DVec2, f64, bool)],
    ground_map: &Map,
    route: &Route,
    rng: &mut ChaCha8Rng,
    blocked: &dyn Fn(DVec2) -> bool,
    plain: &dyn Fn(DVec2) -> bool,
    height_at: &dyn Fn(DVec2, bool) -> f64,
) -> Vec<ClutterPart> {
    let mut out = Vec::new();
    let along = |a: DVec2, b: DVec2, spacing: f64, rng: &mut ChaCha8Rng| -> Vec<DVec2> {
        let len = (b - a).length();
        let mut v = Vec::new();
        let mut s = rng.random_range(0.0..spacing.max(0.5));
        while s < len {
            v.push(a + (b - a) * (s / len));
            s += spacing;
        }
        v
    };
    for &(a, b, hw, footway) in near {
        let dir = (b - a).normalize();
        for side in [1.0, -1.0] {
            let across = DVec2::new(-dir.y, dir.x) * side;
            if !footway && rng.random::<f64>() < k.tree_side_fraction {
                let spacing = rng.random_range(10.0..14.0);
                for p in along(a, b, spacing, rng) {
                    let c = p + across * (hw + 1.8);
                    if !plain(c) || blocked(c) {
                        continue;
                    }
                    let z0 = height_at(c, false);
                    let trunk = rng.random_range(2.5..3.5);
                    let crown_r = rng.random_range(2.0..3.5);
                    let crown_h = rng.random_range(2.5..4.0);
                    out.push(ClutterPart {
                        kind: ClutterKind::Tree,
                        shape: Shape::Cylinder {
                            centre: c,
                            radius_m: rng.random_range(0.15..0.25),
                            z0,
                            z1: z0 + trunk + crown_h,
                        },
                        colour: [0.32, 0.24, 0.17],
                        days: days::BOTH,
                    });
                    let g = rng.random_range(0.0..0.15f32);
                    out.push(ClutterPart {
                        kind: ClutterKind::Tree,
                        shape: Shape::Ellipsoid {
                            centre: DVec3::new(c.x, c.y, z0 + trunk + 0.8 * crown_h),
                            radius_m: crown_r,
                            half_height_m: crown_h,
                        },
                        colour: [0.22 + g, 0.42 + g, 0.18],
                        days: days::BOTH,
                    });
                }
            }
            if !footway && k.pole_every_m > 0.0 {
                for p in along(a, b, k.pole_every_m, rng) {
                    let c = p + across * (hw + 0.5);
                    if blocked(c) {
                        continue;
                    }
                    let tall = rng.random_range(6.0..8.0);
                    out.push(pole(c, 0.1, height_at(c, false), tall, [0.26, 0.27, 0.28]));
                }
            }
            if !footway && 2.0 * hw >= 7.0 {
                for p in along(a, b, 6.0, rng) {
                    let c = p - across * (hw - 1.1);
                    if plain(c) || blocked(c) {
                        continue;
                    }
                    for day in [days::PANORAMA, days::WALK] {
                        if rng.random::<f64>() >= k.car_fill {
                            continue;
                        }
                        let z0 = height_at(c, true);
                        let hue = rng.random_range(0.0..1.0f32);
                        out.push(ClutterPart {
                            kind: ClutterKind::Car,
                            shape: Shape::Box {
                                centre: c + dir * rng.random_range(-0.5..0.5),
                                axis: dir,
                                half_m: DVec2::new(2.25, 0.9),
                                z0,
                                z1: z0 + rng.random_range(1.4..1.6),
                            },
                            colour: [0.15 + 0.7 * hue, 0.2 + 0.5 * (1.0 - hue), 0.25 + 0.3 * hue],
                            days: day,
                        });
                    }
                }
            }
        }
        // People, on the pavement near the route.
        let len = (b - a).length();
        if dist_to_route(route, 0.5 * (a + b)) <= 60.0 {
            for day in [days::PANORAMA, days::WALK] {
                let expected = k.people_per_100m * len / 100.0;
                let n =
                    expected.floor() as usize + (rng.random::<f64>() < expected.fract()) as usize;
                for _ in 0..n {
                    let side = if rng.random::<bool>() { 1.0 } else { -1.0 };
                    let c = a
                        + (b - a) * rng.random::<f64>()
                        + DVec2::new(-dir.y, dir.x) * side * (hw + rng.random_range(0.5..3.0));
                    if blocked(c) {
                        continue;
                    }
                    let z0 = height_at(c, !plain(c));
                    let v = rng.random_range(0.1..0.8f32);
                    out.push(ClutterPart {
                        kind: ClutterKind::Person,
                        shape: Shape::Cylinder {
                            centre: c,
                            radius_m: 0.25,
                            z0,
                            z1: z0 + rng.random_range(1.6..1.9),
                        },
                        colour: [v, v * 0.95, v * 0.9],
                        days: day,
                    });
                }
            }
        }
    }
    // Signs by junctions near the route.
    for x in &ground_map.intersections {
        if dist_to_route(route, x.centre_enu) > 150.0 {
            continue;
        }
        let n = k.signs_per_junction.floor() as usize
            + (rng.random::<f64>() < k.signs_per_junction.fract()) as usize;
        for _ in 0..n {
            let a: f64 = rng.random_range(0.0..std::f64::consts::TAU);
            let r = rng.random_range(6.0..12.0);
            let c = x.centre_enu + DVec2::new(a.cos(), a.sin()) * r;
            if !plain(c) || blocked(c) {
                continue;
            }
            let z0 = height_at(c, false);
            out.push(pole(c, 0.05, z0, 2.8, [0.5, 0.5, 0.52]));
            let face = DVec2::new(a.cos(), a.sin());
            let colour =
                [[0.1, 0.25, 0.7], [0.75, 0.1, 0.1], [0.9, 0.9, 0.9]][rng.random_range(0..3)];
            out.push(ClutterPart {
                kind: ClutterKind::Sign,
                shape: Shape::Box {
                    centre: c + face * 0.06,
                    axis: DVec2::new(-face.y, face.x),
                    half_m: DVec2::new(0.3, 0.02),
                    z0: z0 + 2.1,
                    z1: z0 + 2.7,
                },
                colour,
                days: days::BOTH,
            });
        }
    }
    out
}

/// A pole standing at `c` on the ground at `z0`, there on both days.
fn pole(c: DVec2, radius_m: f64, z0: f64, height_m: f64, colour: [f32; 3]) -> ClutterPart {
    ClutterPart {
        kind: ClutterKind::Pole,
        shape: Shape::Cylinder {
            centre: c,
            radius_m,
            z0,
            z1: z0 + height_m,
        },
        colour,
        days: days::BOTH,
    }
}

/// Where Street View's car took the panoramas along a route: every
/// `every_m` with gaps, 1 m to `max_offset_m` beside the walking line on
/// one side per leg, its camera 2.5 m above the carriageway; the metadata
/// off by the knobs' sigmas. Deterministic in `seed`.
pub fn street_view_stations(
    scene: &SynthScene,
    route: &Route,
    k: &PanoramaKnobs,
    camera_height_m: f64,
    seed: u64,
) -> Vec<Station> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x0057_17e3_71e3);
    let mut side = 1.0;
    let mut last_heading: Option<f64> = None;
    let mut offset = rng.random_range(1.0..k.max_offset_m.max(1.01));
    let mut out = Vec::new();
    for (p, heading) in stations_along(&route.points_enu, k.every_m) {
        if last_heading.is_none_or(|h| crate::frame::bearing_diff_deg(h, heading).abs() > 30.0) {
            // A new leg: the car on either side, at its own offset.
            side = if rng.random::<bool>() { 1.0 } else { -1.0 };
            offset = rng.random_range(1.0..k.max_offset_m.max(1.01));
        }
        last_heading = Some(heading);
        let gap = rng.random::<f64>() < k.gap_fraction;
        let right = crate::frame::dir_from_bearing(heading + 90.0);
        let pos = p + right * side * offset;
        let n = |rng: &mut ChaCha8Rng| -> f64 { rng.sample(StandardNormal) };
        let recorded = pos + DVec2::new(n(&mut rng), n(&mut rng)) * k.position_sigma_m;
        let recorded_heading = (heading + n(&mut rng) * k.heading_sigma_deg).rem_euclid(360.0);
        if gap {
            continue;
        }
        let on_street = !matches!(scene_ground_class(scene, pos), GroundClass::Plain);
        let z = scene
            .terrain()
            .map_or(0.0, |t| t.surface_at(pos, on_street));
        out.push(Station {
            pos_enu: pos,
            camera_z_m: z + camera_height_m,
            heading_deg: heading,
            recorded_pos_enu: recorded,
            recorded_heading_deg: recorded_heading,
        });
    }
    out
}

fn scene_ground_class(scene: &SynthScene, p: DVec2) -> GroundClass {
    match scene
        .label_along(
            DVec3::new(p.x, p.y, 0.5 + scene.ground_height_at(p)),
            -DVec3::Z,
            5.0,
        )
        .0
    {
        super::synth::TruthLabel::Street | super::synth::TruthLabel::Intersection(_) => {
            GroundClass::Street
        }
        _ => GroundClass::Plain,
    }
}

/// The glasses' camera's frame from the true `eye`, placed in the world
/// ([`SynthScene::on_ground`]), in the walk's day: its own
/// intrinsics and lens, the walk's light and facade colours, the walk's
/// parked cars and people, an exposure and white balance of its own,
/// blurred along the head's yaw (`yaw_rate_deg_s`), and noisy. Gives the
/// image and the intrinsics the glasses would report for it (the
/// pinhole's, the distortion being the lens's own).
pub fn glasses_camera_frame(
    scene: &SynthScene,
    eye: &Pose,
    yaw_rate_deg_s: f64,
    k: &CameraKnobs,
    seed: u64,
) -> (image::RgbImage, Intrinsics) {
    let intr = k.intrinsics();
    let camera = Camera::new(eye, intr, Eye::Mono, DEFAULT_IPD_M);
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x91a5_5e5c_a3e7);
    let mut shading = k.shading(0);
    let gain = rng.random_range((1.0 / k.exposure)..k.exposure);
    shading.gain =
        [0, 1, 2].map(|_| gain * (1.0 + rng.random_range(-k.white_balance..=k.white_balance)));
    let view = scene.render_view_with(&camera, 300.0, &shading, days::WALK, k.k1);
    let mut img = view.image;
    // Motion blur along the rows: the yaw swept during the exposure.
    let blur_px = (yaw_rate_deg_s.abs() * k.exposure_s * intr.width as f64 / k.hfov_deg)
        .round()
        .min(32.0) as i64;
    if blur_px >= 1 {
        let src = img.clone();
        let (w, h) = (intr.width as i64, intr.height as i64);
        for y in 0..h {
            for x in 0..w {
                let mut acc = [0u32; 3];
                let mut n = 0u32;
                for dx in 0..=blur_px {
                    let xx = (x + dx - blur_px / 2).clamp(0, w - 1);
                    let p = src.get_pixel(xx as u32, y as u32);
                    for c in 0..3 {
                        acc[c] += u32::from(p[c]);
                    }
                    n += 1;
                }
                img.put_pixel(
                    x as u32,
                    y as u32,
                    image::Rgb(acc.map(|a| ((a + n / 2) / n) as u8)),
                );
            }
        }
    }
    for p in img.pixels_mut() {
        for c in p.0.iter_mut() {
            let noise: f32 = rng.sample::<f32, _>(StandardNormal) * k.noise;
            *c = ((f32::from(*c) / 255.0 + noise).clamp(0.0, 1.0) * 255.0).round() as u8;
        }
    }
    (img, intr)
}

/// Per-panorama statistics of a depth map, to compare with real ones
/// (87-107 planes and 36-43% sky at 512 x 256).
pub fn depth_map_fidelity(map: &crate::panorama::gsv::PlaneDepthMap) -> (usize, f64) {
    let mut used = vec![false; map.planes.len()];
    let mut sky = 0usize;
    for &i in &map.indices {
        if i == 0 {
            sky += 1;
        } else if let Some(u) = used.get_mut(i as usize) {
            *u = true;
        }
    }
    (
        used.iter().filter(|u| **u).count(),
        sky as f64 / map.indices.len().max(1) as f64,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn realism_groups_switch_off_by_name() {
        let r = Realism::default().without("clutter").unwrap();
        assert!(r.clutter.is_none() && r.geometry.is_some());
        assert_eq!(r.groups_on().len(), 5);
        assert!(Realism::default().without("trees").is_err());
    }

    #[test]
    fn the_cameras_intrinsics_give_its_field_of_view() {
        let k = CameraKnobs::default().intrinsics();
        assert!((k.horizontal_fov_deg() - 62.0).abs() < 1e-9);
        assert_eq!((k.width, k.height), (480, 270));
    }

    #[test]
    fn a_detailed_outline_stays_valid_and_near_the_map_s() {
        let square = Polygon::new(
            LineString::from(vec![
                (0.0, 0.0),
                (20.0, 0.0),
                (20.0, 20.0),
                (0.0, 20.0),
                (0.0, 0.0),
            ]),
            vec![],
        );
        let k = GeometryKnobs {
            bay_probability: 1.0,
            ..GeometryKnobs::default()
        };
        for seed in 0..20 {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let p = detail_polygon(&square, &k, &mut rng);
            assert!(p.is_valid());
            // Every edge has a bay or a recess: four vertices each.
            assert!(p.exterior().0.len() > 5 + 4 * 3, "{}", p.exterior().0.len());
            // Area within the bays' and the jitter's reach: 4 bays of at
            // most 6 x 1.2 m, 0.3 m of jitter along 80 m of outline.
            let da = (p.unsigned_area() - 400.0).abs();
            assert!(da <= 4.0 * 6.0 * 1.2 + 80.0 * 0.3 + 1e-9, "{da}");
        }
    }
}
