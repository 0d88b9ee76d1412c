//! Draw data: what one frame draws, as the overlay stage builds it and the
//! renderer consumes it.
//!
//! Takes nothing; gives the neutral types both sides use (so that
//! [`crate::overlay`] never imports [`crate::render`]): a frame's
//! [`FrameDraw`], its meshes ([`TriangleMesh`]) and point sets
//! ([`PointSet`]), their GPU vertex formats (each paired with its shader in
//! `shaders/`), screen-space shapes ([`Vertex2d`], [`quad`]) and text
//! ([`text`]: the faces, their measuring and the strings to draw).

pub mod text;

use std::sync::Arc;

use crate::camera::Camera;
use text::TextItem;

/// One vertex: keep in sync with `MeshIn` in `shaders/mesh.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct MeshVertex {
    /// Position, ENU metres: its height absolute, or above the frame's
    /// ground (see `ground`).
    pub pos: [f32; 3],
    /// Colour, straight RGBA.
    pub colour: [u8; 4],
    /// Where the vertex stands on the frame's ground
    /// ([`FrameDraw::ground_plane`]): `[x, y, w]`, the renderer adding `w`
    /// times the ground's height at `(x, y)` to the height. `w` is 0 for a
    /// height that is absolute (the overlays on the ground, placed on it
    /// already), 1 for a building's: its roof on the ground under its
    /// centroid, its foot on the ground under the foot.
    pub ground: [f32; 3],
}

const _: () = assert!(std::mem::size_of::<MeshVertex>() == 28);

impl MeshVertex {
    /// A vertex at an absolute position.
    pub fn new(pos: [f32; 3], colour: [u8; 4]) -> Self {
        Self {
            pos,
            colour,
            ground: [0.0; 3],
        }
    }

    /// A vertex whose height is above the frame's ground at `on` (ENU
    /// metres).
    pub fn on_ground(pos: [f32; 3], colour: [u8; 4], on: [f32; 2]) -> Self {
        Self {
            pos,
            colour,
            ground: [on[0], on[1], 1.0],
        }
    }
}

/// One vertex: keep in sync with `V2` in `shaders/overlay2d.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct Vertex2d {
    /// Position, pixels from the top-left corner.
    pub pos_px: [f32; 2],
    /// Texture coordinates, 0..1.
    pub uv: [f32; 2],
    /// Colour, straight RGBA.
    pub colour: [u8; 4],
}

const _: () = assert!(std::mem::size_of::<Vertex2d>() == 20);

/// One point: keep in sync with `PointIn` in `shaders/points.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct PointInstance {
    /// Position, ENU metres.
    pub pos: [f32; 3],
    /// Half the side of the screen-facing square the point stands for,
    /// metres.
    pub half_size_m: f32,
    /// Colour, straight RGBA.
    pub colour: [u8; 4],
    /// The building whose silhouette clips the splat, index + 1 (0: none;
    /// see `render::silhouettes`).
    pub building: u32,
}

const _: () = assert!(std::mem::size_of::<PointInstance>() == 24);

/// One vertex: keep in sync with `SilhouetteIn` in
/// `shaders/silhouettes.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct SilhouetteVertex {
    /// Position, ENU metres, as [`MeshVertex::pos`].
    pub pos: [f32; 3],
    /// The building's index in the map plus one (0: none).
    pub building: u32,
    /// Where it stands on the frame's ground, as [`MeshVertex::ground`].
    pub ground: [f32; 3],
}

const _: () = assert!(std::mem::size_of::<SilhouetteVertex>() == 28);

