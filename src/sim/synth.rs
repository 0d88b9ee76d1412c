//! The synthetic street view: panoramas ray-cast from the map.
//!
//! Takes buildings (extruded from `min_height_m` to `height_m`), the map's
//! intersections and streets (for the ground's colours and truth), a camera
//! position, heading and height; gives a [`SynthPanorama`]: the RGB image,
//! its exact depth (as a 16-bit PNG's grid and as a Street View plane map
//! whose planes are the actual wall, roof and ground planes), and the truth
//! per pixel (which building, street, intersection, ground or sky the ray
//! hit). Every later stage gets exact ground truth from it, offline.
//!
//! Rays are cast through a uniform 2D grid over wall segments (8 m cells,
//! traversed cell by cell along the ray's footprint), so a ray only tests
//! the walls it passes near. Ground labels come from the map's
//! [`GroundIndex`], exact at polygon and street boundaries.

use std::collections::HashMap;

use geo::{Contains, MultiPolygon};
use glam::{DVec2, DVec3};
use image::RgbImage;
use rayon::prelude::*;
use serde::Serialize;

use super::clutter::{days, ClutterKind, ClutterPart};
use crate::camera::Camera;
use crate::cloud::CloudOptions;
use crate::frame::LocalFrame;
use crate::map::ground::{GroundClass, GroundIndex};
use crate::map::{Building, Map, OsmId};
use crate::panorama::depth::DepthGrid;
use crate::panorama::gsv::{plane_frame_from_enu, Plane, PlaneDepthMap};
use crate::panorama::{DepthMap, Panorama, PanoramaPose};
use crate::route::{stations_along, Route};
use crate::segment::{SegmentOptions, Segmenter};
use crate::session::{prepare_panorama, refine_panorama_poses, PrepareError, PreparedPano};

/// Size of a wall-grid cell, metres.
const CELL_M: f64 = 8.0;

/// What a ray hit: the truth of one pixel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum TruthLabel {
    /// Nothing within range above the horizon.
    Sky,
    /// The ground away from streets.
    Ground,
    /// The ground on a walkable street outside intersections.
    Street,
    /// The ground inside intersection `id`'s polygon.
    Intersection(usize),
    /// Building `index` of the scene's building list.
    Building(usize),
    /// A tree, pole, sign, car or person ([`ClutterPart`]).
    Clutter(ClutterKind),
}

/// A pinhole view ray-cast from a scene ([`SynthScene::render_view`]).
#[derive(Debug, Clone)]
pub struct SynthView {
    /// The image.
    pub image: RgbImage,
    /// Range along each pixel's ray, row-major, metres (infinite where the
    /// ray meets nothing).
    pub range_m: Vec<f32>,
}

/// Options of the generator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SynthOptions {
    /// Image size (2:1).
    pub size: (u32, u32),
    /// Size of the Street View depth grid (2:1); 512 x 256 as Street View.
    pub depth_size: (u32, u32),
    /// Camera height above the ground, metres.
    pub camera_height_m: f64,
    /// Horizontal range beyond which nothing is seen, metres.
    pub max_range_m: f64,
    /// How the panorama's depth map departs from the exact geometry.
    pub depth: DepthFidelity,
    /// How the panorama's image is lit and coloured.
    pub shading: Shading,
    /// JPEG quality the image is compressed at and decoded back from, as
    /// Street View serves its tiles; `None`: lossless.
    pub jpeg_quality: Option<u8>,
}

impl Default for SynthOptions {
    fn default() -> Self {
        Self {
            size: (2048, 1024),
            depth_size: (512, 256),
            camera_height_m: 2.5,
            max_range_m: 300.0,
            depth: DepthFidelity::default(),
            shading: Shading::default(),
            jpeg_quality: None,
        }
    }
}

/// How a panorama's plane map departs from the exact geometry. The
/// default is exact: every wall, roof and ground plane, to the scene's
/// range, up to the format's 255 planes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DepthFidelity {
    /// Planes kept, the most used first (1..=255). Real Street View depth
    /// maps at 512 x 256 carry 87-107; a cell whose plane is not kept takes
    /// the plane of the nearest kept cell in its row (within 16 cells), as
    /// a coarse fit spreads a facade's plane over its recesses.
    pub max_planes: usize,
    /// Range beyond which a cell has no depth (sky), metres.
    pub max_range_m: f64,
    /// Each kept plane's normal is turned by up to this many degrees.
    pub plane_tilt_deg: f64,
    /// Each kept plane's distance is scaled by up to this fraction.
    pub plane_distance_fraction: f64,
    /// Seed of the planes' errors.
    pub seed: u64,
}

impl Default for DepthFidelity {
    fn default() -> Self {
        Self {
            max_planes: 255,
            max_range_m: f64::INFINITY,
            plane_tilt_deg: 0.0,
            plane_distance_fraction: 0.0,
            seed: 0,
        }
    }
}

/// How a view of the scene is lit and coloured: the sun, the facades'
/// palette, their texture, and the camera's exposure and white balance.
/// The default is the panoramas' own, as every earlier figure was taken.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Shading {
    /// Direction to the sun, ENU (any length).
    pub sun_enu: [f64; 3],
    /// Light a surface facing away from the sun still gets.
    pub ambient: f32,
    /// Light a surface facing the sun gets on top of `ambient`.
    pub direct: f32,
    /// Each facade's hue is moved by up to this many degrees from the
    /// map-hashed palette (drawn per building from `palette_seed`).
    pub facade_hue_deg: f32,
    /// Each facade's saturation and value are scaled by up to this
    /// fraction.
    pub facade_fraction: f32,
    /// Seed of the facades' colour changes.
    pub palette_seed: u64,
    /// Amplitude of a plaster-and-brick texture on facades and of grain on
    /// the ground (0: flat colour).
    pub texture: f32,
    /// Exposure times white balance: a gain per channel.
    pub gain: [f32; 3],
    /// The ground's colour, multiplied in (wet or dry paving).
    pub ground_tint: [f32; 3],
}

impl Default for Shading {
    fn default() -> Self {
        Self {
            sun_enu: [-0.3, -0.55, 0.78],
            ambient: 0.55,
            direct: 0.45,
            facade_hue_deg: 0.0,
            facade_fraction: 0.0,
            palette_seed: 0,
            texture: 0.0,
            gain: [1.0; 3],
            ground_tint: [1.0; 3],
        }
    }
}

/// The world's ground: a plane with a grade, and the carriageway a kerb
/// below the pavement. Heights are above the map's origin.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Terrain {
    /// Rise per metre east and per metre north.
    pub grade: [f64; 2],
    /// How far the carriageway (the world's streets and junctions) lies
    /// below the pavement, metres.
    pub kerb_m: f64,
}

