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

pub mod geometry;
pub mod seen;
pub mod style;

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use glam::{DVec2, DVec3};

use crate::camera::{Camera, Projection};
use crate::guidance::{Guidance, GuidanceState};
use crate::map::Map;
use crate::render::text::{Fonts, TextItem};
use crate::render::{
    quad, FrameDraw, Mesh, MeshVertex, PointInstance, PointSet, SilhouetteMesh, SilhouetteVertex,
    Vertex2d,
};
use crate::route::Route;
use crate::segment::{Label, Segmentation};
use geometry::{arrow_shape, c8, extrude, ribbon};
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
    /// The points above the ground with their colours (the virtual view).
    pub all: PointSet,
    /// The ground's points with their colours (the virtual view; drawn
    /// without depth so that their splats do not stand over the arrow).
    pub ground: PointSet,
    /// Points that hide overlays: buildings but the destination, and
    /// other things above ground (not the ground the arrow lies on).
    pub occluders: PointSet,
    /// The destination building's own points, in the highlight's colour.
    pub destination: PointSet,
    /// The destination's walls this panorama saw too sparsely (out of
    /// range, or few points for their size), extruded: they complete the
    /// highlight where the cloud has holes. Only where no panorama aligned
    /// the destination: else its aligned extrusion completes it.
    pub destination_patch: Option<Mesh>,
    /// The destination's extrusion from its footprint as this panorama's
    /// segmentation moved it onto the walls (when it did): the highlight
    /// where the panorama has too few of its points.
    pub destination_aligned: Option<Mesh>,
}

/// Fewest points of the destination a panorama needs for them to be the
/// highlight (else the OSM extrusion is).
pub const MIN_DESTINATION_POINTS: usize = 150;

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
    /// The occluders with each building where the panoramas put it (see
    /// `destination_aligned_best`).
    buildings_occluders_aligned: Mesh,
    /// The buildings some panorama aligned, where it put them, and those
    /// some panorama confirmed where they are mapped, as silhouettes that
    /// clip their splats (`render::silhouettes`).
    silhouettes: SilhouetteMesh,
    destination_mesh: Option<Mesh>,
    /// The destination extruded from its footprint as aligned by the
    /// panorama whose wall points pin its shift best
    /// (`Alignment::shift_precision`), over all panoramas: where the pose's
    /// own panorama saw too little of it (far off, or from the side), the
    /// building is still where the best view of it put it.
    destination_aligned_best: Option<Mesh>,
    /// The destination's footprint as that alignment placed it: where the
    /// highlight's outline is drawn and where the frame is asked whether it
    /// sees the building.
    destination_placed: Option<geo::MultiPolygon<f64>>,
    /// The outline of each intersection's segmented points, per panorama:
    /// `(panorama, intersection) -> ring (ENU xy)`.
    pub contours: std::collections::HashMap<(usize, usize), Vec<DVec2>>,
}

impl std::fmt::Debug for OverlayScene {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OverlayScene")
            .field("panos", &self.panos.len())
            .field("destination", &self.destination)
            .finish()
    }
}

/// Half the side of the square a cloud point stands for: half its range
/// times the angle between samples, 4% over so that neighbours meet without
/// seams. Seen from its panorama the squares tile the surface, and at a
/// silhouette they reach past the last sample by about as much as the
/// surface does on average (a disc wide enough to leave no holes reached
/// 0.7 of the spacing past it: it ate the edge of whatever was behind).
fn splat_half_size(range_m: f64, samples_per_turn: f64) -> f32 {
    (SPLAT_OVERLAP * 0.5 * range_m * std::f64::consts::TAU / samples_per_turn.max(1.0)).max(0.02)
        as f32
}