/// A vertex's position (ENU metres): what the renderer bounds a mesh by.
pub trait VertexPosition {
    /// The position as stored (its height above the ground where
    /// [`VertexPosition::ground`]'s weight is not 0).
    fn pos_enu(&self) -> [f32; 3];
    /// Where it stands on the frame's ground, `[x, y, w]`
    /// ([`MeshVertex::ground`]).
    fn ground(&self) -> [f32; 3];
    /// Its position on a frame's ground `plane` `[a, b, c]`
    /// (`z = a x + b y + c`, [`FrameDraw::ground_plane`]): what the
    /// shaders' `on_ground` computes.
    fn pos_on(&self, plane: [f32; 3]) -> [f32; 3] {
        let (pos, g) = (self.pos_enu(), self.ground());
        let lift = g[2] * (plane[0] * g[0] + plane[1] * g[1] + plane[2]);
        [pos[0], pos[1], pos[2] + lift]
    }
}

impl VertexPosition for MeshVertex {
    fn pos_enu(&self) -> [f32; 3] {
        self.pos
    }
    fn ground(&self) -> [f32; 3] {
        self.ground
    }
}

impl VertexPosition for SilhouetteVertex {
    fn pos_enu(&self) -> [f32; 3] {
        self.pos
    }
    fn ground(&self) -> [f32; 3] {
        self.ground
    }
}

/// Buildings' silhouettes as triangles.
pub type SilhouetteMesh = TriangleMesh<SilhouetteVertex>;

/// A set of point splats; `key` names it for the GPU cache (the same key
/// must mean the same points). Its points are cut into [`PointCluster`]s,
/// runs of points that lie close together, which the renderer draws only
/// where they can reach what a frame draws: make one with
/// [`PointSet::spatial`] or [`PointSet::in_order`].
#[derive(Debug, Clone)]
pub struct PointSet {
    /// Cache key.
    pub key: u64,
    /// The points.
    pub points: Arc<Vec<PointInstance>>,
    /// The points' runs, in order, covering them all.
    pub clusters: Arc<Vec<PointCluster>>,
}

/// A run of a [`PointSet`]'s points with their bounds: what the renderer
/// culls against the frame (a cluster whose box, grown by its largest
/// splat, cannot reach the pixels a pass draws is not drawn).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointCluster {
    /// The run's first point.
    pub start: u32,
    /// One past its last point.
    pub end: u32,
    /// The smallest corner of its points' box (ENU metres).
    pub min_enu: [f32; 3],
    /// The largest corner.
    pub max_enu: [f32; 3],
    /// Its points' largest `half_size_m`.
    pub max_half_size_m: f32,
}

/// Most points in a [`PointCluster`]: a few hundred clusters a panorama,
/// culled in tens of microseconds a frame.
pub const CLUSTER_POINTS: usize = 256;

/// Largest side of a [`PointCluster`]'s box, metres (a point that would
/// make it longer starts the next; a point off the finite numbers is a
/// cluster of its own).
pub const CLUSTER_EXTENT_M: f32 = 4.0;

/// The cells [`PointSet::spatial`] orders points by, metres.
const CLUSTER_CELL_M: f32 = 1.0;

impl PointSet {
    /// A set whose points are reordered along a Morton curve over cells
    /// of a metre, so that each cluster is a compact patch: for sets drawn
    /// with depth writes, where the order does not change the picture.
    pub fn spatial(key: u64, points: Vec<PointInstance>) -> Self {
        let order = Self::spatial_order(&points);
        Self::in_order(key, order.into_iter().map(|i| points[i]).collect())
    }

    /// The order [`PointSet::spatial`] puts `points` in (indices into
    /// them), for reordering what goes with them alike.
    pub fn spatial_order(points: &[PointInstance]) -> Vec<usize> {
        let lo = points.iter().fold([f32::INFINITY; 3], |m, p| {
            std::array::from_fn(|k| m[k].min(p.pos[k]))
        });
        let cell = |p: &PointInstance| -> u32 {
            let c: [u32; 3] = std::array::from_fn(|k| {
                // NaN and far-off points land in the last cell.
                let v = ((p.pos[k] - lo[k]) / CLUSTER_CELL_M).floor();
                if v.is_finite() {
                    v.clamp(0.0, 1023.0) as u32
                } else {
                    1023
                }
            });
            morton3(c)
        };
        let mut order: Vec<usize> = (0..points.len()).collect();
        order.sort_by_cached_key(|&i| cell(&points[i]));
        order
    }