impl Terrain {
    /// The pavement's height at `p` (ENU metres).
    pub fn height_at(&self, p: DVec2) -> f64 {
        self.grade[0] * p.x + self.grade[1] * p.y
    }

    /// The ground's height at `p`: the pavement's, or a kerb lower on the
    /// carriageway.
    pub fn surface_at(&self, p: DVec2, carriageway: bool) -> f64 {
        self.height_at(p) - if carriageway { self.kerb_m } else { 0.0 }
    }
}

/// Where a panorama was taken, and where its metadata says it was.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Station {
    /// Where the camera truly stands (ENU metres).
    pub pos_enu: DVec2,
    /// The camera's true height above the map's origin, metres.
    pub camera_z_m: f64,
    /// The image's true heading (its middle column), degrees.
    pub heading_deg: f64,
    /// The position the panorama's metadata gives.
    pub recorded_pos_enu: DVec2,
    /// The heading the panorama's metadata gives.
    pub recorded_heading_deg: f64,
}

#[derive(Debug, Clone, Copy)]
struct Wall {
    a: DVec2,
    b: DVec2,
    /// Outward unit normal (away from the building's material).
    normal: DVec2,
    z0: f64,
    z1: f64,
    building: u32,
}

#[derive(Debug, Clone)]
struct SceneBuilding {
    osm_id: OsmId,
    footprint: MultiPolygon<f64>,
    z0: f64,
    z1: f64,
    colour: [f32; 3],
    /// The hashed colour's hue, saturation and value.
    hsv: [f32; 3],
}

/// The surface a ray hit.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Surface {
    Wall(u32),
    /// A horizontal cap of a building: its roof (`up`) or its underside.
    Cap {
        building: u32,
        up: bool,
    },
    Ground,
    /// The carriageway, a kerb below the pavement.
    LowGround,
    /// A clutter part, and its outward normal where the ray met it.
    Clutter {
        part: u32,
        normal: DVec3,
    },
}

/// A ray that is not vertical, seen in plan: its origin, its horizontal
/// direction (unit) and its rise per horizontal metre. Distances along it
/// are horizontal metres.
struct Ray2 {
    origin: DVec3,
    o2: DVec2,
    d2: DVec2,
    slope: f64,
}

#[derive(Debug, Clone, Copy)]
struct Hit {
    t: f64,
    surface: Surface,
    point: DVec3,
}

/// A scene to ray-cast: buildings as walls and caps, and the ground's
/// labels.
#[derive(Debug, Clone)]
pub struct SynthScene {
    buildings: Vec<SceneBuilding>,
    walls: Vec<Wall>,
    grid_min: DVec2,
    grid_dims: (i64, i64),
    /// CSR: cell -> wall indices.
    cell_start: Vec<u32>,
    cell_walls: Vec<u32>,
    /// CSR: cell -> clutter parts.
    cell_clutter_start: Vec<u32>,
    cell_clutter: Vec<u32>,
    clutter: Vec<ClutterPart>,
    terrain: Option<Terrain>,
    /// Per scene building: the map building it stands for.
    stands_for: Vec<Option<usize>>,
    ground: GroundIndex,
}

fn hash_colour(id: OsmId) -> [f32; 3] {
    let [h, s, v] = hash_hsv(id);
    hsv(h, s, v)
}

fn hash_hsv(id: OsmId) -> [f32; 3] {
    let raw = match id {
        OsmId::Node(i) => i as u64 ^ 0x1111,
        OsmId::Way(i) => i as u64 ^ 0x2222,
        OsmId::Relation(i) => i as u64 ^ 0x3333,
    };
    let mut h = raw.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    h ^= h >> 29;
    let hue = (h % 360) as f32;
    let sat = 0.25 + ((h >> 12) % 100) as f32 / 400.0;
    let val = 0.7 + ((h >> 20) % 100) as f32 / 500.0;
    [hue, sat, val]
}

/// A hash of `v` and `seed` to 0..1.
fn unit_hash(v: u64, seed: u64) -> f32 {
    let mut h = (v ^ seed.rotate_left(17)).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    h ^= h >> 31;
    h = h.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    h ^= h >> 29;
    (h >> 40) as f32 / (1u64 << 24) as f32
}

/// A hash of a lattice cell to 0..1.
fn cell_hash(x: f64, y: f64, seed: u64) -> f32 {
    let (xi, yi) = (x.floor() as i64 as u64, y.floor() as i64 as u64);
    unit_hash(xi.wrapping_mul(0x1000_0000_01b3) ^ yi.rotate_left(32), seed)
}

fn osm_key(id: OsmId) -> u64 {
    match id {
        OsmId::Node(i) => i as u64 ^ 0x1111,
        OsmId::Way(i) => i as u64 ^ 0x2222,
        OsmId::Relation(i) => i as u64 ^ 0x3333,
    }
}

fn hsv(h: f32, s: f32, v: f32) -> [f32; 3] {
    let c = v * s;
    let hp = h / 60.0;
    let x = c * (1.0 - (hp % 2.0 - 1.0).abs());
    let (r, g, b) = match hp as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = v - c;
    [r + m, g + m, b + m]
}

impl SynthScene {
    /// The scene of a map: its own buildings.
    pub fn from_map(map: &Map) -> Self {
        Self::new(&map.buildings, map)
    }

    /// A scene whose buildings are `buildings` (for example the map's,
    /// perturbed to make a "world" that differs from the map) and whose
    /// ground labels come from `map`'s intersections and streets.
    pub fn new(buildings: &[Building], map: &Map) -> Self {
        Self::with_extras(
            buildings,
            (0..buildings.len()).map(Some).collect(),
            map.ground_index().clone(),
            None,
            Vec::new(),
        )
    }