/// How far neighbouring splats overlap (see [`splat_half_size`]).
const SPLAT_OVERLAP: f64 = 1.04;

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
        let mut contours = std::collections::HashMap::new();
        // Per building: its top as the panorama with the most of its
        // points saw it, and that number of points.
        let mut tops: std::collections::HashMap<usize, (usize, Option<f64>)> =
            std::collections::HashMap::new();
        // A building whose footprint overlaps another's (a part, a complex
        // with buildings mapped inside) may carry the other's points: its
        // top is only lowered, never raised, by what the points show.
        let groups = crate::map::buildings::overlap_groups(&map.buildings);
        let mut group_size = vec![0usize; groups.len()];
        for &g in &groups {
            group_size[g] += 1;
        }
        let alone = |b: usize| group_size[groups[b]] == 1;
        // Where the panoramas put each building: the alignment whose
        // points pin its shift down best in the weakest direction, over all
        // panoramas (a panorama that sees two walls beats one that sees a
        // single wall with more points: along that wall the shift is free;
        // and one whose points fit the moved outline closely beats one with
        // more points that fit it loosely).
        // A building's misregistration is the map's, not one view's, so the
        // best view of it places it for every pose.
        let mut best: std::collections::HashMap<usize, crate::segment::align::Alignment> =
            std::collections::HashMap::new();
        for a in panos.iter().flat_map(|p| p.1.alignments.iter()) {
            let e = best.entry(a.building).or_insert(*a);
            if (a.shift_precision(), a.points) > (e.shift_precision(), e.points) {
                *e = *a;
            }
        }
        // Each building's silhouette id (index + 1; 0: none): those some
        // panorama aligned, and those some panorama's walls confirm where
        // they are mapped, whose outline is as good as an aligned one.
        let mut silhouette_id = vec![0u32; map.buildings.len()];
        for b in best
            .keys()
            .copied()
            .chain(panos.iter().flat_map(|p| p.1.confirmed.iter().copied()))
        {
            if let Some(id) = silhouette_id.get_mut(b) {
                *id = b as u32 + 1;
            }
        }
        for (pi, (centre, seg, samples)) in panos.into_iter().enumerate() {
            let mut by_isect: std::collections::HashMap<usize, Vec<DVec2>> =
                std::collections::HashMap::new();
            for i in 0..seg.cloud.len() {
                if seg.label(i) == Label::Intersection && seg.cloud.instances[i] >= 0 {
                    let p = seg.cloud.positions[i];
                    by_isect
                        .entry(seg.cloud.instances[i] as usize)
                        .or_default()
                        .push(DVec2::new(p[0] as f64, p[1] as f64));
                }
            }
            for (k, pts) in by_isect {
                let ring = geometry::region_outline(&pts, 0.75);
                if ring.len() >= 3 {
                    contours.insert((pi, k), ring);
                }
            }
            let c = &seg.cloud;
            let mut all = Vec::with_capacity(c.len());
            let mut ground = Vec::new();
            let mut occ = Vec::new();
            let mut dest = Vec::new();
            let mut by_building: std::collections::HashMap<usize, Vec<[f32; 3]>> =
                std::collections::HashMap::new();
            for i in 0..c.len() {
                let p = c.positions[i];
                if !p.iter().all(|v| v.is_finite()) {
                    continue;
                }
                let rgb = c.colors.get(i).copied().unwrap_or([200, 200, 200]);
                let range = (DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64) - centre).length();
                let inst = PointInstance {
                    pos: p,
                    half_size_m: splat_half_size(range, samples),
                    colour: [rgb[0], rgb[1], rgb[2], 255],
                    building: 0,
                };
                let label = seg.label(i);
                if label.is_ground() {
                    ground.push(inst);
                } else {
                    all.push(inst);
                }
                if label == Label::Building && c.instances[i] >= 0 {
                    by_building
                        .entry(c.instances[i] as usize)
                        .or_default()
                        .push(p);
                }
                let is_dest = label == Label::Building
                    && destination.is_some_and(|d| c.instances[i] == d as i32);
                // A building's occluding or highlighted splats are clipped
                // at its silhouette where a panorama aligned it (see
                // `render::silhouettes`).
                let clipped = PointInstance {
                    building: match (label, usize::try_from(c.instances[i])) {
                        (Label::Building, Ok(b)) => silhouette_id.get(b).copied().unwrap_or(0),
                        _ => 0,
                    },
                    ..inst
                };
                if is_dest {
                    // Drawn in the highlight's colour, not its own.
                    dest.push(PointInstance {
                        colour: c8(style.highlight.colour),
                        ..clipped
                    });
                } else if matches!(label, Label::Building | Label::Other) {
                    occ.push(clipped);
                }
            }
            let set = |v: Vec<PointInstance>| PointSet {
                key: new_key(),
                points: Arc::new(v),
            };
            let seen = seen::RangeGrid::new(&c.positions, centre, samples);
            // The patch is the fallback where no panorama aligned the
            // destination (`build_frame` draws the aligned extrusion
            // whenever one did).
            let destination_patch = destination.filter(|d| !best.contains_key(d)).and_then(|d| {
                sparse_walls(
                    map,
                    d,
                    &PatchView {
                        centre,
                        samples,
                        points: &dest,
                        seen: &seen,
                        alignment: seg.alignment_of(d),
                    },
                    style.highlight.colour,
                )
                .map(|(v, i)| Mesh {
                    key: Some(new_key()),
                    vertices: Arc::new(v),
                    indices: Arc::new(i),
                })
            });
            // Each building's top as this panorama saw it, with how many
            // of its points it had.
            let mut destination_top_m = None;
            for (bi, pts) in &by_building {
                let top = seen_top_m(&map.buildings[*bi], pts, &seen, centre, alone(*bi));
                if Some(*bi) == destination {
                    destination_top_m = top;
                }
                let e = tops.entry(*bi).or_insert((0, None));
                if pts.len() > e.0 {
                    *e = (pts.len(), top);
                }
            }
            let destination_aligned = destination.and_then(|d| {
                let a = seg.alignment_of(d)?;
                let b = as_seen(&map.buildings[d], destination_top_m);
                Some(highlight_extrusion(
                    &b,
                    &a.apply_footprint(&b.footprint),
                    style.highlight.colour,
                ))
            });
            layers.push(PanoLayer {
                centre_enu: centre,
                segmentation: seg,
                all: set(all),
                ground: set(ground),
                occluders: set(occ),
                destination: set(dest),
                destination_patch,
                destination_aligned,
            });
        }
        // Extruded buildings: as mapped, and as aligned.
        let (mut vv, mut vi) = (Vec::new(), Vec::new());
        let (mut ov, mut oi, mut av, mut ai) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let (mut sv, mut si) = (Vec::new(), Vec::new());
        let grey = [0.78, 0.76, 0.72, 1.0];
        for (i, b) in map.buildings.iter().enumerate() {
            let aligned = best.get(&i).map(|a| a.apply_footprint(&b.footprint));
            let placed = aligned.as_ref().unwrap_or(&b.footprint);
            // Its top as the panorama with the most of its points saw it.
            let top = tops.get(&i).and_then(|t| t.1).unwrap_or(b.height_m);
            extrude(placed, b.min_height_m, top, grey, true, &mut vv, &mut vi);
            // Where the panoramas put it, once: an occluder (but the
            // destination) and, where it has one, its silhouette, which
            // clips its splats.
            let (mut pv, mut pi) = (Vec::new(), Vec::new());
            extrude(placed, b.min_height_m, top, grey, false, &mut pv, &mut pi);
            if silhouette_id[i] != 0 {
                let base = sv.len() as u32;
                si.extend(pi.iter().map(|k| k + base));
                sv.extend(pv.iter().map(|v| SilhouetteVertex {
                    pos: v.pos,
                    building: silhouette_id[i],
                }));
            }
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
                let base = av.len() as u32;
                ai.extend(pi.iter().map(|k| k + base));
                av.extend(pv);
            }
        }
        let keyed = |v: Vec<MeshVertex>, i: Vec<u32>| Mesh {
            key: Some(new_key()),
            vertices: Arc::new(v),
            indices: Arc::new(i),
        };
        let destination_mesh = destination.map(|d| {
            let b = &map.buildings[d];
            highlight_extrusion(b, &b.footprint, style.highlight.colour)
        });
        let destination_placed = destination
            .and_then(|d| Some(best.get(&d)?.apply_footprint(&map.buildings[d].footprint)));
        let destination_aligned_best =
            destination.zip(destination_placed.as_ref()).map(|(d, f)| {
                let b = as_seen(&map.buildings[d], tops.get(&d).and_then(|t| t.1));
                highlight_extrusion(&b, f, style.highlight.colour)
            });
        Self {
            style,
            panos: layers,
            destination,
            buildings_virtual: keyed(vv, vi),
            buildings_occluders: keyed(ov, oi),
            buildings_occluders_aligned: keyed(av, ai),
            silhouettes: SilhouetteMesh {
                key: Some(new_key()),
                vertices: Arc::new(sv),
                indices: Arc::new(si),
            },
            destination_mesh,
            destination_aligned_best,
            destination_placed,
            contours,
        }
    }

    /// Changes the style without rebuilding the scene: the destination's
    /// points and meshes, which carry the highlight colour, are recoloured.
    pub fn set_style(&mut self, style: Style) {
        let colour = c8(style.highlight.colour);
        if style.highlight.colour != self.style.highlight.colour {
            let recolour_mesh = |m: &mut Mesh| {
                let v: Vec<MeshVertex> = m
                    .vertices
                    .iter()
                    .map(|v| MeshVertex { colour, ..*v })
                    .collect();
                m.vertices = Arc::new(v);
                m.key = Some(new_key());
            };
            for l in &mut self.panos {
                let pts: Vec<PointInstance> = l
                    .destination
                    .points
                    .iter()
                    .map(|p| PointInstance { colour, ..*p })
                    .collect();
                l.destination = PointSet {
                    key: new_key(),
                    points: Arc::new(pts),
                };
                if let Some(m) = &mut l.destination_patch {
                    recolour_mesh(m);
                }
                if let Some(m) = &mut l.destination_aligned {
                    recolour_mesh(m);
                }
            }
            if let Some(m) = &mut self.destination_mesh {
                recolour_mesh(m);
            }
            if let Some(m) = &mut self.destination_aligned_best {
                recolour_mesh(m);
            }
        }
        self.style = style;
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

/// Building `b` extruded from `footprint` (its own, or as aligned) in the
/// highlight's colour.
fn highlight_extrusion(
    b: &crate::map::Building,
    footprint: &geo::MultiPolygon<f64>,
    colour: [f32; 4],
) -> Mesh {
    let (mut v, mut i) = (Vec::new(), Vec::new());
    extrude(
        footprint,
        b.min_height_m,
        b.height_m,
        colour,
        false,
        &mut v,
        &mut i,
    );
    Mesh {
        key: Some(new_key()),
        vertices: Arc::new(v),
        indices: Arc::new(i),
    }
}

/// The top of building `b` (ENU z, metres) as a panorama at `centre` saw
/// it through the building's `points`: their top where it stands above the
/// mapped height (the points are the wall; only if `may_rise`), or below it
/// where the panorama saw past the mapped wall above most of the topmost
/// points (sky, or something further); `None` where the points say nothing
/// else than the map (too few, or the top hidden behind something nearer).
///
/// The cloud has one point per cell of `seen`, so the wall's top lies up
/// to a cell above the points'; a top lower than mapped counts from two
/// cells at the top point's range (plus [`TOP_SLACK_M`]) below the map
/// on, where a probe two cells above the points' top (clear of their cell
/// and its neighbours, which [`seen::RangeGrid::sight`] looks at) still
/// lies under the mapped top. A fixed half metre kept a podium 0.44 m
/// lower than mapped at its mapped height, and the band it hid of what
/// stands far behind went missing from the highlight; at 512 cells a turn
/// such a top now counts from within 15.9 m of the panorama.
fn seen_top_m(
    b: &crate::map::Building,
    points: &[[f32; 3]],
    seen: &seen::RangeGrid,
    centre: DVec3,
    may_rise: bool,
) -> Option<f64> {
    if points.len() < MIN_DESTINATION_POINTS {
        return None;
    }
    let mut by_z: Vec<&[f32; 3]> = points.iter().collect();
    by_z.sort_by(|a, b| a[2].total_cmp(&b[2]));
    // The top but for one point in 200 (stray labels).
    let top_point = by_z[by_z.len() - 1 - by_z.len() / 200];
    let top = top_point[2] as f64;
    if top > b.height_m + TOP_MARGIN_M {
        return may_rise.then_some(top);
    }
    let to_top = DVec3::new(top_point[0] as f64, top_point[1] as f64, top) - centre;
    let cos_el = (to_top.truncate().length() / to_top.length().max(1e-6)).max(0.1);
    let cell_m = to_top.length() * seen.step_rad() / cos_el;
    if top >= b.height_m - (2.0 * cell_m + TOP_SLACK_M) || top <= b.min_height_m {
        return None;
    }
    // Two cells above each of the topmost points, within the cloud's range.
    let probe_z = top + 2.0 * cell_m;
    let mut looked = 0;
    let mut through = 0;
    for p in points.iter().filter(|p| p[2] as f64 > top - 1.0) {
        let q = DVec3::new(p[0] as f64, p[1] as f64, probe_z);
        if (q - centre).length() > 0.9 * PATCH_MAX_RANGE_M {
            continue;
        }
        looked += 1;
        through += matches!(
            seen.sight(q, PATCH_SIGHT_MARGIN_M),
            seen::Sight::Through | seen::Sight::Nothing
        ) as usize;
    }
    (looked >= 5 && 2 * through > looked).then_some(top)
}

/// How far the points' top must stand above the mapped height to replace
/// it, metres (nothing checks a rise: the margin keeps a stray label from
/// raising a building).
const TOP_MARGIN_M: f64 = 0.5;

/// How much lower than the map, metres, beyond the two cells, a top
/// must be to count as lower: a depth map's range error at a wall's top.
const TOP_SLACK_M: f64 = 0.05;

/// Building `b` with its top as seen, if a panorama saw one.
fn as_seen(b: &crate::map::Building, top_m: Option<f64>) -> crate::map::Building {
    let mut b = b.clone();
    if let Some(t) = top_m {
        b.height_m = t;
    }
    b
}

/// Longest piece of wall [`sparse_walls`] judges on its own, metres.
const PATCH_PIECE_M: f64 = 2.0;

/// Beyond this range, metres, a panorama's cloud (at the default 100 m
/// `max_range`) has no points: walls further away are always patched.
const PATCH_MAX_RANGE_M: f64 = 100.0;

/// How far behind a patch cell the panorama's nearest surface must be for
/// the cell to count as seen through, metres (the segmentation's building
/// tolerance plus a little: a wall the map has slightly off is still
/// there).
const PATCH_SIGHT_MARGIN_M: f64 = 2.0;

/// The walls of a building that a panorama at `centre` saw too sparsely,
/// in pieces of at most [`PATCH_PIECE_M`]:
/// facing it, and either beyond [`PATCH_MAX_RANGE_M`], seen at more than 45 degrees
/// from square on, or with fewer than a quarter of the points their
/// angular size would give at `samples` per turn; less the parts where
/// `seen` says the panorama saw past the wall. Extruded, they fill the
/// highlight where the cloud has holes.
/// What [`sparse_walls`] knows of one panorama.
struct PatchView<'a> {
    centre: DVec3,
    samples: f64,
    /// The destination's points in its cloud.
    points: &'a [PointInstance],
    seen: &'a seen::RangeGrid,
    /// How the segmentation moved the destination's footprint onto the
    /// cloud, if it did: the patch stands where the walls are.
    alignment: Option<&'a crate::segment::align::Alignment>,
}