    /// A set whose points keep their order (drawn in it: for sets without
    /// depth writes, whose later splats cover earlier ones), cut into runs
    /// of at most [`CLUSTER_POINTS`] whose box stays within
    /// [`CLUSTER_EXTENT_M`] on each axis.
    pub fn in_order(key: u64, points: Vec<PointInstance>) -> Self {
        let mut clusters: Vec<PointCluster> = Vec::new();
        for (i, p) in points.iter().enumerate() {
            let fits = clusters.last().is_some_and(|c| {
                (c.end - c.start) < CLUSTER_POINTS as u32
                    && (0..3).all(|k| {
                        c.max_enu[k].max(p.pos[k]) - c.min_enu[k].min(p.pos[k]) <= CLUSTER_EXTENT_M
                    })
            });
            match clusters.last_mut() {
                Some(c) if fits => {
                    c.end += 1;
                    for k in 0..3 {
                        c.min_enu[k] = c.min_enu[k].min(p.pos[k]);
                        c.max_enu[k] = c.max_enu[k].max(p.pos[k]);
                    }
                    c.max_half_size_m = c.max_half_size_m.max(p.half_size_m);
                }
                _ => clusters.push(PointCluster {
                    start: i as u32,
                    end: i as u32 + 1,
                    min_enu: p.pos,
                    max_enu: p.pos,
                    max_half_size_m: p.half_size_m,
                }),
            }
        }
        Self {
            key,
            points: Arc::new(points),
            clusters: Arc::new(clusters),
        }
    }

    /// The same points, changed in place by `f` (recoloured: positions and
    /// sizes kept, so the clusters stay), under a new `key`.
    pub fn map_points(&self, key: u64, f: impl FnMut(&PointInstance) -> PointInstance) -> Self {
        Self {
            key,
            points: Arc::new(self.points.iter().map(f).collect()),
            clusters: self.clusters.clone(),
        }
    }
}

/// The Morton code of a cell (10 bits an axis).
fn morton3(c: [u32; 3]) -> u32 {
    fn spread(v: u32) -> u32 {
        let mut x = v & 0x3ff;
        x = (x | (x << 16)) & 0x0300_00ff;
        x = (x | (x << 8)) & 0x0300_f00f;
        x = (x | (x << 4)) & 0x030c_30c3;
        (x | (x << 2)) & 0x0924_9249
    }
    spread(c[0]) | (spread(c[1]) << 1) | (spread(c[2]) << 2)
}

/// A triangle mesh of vertices `V`; with a `key` it is cached on the GPU
/// (the same key must mean the same mesh), without one it is uploaded for
/// this frame.
#[derive(Debug, Clone)]
pub struct TriangleMesh<V> {
    /// Cache key, for static meshes.
    pub key: Option<u64>,
    /// Vertices.
    pub vertices: Arc<Vec<V>>,
    /// Triangle indices.
    pub indices: Arc<Vec<u32>>,
    /// A closed solid whose triangles wind counter-clockwise seen from
    /// outside (as [`crate::overlay::geometry::extrude`] makes them): where
    /// only its nearest surface counts (depth, opaque colour, the
    /// silhouettes) its back faces are culled. `false`: two-sided.
    pub closed: bool,
}

/// A mesh with a colour per vertex (the mesh pipeline's).
pub type Mesh = TriangleMesh<MeshVertex>;

impl<V> Default for TriangleMesh<V> {
    fn default() -> Self {
        Self {
            key: None,
            vertices: Arc::default(),
            indices: Arc::default(),
            closed: false,
        }
    }
}

impl<V> TriangleMesh<V> {
    /// A per-frame mesh.
    pub fn new(vertices: Vec<V>, indices: Vec<u32>) -> Self {
        Self {
            key: None,
            vertices: Arc::new(vertices),
            indices: Arc::new(indices),
            closed: false,
        }
    }