    /// A scene of `buildings` (heights above the map's origin), each
    /// standing for the map building `stands_for` names (none: a building
    /// the map lacks), on `ground`'s classes, with a terrain (none: flat
    /// at 0) and clutter.
    pub fn with_extras(
        buildings: &[Building],
        stands_for: Vec<Option<usize>>,
        ground: GroundIndex,
        terrain: Option<Terrain>,
        clutter: Vec<ClutterPart>,
    ) -> Self {
        let mut scene_buildings = Vec::with_capacity(buildings.len());
        let mut walls = Vec::new();
        for (bi, b) in buildings.iter().enumerate() {
            scene_buildings.push(SceneBuilding {
                osm_id: b.osm_id,
                footprint: b.footprint.clone(),
                z0: b.min_height_m,
                z1: b.height_m,
                colour: hash_colour(b.osm_id),
                hsv: hash_hsv(b.osm_id),
            });
            for poly in &b.footprint.0 {
                // Exterior rings are counter-clockwise and holes clockwise
                // (geo's default orientation), so the material is on the
                // left of every edge and the outward normal is on the right.
                for ring in std::iter::once(poly.exterior()).chain(poly.interiors()) {
                    for line in ring.lines() {
                        let a = DVec2::new(line.start.x, line.start.y);
                        let b2 = DVec2::new(line.end.x, line.end.y);
                        let d = b2 - a;
                        if d.length() < 1e-6 {
                            continue;
                        }
                        let dn = d.normalize();
                        walls.push(Wall {
                            a,
                            b: b2,
                            normal: DVec2::new(dn.y, -dn.x),
                            z0: b.min_height_m,
                            z1: b.height_m,
                            building: bi as u32,
                        });
                    }
                }
            }
        }
        // The wall grid.
        let (mut lo, mut hi) = (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY));
        for w in &walls {
            lo = lo.min(w.a.min(w.b));
            hi = hi.max(w.a.max(w.b));
        }
        for c in &clutter {
            let (a, b) = c.shape.bounds();
            lo = lo.min(a);
            hi = hi.max(b);
        }
        if walls.is_empty() && clutter.is_empty() {
            lo = DVec2::ZERO;
            hi = DVec2::ONE;
        }
        let grid_min = lo - DVec2::splat(CELL_M);
        let dims = (
            ((hi.x - grid_min.x) / CELL_M).ceil() as i64 + 1,
            ((hi.y - grid_min.y) / CELL_M).ceil() as i64 + 1,
        );
        let mut per_cell: Vec<Vec<u32>> = vec![Vec::new(); (dims.0 * dims.1) as usize];
        for (wi, w) in walls.iter().enumerate() {
            let (a, b) = (w.a.min(w.b), w.a.max(w.b));
            let (x0, y0) = (
                ((a.x - grid_min.x) / CELL_M) as i64,
                ((a.y - grid_min.y) / CELL_M) as i64,
            );
            let (x1, y1) = (
                ((b.x - grid_min.x) / CELL_M) as i64,
                ((b.y - grid_min.y) / CELL_M) as i64,
            );
            for cy in y0..=y1 {
                for cx in x0..=x1 {
                    if segment_meets_cell(w.a, w.b, grid_min, cx, cy) {
                        per_cell[(cy * dims.0 + cx) as usize].push(wi as u32);
                    }
                }
            }
        }
        let (cell_start, cell_walls) = csr(&per_cell);
        let mut per_cell: Vec<Vec<u32>> = vec![Vec::new(); (dims.0 * dims.1) as usize];
        for (ci, c) in clutter.iter().enumerate() {
            // Every cell its footprint's bounding box meets.
            let (a, b) = c.shape.bounds();
            let cell = |p: DVec2| {
                (
                    ((p.x - grid_min.x) / CELL_M) as i64,
                    ((p.y - grid_min.y) / CELL_M) as i64,
                )
            };
            let ((x0, y0), (x1, y1)) = (cell(a), cell(b));
            for cy in y0.max(0)..=y1.min(dims.1 - 1) {
                for cx in x0.max(0)..=x1.min(dims.0 - 1) {
                    per_cell[(cy * dims.0 + cx) as usize].push(ci as u32);
                }
            }
        }
        let (cell_clutter_start, cell_clutter) = csr(&per_cell);