fn sparse_walls(
    map: &Map,
    building: usize,
    view: &PatchView<'_>,
    colour: [f32; 4],
) -> Option<(Vec<MeshVertex>, Vec<u32>)> {
    let max_range_m = PATCH_MAX_RANGE_M;
    let (centre, samples, points, seen) = (view.centre, view.samples, view.points, view.seen);
    let b = &map.buildings[building];
    let footprint = match view.alignment {
        Some(a) => a.apply_footprint(&b.footprint),
        None => b.footprint.clone(),
    };
    let step = std::f64::consts::TAU / samples.max(1.0);
    let c2 = DVec2::new(centre.x, centre.y);
    // A party wall (another building just outside it) is nobody's facade.
    let shared = |p: DVec2| {
        use geo::Contains;
        map.index.buildings_near(p, 1.0).into_iter().any(|o| {
            o != building
                && map.buildings[o]
                    .footprint
                    .contains(&geo::Point::new(p.x, p.y))
        })
    };
    let (mut v, mut i) = (Vec::new(), Vec::new());
    for poly in &footprint.0 {
        for l in std::iter::once(poly.exterior())
            .chain(poly.interiors())
            .flat_map(|r| r.lines())
        {
            let (a, e) = (
                DVec2::new(l.start.x, l.start.y),
                DVec2::new(l.end.x, l.end.y),
            );
            let d = e - a;
            let len = d.length();
            if len < 0.5 {
                continue;
            }
            let n = DVec2::new(d.y, -d.x) / len;
            let u = d / len;
            // The wall in pieces of at most PATCH_PIECE_M: a hole where
            // something stood between the panorama and part of a wall is
            // patched without patching the whole wall.
            let pieces = (len / PATCH_PIECE_M).ceil().max(1.0) as usize;
            let mut have = vec![0usize; pieces];
            for p in points {
                let q = DVec2::new(p.pos[0] as f64, p.pos[1] as f64) - a;
                let along = q.dot(u);
                if q.dot(n).abs() < 2.0 && (0.0..=len).contains(&along) {
                    have[((along / len * pieces as f64) as usize).min(pieces - 1)] += 1;
                }
            }
            for (k, &have) in have.iter().enumerate() {
                let pa = a + d * (k as f64 / pieces as f64);
                let pe = a + d * ((k + 1) as f64 / pieces as f64);
                let mid = 0.5 * (pa + pe);
                let to_cam = c2 - mid;
                let r = to_cam.length().max(1.0);
                if n.dot(to_cam) <= 0.0 || shared(mid + n * 0.7) {
                    continue; // facing away, or against a neighbour
                }
                let cos = n.dot(to_cam) / r;
                let cols = (len / pieces as f64) * cos / r / step;
                let up =
                    ((b.height_m - centre.z) / r).atan() - ((b.min_height_m - centre.z) / r).atan();
                let rows = up / step;
                let expected = (cols * rows).max(0.0);
                // Seen this obliquely, the points stand further apart along
                // the wall than their squares reach (`splat_half_size`
                // overlaps them 1.04 times as the panorama saw them): from a
                // pose that faces the wall better, the cloud is striped.
                if !(r > max_range_m || (have as f64) < 0.25 * expected || cos < 0.7) {
                    continue;
                }
                // In cells of at most PATCH_PIECE_M * 1.5 high, each kept
                // unless the panorama saw past it (free space, or nothing
                // that way within its range): a wall the map has and the
                // world has not is not patched in.
                let span = b.height_m - b.min_height_m;
                let levels = (span / (1.5 * PATCH_PIECE_M)).ceil().max(1.0) as usize;
                let col = c8(colour);
                for lv in 0..levels {
                    let z0 = b.min_height_m + span * lv as f64 / levels as f64;
                    let z1 = b.min_height_m + span * (lv + 1) as f64 / levels as f64;
                    let probe = DVec3::new(mid.x, mid.y, 0.5 * (z0 + z1));
                    let free = match seen.sight(probe, PATCH_SIGHT_MARGIN_M) {
                        seen::Sight::Through => true,
                        seen::Sight::Nothing => r <= max_range_m,
                        seen::Sight::Surface | seen::Sight::Hidden => false,
                    };
                    if free {
                        continue;
                    }
                    geometry::push_wall_quad(pa, pe, z0, z1, col, &mut v, &mut i);
                }
            }
        }
    }
    (!i.is_empty()).then_some((v, i))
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
    /// The bounding box of its vertices in front of the eye, when any
    /// land in the frame (occlusion not accounted).
    pub bbox_px: Option<[f64; 4]>,
}