    /// Whether it has no triangles.
    pub fn is_empty(&self) -> bool {
        self.indices.is_empty()
    }
}

/// Everything one frame draws, in order.
#[derive(Debug, Clone)]
pub struct FrameDraw {
    /// The camera.
    pub camera: Camera,
    /// Clear colour, straight RGBA.
    pub clear: [f32; 4],
    /// A background image, stretched to the frame.
    pub background_image: Option<Arc<image::RgbaImage>>,
    /// Multiplier of the splats' size.
    pub point_scale: f32,
    /// The frame's ground, `[a, b, c]`: `z = a x + b y + c` (ENU metres),
    /// the plane the heights of meshes on the ground stand on
    /// ([`MeshVertex::ground`]); flat at 0 by default.
    pub ground_plane: [f32; 3],
    /// Opaque meshes drawn first, under everything (the virtual view's
    /// ground plane).
    pub colour_under: Vec<Mesh>,
    /// Coloured points that write no depth (the virtual view's ground
    /// points: their splats must not hide what lies on the ground).
    pub flat_points: Vec<PointSet>,
    /// Opaque, coloured points (the virtual view's cloud).
    pub colour_points: Vec<PointSet>,
    /// Opaque, coloured meshes (the virtual view's buildings).
    pub colour_meshes: Vec<Mesh>,
    /// The buildings' silhouettes, which clip their splats (occluders and
    /// highlight; see `render::silhouettes`).
    pub silhouettes: Vec<SilhouetteMesh>,
    /// Depth-only points (occluders).
    pub occluder_points: Vec<PointSet>,
    /// Depth-only meshes (occluders).
    pub occluder_meshes: Vec<Mesh>,
    /// Depth-only meshes pushed 0.5% back (fallback occluders behind a
    /// cloud's own points).
    pub occluder_meshes_behind: Vec<Mesh>,
    /// Highlighted surfaces, depth only: where one stands in front of
    /// every occluder, the highlight is filled with `highlight_colour`,
    /// once (their own colours are not drawn).
    pub highlight_points: Vec<PointSet>,
    /// See `highlight_points`.
    pub highlight_meshes: Vec<Mesh>,
    /// The highlight's fill, straight RGBA.
    pub highlight_colour: [f32; 4],
    /// Whether closed meshes ([`TriangleMesh::closed`]) are drawn
    /// one-sided: the same picture from outside every one of them, and
    /// cheaper; `false` where the camera may stand inside one (then it sees
    /// their inner faces).
    pub one_sided: bool,
    /// The highlight's fill alpha is multiplied by this, 0..1 (its bound
    /// on how much of the street it hides).
    pub highlight_alpha: f32,
    /// Blended meshes, depth tested and written (solid overlays: the
    /// raised turn arrow), drawn before `overlay_meshes`.
    pub solid_meshes: Vec<Mesh>,
    /// Blended meshes drawn only where something nearer hides them, not
    /// written (the turn arrow's ghost: its hidden part seen through a
    /// building), drawn before `solid_meshes`.
    pub ghost_meshes: Vec<Mesh>,
    /// Blended, depth-tested meshes (the ground arrow, the contour).
    pub overlay_meshes: Vec<Mesh>,
    /// Screen-space triangles (pixels), untextured.
    pub shapes: Vec<Vertex2d>,
    /// Text.
    pub texts: Vec<TextItem>,
}

impl FrameDraw {
    /// Every point set the frame draws, in any pass.
    pub fn point_sets(&self) -> impl Iterator<Item = &PointSet> {
        self.colour_points
            .iter()
            .chain(&self.flat_points)
            .chain(&self.occluder_points)
            .chain(&self.highlight_points)
    }

