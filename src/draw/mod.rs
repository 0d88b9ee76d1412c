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
    /// Position, ENU metres.
    pub pos: [f32; 3],
    /// Colour, straight RGBA.
    pub colour: [u8; 4],
}

const _: () = assert!(std::mem::size_of::<MeshVertex>() == 16);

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
    /// Position, ENU metres.
    pub pos: [f32; 3],
    /// The building's index in the map plus one (0: none).
    pub building: u32,
}

const _: () = assert!(std::mem::size_of::<SilhouetteVertex>() == 16);

/// Buildings' silhouettes as triangles.
pub type SilhouetteMesh = TriangleMesh<SilhouetteVertex>;

/// A set of point splats; `key` names it for the GPU cache (the same key
/// must mean the same points).
#[derive(Debug, Clone)]
pub struct PointSet {
    /// Cache key.
    pub key: u64,
    /// The points.
    pub points: Arc<Vec<PointInstance>>,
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
}

/// A mesh with a colour per vertex (the mesh pipeline's).
pub type Mesh = TriangleMesh<MeshVertex>;

impl<V> Default for TriangleMesh<V> {
    fn default() -> Self {
        Self {
            key: None,
            vertices: Arc::default(),
            indices: Arc::default(),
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
    /// Highlighted surfaces: their depth first, then their colour where
    /// they are the nearest surface.
    pub highlight_points: Vec<PointSet>,
    /// See `highlight_points`.
    pub highlight_meshes: Vec<Mesh>,
    /// The highlight's fill alpha is multiplied by this, 0..1 (its bound
    /// on how much of the street it hides).
    pub highlight_alpha: f32,
    /// Blended meshes, depth tested and written (solid overlays: the
    /// raised turn arrow), drawn before `overlay_meshes`.
    pub solid_meshes: Vec<Mesh>,
    /// Blended, depth-tested meshes (the ground arrow, the contour).
    pub overlay_meshes: Vec<Mesh>,
    /// Screen-space triangles (pixels), untextured.
    pub shapes: Vec<Vertex2d>,
    /// Text.
    pub texts: Vec<TextItem>,
}

impl FrameDraw {
    /// An empty frame for a camera, cleared transparent.
    pub fn new(camera: Camera) -> Self {
        Self {
            camera,
            clear: [0.0; 4],
            background_image: None,
            point_scale: 1.0,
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
            highlight_alpha: 1.0,
            solid_meshes: Vec::new(),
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
        d.silhouettes = self.silhouettes.clone();
        d.occluder_points = self.occluder_points.clone();
        d.occluder_points.extend(self.colour_points.iter().cloned());
        d.occluder_meshes = self.occluder_meshes.clone();
        d.occluder_meshes.extend(self.colour_meshes.iter().cloned());
        d.occluder_meshes_behind = self.occluder_meshes_behind.clone();
        d.highlight_points = self.highlight_points.clone();
        d.highlight_meshes = self.highlight_meshes.clone();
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