        Self {
            buildings: scene_buildings,
            walls,
            grid_min,
            grid_dims: dims,
            cell_start,
            cell_walls,
            cell_clutter_start,
            cell_clutter,
            clutter,
            terrain,
            stands_for,
            ground,
        }
    }

    /// The map building scene building `index` stands for (none: one the
    /// map lacks).
    pub fn stands_for(&self, index: usize) -> Option<usize> {
        self.stands_for.get(index).copied().flatten()
    }

    /// The world's terrain, if not flat.
    pub fn terrain(&self) -> Option<&Terrain> {
        self.terrain.as_ref()
    }

    /// The ground's height at `p` (0 on flat ground; the pavement's on a
    /// terrain).
    pub fn ground_height_at(&self, p: DVec2) -> f64 {
        self.terrain.map_or(0.0, |t| t.height_at(p))
    }

    /// A pose whose height is above the ground under it (as poses carry
    /// it) placed in this world: lifted by the ground's height there.
    pub fn on_ground(&self, pose: &crate::pose::Pose) -> crate::pose::Pose {
        let mut lifted = *pose;
        lifted.pos_enu.z += self.ground_height_at(DVec2::new(pose.pos_enu.x, pose.pos_enu.y));
        lifted
    }

    /// What a ray from `origin` along the unit `dir` hits first within
    /// `max_range_m`, and how far: the truth of one pixel of any camera,
    /// on the walk's day (its clutter).
    pub fn label_along(&self, origin: DVec3, dir: DVec3, max_range_m: f64) -> (TruthLabel, f64) {
        let under = self.under(origin);
        match self.cast(origin, dir, max_range_m, &under, days::WALK) {
            Some(hit) => (self.label_of(&hit), hit.t),
            None => (
                if dir.z < 0.0 {
                    TruthLabel::Ground
                } else {
                    TruthLabel::Sky
                },
                f64::INFINITY,
            ),
        }
    }

    fn label_of(&self, hit: &Hit) -> TruthLabel {
        match hit.surface {
            Surface::Wall(wi) => TruthLabel::Building(self.walls[wi as usize].building as usize),
            Surface::Cap { building, .. } => TruthLabel::Building(building as usize),
            Surface::Ground | Surface::LowGround => {
                self.ground_label(DVec2::new(hit.point.x, hit.point.y))
            }
            Surface::Clutter { part, .. } => TruthLabel::Clutter(self.clutter[part as usize].kind),
        }
    }

    /// A pinhole view of the scene from `camera`, shaded as the panoramas
    /// are: what a camera at that pose sees of this world, with the range
    /// along each pixel's ray.
    pub fn render_view(&self, camera: &Camera, max_range_m: f64) -> SynthView {
        self.render_view_with(camera, max_range_m, &Shading::default(), days::WALK, 0.0)
    }

    /// A view of the scene from `camera`, lit and coloured by `shading`,
    /// with the clutter of `day` ([`days`]), through a lens whose radial
    /// distortion is `k1` (a pixel at normalised radius r_d looks along the
    /// pinhole ray at r_d / (1 + k1 r_d^2); 0: a pinhole).
    pub fn render_view_with(
        &self,
        camera: &Camera,
        max_range_m: f64,
        shading: &Shading,
        day: u8,
        k1: f64,
    ) -> SynthView {
        let k = camera.intrinsics;
        let origin = camera.centre_enu;
        let under = self.under(origin);
        let pixels: Vec<([u8; 3], f32)> = (0..k.height)
            .into_par_iter()
            .flat_map_iter(|y| {
                let under = &under;
                (0..k.width).map(move |x| {
                    let (mut px, mut py) = (x as f64 + 0.5, y as f64 + 0.5);
                    if k1 != 0.0 {
                        let (xd, yd) = ((px - k.cx) / k.fx, (py - k.cy) / k.fy);
                        let f = 1.0 / (1.0 + k1 * (xd * xd + yd * yd));
                        px = k.cx + xd * f * k.fx;
                        py = k.cy + yd * f * k.fy;
                    }
                    let dir = camera.ray_enu(px, py);
                    match self.cast(origin, dir, max_range_m, under, day) {
                        Some(hit) => (to_rgb8(self.shade(&hit, dir, shading).0), hit.t as f32),
                        None => (to_rgb8(sky_colour(dir, shading)), f32::INFINITY),
                    }
                })
            })
            .collect();
        let mut image = RgbImage::new(k.width, k.height);
        for (px, (c, _)) in image.pixels_mut().zip(&pixels) {
            *px = image::Rgb(*c);
        }
        SynthView {
            image,
            range_m: pixels.iter().map(|p| p.1).collect(),
        }
    }

    /// The buildings whose undersides lie above `origin` (a passage or an
    /// arcade the camera stands under).
    fn under(&self, origin: DVec3) -> Vec<u32> {
        if origin.z <= 0.0 {
            return Vec::new();
        }
        self.buildings
            .iter()
            .enumerate()
            .filter(|(_, b)| {
                b.z0 > origin.z && b.footprint.contains(&geo::Point::new(origin.x, origin.y))
            })
            .map(|(i, _)| i as u32)
            .collect()
    }

    /// The OSM id of scene building `index`.
    pub fn building_id(&self, index: usize) -> Option<OsmId> {
        self.buildings.get(index).map(|b| b.osm_id)
    }

    fn ground_label(&self, p: DVec2) -> TruthLabel {
        match self.ground.classify(p) {
            GroundClass::Plain => TruthLabel::Ground,
            GroundClass::Street => TruthLabel::Street,
            GroundClass::Intersection(k) => TruthLabel::Intersection(k),
        }
    }

    /// Casts one ray from `origin` along the unit `dir`.
    /// Casts one ray from `origin` along the unit `dir`, meeting the
    /// clutter of `day` ([`days`]; 0: none, as a depth map has it).
    fn cast(
        &self,
        origin: DVec3,
        dir: DVec3,
        max_range_m: f64,
        under: &[u32],
        day: u8,
    ) -> Option<Hit> {
        let horiz = dir.x.hypot(dir.y);
        // Where the ray meets the ground, as a horizontal distance, and
        // whether on the carriageway below the kerb.
        let (ground_s, low) = match &self.terrain {
            None => (
                if dir.z < -1e-12 {
                    origin.z * horiz / -dir.z
                } else {
                    f64::INFINITY
                },
                false,
            ),
            Some(t) if horiz > 1e-9 => self.terrain_s(t, origin, dir, horiz),
            Some(_) => (f64::INFINITY, false),
        };
        let hit_at = |s: f64, surface: Surface| {
            let t = if horiz > 1e-12 { s / horiz } else { s };
            Hit {
                t,
                surface,
                point: origin + dir * t,
            }
        };
        if horiz < 1e-9 {
            return self.cast_vertical(origin, dir, under);
        }
        let ray = Ray2 {
            origin,
            o2: DVec2::new(origin.x, origin.y),
            d2: DVec2::new(dir.x, dir.y) / horiz,
            slope: dir.z / horiz,
        };
        let s_max = max_range_m.min(ground_s);
        let mut best = self.underside(&ray, under);
        self.traverse(&ray, s_max, day, &mut best);
        if let Some((s, surface)) = best {
            if s <= s_max {
                return Some(hit_at(s, surface));
            }
        }
        if ground_s <= max_range_m {
            let mut h = hit_at(
                ground_s,
                if low {
                    Surface::LowGround
                } else {
                    Surface::Ground
                },
            );
            h.point.z = match &self.terrain {
                None => 0.0,
                Some(t) => t.surface_at(DVec2::new(h.point.x, h.point.y), low),
            };
            return Some(h);
        }
        None
    }

    /// [`SynthScene::cast`] for a ray straight up or down: the ground (or
    /// the carriageway) below, or the nearest underside of the buildings
    /// overhead.
    fn cast_vertical(&self, origin: DVec3, dir: DVec3, under: &[u32]) -> Option<Hit> {
        if dir.z < 0.0 {
            let o2 = DVec2::new(origin.x, origin.y);
            let (z, surface) = match &self.terrain {
                Some(t) if t.kerb_m > 0.0 && self.is_carriageway(o2) => {
                    (t.surface_at(o2, true), Surface::LowGround)
                }
                _ => (self.ground_height_at(o2), Surface::Ground),
            };
            return Some(Hit {
                t: origin.z - z,
                surface,
                point: DVec3::new(origin.x, origin.y, z),
            });
        }
        under
            .iter()
            .map(|&b| (self.buildings[b as usize].z0 - origin.z, b))
            .filter(|(t, _)| *t > 0.0)
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map(|(t, b)| Hit {
                t,
                surface: Surface::Cap {
                    building: b,
                    up: false,
                },
                point: origin + dir * t,
            })
    }

    /// The nearest underside of the buildings the camera stands under that
    /// a rising ray meets inside its footprint.
    fn underside(&self, ray: &Ray2, under: &[u32]) -> Option<(f64, Surface)> {
        let (origin, o2, d2, slope) = (ray.origin, ray.o2, ray.d2, ray.slope);
        let mut best: Option<(f64, Surface)> = None;
        if slope > 0.0 {
            for &b in under {
                let sb = &self.buildings[b as usize];
                let s = (sb.z0 - origin.z) / slope;
                if s > 0.0 && s < best.map_or(f64::INFINITY, |x| x.0) {
                    let p = o2 + d2 * s;
                    if sb.footprint.contains(&geo::Point::new(p.x, p.y)) {
                        best = Some((
                            s,
                            Surface::Cap {
                                building: b,
                                up: false,
                            },
                        ));
                    }
                }
            }
        }
        best
    }

    /// Amanatides-Woo traversal of the wall grid along `ray` up to
    /// `s_max`: the nearest wall, cap or (with `day`) clutter hit into
    /// `best`, stopping once a cell's exit is past it.
    fn traverse(&self, ray: &Ray2, s_max: f64, day: u8, best: &mut Option<(f64, Surface)>) {
        let (o2, d2) = (ray.o2, ray.d2);
        // Amanatides-Woo traversal of the wall grid.
        let rel = (o2 - self.grid_min) / CELL_M;
        let (mut cx, mut cy) = (rel.x.floor() as i64, rel.y.floor() as i64);
        let step_x: i64 = if d2.x > 0.0 { 1 } else { -1 };
        let step_y: i64 = if d2.y > 0.0 { 1 } else { -1 };
        let next_boundary = |c: i64, step: i64| if step > 0 { (c + 1) as f64 } else { c as f64 };
        let inv = |v: f64| {
            if v.abs() > 1e-15 {
                1.0 / v.abs()
            } else {
                f64::INFINITY
            }
        };
        let mut t_max_x = (next_boundary(cx, step_x) - rel.x).abs() * CELL_M * inv(d2.x);
        let mut t_max_y = (next_boundary(cy, step_y) - rel.y).abs() * CELL_M * inv(d2.y);
        let t_delta_x = CELL_M * inv(d2.x);
        let t_delta_y = CELL_M * inv(d2.y);
        let mut s_in = 0.0f64;
        let (gw, gh) = self.grid_dims;
        loop {
            let s_out = t_max_x.min(t_max_y);
            let inside_grid = cx >= 0 && cy >= 0 && cx < gw && cy < gh;
            if inside_grid {
                let cell = (cy * gw + cx) as usize;
                self.walls_hit(ray, cell, (s_in, s_out), best);
                if day != 0 {
                    self.clutter_hit(ray, cell, s_max, day, best);
                }
            }
            if best.is_some_and(|(b, _)| b <= s_out) || s_out >= s_max {
                break;
            }
            // Leaving the grid for good?
            let leaving = (cx < 0 && step_x < 0)
                || (cy < 0 && step_y < 0)
                || (cx >= gw && step_x > 0)
                || (cy >= gh && step_y > 0);
            if leaving {
                break;
            }
            s_in = s_out;
            if t_max_x < t_max_y {
                t_max_x += t_delta_x;
                cx += step_x;
            } else {
                t_max_y += t_delta_y;
                cy += step_y;
            }
        }
    }

    /// The walls of `cell` (and the caps entered over them) that `ray`
    /// meets between `s_in` and `s_out`, nearer than `best`.
    fn walls_hit(
        &self,
        ray: &Ray2,
        cell: usize,
        (s_in, s_out): (f64, f64),
        best: &mut Option<(f64, Surface)>,
    ) {
        let (origin, o2, d2, slope) = (ray.origin, ray.o2, ray.d2, ray.slope);
        let walls =
            &self.cell_walls[self.cell_start[cell] as usize..self.cell_start[cell + 1] as usize];
        for &wi in walls {
            let w = &self.walls[wi as usize];
            let e = w.b - w.a;
            let denom = d2.perp_dot(e);
            if denom.abs() < 1e-12 {
                continue;
            }
            let q = w.a - o2;
            let s = q.perp_dot(e) / denom;
            let u = q.perp_dot(d2) / denom;
            if !(0.0..=1.0).contains(&u) || s <= 1e-6 || s < s_in - 1e-6 || s > s_out + 1e-6 {
                continue;
            }
            if best.is_some_and(|(b, _)| s >= b) {
                continue;
            }
            let z = origin.z + s * slope;
            if z >= w.z0 && z <= w.z1 {
                *best = Some((s, Surface::Wall(wi)));
            } else if d2.dot(w.normal) < 0.0 {
                // Entering the footprint above its roof or below its
                // bottom: the ray may meet the cap inside it.
                let cap = if z > w.z1 && slope < 0.0 {
                    Some(((origin.z - w.z1) / -slope, true))
                } else if z < w.z0 && slope > 0.0 {
                    Some(((w.z0 - origin.z) / slope, false))
                } else {
                    None
                };
                if let Some((sc, up)) = cap {
                    let p = o2 + d2 * sc;
                    let sb = &self.buildings[w.building as usize];
                    if sc > s
                        && best.is_none_or(|(b, _)| sc < b)
                        && sb.footprint.contains(&geo::Point::new(p.x, p.y))
                    {
                        *best = Some((
                            sc,
                            Surface::Cap {
                                building: w.building,
                                up,
                            },
                        ));
                    }
                }
            }
        }
    }

    /// The clutter of `cell` present on `day` that `ray` meets within
    /// `s_max`, nearer than `best`.
    fn clutter_hit(
        &self,
        ray: &Ray2,
        cell: usize,
        s_max: f64,
        day: u8,
        best: &mut Option<(f64, Surface)>,
    ) {
        let (origin, d2, slope) = (ray.origin, ray.d2, ray.slope);
        let parts = &self.cell_clutter
            [self.cell_clutter_start[cell] as usize..self.cell_clutter_start[cell + 1] as usize];
        for &ci in parts {
            let c = &self.clutter[ci as usize];
            if c.days & day == 0 {
                continue;
            }
            if let Some((s, normal)) = c.shape.hit(origin, d2, slope) {
                if s <= s_max && best.is_none_or(|(b, _)| s < b) {
                    *best = Some((s, Surface::Clutter { part: ci, normal }));
                }
            }
        }
    }

    /// Where a ray (not vertical; `horiz` its horizontal length) meets a
    /// terrain, as a horizontal distance, and whether on the carriageway.
    /// A ray that meets the pavement's plane over the carriageway goes on
    /// to the carriageway's plane a kerb lower; if that point is pavement,
    /// it met the kerb's face, taken at the first point.
    fn terrain_s(&self, t: &Terrain, origin: DVec3, dir: DVec3, horiz: f64) -> (f64, bool) {
        let o2 = DVec2::new(origin.x, origin.y);
        let d2 = DVec2::new(dir.x, dir.y) / horiz;
        let slope = dir.z / horiz;
        let above = origin.z - t.height_at(o2);
        let closing = t.grade[0] * d2.x + t.grade[1] * d2.y - slope;
        if closing <= 1e-12 {
            return (f64::INFINITY, false);
        }
        let s = above / closing;
        if t.kerb_m <= 0.0 || !self.is_carriageway(o2 + d2 * s) {
            return (s.max(0.0), false);
        }
        let s_low = (above + t.kerb_m) / closing;
        if self.is_carriageway(o2 + d2 * s_low) {
            (s_low, true)
        } else {
            (s.max(0.0), false)
        }
    }

    fn is_carriageway(&self, p: DVec2) -> bool {
        !matches!(self.ground.classify(p), GroundClass::Plain)
    }
}