    /// An empty frame for a camera, cleared transparent.
    pub fn new(camera: Camera) -> Self {
        Self {
            camera,
            clear: [0.0; 4],
            background_image: None,
            point_scale: 1.0,
            ground_plane: [0.0; 3],
            colour_under: Vec::new(),
            flat_points: Vec::new(),
            colour_points: Vec::new(),
            colour_meshes: Vec::new(),
            silhouettes: Vec::new(),
            occluder_points: Vec::new(),
            occluder_meshes: Vec::new(),
            occluder_meshes_behind: Vec::new(),
            highlight_points: Vec::new(),
            highlight_meshes: Vec::new(),
            highlight_colour: [1.0, 0.0, 1.0, 0.5],
            one_sided: true,
            highlight_alpha: 1.0,
            solid_meshes: Vec::new(),
            ghost_meshes: Vec::new(),
            overlay_meshes: Vec::new(),
            shapes: Vec::new(),
            texts: Vec::new(),
        }
    }
}

impl FrameDraw {
    /// The same frame with the destination highlight alone in colour:
    /// everything that hides it kept as depth (the virtual view's cloud and
    /// buildings too), nothing else drawn, cleared transparent. Its
    /// non-transparent pixels are the highlight's after occlusion.
    pub fn highlight_alone(&self) -> FrameDraw {
        let mut d = FrameDraw::new(self.camera);
        d.point_scale = self.point_scale;
        d.ground_plane = self.ground_plane;
        d.silhouettes = self.silhouettes.clone();
        d.occluder_points = self.occluder_points.clone();
        d.occluder_points.extend(self.colour_points.iter().cloned());
        d.occluder_meshes = self.occluder_meshes.clone();
        d.occluder_meshes.extend(self.colour_meshes.iter().cloned());
        d.occluder_meshes_behind = self.occluder_meshes_behind.clone();
        d.highlight_points = self.highlight_points.clone();
        d.highlight_meshes = self.highlight_meshes.clone();
        d.highlight_colour = self.highlight_colour;
        d.one_sided = self.one_sided;
        d.highlight_alpha = self.highlight_alpha;
        d
    }
}

impl FrameDraw {
    /// The same frame with the solid overlays (the turn arrow) alone in
    /// colour: everything that hides them kept as depth (the highlighted
    /// building too), cleared transparent. Its non-transparent pixels are
    /// the arrow's after occlusion.
    pub fn arrow_alone(&self) -> FrameDraw {
        let mut d = self.highlight_alone();
        d.occluder_points.append(&mut d.highlight_points);
        d.occluder_meshes.append(&mut d.highlight_meshes);
        d.solid_meshes = self.solid_meshes.clone();
        d
    }

    /// The same frame with the turn arrow's ghost alone in colour (its
    /// part hidden behind what stands nearer, see [`FrameDraw::arrow_alone`]
    /// for the rest): its non-transparent pixels are the arrow's hidden
    /// ones.
    pub fn ghost_alone(&self) -> FrameDraw {
        let mut d = self.highlight_alone();
        d.occluder_points.append(&mut d.highlight_points);
        d.occluder_meshes.append(&mut d.highlight_meshes);
        d.ghost_meshes = self.ghost_meshes.clone();
        d
    }
}

/// Two triangles covering a pixel rectangle.
pub fn quad(
    min: [f32; 2],
    max: [f32; 2],
    min_uv: [f32; 2],
    max_uv: [f32; 2],
    colour: [u8; 4],
) -> [Vertex2d; 6] {
    let v = |x, y, u, w| Vertex2d {
        pos_px: [x, y],
        uv: [u, w],
        colour,
    };
    let a = v(min[0], min[1], min_uv[0], min_uv[1]);
    let b = v(max[0], min[1], max_uv[0], min_uv[1]);
    let c = v(max[0], max[1], max_uv[0], max_uv[1]);
    let d = v(min[0], max[1], min_uv[0], max_uv[1]);
    [a, b, c, a, c, d]
}

