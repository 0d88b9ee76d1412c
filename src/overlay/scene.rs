//! The overlay scene: what the overlays draw on, analysed once per map,
//! route and panoramas (not per frame).
//!
//! Takes the map, the route, the style and the panoramas' labelled clouds;
//! gives an [`OverlayScene`]: each panorama's points split for drawing
//! ([`PanoLayer`]: the virtual view's, the occluders, the destination's),
//! the buildings extruded (as mapped, and where the panoramas placed
//! them), their silhouettes, the destination's highlight meshes (its seen
//! tops, the patches of its sparse walls, its aligned extrusion) and the
//! intersections' contours.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use glam::{DVec2, DVec3};

use super::geometry::{self, c8, extrude};
use super::seen;
use super::Style;
use crate::draw::{Mesh, MeshVertex, PointInstance, PointSet, SilhouetteMesh, SilhouetteVertex};
use crate::map::Map;
use crate::route::Route;
use crate::segment::{Label, Segmentation};

static NEXT_KEY: AtomicU64 = AtomicU64::new(1);

fn new_key() -> u64 {
    NEXT_KEY.fetch_add(1, Ordering::Relaxed)
}

/// A panorama's labelled cloud, ready to draw.
#[derive(Debug, Clone)]
pub struct PanoLayer {
    /// Its camera centre (ENU metres).
    pub centre_enu: DVec3,
    /// The segmentation.
    pub segmentation: Arc<Segmentation>,
    /// The points above the ground with their colours, muted by the
    /// style's `virtual_view.saturation` (the virtual view; empty in a
    /// layer built without it, see [`PanoLayer::build`]).
    pub all: PointSet,
    /// Those points' own colours, in the same order (to mute them again
    /// when the style changes).
    pub all_rgb: Arc<Vec<[u8; 3]>>,
    /// Points that hide overlays: buildings but the destination, and
    /// other things above ground (not the ground the arrow lies on).
    pub occluders: PointSet,
    /// The destination building's own points, in the highlight's colour.
    pub destination: PointSet,
    /// The destination's walls this panorama saw too sparsely (out of
    /// range, or few points for their size), extruded: they complete the
    /// highlight where the cloud has holes. Drawn only where no panorama
    /// of the scene aligned the destination: else its aligned extrusion
    /// completes it.
    pub destination_patch: Option<Mesh>,
    /// The destination's extrusion from its footprint as this panorama's
    /// segmentation moved it onto the walls (when it did): the highlight
    /// where the panorama has too few of its points.
    pub destination_aligned: Option<Mesh>,
    /// The outline of each intersection's points in its cloud:
    /// (intersection, ring in ENU xy), by intersection.
    pub contours: Arc<Vec<(usize, Vec<DVec2>)>>,
    /// Each building its cloud has points of: (building, points, its top
    /// as those points show it), by building.
    pub building_tops: Arc<Vec<(usize, usize, SeenTop)>>,
}

/// A building's top as one panorama's points of it show it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SeenTop {
    /// The points say nothing of it: too few, the top hidden behind
    /// something nearer, or points above the mapped top that may be
    /// another building's.
    Unknown,
    /// The points reach the mapped top, and no higher.
    AsMapped,
    /// The top stands this high above the ground under the building,
    /// metres, where the map has it otherwise.
    At(f64),
}

impl SeenTop {
    /// The height seen where it is not the map's.
    pub fn height_m(self) -> Option<f64> {
        match self {
            SeenTop::At(t) => Some(t),
            SeenTop::Unknown | SeenTop::AsMapped => None,
        }
    }
}

/// The side of the squares the buildings' meshes are tiled by, metres.
pub const TILE_M: f64 = 48.0;

/// One tile's buildings: shaded (`v`), occluders as mapped (`o`) and as
/// aligned (`a`), silhouettes (`s`); vertices and indices.
#[derive(Default)]
struct Tile {
    vv: Vec<MeshVertex>,
    vi: Vec<u32>,
    ov: Vec<MeshVertex>,
    oi: Vec<u32>,
    av: Vec<MeshVertex>,
    ai: Vec<u32>,
    sv: Vec<SilhouetteVertex>,
    si: Vec<u32>,
}