/// Per-cell lists as compressed rows: each cell's start in one flat list,
/// and the list.
fn csr(per_cell: &[Vec<u32>]) -> (Vec<u32>, Vec<u32>) {
    let mut start = Vec::with_capacity(per_cell.len() + 1);
    let mut flat = Vec::new();
    for c in per_cell {
        start.push(flat.len() as u32);
        flat.extend_from_slice(c);
    }
    start.push(flat.len() as u32);
    (start, flat)
}

fn segment_meets_cell(a: DVec2, b: DVec2, grid_min: DVec2, cx: i64, cy: i64) -> bool {
    let lo = grid_min + DVec2::new(cx as f64, cy as f64) * CELL_M;
    let hi = lo + DVec2::splat(CELL_M);
    // Liang-Barsky clip of the segment against the cell.
    let d = b - a;
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (p, q) in [
        (-d.x, a.x - lo.x),
        (d.x, hi.x - a.x),
        (-d.y, a.y - lo.y),
        (d.y, hi.y - a.y),
    ] {
        if p.abs() < 1e-15 {
            if q < 0.0 {
                return false;
            }
        } else {
            let r = q / p;
            if p < 0.0 {
                t0 = t0.max(r);
            } else {
                t1 = t1.min(r);
            }
        }
    }
    t0 <= t1 + 1e-9
}