/// A straight colour as bytes.
pub fn rgba8(c: [f32; 4]) -> [u8; 4] {
    c.map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn point(x: f32, y: f32, z: f32, half: f32) -> PointInstance {
        PointInstance {
            pos: [x, y, z],
            half_size_m: half,
            colour: [1, 2, 3, 255],
            building: 0,
        }
    }

    #[test]
    fn morton_interleaves_the_axes() {
        assert_eq!(morton3([1, 0, 0]), 0b001);
        assert_eq!(morton3([0, 1, 0]), 0b010);
        assert_eq!(morton3([0, 0, 1]), 0b100);
        assert_eq!(morton3([3, 0, 0]), 0b001_001);
        assert_eq!(morton3([1023, 1023, 1023]), (1 << 30) - 1);
    }

    #[test]
    fn clusters_cover_every_point_and_bound_them() {
        // Two far-apart walls, interleaved in the input as a panorama's
        // rows interleave what they see.
        let pts: Vec<PointInstance> = (0..1000)
            .map(|i| {
                let t = (i / 2) as f32 * 0.05;
                if i % 2 == 0 {
                    point(t, 10.0, 1.0, 0.03)
                } else {
                    point(-t, -40.0, 2.0, 0.2)
                }
            })
            .collect();
        let s = PointSet::spatial(7, pts.clone());
        assert_eq!(s.points.len(), 1000);
        let mut a: Vec<[u32; 3]> = pts.iter().map(|p| p.pos.map(f32::to_bits)).collect();
        let mut b: Vec<[u32; 3]> = s.points.iter().map(|p| p.pos.map(f32::to_bits)).collect();
        a.sort();
        b.sort();
        assert_eq!(a, b, "the same points, reordered");
        let mut next = 0;
        for c in s.clusters.iter() {
            assert_eq!(c.start, next);
            assert!(c.end > c.start && (c.end - c.start) as usize <= CLUSTER_POINTS);
            next = c.end;
            for p in &s.points[c.start as usize..c.end as usize] {
                for k in 0..3 {
                    assert!(c.min_enu[k] <= p.pos[k] && p.pos[k] <= c.max_enu[k]);
                }
                assert!(p.half_size_m <= c.max_half_size_m);
            }
            // Ordered by cell, no cluster spans both walls (50 m apart).
            assert!(c.max_enu[1] - c.min_enu[1] < 1.0, "{c:?}");
        }
        assert_eq!(next, 1000);
        // In order, a run is cut where the next point is off its box.
        let o = PointSet::in_order(8, pts[..6].to_vec());
        assert_eq!(o.clusters.len(), 6);
        // A row with points 1/32 m apart: 129 points span 4 m.
        let row: Vec<PointInstance> = (0..600)
            .map(|i| point(i as f32 * 0.03125, 0.0, 0.0, 0.1))
            .collect();
        let o = PointSet::in_order(9, row);
        let ends: Vec<u32> = o.clusters.iter().map(|c| c.end).collect();
        assert_eq!(ends, vec![129, 258, 387, 516, 600], "4 m a run");
        let dense: Vec<PointInstance> = (0..600)
            .map(|i| point(i as f32 * 1e-3, 0.0, 0.0, 0.1))
            .collect();
        let ends: Vec<u32> = PointSet::in_order(10, dense)
            .clusters
            .iter()
            .map(|c| c.end)
            .collect();
        assert_eq!(ends, vec![256, 512, 600], "256 points a run");
    }

    #[test]
    fn recolouring_keeps_the_clusters() {
        let s = PointSet::spatial(
            1,
            (0..300).map(|i| point(i as f32, 0.0, 0.0, 0.1)).collect(),
        );
        let r = s.map_points(2, |p| PointInstance {
            colour: [9, 9, 9, 255],
            ..*p
        });
        assert_eq!(r.key, 2);
        assert!(Arc::ptr_eq(&r.clusters, &s.clusters));
        assert!(r.points.iter().all(|p| p.colour == [9, 9, 9, 255]));
        assert!(PointSet::spatial(3, Vec::new()).clusters.is_empty());
    }
}