/// Fewest points of the destination a panorama needs for them to be the
/// highlight (else the OSM extrusion is).
pub const MIN_DESTINATION_POINTS: usize = 150;

/// What the overlays draw on: built once per map, route and panoramas.
#[derive(Clone)]
pub struct OverlayScene {
    /// The style.
    pub style: Style,
    /// Panoramas with their labelled clouds.
    pub panos: Vec<PanoLayer>,
    /// The destination building (index in the map).
    pub destination: Option<usize>,
    /// The panoramas' fitted ground planes, each with its panorama's
    /// centre (ENU metres): where a frame without a panorama of its own
    /// finds its ground ([`OverlayScene::ground_plane_near`]). Filled from
    /// `panos`, or given alone ([`OverlayScene::set_ground_planes`]) to a
    /// scene that draws from the map only.
    pub ground_planes: Vec<(DVec2, crate::segment::GroundPlane)>,
    /// The buildings extruded, shaded (the virtual view), in tiles of
    /// [`TILE_M`] (the renderer draws only the tiles a frame can see).
    pub(super) buildings_virtual: Vec<Mesh>,
    /// The buildings but the destination as mapped (occluders), in tiles.
    pub(super) buildings_occluders: Vec<Mesh>,
    /// The occluders with each building where the panoramas put it (see
    /// `destination_aligned_best`), in tiles.
    pub(super) buildings_occluders_aligned: Vec<Mesh>,
    /// The buildings some panorama aligned, where it put them, and those
    /// some panorama confirmed where they are mapped, as silhouettes that
    /// clip their splats (`render::silhouettes`), in tiles.
    pub(super) silhouettes: Vec<SilhouetteMesh>,
    /// The tiles those lists are made of, with what each was made from.
    tiles: std::collections::BTreeMap<(i64, i64), TileMeshes>,
    pub(super) destination_mesh: Option<Mesh>,
    /// The destination extruded from its footprint as aligned by the
    /// panorama whose wall points pin its shift best
    /// (`Alignment::shift_precision`), over all panoramas: where the pose's
    /// own panorama saw too little of it (far off, or from the side), the
    /// building is still where the best view of it put it.
    pub(super) destination_aligned_best: Option<Mesh>,
    /// The destination's footprint as that alignment placed it: where the
    /// highlight's outline is drawn and where the frame is asked whether it
    /// sees the building.
    pub(super) destination_placed: Option<geo::MultiPolygon<f64>>,
    /// The destination's walls from its base to [`SKIRT_M`] up, where the
    /// panoramas placed it (else as mapped): drawn with its points, it
    /// closes the steps a cloud's lowest rows leave above the ground.
    pub(super) destination_skirt: Option<Mesh>,
    /// Where the panoramas put each building they aligned (the meshes'
    /// placement), by building.
    pub(super) placements: std::collections::HashMap<usize, crate::segment::align::Alignment>,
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

/// A colour with `saturation` (0..1) of its distance from its grey (Rec.
/// 709 luma) kept: the virtual view's muted facades.
pub fn muted(rgb: [u8; 3], saturation: f32) -> [u8; 4] {
    let [r, g, b] = rgb.map(f32::from);
    let y = 0.2126 * r + 0.7152 * g + 0.0722 * b;
    let m = |c: f32| {
        (y + saturation.clamp(0.0, 1.0) * (c - y))
            .round()
            .clamp(0.0, 255.0) as u8
    };
    [m(r), m(g), m(b), 255]
}

/// How far neighbouring splats overlap (see [`splat_half_size`]).
const SPLAT_OVERLAP: f64 = 1.04;

/// Which buildings stand alone (their footprint overlaps no other's): a
/// building that overlaps another's (a part, a complex with buildings
/// mapped inside) may carry the other's points, so its top is only
/// lowered, never raised, by what the points show. Map-wide: made once
/// and handed to each [`PanoLayer::build`].
pub fn alone_buildings(map: &Map) -> Vec<bool> {
    let groups = crate::map::buildings::overlap_groups(&map.buildings);
    let mut group_size = vec![0usize; groups.len()];
    for &g in &groups {
        group_size[g] += 1;
    }
    groups.iter().map(|&g| group_size[g] == 1).collect()
}

impl PanoLayer {
    /// A panorama's layer: its camera centre, its labelled cloud and the
    /// number of samples its cloud has round a full turn (the panorama's
    /// width over the sampling step). It depends on this panorama alone
    /// (and the map, the route's destination and the style), so a scene
    /// assembled from a changing set of panoramas
    /// ([`OverlayScene::assemble`]) keeps the layers it already has.
    /// `alone`: [`alone_buildings`]. `virtual_view`: whether the layer
    /// carries the virtual view's points ([`PanoLayer::all`]); a frame
    /// loop that draws only see-through frames leaves them out (a
    /// panorama's worth, some 3.5 MB, each) and a virtual view of such a
    /// layer shows the extruded buildings alone.
    pub fn build(
        map: &Map,
        route: &Route,
        style: &Style,
        pano: (DVec3, Arc<Segmentation>, f64),
        alone: &[bool],
        virtual_view: bool,
    ) -> Self {
        let (centre, seg, samples) = pano;
        let destination = route.destination.as_ref().and_then(|d| d.building);
        let mut by_isect: std::collections::HashMap<usize, Vec<DVec2>> =
            std::collections::HashMap::new();
        for i in 0..seg.cloud.len() {
            if seg.label(i) == Label::Intersection && seg.labels.instances[i] >= 0 {
                let p = seg.cloud.positions[i];
                by_isect
                    .entry(seg.labels.instances[i] as usize)
                    .or_default()
                    .push(DVec2::new(p[0] as f64, p[1] as f64));
            }
        }
        let mut contours: Vec<(usize, Vec<DVec2>)> = by_isect
            .into_iter()
            .map(|(k, pts)| (k, geometry::region_outline(&pts, 0.75)))
            .filter(|(_, ring)| ring.len() >= 3)
            .collect();
        contours.sort_by_key(|c| c.0);
        let c = &seg.cloud;
        let virtual_len = if virtual_view { c.len() } else { 0 };
        let mut all = Vec::with_capacity(virtual_len);
        let mut all_rgb = Vec::with_capacity(virtual_len);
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
            if virtual_view && !label.is_ground() {
                all.push(PointInstance {
                    colour: muted(rgb, style.virtual_view.saturation),
                    ..inst
                });
                all_rgb.push(rgb);
            }
            if label == Label::Building && seg.labels.instances[i] >= 0 {
                by_building
                    .entry(seg.labels.instances[i] as usize)
                    .or_default()
                    .push(p);
            }
            let is_dest = label == Label::Building
                && destination.is_some_and(|d| seg.labels.instances[i] == d as i32);
            // A building's occluding or highlighted splats carry its id
            // (index + 1): they are clipped at its silhouette where the
            // frame draws one (`render::silhouettes`; a splat whose centre
            // does not read its own building's id is not clipped).
            let clipped = PointInstance {
                building: match (label, u32::try_from(seg.labels.instances[i])) {
                    (Label::Building, Ok(b)) if (b as usize) < map.buildings.len() => b + 1,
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
        // The virtual view's points with their own colours, alike
        // reordered for culling.
        let order = PointSet::spatial_order(&all);
        let all_rgb: Vec<[u8; 3]> = order.iter().map(|&i| all_rgb[i]).collect();
        let all = PointSet::in_order(new_key(), order.iter().map(|&i| all[i]).collect());
        let seen = seen::RangeGrid::new(&c.positions, centre, samples);
        // The patch: the fallback where no panorama aligned the destination
        // (`build_frame` draws the aligned extrusion whenever one did).
        let destination_patch = destination.and_then(|d| {
            sparse_walls(
                map,
                d,
                &PatchView {
                    centre,
                    samples,
                    points: &dest,
                    seen: &seen,
                    alignment: seg.alignment_of(d),
                    ground: &seg.ground,
                },
                style.highlight.colour,
            )
            .map(|(v, i)| Mesh {
                key: Some(new_key()),
                vertices: Arc::new(v),
                indices: Arc::new(i),
                // (Walls alone, seen from either side.)
                closed: false,
            })
        });
        // Each building's top as this panorama saw it, with how many of
        // its points it had.
        let mut destination_top_m = None;
        let mut tops: Vec<(usize, usize, SeenTop)> = by_building
            .iter()
            .map(|(&bi, pts)| {
                let top = seen_top_m(
                    &map.buildings[bi],
                    pts,
                    &seen,
                    (centre, &seg.ground),
                    alone.get(bi).copied().unwrap_or(true),
                );
                if Some(bi) == destination {
                    destination_top_m = top.height_m();
                }
                (bi, pts.len(), top)
            })
            .collect();
        tops.sort_by_key(|t| t.0);
        let destination_aligned = destination.and_then(|d| {
            let a = seg.alignment_of(d)?;
            let b = as_seen(&map.buildings[d], destination_top_m);
            Some(highlight_extrusion(
                &b,
                &a.apply_footprint(&b.footprint),
                style.highlight.colour,
            ))
        });
        PanoLayer {
            centre_enu: centre,
            segmentation: seg,
            all,
            all_rgb: Arc::new(all_rgb),
            occluders: PointSet::spatial(new_key(), occ),
            destination: PointSet::spatial(new_key(), dest),
            destination_patch,
            destination_aligned,
            contours: Arc::new(contours),
            building_tops: Arc::new(tops),
        }
    }

    /// Takes a new style in, from `old`: the destination's points and
    /// meshes recoloured when the highlight's colour changed, the virtual
    /// view's points muted again when its saturation did (no rebuild).
    pub fn restyle(&mut self, old: &Style, new: &Style) {
        if new.virtual_view.saturation != old.virtual_view.saturation {
            let rgb = &self.all_rgb;
            let mut i = 0;
            self.all = self.all.map_points(new_key(), |p| {
                let c = rgb.get(i).copied().unwrap_or([200; 3]);
                i += 1;
                PointInstance {
                    colour: muted(c, new.virtual_view.saturation),
                    ..*p
                }
            });
        }
        if new.highlight.colour != old.highlight.colour {
            let colour = c8(new.highlight.colour);
            self.destination = self
                .destination
                .map_points(new_key(), |p| PointInstance { colour, ..*p });
            for m in [&mut self.destination_patch, &mut self.destination_aligned]
                .into_iter()
                .flatten()
            {
                recolour_mesh(m, colour);
            }
        }
    }
}

/// A mesh in one colour, under a new key.
fn recolour_mesh(m: &mut Mesh, colour: [u8; 4]) {
    let v: Vec<MeshVertex> = m
        .vertices
        .iter()
        .map(|v| MeshVertex { colour, ..*v })
        .collect();
    m.vertices = Arc::new(v);
    m.key = Some(new_key());
}

/// What a tile's meshes were made from: per building, its index, the
/// alignment that placed it, its top and whether it has a silhouette.
type TileSignature = Vec<(
    usize,
    Option<crate::segment::align::Alignment>,
    Option<f64>,
    bool,
)>;

/// A tile's meshes, kept with what they were made from
/// ([`OverlayScene::assemble`] reuses them, with their GPU keys, while
/// that stays).
#[derive(Clone)]
struct TileMeshes {
    signature: TileSignature,
    shaded: Option<Mesh>,
    mapped: Option<Mesh>,
    placed: Option<Mesh>,
    silhouettes: Option<SilhouetteMesh>,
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
        let alone = alone_buildings(map);
        let layers = panos
            .into_iter()
            .map(|p| PanoLayer::build(map, route, &style, p, &alone, true))
            .collect();
        Self::assemble(map, route, style, layers, None)
    }

    /// A scene from panoramas' layers ([`PanoLayer::build`], made with
    /// `style`): what depends on them all (where each building stands and
    /// how tall, the silhouettes, the destination's meshes) made anew,
    /// keeping `previous`'s building tiles where what they were made from
    /// did not change (so the renderer keeps their buffers).
    pub fn assemble(
        map: &Map,
        route: &Route,
        style: Style,
        layers: Vec<PanoLayer>,
        previous: Option<&OverlayScene>,
    ) -> Self {
        let destination = route.destination.as_ref().and_then(|d| d.building);
        let tops = best_tops(layers.iter().flat_map(|l| l.building_tops.iter()));
        let contours = contours_of(&layers);
        let best = best_placements(&layers);
        let has_silhouette = silhouetted(map, &best, &layers);
        let tiles = building_tiles(map, destination, (&best, &tops, &has_silhouette), previous);
        let list = |f: fn(&TileMeshes) -> Option<Mesh>| tiles.values().filter_map(f).collect();
        let buildings_virtual = list(|t| t.shaded.clone());
        let buildings_occluders = list(|t| t.mapped.clone());
        let buildings_occluders_aligned = list(|t| t.placed.clone());
        let silhouettes = tiles
            .values()
            .filter_map(|t| t.silhouettes.clone())
            .collect();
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
        let destination_skirt = destination.map(|d| {
            let b = &map.buildings[d];
            let mut low = b.clone();
            low.height_m = (b.min_height_m + SKIRT_M).min(b.height_m);
            highlight_extrusion(
                &low,
                destination_placed.as_ref().unwrap_or(&b.footprint),
                style.highlight.colour,
            )
        });
        let ground_planes = layers
            .iter()
            .map(|l| {
                (
                    DVec2::new(l.centre_enu.x, l.centre_enu.y),
                    l.segmentation.ground,
                )
            })
            .collect();
        Self {
            style,
            panos: layers,
            destination,
            ground_planes,
            destination_skirt,
            buildings_virtual,
            buildings_occluders,
            buildings_occluders_aligned,
            silhouettes,
            tiles,
            destination_mesh,
            destination_aligned_best,
            destination_placed,
            placements: best,
            contours,
        }
    }

    /// Whether `p_enu` (ENU xy) lies inside a building's footprint, as
    /// mapped or where the panoramas put it: a camera there may be inside
    /// the scene's closed solids, whose back faces it sees (the frame
    /// draws them two-sided then, [`crate::draw::FrameDraw::one_sided`]).
    pub fn inside_a_building(&self, map: &Map, p_enu: DVec2) -> bool {
        use geo::Contains;
        let inside = |b: usize, q: DVec2| {
            map.buildings
                .get(b)
                .is_some_and(|b| b.footprint.contains(&geo::Point::new(q.x, q.y)))
        };
        map.index
            .buildings_near(p_enu, 0.0)
            .into_iter()
            .any(|b| inside(b, p_enu))
            || self
                .placements
                .iter()
                .any(|(&b, a)| inside(b, a.unapply(p_enu)))
    }

    /// Changes the style without rebuilding the scene: the destination's
    /// points and meshes, which carry the highlight colour, are recoloured,
    /// and the virtual view's points muted again when its saturation
    /// changes.
    pub fn set_style(&mut self, style: Style) {
        for l in &mut self.panos {
            l.restyle(&self.style, &style);
        }
        if style.highlight.colour != self.style.highlight.colour {
            let colour = c8(style.highlight.colour);
            for m in [
                &mut self.destination_mesh,
                &mut self.destination_aligned_best,
                &mut self.destination_skirt,
            ]
            .into_iter()
            .flatten()
            {
                recolour_mesh(m, colour);
            }
        }
        self.style = style;
    }

    /// The fitted ground plane of the panorama nearest `p`
    /// ([`OverlayScene::ground_planes`]), if the scene has any.
    pub fn ground_plane_near(&self, p: DVec2) -> Option<crate::segment::GroundPlane> {
        self.ground_planes
            .iter()
            .map(|(c, g)| ((*c - p).length_squared(), g))
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map(|(_, g)| *g)
    }

    /// Gives a scene the panoramas' ground planes without their clouds
    /// (a map-only scene then stands its eye and extrusions on the
    /// panoramas' ground, not on 0). Non-finite planes are left out.
    pub fn set_ground_planes(&mut self, planes: Vec<(DVec2, crate::segment::GroundPlane)>) {
        self.ground_planes = planes
            .into_iter()
            .filter(|(c, g)| c.is_finite() && g.a.is_finite() && g.b.is_finite() && g.c.is_finite())
            .collect();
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
        closed: true,
    }
}

/// The top of building `b` (metres above the panorama's `ground` under its
/// centroid, as the map's heights are and its roof is drawn) as a
/// panorama at `centre` saw it through the building's `points` (ENU, the
/// panorama's heights): their top where it stands above the mapped height
/// (the points are the wall; only if `may_rise`), or below it
/// where the panorama saw past the mapped wall above most of the topmost
/// points (sky, or something further); [`SeenTop::AsMapped`] where the
/// points reach the mapped top, and [`SeenTop::Unknown`] where they say
/// nothing (too few, the top hidden behind something nearer, or a rise
/// where it may not).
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
pub(super) fn seen_top_m(
    b: &crate::map::Building,
    points: &[[f32; 3]],
    seen: &seen::RangeGrid,
    (centre, ground): (DVec3, &crate::segment::GroundPlane),
    may_rise: bool,
) -> SeenTop {
    if points.len() < MIN_DESTINATION_POINTS {
        return SeenTop::Unknown;
    }
    let mut by_z: Vec<&[f32; 3]> = points.iter().collect();
    by_z.sort_by(|a, b| a[2].total_cmp(&b[2]));
    // The top but for one point in 200 (stray labels).
    let top_point = by_z[by_z.len() - 1 - by_z.len() / 200];
    let top_z = top_point[2] as f64;
    // Above the ground under the building (where its roof stands).
    let at = geometry::centroid_of(&b.footprint);
    let top = top_z - ground.z_at(at.x, at.y);
    if !top.is_finite() {
        return SeenTop::Unknown;
    }
    if top > b.height_m + TOP_MARGIN_M {
        return if may_rise {
            SeenTop::At(top)
        } else {
            SeenTop::Unknown
        };
    }
    // Points no higher than its base say nothing of its top (checked
    // first: on a part thinner than the band below, they would read as
    // mapped).
    if top <= b.min_height_m {
        return SeenTop::Unknown;
    }
    let to_top = DVec3::new(top_point[0] as f64, top_point[1] as f64, top_z) - centre;
    let cos_el = (to_top.truncate().length() / to_top.length().max(1e-6)).max(0.1);
    let cell_m = to_top.length() * seen.step_rad() / cos_el;
    if top >= b.height_m - (2.0 * cell_m + TOP_SLACK_M) {
        return SeenTop::AsMapped;
    }
    // Two cells above each of the topmost points, within the cloud's range.
    let probe_z = top_z + 2.0 * cell_m;
    let mut looked = 0;
    let mut through = 0;
    for p in points.iter().filter(|p| p[2] as f64 > top_z - 1.0) {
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
    if looked >= 5 && 2 * through > looked {
        SeenTop::At(top)
    } else {
        SeenTop::Unknown
    }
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

/// How high the destination's skirt reaches above its base, metres (a
/// cloud's lowest rows go missing by a cell or two, 0.3 m each at 25 m).
pub const SKIRT_M: f64 = 2.5;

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
    /// The panorama's ground, which the walls stand on.
    ground: &'a crate::segment::GroundPlane,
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
    // The walls stand on the panorama's ground (their heights above it, as
    // the renderer lifts them; what is probed in the panorama is at its
    // own heights): the foot under each piece, the rest under the centroid.
    let centroid = geometry::centroid_of(&footprint);
    let roof_ground = view.ground.z_at(centroid.x, centroid.y);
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
                let foot_ground = if b.min_height_m > 0.0 {
                    roof_ground
                } else {
                    view.ground.z_at(mid.x, mid.y)
                };
                let up = ((b.height_m + roof_ground - centre.z) / r).atan()
                    - ((b.min_height_m + foot_ground - centre.z) / r).atan();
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
                    let probe_ground = if lv == 0 { foot_ground } else { roof_ground };
                    let probe = DVec3::new(mid.x, mid.y, 0.5 * (z0 + z1) + probe_ground);
                    let free = match seen.sight(probe, PATCH_SIGHT_MARGIN_M) {
                        seen::Sight::Through => true,
                        seen::Sight::Nothing => r <= max_range_m,
                        seen::Sight::Surface | seen::Sight::Hidden => false,
                    };
                    if free {
                        continue;
                    }
                    geometry::push_wall_quad(pa, pe, z0, z1, centroid, col, &mut v, &mut i);
                }
            }
        }
    }
    (!i.is_empty()).then_some((v, i))
}