/// A generated panorama with its exact depth and truth.
#[derive(Debug, Clone)]
pub struct SynthPanorama {
    /// The panorama, its depth the Street View plane map.
    pub panorama: Panorama,
    /// Exact depth per image pixel (metres, 0 = none), as `depth.png` holds
    /// it.
    pub depth_image: DepthGrid,
    /// Truth value per image pixel; see `legend`.
    pub truth: Vec<u16>,
    /// Truth value -> label.
    pub legend: Vec<(u16, TruthLabel)>,
    /// Depth-grid cells that lost their plane because the format's byte
    /// indices allow at most 255 planes.
    pub gsv_dropped_cells: usize,
}

impl SynthPanorama {
    /// The label of a truth value.
    pub fn label_of(&self, value: u16) -> Option<TruthLabel> {
        self.legend
            .iter()
            .find(|(v, _)| *v == value)
            .map(|(_, l)| *l)
    }
}

struct PixelOut {
    rgb: [u8; 3],
    depth: f32,
    label: TruthLabel,
}

fn sky_colour(dir: DVec3, shading: &Shading) -> [f32; 3] {
    let t = dir.z.clamp(0.0, 1.0) as f32;
    let c = [0.62 - 0.3 * t, 0.75 - 0.25 * t, 0.92 - 0.05 * t];
    [0, 1, 2].map(|i| c[i] * shading.gain[i])
}