/// The alarm as drawn.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct AlarmRecord {
    /// Which way the wearer must turn their head.
    pub side: AlarmSide,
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
    /// ("Next turn" without one), "Route" off route, "Turn around" behind.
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
    /// The pixels it covers after occlusion, when counted (the renderer's
    /// highlight alone: see `Session`'s `count_highlight_pixels`).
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

/// The turn-around cue: a hook (a bar up, a half turn over, a bar down
/// ending in a head) centred on `(cx, cy)`, `size` high; its head on the
/// right when `right`; every stroke `grow` pixels fatter on each side (its
/// rim).
fn turn_around_shape(
    cx: f32,
    cy: f32,
    size: f32,
    right: bool,
    grow: f32,
    colour: [u8; 4],
) -> Vec<Vertex2d> {
    let s = if right { 1.0 } else { -1.0 };
    let (r, t) = (0.24 * size, 0.09 * size + grow);
    let top = cy - 0.14 * size;
    let leg = 0.36 * size;
    let mut out = Vec::new();
    let mut quad = |a: [f32; 2], b: [f32; 2], c: [f32; 2], d: [f32; 2]| {
        let v = |p: [f32; 2]| Vertex2d {
            pos_px: p,
            uv: [0.0, 0.0],
            colour,
        };
        out.extend_from_slice(&[v(a), v(b), v(c), v(a), v(c), v(d)]);
    };
    // The leg it starts from, the half turn, the leg it ends on.
    let x_from = cx - s * r;
    let x_to = cx + s * r;
    quad(
        [x_from - t, top],
        [x_from + t, top],
        [x_from + t, top + leg + grow],
        [x_from - t, top + leg + grow],
    );
    let n = 16;
    for i in 0..n {
        let a0 = std::f32::consts::PI * i as f32 / n as f32;
        let a1 = std::f32::consts::PI * (i + 1) as f32 / n as f32;
        let p = |a: f32, rr: f32| [cx - s * rr * a.cos(), top - rr * a.sin()];
        quad(p(a0, r - t), p(a0, r + t), p(a1, r + t), p(a1, r - t));
    }
    let head_y = top + 0.42 * leg;
    quad(
        [x_to - t, top],
        [x_to + t, top],
        [x_to + t, head_y],
        [x_to - t, head_y],
    );
    let hw = 0.2 * size + 1.5 * grow;
    let v = |p: [f32; 2]| Vertex2d {
        pos_px: p,
        uv: [0.0, 0.0],
        colour,
    };
    out.extend_from_slice(&[
        v([x_to - hw, head_y - 0.2 * grow]),
        v([x_to + hw, head_y - 0.2 * grow]),
        v([x_to, top + leg + 1.5 * grow]),
    ]);
    out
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
    let mut anchors = Anchors::default();
    let ground_pos = DVec2::new(cam.centre_enu.x, cam.centre_enu.y);
    let pano_index = scene.pano_near(ground_pos, req.pano_radius_m);
    // Zero radius: no panorama's data at all, the map as mapped.
    let use_panoramas = req.pano_radius_m > 0.0;
    let pano = pano_index.map(|i| &scene.panos[i]);
    let ground_z = |p: DVec2| pano.map_or(0.0, |l| l.segmentation.ground.z_at(p.x, p.y));

    // Confidence, with slack between showing and hiding.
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
    let weak = weak_pos || weak_head;
    state.weak = weak;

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
            if let Some(l) = pano {
                draw.flat_points.push(l.ground.clone());
                draw.colour_points.push(l.all.clone());
            }
            draw.colour_meshes.push(scene.buildings_virtual.clone());
            let z = ground_z(ground_pos) as f32 - 0.02;
            let col = c8([0.55, 0.54, 0.5, 1.0]);
            let (x, y) = (cam.centre_enu.x as f32, cam.centre_enu.y as f32);
            let v = |dx: f32, dy: f32| MeshVertex {
                pos: [x + dx, y + dy, z],
                colour: col,
            };
            draw.colour_under.push(Mesh::new(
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
    // Occluders: the cloud near the pose, with the extruded buildings
    // (where the panoramas put them) behind it where it is sparse; the
    // buildings alone without one; as mapped where no panorama is used.
    let occluders = if use_panoramas {
        &scene.buildings_occluders_aligned
    } else {
        &scene.buildings_occluders
    };
    match pano {
        Some(l) => {
            draw.silhouettes.push(scene.silhouettes.clone());
            draw.occluder_points.push(l.occluders.clone());
            draw.occluder_meshes_behind.push(occluders.clone());
        }
        None => draw.occluder_meshes.push(occluders.clone()),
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
    let mut records = LayerRecords::default();

    // The alarm, decided first (it and the turn arrow are never drawn
    // together): shown while the point to look at is out of view, with
    // hysteresis at the view's edge. That point is the next turn's gap
    // (within `alarm.within_m` along the route) or, off route, the nearest
    // point of the route. Its side is the sign of that point's bearing
    // from the pose; from 150 degrees round (until back under 140) it is
    // the turn-around cue.
    let look_at = match g.state {
        GuidanceState::OffRoute => g.back_to_route.map(|b| {
            let p = ground_pos + crate::frame::dir_from_bearing(b.bearing_deg) * b.distance_m;
            (p, b.relative_deg)
        }),
        GuidanceState::Arrived => None,
        _ => g
            .next_turn
            .as_ref()
            .filter(|t| t.distance_m <= style.alarm.within_m)
            .map(|t| (DVec2::new(t.gap_enu[0], t.gap_enu[1]), t.gap_relative_deg)),
    };
    let mut alarm_now = false;
    let mut alarm_side = None;
    if let Some((target, relative_deg)) = look_at {
        let p = DVec3::new(target.x, target.y, ground_z(target) + 1.0);
        let (az, el) = camera_angles_deg(cam, p);
        let half = |c: f64, f: f64| c.max(0.0).atan2(f).to_degrees();
        let out_h = (az - half(k.width as f64 - k.cx, k.fx)).max(-half(k.cx, k.fx) - az);
        let out_v = (el - half(k.cy, k.fy)).max(-half(k.height as f64 - k.cy, k.fy) - el);
        let band = 0.5 * style.alarm.hysteresis_deg;
        let out = out_h.max(out_v);
        alarm_now = if state.alarm_shown {
            out > -band
        } else {
            out > band
        };
        let behind = alarm_now
            && if state.alarm_behind {
                relative_deg.abs() >= BEHIND_EXIT_DEG
            } else {
                relative_deg.abs() >= BEHIND_ENTER_DEG
            };
        if behind && !state.alarm_behind {
            state.behind_right = relative_deg > 0.0;
        }
        state.alarm_behind = behind;
        alarm_side = alarm_now.then_some({
            if behind {
                AlarmSide::Behind
            } else if out_h > 0.0 || out_v <= 0.0 {
                if relative_deg > 0.0 {
                    AlarmSide::Right
                } else {
                    AlarmSide::Left
                }
            } else if el > 0.0 {
                AlarmSide::Up
            } else {
                AlarmSide::Down
            }
        });
    } else {
        state.alarm_behind = false;
    }
    state.alarm_shown = alarm_now;
    let alarm_drawn = alarm_now && req.layers.alarm && !weak_head;

    // The turn arrow, lying on the ground from inside the intersection into
    // the outgoing arm, its head at the turn's gap.
    if req.layers.arrow && !weak && !alarm_drawn {
        if let Some((t, turn)) = turn {
            let out = &map.intersections[turn.intersection].arms[turn.out_arm];
            // Along the route: from 6 m before the turn, round its corner,
            // to the gap, the head lying along the route there.
            let d = turn.distance_m;
            let gap = DVec2::new(t.gap_enu[0], t.gap_enu[1]);
            let start2 = route.point_at(d - 6.0);
            let into = (route.point_at(d) - start2).normalize_or_zero();
            let out_dir = (gap - route.point_at(t.gap_along_m - 2.0)).normalize_or_zero();
            let lift = style.arrow.lift_m;
            let at = |p: DVec2| DVec3::new(p.x, p.y, ground_z(p) + lift);
            let width = (style.arrow.width_fraction * out.width_m)
                .clamp(style.arrow.min_width_m, style.arrow.max_width_m);
            // The head (as long as `arrow_shape` makes it) lies straight
            // along the route, so that it points where the route goes
            // however near the gap is.
            let straight = (geometry::ARROW_HEAD_LENGTH * width).min(0.5 * (gap - start2).length());
            let head_base = gap - out_dir * straight;
            let c1 = start2 + into * 3.6;
            let c2 = head_base - out_dir * 0.6 * (t.gap_along_m - d).max(1.0);
            let mut path = geometry::cubic(at(start2), at(c1), at(c2), at(head_base), 24);
            path.extend((1..=4).map(|k| at(head_base + out_dir * straight * k as f64 / 4.0)));
            if let Some((shaft, head)) = arrow_shape(&path, width) {
                let (mut v, mut i) = (Vec::new(), Vec::new());
                // Outline first (wider, below), the fill on top of it.
                let rim = 0.12 * width;
                let outline_c = c8(style.arrow.outline);
                ribbon(&shaft, width + 2.0 * rim, outline_c, false, &mut v, &mut i);
                let grow = |p: DVec3, from: DVec3, by: f64| {
                    p + (p - from).truncate().normalize_or_zero().extend(0.0) * by
                };
                let hc = (head[0] + head[1] + head[2]) / 3.0;
                let big = [
                    grow(head[0], hc, 2.0 * rim),
                    grow(head[1], hc, 2.0 * rim),
                    grow(head[2], hc, 2.0 * rim),
                ];
                let fill_c = c8(style.arrow.colour);
                let up = DVec3::new(0.0, 0.0, 0.005);
                for (tri, colour, dz) in [(big, outline_c, DVec3::ZERO), (head, fill_c, up)] {
                    let base = v.len() as u32;
                    for p in tri {
                        let p = p + dz;
                        v.push(MeshVertex {
                            pos: [p.x as f32, p.y as f32, p.z as f32],
                            colour,
                        });
                    }
                    i.extend_from_slice(&[base, base + 1, base + 2]);
                }
                let lifted: Vec<DVec3> = shaft.iter().map(|p| *p + up).collect();
                ribbon(&lifted, width, fill_c, false, &mut v, &mut i);
                let base = 0.5 * (head[0] + head[2]);
                let tip_px = project_in(cam, head[1]).map(|(u, v)| [u, v]);
                if path.iter().any(|p| project_in(cam, *p).is_some()) {
                    drawn.push("arrow");
                    let direction_px = match (cam.project(base), cam.project(head[1])) {
                        (
                            Projection::InFront { u: u0, v: v0, .. },
                            Projection::InFront { u: u1, v: v1, .. },
                        ) => DVec2::new(u1 - u0, v1 - v0)
                            .try_normalize()
                            .map(|d| [d.x, d.y]),
                        _ => None,
                    };
                    records.arrow = Some(ArrowRecord {
                        tip_enu: head[1].to_array(),
                        tip_px,
                        direction_px,
                        bbox_px: screen_bbox(
                            cam,
                            v.iter().map(|m| DVec3::from(m.pos.map(f64::from))),
                        ),
                    });
                }
                anchors.arrow_tip_px = tip_px;
                anchors.arrow_tip_enu = Some([head[1].x, head[1].y]);
                anchors.arrow_bearing_deg =
                    Some(crate::frame::bearing_deg((head[1] - base).truncate()));
                draw.overlay_meshes.push(Mesh::new(v, i));
            }
        }
    }

    // The intersection's contour: the outline of its segmented points where
    // a panorama is near (thesis Fig. 23), its OSM polygon otherwise; on
    // the ground, hidden by what stands in front of it.
    if req.layers.contour && !weak {
        if let Some((_, turn)) = turn {
            let ring: Vec<DVec2> = pano_index
                .and_then(|pi| scene.contours.get(&(pi, turn.intersection)).cloned())
                .unwrap_or_else(|| {
                    let ext = &map.intersections[turn.intersection].polygon.exterior().0;
                    let n = if ext.len() > 1 && ext.first() == ext.last() {
                        ext.len() - 1
                    } else {
                        ext.len()
                    };
                    ext[..n].iter().map(|c| DVec2::new(c.x, c.y)).collect()
                });
            let ring3: Vec<DVec3> = ring
                .iter()
                .map(|p| DVec3::new(p.x, p.y, ground_z(*p) + 0.03))
                .collect();
            let (mut v, mut i) = (Vec::new(), Vec::new());
            ribbon(
                &ring3,
                style.contour.width_m,
                c8(style.contour.colour),
                true,
                &mut v,
                &mut i,
            );
            // Drawn if any part of it, sampled every metre, is in view.
            let seen = (0..ring3.len()).any(|i| {
                let (a, b) = (ring3[i], ring3[(i + 1) % ring3.len()]);
                let n = ((b - a).length().ceil() as usize).clamp(1, 200);
                (0..=n).any(|k| project_in(cam, a.lerp(b, k as f64 / n as f64)).is_some())
            });
            if seen {
                drawn.push("contour");
            }
            draw.overlay_meshes.push(Mesh::new(v, i));
        }
    }

    // The alarm, drawn: a chevron at the frame's edge on the side to turn
    // the head to (up or down at the top or bottom edge's middle), or the
    // turn-around cue at the bottom centre, above the HUD.
    if let (true, Some(side), Some((_, relative_deg))) = (alarm_drawn, alarm_side, look_at) {
        let size = (style.alarm.size_fraction * h).min(0.4 * w).min(0.4 * h);
        let hud_h = 1.3 * style.hud.size_fraction * h;
        let col = c8(style.alarm.colour);
        let rim = c8([1.0, 1.0, 1.0, style.alarm.colour[3]]);
        let margin = 0.5 * size + 0.02 * w;
        let (cx, cy) = match side {
            AlarmSide::Left => (margin, 0.45 * h),
            AlarmSide::Right => (w - margin, 0.45 * h),
            AlarmSide::Up => (0.5 * w, margin),
            AlarmSide::Down | AlarmSide::Behind => {
                (0.5 * w, (h - hud_h - margin).max(margin.min(0.5 * h)))
            }
        };
        let first = draw.shapes.len();
        let direction_px: [f32; 2] = match side {
            AlarmSide::Left => [-1.0, 0.0],
            AlarmSide::Right => [1.0, 0.0],
            AlarmSide::Up => [0.0, -1.0],
            AlarmSide::Down => [0.0, 1.0],
            AlarmSide::Behind => [if state.behind_right { 1.0 } else { -1.0 }, 0.0],
        };
        if side == AlarmSide::Behind {
            for (grow, colour) in [(0.06 * size, rim), (0.0, col)] {
                draw.shapes.extend(turn_around_shape(
                    cx,
                    cy,
                    size,
                    state.behind_right,
                    grow,
                    colour,
                ));
            }
        } else {
            // A chevron arrow, head and shaft, with a white rim, pointing
            // along `direction_px`.
            let [dx, dy] = direction_px;
            let pt = |x: f32, y: f32, colour| Vertex2d {
                pos_px: [cx + (dx * x - dy * y) * size, cy + (dy * x + dx * y) * size],
                uv: [0.0, 0.0],
                colour,
            };
            for (sc, colour) in [(1.12, rim), (1.0, col)] {
                let q = |x: f32, y: f32| pt(x * sc, y * sc, colour);
                draw.shapes.extend_from_slice(&[
                    q(0.5, 0.0),
                    q(0.0, -0.5),
                    q(0.0, 0.5),
                    q(0.02, -0.2),
                    q(-0.5, -0.2),
                    q(-0.5, 0.2),
                    q(0.02, -0.2),
                    q(-0.5, 0.2),
                    q(0.02, 0.2),
                ]);
            }
        }
        let bbox_px = shapes_bbox(&draw.shapes[first..]);
        // What it points to, under it, inside the frame: the street's name
        // says why it may point against the turn's own direction (the
        // head turned past the gap).
        let text = match (side, g.state) {
            (AlarmSide::Behind, _) => "Turn around".to_string(),
            (_, GuidanceState::OffRoute) => "Route".to_string(),
            _ => g
                .next_turn
                .as_ref()
                .and_then(|t| t.out_street.clone())
                .unwrap_or_else(|| "Next turn".to_string()),
        };
        let size_px = 0.7 * style.hud.size_fraction * h;
        let tw = fonts.measure(&text, size_px, style.hud.weight);
        // Below it; above it at the bottom (clear of the HUD).
        let y = if matches!(side, AlarmSide::Behind | AlarmSide::Down) {
            bbox_px[1] - 0.35 * size_px
        } else {
            bbox_px[3] + 1.1 * size_px
        };
        let origin_px = [
            (cx - 0.5 * tw).clamp(4.0, (w - tw - 4.0).max(4.0)),
            y.clamp(size_px, h - 4.0),
        ];
        let label = push_text(&mut draw, fonts, text, origin_px, size_px, style);
        anchors.alarm_px = Some([cx, cy]);
        anchors.alarm_side = Some(side);
        records.alarm = Some(AlarmRecord {
            side,
            centre_px: [cx, cy],
            direction_px,
            bbox_px,
            gap_relative_deg: relative_deg,
            label,
        });
        drawn.push("alarm");
    }

    // The destination highlight: its visible surfaces filled once, with a
    // crisp outline, and its name in the legend.
    if req.layers.highlight && !weak {
        if let (Some(d), Some(mesh)) = (scene.destination, &scene.destination_mesh) {
            let b = &map.buildings[d];
            use geo::{Distance, Euclidean};
            let dist =
                Euclidean.distance(&geo::Point::new(ground_pos.x, ground_pos.y), &b.footprint);
            let zs = [
                b.min_height_m,
                0.5 * (b.min_height_m + b.height_m),
                b.height_m,
            ];
            // A corner in view, or (standing close to a long wall, with
            // every corner out of view) the footprint inside the view's
            // horizontal wedge.
            // Where the panoramas put it (where the highlight stands), else
            // as mapped.
            let footprint = scene
                .destination_placed
                .as_ref()
                .filter(|_| use_panoramas)
                .unwrap_or(&b.footprint);
            let in_view = dist <= style.highlight.max_distance_m
                && (footprint
                    .0
                    .iter()
                    .flat_map(|p| p.exterior().0.iter())
                    .any(|c| {
                        zs.iter()
                            .any(|&z| project_in(cam, DVec3::new(c.x, c.y, z)).is_some())
                    })
                    || view_wedge(cam, style.highlight.max_distance_m)
                        .is_some_and(|w| geo::Intersects::intersects(&w, footprint)));
            if in_view {
                // The panorama's own points of the destination are its true
                // surfaces: where it has enough of them, they are the
                // highlight; else the OSM extrusion, hidden by what stands
                // in front of it.
                // Where the building is as the panoramas aligned it: the
                // panorama that pins it best, else this pose's; none where
                // the request uses no panorama.
                let aligned = scene
                    .destination_aligned_best
                    .as_ref()
                    .filter(|_| use_panoramas)
                    .or(pano.and_then(|l| l.destination_aligned.as_ref()));
                match pano.filter(|l| l.destination.points.len() >= MIN_DESTINATION_POINTS) {
                    Some(l) => {
                        // Its points, and the walls they miss: the aligned
                        // extrusion where there is one, else the patch of
                        // the walls this panorama saw too sparsely.
                        draw.highlight_points.push(l.destination.clone());
                        anchors.highlight_source = Some(HighlightSource::Cloud);
                        if let Some(m) = aligned {
                            draw.highlight_meshes.push(m.clone());
                            anchors.highlight_source =
                                Some(HighlightSource::CloudAndAlignedExtrusion);
                        } else if let Some(patch) = &l.destination_patch {
                            draw.highlight_meshes.push(patch.clone());
                            anchors.highlight_source = Some(HighlightSource::CloudAndPatch);
                        }
                    }
                    None => {
                        draw.highlight_meshes.push(aligned.unwrap_or(mesh).clone());
                        anchors.highlight_source = Some(match aligned {
                            Some(_) => HighlightSource::AlignedExtrusion,
                            None => HighlightSource::Extrusion,
                        });
                    }
                }
                // Outline: the footprint's (where the highlight stands) top
                // and bottom edges and its corners.
                let mut segs = Vec::new();
                for poly in &footprint.0 {
                    for ring in std::iter::once(poly.exterior()).chain(poly.interiors()) {
                        let lines: Vec<(DVec2, DVec2)> = ring
                            .lines()
                            .map(|l| {
                                (
                                    DVec2::new(l.start.x, l.start.y),
                                    DVec2::new(l.end.x, l.end.y),
                                )
                            })
                            .filter(|(a, c)| (*c - *a).length() > 0.05)
                            .collect();
                        for (k, &(a, c)) in lines.iter().enumerate() {
                            for z in [b.min_height_m.max(ground_z(a)), b.height_m] {
                                segs.push((a.extend(z), c.extend(z)));
                            }
                            // A corner only where the outline turns.
                            let (pa, _) = lines[(k + lines.len() - 1) % lines.len()];
                            let turn = (a - pa)
                                .normalize_or_zero()
                                .dot((c - a).normalize_or_zero());
                            if turn < 20f64.to_radians().cos() {
                                segs.push((
                                    a.extend(b.min_height_m.max(ground_z(a))),
                                    a.extend(b.height_m),
                                ));
                            }
                        }
                    }
                }
                let (mut v, mut i) = (Vec::new(), Vec::new());
                geometry::screen_lines(
                    cam,
                    &segs,
                    2.5,
                    0.15,
                    c8(style.highlight.outline),
                    &mut v,
                    &mut i,
                );
                draw.overlay_meshes.push(Mesh::new(v, i));
                drawn.push("highlight");
                if let Some(source) = anchors.highlight_source {
                    records.highlight = Some(HighlightRecord {
                        source,
                        bbox_px: screen_bbox(
                            cam,
                            segs.iter().flat_map(|(a, c)| [*a, *c]).flat_map(|p| {
                                [
                                    p,
                                    DVec3::new(p.x, p.y, b.min_height_m),
                                    DVec3::new(p.x, p.y, b.height_m),
                                ]
                            }),
                        ),
                        pixels: None,
                    });
                }
                use geo::Centroid;
                if let Some(cen) = footprint.centroid() {
                    if let Projection::InFront { u, v, .. } =
                        cam.project(DVec3::new(cen.x(), cen.y(), zs[1]))
                    {
                        anchors.highlight_centre_px = Some([u, v]);
                    }
                }
                // The legend: a swatch in its colour, the name, the distance.
                let size_px = 0.8 * style.hud.size_fraction * h;
                let x0 = 0.03 * w;
                let y0 = 0.04 * h;
                let sw = style.highlight.colour;
                draw.shapes.extend_from_slice(&quad(
                    [x0, y0],
                    [x0 + size_px, y0 + size_px],
                    [0.0, 0.0],
                    [0.0, 0.0],
                    c8([sw[0], sw[1], sw[2], 1.0]),
                ));
                let name = shown_name(b, style).unwrap_or("Destination");
                let text = format!("{name}  {}", spoken_distance(dist));
                let origin_px = [x0 + 1.4 * size_px, y0 + 0.85 * size_px];
                records.label = Some(push_text(&mut draw, fonts, text, origin_px, size_px, style));
            }
        }
    }

    // The instruction line, and the weak-position marker.
    let mut instruction_text = None;
    if req.layers.hud {
        let size_px = style.hud.size_fraction * h;
        let text = instruction(g, route);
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
        records.hud = Some(push_text(
            &mut draw,
            fonts,
            text.clone(),
            [x, y],
            size_px,
            style,
        ));
        if weak {
            // A hollow ring (the fix is somewhere in there) and the spread.
            let (cx, cy, r) = (w - 0.06 * w, 0.09 * h, 0.04 * h);
            let col = c8(c.marker);
            for k in 0..32 {
                let a0 = k as f32 / 32.0 * std::f32::consts::TAU;
                let a1 = (k + 1) as f32 / 32.0 * std::f32::consts::TAU;
                let p = |a: f32, rr: f32| Vertex2d {
                    pos_px: [cx + rr * a.cos(), cy + rr * a.sin()],
                    uv: [0.0, 0.0],
                    colour: col,
                };
                let (ri, ro) = (0.7 * r, r);
                draw.shapes.extend_from_slice(&[
                    p(a0, ri),
                    p(a0, ro),
                    p(a1, ro),
                    p(a0, ri),
                    p(a1, ro),
                    p(a1, ri),
                ]);
            }
            let what = if weak_pos {
                format!("Weak position ±{:.0} m", acc)
            } else {
                format!("Weak heading ±{:.0}°", hacc)
            };
            let sz = 0.7 * size_px;
            let tw = fonts.measure(&what, sz, style.hud.weight);
            draw.texts.push(TextItem {
                text: what,
                origin_px: [w - 0.06 * w - r - 0.3 * sz - tw, cy + 0.35 * sz],
                size_px: sz,
                colour: c.marker,
                weight: style.hud.weight,
            });
        }
        instruction_text = Some(text);
        drawn.push("hud");
    }
    let layers_drawn: Vec<&'static str> = Layers::NAMES
        .iter()
        .copied()
        .filter(|n| drawn.contains(n))
        .collect();
    BuiltFrame {
        draw,
        layers_drawn,
        pano: pano_index,
        instruction: instruction_text,
        weak_position: weak,
        anchors,
        records,
    }
}

/// Draws a line of text in the HUD's colour and weight at `origin_px`
/// (its baseline's left end), and gives its record.
fn push_text(
    draw: &mut FrameDraw,
    fonts: &Fonts,
    text: String,
    origin_px: [f32; 2],
    size_px: f32,
    style: &Style,
) -> TextRecord {
    let record = text_record(fonts, &text, origin_px, size_px, style);
    draw.texts.push(TextItem {
        text,
        origin_px,
        size_px,
        colour: style.hud.colour,
        weight: style.hud.weight,
    });
    record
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
    }
}

#[cfg(test)]
mod tests {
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

    fn top(points: &[[f32; 3]], others: &[[f32; 3]]) -> Option<f64> {
        let centre = DVec3::new(0.0, 0.0, 2.5);
        let all: Vec<[f32; 3]> = points.iter().chain(others).copied().collect();
        // Cells of 1.4 degrees: the walls' points fill every one.
        let seen = seen::RangeGrid::new(&all, centre, 256.0);
        seen_top_m(&building(), points, &seen, centre, true)
    }

    #[test]
    fn a_top_seen_against_the_sky_replaces_the_mapped_height() {
        // Shorter than mapped, with nothing above: 15 m.
        let t = top(&wall(20.0, (-5.0, 5.0), (0.0, 15.0)), &[]).unwrap();
        assert!((t - 15.0).abs() < 0.25, "{t}");
        // Taller than mapped: the wall's points are the wall.
        let t = top(&wall(20.0, (-5.0, 5.0), (0.0, 24.0)), &[]).unwrap();
        assert!((t - 24.0).abs() < 0.25, "{t}");
        // Not where the building overlaps another, whose points these may be.
        let points = wall(20.0, (-5.0, 5.0), (0.0, 24.0));
        let centre = DVec3::new(0.0, 0.0, 2.5);
        let seen = seen::RangeGrid::new(&points, centre, 256.0);
        assert_eq!(seen_top_m(&building(), &points, &seen, centre, false), None);
        // Within half a metre of the map: as mapped.
        assert_eq!(top(&wall(20.0, (-5.0, 5.0), (0.0, 19.8)), &[]), None);
    }

    #[test]
    fn a_finely_sampled_top_counts_from_two_cells_below_the_map() {
        let seen_with = |points: &[[f32; 3]], samples: f64| {
            let centre = DVec3::new(0.0, 0.0, 2.5);
            let seen = seen::RangeGrid::new(points, centre, samples);
            seen_top_m(&building(), points, &seen, centre, true)
        };
        // At 2048 cells a turn a cell is 3.07 mrad: 20 m out and 17.1 m up
        // (range 26.3 m, cos of the elevation 0.76) that is 0.106 m of
        // wall, so a top 0.4 m under the map's 20 m is seen (margin 0.26 m).
        let wall_19_6 = wall(20.0, (-5.0, 5.0), (0.0, 19.6));
        let t = seen_with(&wall_19_6, 2048.0).unwrap();
        assert!((t - 19.6).abs() < 0.01, "{t}");
        // At 256 a cell is 0.85 m there: the same top may be the points'
        // sampling, and the map stands.
        assert_eq!(seen_with(&wall_19_6, 256.0), None);
        // Within two cells and the slack of the map: as mapped.
        assert_eq!(
            seen_with(&wall(20.0, (-5.0, 5.0), (0.0, 19.8)), 2048.0),
            None
        );
    }

    #[test]
    fn a_top_hidden_behind_something_nearer_says_nothing() {
        // A wall 10 m out hides the view above 15 m at 20 m (rays to
        // 17.5 m up the wall pass it at 10 m).
        let screen = wall(10.0, (-4.0, 4.0), (8.0, 12.0));
        assert_eq!(top(&wall(20.0, (-5.0, 5.0), (0.0, 15.0)), &screen), None);
        // Too few points say nothing either.
        assert_eq!(top(&wall(20.0, (-1.0, 1.0), (0.0, 1.0)), &[]), None);
    }
}