/// Per building: its top as the panorama with the most of its points saw
/// it (its height where not the map's), and that number of points. Only
/// a panorama whose points say something of the top counts: one that
/// has many points of the lower floors and none of the top, hidden behind
/// something nearer, does not keep the map's height over another that
/// saw the top.
pub(super) fn best_tops<'a>(
    seen: impl IntoIterator<Item = &'a (usize, usize, SeenTop)>,
) -> std::collections::HashMap<usize, (usize, Option<f64>)> {
    let mut tops: std::collections::HashMap<usize, (usize, Option<f64>)> =
        std::collections::HashMap::new();
    for &(b, n, top) in seen {
        if top == SeenTop::Unknown {
            continue;
        }
        let e = tops.entry(b).or_insert((0, None));
        if n > e.0 {
            *e = (n, top.height_m());
        }
    }
    tops
}

/// Every panorama's intersection contours, by (panorama, intersection).
#[allow(clippy::type_complexity)]
fn contours_of(layers: &[PanoLayer]) -> std::collections::HashMap<(usize, usize), Vec<DVec2>> {
    let mut contours = std::collections::HashMap::new();
    for (pi, l) in layers.iter().enumerate() {
        for (k, ring) in l.contours.iter() {
            contours.insert((pi, *k), ring.clone());
        }
    }
    contours
}