fn to_rgb8(c: [f32; 3]) -> [u8; 3] {
    c.map(|v| (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8)
}

impl SynthScene {
    /// A building's facade colour under `shading`.
    fn facade_colour(&self, b: &SceneBuilding, shading: &Shading) -> [f32; 3] {
        if shading.facade_hue_deg == 0.0 && shading.facade_fraction == 0.0 {
            return b.colour;
        }
        let key = osm_key(b.osm_id);
        let r = |i: u64| 2.0 * unit_hash(key ^ i, shading.palette_seed) - 1.0;
        let [h, s, v] = b.hsv;
        hsv(
            (h + shading.facade_hue_deg * r(1)).rem_euclid(360.0),
            (s * (1.0 + shading.facade_fraction * r(2))).clamp(0.0, 1.0),
            (v * (1.0 + shading.facade_fraction * r(3))).clamp(0.0, 1.0),
        )
    }

    fn shade(&self, hit: &Hit, dir: DVec3, shading: &Shading) -> ([f32; 3], TruthLabel) {
        let sun = DVec3::from_array(shading.sun_enu).normalize_or(DVec3::Z);
        let light = |n: DVec3| shading.ambient + shading.direct * n.dot(sun).max(0.0) as f32;
        let gain = |c: [f32; 3]| [0, 1, 2].map(|i| c[i] * shading.gain[i]);
        let label = self.label_of(hit);
        match hit.surface {
            Surface::Wall(wi) => {
                let w = &self.walls[wi as usize];
                let b = &self.buildings[w.building as usize];
                let n = DVec3::new(w.normal.x, w.normal.y, 0.0);
                let shade = light(n);
                // Windows: 1.4 m wide every 3 m along the wall, 1.3 m tall
                // every 3 m up, from 1 m above the building's bottom.
                let along = (DVec2::new(hit.point.x, hit.point.y) - w.a).length();
                let up = hit.point.z - w.z0;
                let window = along % 3.0 > 0.8
                    && along % 3.0 < 2.2
                    && up > 1.0
                    && up % 3.0 > 0.9
                    && up % 3.0 < 2.2
                    && hit.point.z < w.z1 - 0.6;
                let base = self.facade_colour(b, shading);
                let c = if window {
                    [
                        0.18 + 0.2 * base[0] * 0.5,
                        0.22 + 0.1 * base[1],
                        0.3 + 0.1 * base[2],
                    ]
                } else if shading.texture > 0.0 {
                    // Courses of brick or plaster panels: 0.25 m rows,
                    // 0.5 m blocks, every other row offset.
                    let row = (up / 0.25).floor();
                    let n = cell_hash(along / 0.5 + 0.5 * row, row, shading.palette_seed);
                    let f = 1.0 + shading.texture * (n - 0.5);
                    base.map(|v| v * f)
                } else {
                    base
                };
                (gain(c.map(|v| v * shade)), label)
            }
            Surface::Cap { building, up } => {
                let b = &self.buildings[building as usize];
                let f = if up { 0.8 } else { 0.45 };
                (gain(self.facade_colour(b, shading).map(|v| v * f)), label)
            }
            Surface::Clutter { part, normal } => {
                let c = &self.clutter[part as usize];
                let mut f = light(normal);
                if c.kind == ClutterKind::Tree && shading.texture > 0.0 {
                    // Leaves: light and shade in 0.3 m clumps.
                    f *= 1.0
                        + 2.0
                            * shading.texture
                            * (cell_hash(
                                hit.point.x / 0.3 + hit.point.z / 0.3,
                                hit.point.y / 0.3,
                                shading.palette_seed,
                            ) - 0.5);
                }
                (gain(c.colour.map(|v| v * f)), label)
            }
            Surface::Ground | Surface::LowGround => {
                // Mild distance fog so that far ground reads as far.
                let fog = (1.0 - (-hit.t / 400.0).exp()) as f32;
                let mut base = match label {
                    TruthLabel::Street => [0.33, 0.33, 0.35],
                    TruthLabel::Intersection(_) => [0.42, 0.41, 0.38],
                    _ => [0.58, 0.57, 0.53],
                };
                base = [0, 1, 2].map(|i| base[i] * shading.ground_tint[i]);
                if shading.texture > 0.0 {
                    let n = cell_hash(hit.point.x / 0.4, hit.point.y / 0.4, shading.palette_seed);
                    base = base.map(|v| v * (1.0 + shading.texture * (n - 0.5)));
                }
                let sky = sky_colour(DVec3::new(dir.x, dir.y, 0.0), shading);
                (
                    [0, 1, 2].map(|i| base[i] * shading.gain[i] * (1.0 - fog) + sky[i] * fog),
                    label,
                )
            }
        }
    }

    /// The plane of a surface in the Street View frame, as `(normal, d)`
    /// with `d >= 0`.
    fn plane_of(&self, surface: Surface, cam: DVec3, heading_deg: f64) -> ([f64; 3], f64) {
        let (n_enu, p) = match surface {
            Surface::Wall(wi) => {
                let w = &self.walls[wi as usize];
                (
                    DVec3::new(w.normal.x, w.normal.y, 0.0),
                    DVec3::new(w.a.x, w.a.y, 0.0),
                )
            }
            Surface::Cap { building, up } => {
                let b = &self.buildings[building as usize];
                let z = if up { b.z1 } else { b.z0 };
                (DVec3::Z, DVec3::new(0.0, 0.0, z))
            }
            Surface::Ground | Surface::LowGround => match &self.terrain {
                None => (DVec3::Z, DVec3::ZERO),
                Some(t) => {
                    let low = if surface == Surface::LowGround {
                        t.kerb_m
                    } else {
                        0.0
                    };
                    (
                        DVec3::new(-t.grade[0], -t.grade[1], 1.0).normalize(),
                        DVec3::new(0.0, 0.0, -low),
                    )
                }
            },
            // Never in a depth map (its rays pass through the clutter).
            Surface::Clutter { normal, .. } => (normal, DVec3::ZERO),
        };
        let mut n = plane_frame_from_enu(n_enu, heading_deg);
        let mut d = n_enu.dot(p - cam);
        if d < 0.0 {
            n = -n;
            d = -d;
        }
        ([n.x, n.y, n.z], d)
    }

    /// Renders a panorama at `pos_enu` (ground position, map frame) facing
    /// `heading_deg`, its metadata exact.
    pub fn render(
        &self,
        frame: &LocalFrame,
        pos_enu: DVec2,
        heading_deg: f64,
        options: &SynthOptions,
    ) -> SynthPanorama {
        let station = Station {
            pos_enu,
            camera_z_m: self.ground_height_at(pos_enu) + options.camera_height_m,
            heading_deg,
            recorded_pos_enu: pos_enu,
            recorded_heading_deg: heading_deg,
        };
        self.render_station(frame, &station, options)
    }

    /// Renders a panorama taken at `station` on the panoramas' day (their
    /// clutter in the image, none in the depth), its metadata the
    /// station's recorded position and heading.
    pub fn render_station(
        &self,
        frame: &LocalFrame,
        station: &Station,
        options: &SynthOptions,
    ) -> SynthPanorama {
        let (w, h) = options.size;
        let heading_deg = station.heading_deg;
        let pos_enu = station.pos_enu;
        let cam = DVec3::new(pos_enu.x, pos_enu.y, station.camera_z_m);
        let shading = &options.shading;
        let under: Vec<u32> = self
            .buildings
            .iter()
            .enumerate()
            .filter(|(_, b)| b.z0 > cam.z && b.footprint.contains(&geo::Point::new(cam.x, cam.y)))
            .map(|(i, _)| i as u32)
            .collect();
        // Per-column and per-row trigonometry.
        let cols: Vec<(f64, f64)> = (0..w)
            .map(|x| {
                let az = crate::panorama::azimuth_deg(x as f64 + 0.5, w as f64, heading_deg)
                    .to_radians();
                az.sin_cos()
            })
            .collect();
        let rows: Vec<(f64, f64)> = (0..h)
            .map(|y| {
                crate::panorama::elevation_deg(y as f64 + 0.5, h as f64)
                    .to_radians()
                    .sin_cos()
            })
            .collect();
        let pixels: Vec<PixelOut> = (0..h)
            .into_par_iter()
            .flat_map_iter(|y| {
                let (se, ce) = rows[y as usize];
                let cols = &cols;
                let under = &under;
                (0..w).map(move |x| {
                    let (sa, ca) = cols[x as usize];
                    let dir = DVec3::new(ce * sa, ce * ca, se);
                    match self.cast(cam, dir, options.max_range_m, under, days::PANORAMA) {
                        Some(hit) => {
                            let (c, label) = self.shade(&hit, dir, shading);
                            PixelOut {
                                rgb: to_rgb8(c),
                                depth: hit.t as f32,
                                label,
                            }
                        }
                        None => PixelOut {
                            rgb: to_rgb8(sky_colour(dir, shading)),
                            depth: 0.0,
                            label: if dir.z < 0.0 {
                                TruthLabel::Ground
                            } else {
                                TruthLabel::Sky
                            },
                        },
                    }
                })
            })
            .collect();

        // Truth values: fixed for sky, ground and street; the others in
        // order of first appearance.
        let mut legend: Vec<(u16, TruthLabel)> = vec![
            (0, TruthLabel::Sky),
            (1, TruthLabel::Ground),
            (2, TruthLabel::Street),
        ];
        let mut value_of: HashMap<TruthLabel, u16> = legend.iter().map(|(v, l)| (*l, *v)).collect();
        let mut truth = Vec::with_capacity(pixels.len());
        let mut image = RgbImage::new(w, h);
        let mut depth_m = Vec::with_capacity(pixels.len());
        for (i, p) in pixels.iter().enumerate() {
            let next = legend.len() as u16;
            let v = *value_of.entry(p.label).or_insert_with(|| {
                legend.push((next, p.label));
                next
            });
            truth.push(v);
            depth_m.push(p.depth);
            image.put_pixel(i as u32 % w, i as u32 / w, image::Rgb(p.rgb));
        }

        // The Street View plane map: one ray per depth cell.
        let (dw, dh) = options.depth_size;
        let cells: Vec<Option<Surface>> = (0..dh)
            .into_par_iter()
            .flat_map_iter(|y| {
                let under = &under;
                (0..dw).map(move |x| {
                    let dir = crate::panorama::dir_enu(
                        x as f64 + 0.5,
                        y as f64 + 0.5,
                        dw,
                        dh,
                        heading_deg,
                    );
                    self.cast(cam, dir, options.max_range_m, under, 0)
                        .filter(|h| h.t <= options.depth.max_range_m)
                        .map(|h| h.surface)
                })
            })
            .collect();
        let (plane_map, dropped) = self.plane_map(&cells, dw, dh, cam, heading_deg, &options.depth);
        if let Some(q) = options.jpeg_quality {
            image = jpeg_round_trip(&image, q);
        }

        let pose = PanoramaPose {
            pos: frame.to_latlon(station.recorded_pos_enu),
            heading_deg: station.recorded_heading_deg,
            camera_height_m: options.camera_height_m,
        };
        SynthPanorama {
            panorama: Panorama {
                pose,
                image,
                depth: DepthMap::Planes(plane_map),
            },
            depth_image: DepthGrid {
                width: w,
                height: h,
                depth_m,
            },
            truth,
            legend,
            gsv_dropped_cells: dropped,
        }
    }

    fn plane_map(
        &self,
        cells: &[Option<Surface>],
        w: u32,
        h: u32,
        cam: DVec3,
        heading_deg: f64,
        fidelity: &DepthFidelity,
    ) -> (PlaneDepthMap, usize) {
        // Distinct planes (coplanar faces merged: normals within ~0.5
        // degrees, distances within 5 cm) and how many cells use each.
        let key = |n: [f64; 3], d: f64| {
            (
                (n[0] * 100.0).round() as i64,
                (n[1] * 100.0).round() as i64,
                (n[2] * 100.0).round() as i64,
                (d * 20.0).round() as i64,
            )
        };
        let mut planes: Vec<([f64; 3], f64, usize)> = Vec::new();
        let mut by_key: HashMap<(i64, i64, i64, i64), usize> = HashMap::new();
        let mut cell_plane: Vec<Option<usize>> = Vec::with_capacity(cells.len());
        for c in cells {
            cell_plane.push(c.map(|s| {
                let (n, d) = self.plane_of(s, cam, heading_deg);
                let k = key(n, d);
                let i = *by_key.entry(k).or_insert_with(|| {
                    planes.push((n, d, 0));
                    planes.len() - 1
                });
                planes[i].2 += 1;
                i
            }));
        }
        // Keep the most used planes (byte indices 1..=255).
        let keep = fidelity.max_planes.clamp(1, 255);
        let mut order: Vec<usize> = (0..planes.len()).collect();
        order.sort_by(|&a, &b| planes[b].2.cmp(&planes[a].2).then(a.cmp(&b)));
        let mut index_of = vec![0u8; planes.len()];
        let mut out = vec![Plane {
            normal: [0.0, 0.0, 1.0],
            d: 0.0,
        }];
        for (rank, &p) in order.iter().take(keep).enumerate() {
            index_of[p] = (rank + 1) as u8;
            let (mut n, mut d, _) = planes[p];
            if fidelity.plane_tilt_deg > 0.0 || fidelity.plane_distance_fraction > 0.0 {
                let r =
                    |i: u64| 2.0 * f64::from(unit_hash(rank as u64 * 4 + i, fidelity.seed)) - 1.0;
                let axis = DVec3::new(r(0), r(1), r(2)).normalize_or(DVec3::X);
                let turn =
                    glam::DQuat::from_axis_angle(axis, fidelity.plane_tilt_deg.to_radians() * r(3));
                let nv = (turn * DVec3::from_array(n)).normalize();
                n = [nv.x, nv.y, nv.z];
                d *= 1.0 + fidelity.plane_distance_fraction * r(5);
            }
            out.push(Plane {
                normal: [n[0] as f32, n[1] as f32, n[2] as f32],
                d: d as f32,
            });
        }
        let mut dropped = 0;
        let mut indices: Vec<u8> = cell_plane
            .iter()
            .map(|c| match c {
                Some(p) => {
                    let i = index_of[*p];
                    if i == 0 {
                        dropped += 1;
                    }
                    i
                }
                None => 0,
            })
            .collect();
        if keep < 255 {
            // A cell whose plane was not kept takes the nearest kept
            // plane in its row, within 16 cells.
            let lost: Vec<usize> = cell_plane
                .iter()
                .enumerate()
                .filter(|(i, c)| c.is_some() && indices[*i] == 0)
                .map(|(i, _)| i)
                .collect();
            let before = indices.clone();
            for i in lost {
                let (x, row) = (i % w as usize, i - i % w as usize);
                let near = (1..=16usize).find_map(|k| {
                    [x.checked_sub(k), Some(x + k).filter(|v| *v < w as usize)]
                        .into_iter()
                        .flatten()
                        .map(|xx| before[row + xx])
                        .find(|v| *v != 0)
                });
                if let Some(v) = near {
                    indices[i] = v;
                }
            }
        }
        (
            PlaneDepthMap {
                width: w,
                height: h,
                indices,
                planes: out,
            },
            dropped,
        )
    }
}

/// An image compressed as JPEG at `quality` and decoded back (the image
/// as is, should the codec fail).
fn jpeg_round_trip(image: &RgbImage, quality: u8) -> RgbImage {
    let mut bytes = Vec::new();
    let mut enc =
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut bytes, quality.clamp(1, 100));
    if enc.encode_image(image).is_err() {
        return image.clone();
    }
    image::load_from_memory_with_format(&bytes, image::ImageFormat::Jpeg)
        .map(|i| i.to_rgb8())
        .unwrap_or_else(|_| image.clone())
}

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

/// Prepares synthetic panoramas (segmented with the map's own buildings,
/// their poses refined together as the CLI refines a folder's).
pub fn prepare_synthetic(
    map: &Map,
    synth: &[SynthPanorama],
    cloud: &CloudOptions,
) -> Result<Vec<PreparedPano>, PrepareError> {
    let segmenter = Segmenter::new(map, &map.buildings, &SegmentOptions::default())?;
    let mut prepared = synth
        .iter()
        .map(|s| prepare_panorama(&s.panorama, map, &segmenter, cloud))
        .collect::<Result<Vec<_>, _>>()?;
    let panos: Vec<&Panorama> = synth.iter().map(|s| &s.panorama).collect();
    refine_panorama_poses(&mut prepared, &panos, map, &segmenter, cloud)?;
    Ok(prepared)
}