/// Where the panoramas put each building: the alignment whose points pin
/// its shift down best in the weakest direction, over all panoramas (a
/// panorama that sees two walls beats one that sees a single wall with
/// more points: along that wall the shift is free; and one whose points
/// fit the moved outline closely beats one with more points that fit it
/// loosely). A building's misregistration is the map's, not one view's,
/// so the best view of it places it for every pose.
fn best_placements(
    layers: &[PanoLayer],
) -> std::collections::HashMap<usize, crate::segment::align::Alignment> {
    let mut best: std::collections::HashMap<usize, crate::segment::align::Alignment> =
        std::collections::HashMap::new();
    for a in layers.iter().flat_map(|l| l.segmentation.alignments.iter()) {
        let e = best.entry(a.building).or_insert(*a);
        if (a.shift_precision(), a.points) > (e.shift_precision(), e.points) {
            *e = *a;
        }
    }
    best
}

/// The buildings with a silhouette: those some panorama aligned, and
/// those some panorama's walls confirm where they are mapped, whose
/// outline is as good as an aligned one.
fn silhouetted(
    map: &Map,
    best: &std::collections::HashMap<usize, crate::segment::align::Alignment>,
    layers: &[PanoLayer],
) -> Vec<bool> {
    let mut has_silhouette = vec![false; map.buildings.len()];
    for b in best.keys().copied().chain(
        layers
            .iter()
            .flat_map(|l| l.segmentation.confirmed.iter().copied()),
    ) {
        if let Some(s) = has_silhouette.get_mut(b) {
            *s = true;
        }
    }
    has_silhouette
}

/// The buildings extruded in tiles by where their footprints lie: as
/// mapped, and as the panoramas placed them (`best`, at their seen
/// `tops`, with silhouettes where `has_silhouette`). A tile whose
/// buildings are placed as in `previous` is kept from it, and the mapped
/// occluders (which do not depend on the panoramas) always are.
#[allow(clippy::type_complexity)]
fn building_tiles(
    map: &Map,
    destination: Option<usize>,
    (best, tops, has_silhouette): (
        &std::collections::HashMap<usize, crate::segment::align::Alignment>,
        &std::collections::HashMap<usize, (usize, Option<f64>)>,
        &[bool],
    ),
    previous: Option<&OverlayScene>,
) -> std::collections::BTreeMap<(i64, i64), TileMeshes> {
    let mut cells: std::collections::BTreeMap<(i64, i64), Vec<usize>> = Default::default();
    for (i, b) in map.buildings.iter().enumerate() {
        use geo::BoundingRect;
        let at = b.footprint.bounding_rect().map_or((0, 0), |r| {
            let c = r.center();
            ((c.x / TILE_M).floor() as i64, (c.y / TILE_M).floor() as i64)
        });
        cells.entry(at).or_default().push(i);
    }
    let grey = [0.78, 0.76, 0.72, 1.0];
    let mut tiles = std::collections::BTreeMap::new();
    for (at, members) in cells {
        let signature: TileSignature = members
            .iter()
            .map(|&i| {
                (
                    i,
                    best.get(&i).copied(),
                    tops.get(&i).and_then(|t| t.1),
                    has_silhouette[i],
                )
            })
            .collect();
        if let Some(kept) = previous
            .and_then(|p| p.tiles.get(&at))
            .filter(|t| t.signature == signature)
        {
            tiles.insert(at, kept.clone());
            continue;
        }
        let mut t = Tile::default();
        for &(i, aligned, top, silhouette) in &signature {
            let b = &map.buildings[i];
            let aligned = aligned.map(|a| a.apply_footprint(&b.footprint));
            let placed = aligned.as_ref().unwrap_or(&b.footprint);
            // Its top as the panorama with the most of its points saw
            // it.
            let top = top.unwrap_or(b.height_m);
            extrude(
                placed,
                b.min_height_m,
                top,
                grey,
                true,
                &mut t.vv,
                &mut t.vi,
            );
            // Where the panoramas put it, once: an occluder (but the
            // destination) and, where it has one, its silhouette, which
            // clips its splats.
            let (mut pv, mut pi) = (Vec::new(), Vec::new());
            extrude(placed, b.min_height_m, top, grey, false, &mut pv, &mut pi);
            if silhouette {
                let base = t.sv.len() as u32;
                t.si.extend(pi.iter().map(|k| k + base));
                t.sv.extend(pv.iter().map(|v| SilhouetteVertex {
                    pos: v.pos,
                    building: i as u32 + 1,
                    ground: v.ground,
                }));
            }
            if Some(i) != destination {
                extrude(
                    &b.footprint,
                    b.min_height_m,
                    b.height_m,
                    grey,
                    false,
                    &mut t.ov,
                    &mut t.oi,
                );
                let base = t.av.len() as u32;
                t.ai.extend(pi.iter().map(|k| k + base));
                t.av.extend(pv);
            }
        }
        let keyed = |v: Vec<MeshVertex>, i: Vec<u32>| {
            (!i.is_empty()).then(|| Mesh {
                key: Some(new_key()),
                vertices: Arc::new(v),
                indices: Arc::new(i),
                // Extrusions.
                closed: true,
            })
        };
        // The mapped occluders do not depend on the panoramas.
        let mapped = previous
            .and_then(|p| p.tiles.get(&at))
            .map(|t| t.mapped.clone())
            .unwrap_or_else(|| keyed(t.ov, t.oi));
        tiles.insert(
            at,
            TileMeshes {
                signature,
                shaded: keyed(t.vv, t.vi),
                mapped,
                placed: keyed(t.av, t.ai),
                silhouettes: (!t.si.is_empty()).then(|| SilhouetteMesh {
                    key: Some(new_key()),
                    vertices: Arc::new(t.sv),
                    indices: Arc::new(t.si),
                    closed: true,
                }),
            },
        );
    }
    tiles
}

#[cfg(test)]
mod tests {
    use super::muted;

    #[test]
    fn muted_colours_keep_their_grey() {
        // A grey stays itself; magenta at 20% saturation sits 20% of the
        // way from its luma (0.2126 + 0.0722) x 255 = 72.6 to itself.
        assert_eq!(muted([120, 120, 120], 0.2), [120, 120, 120, 255]);
        let m = muted([255, 0, 255], 0.2);
        let y: f32 = 0.2848 * 255.0;
        assert_eq!(m[0], (y + 0.2 * (255.0 - y)).round() as u8);
        assert_eq!(m[1], (0.8 * y).round() as u8);
        assert_eq!(muted([255, 0, 255], 0.0), [73, 73, 73, 255]);
        assert_eq!(muted([10, 200, 30], 1.0), [10, 200, 30, 255]);
    }
}
