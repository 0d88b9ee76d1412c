//! A frame's draw data made ready for the passes: its buffers uploaded,
//! and what each group of the frame pass draws cut to where that group can
//! reach.
//!
//! Takes a [`FrameDraw`]; gives a [`Prepared`] frame:
//! - the static buffers (a panorama's cloud, a tile of buildings) in the
//!   renderer's caches, keyed by the caller, and those not drawn for
//!   [`CACHE_KEEP_FRAMES`] dropped; the frame's own meshes, shapes, text
//!   and background uploaded for this frame;
//! - where each kind of group may draw ([`Clips`]): the whole frame under a
//!   background, else the overlays' rectangles;
//! - of each point set the runs of points, and of each mesh list the
//!   meshes, that can reach there ([`PointRuns`], [`MeshRefs`]);
//! - how the highlight is filled: straight on a see-through frame, else a
//!   quad over the stencil's marks.

use std::collections::HashMap;
use std::ops::Range;

use super::atlas::TextDraw;
use super::bounds::{self, OverlayRects, Projection};
use super::fxaa::PixelRect;
use super::upload::{buffer, texture_from_image};
use super::{
    quad, rgba8, FrameDraw, Mesh, PointSet, RenderContext, Renderer, TriangleMesh,
    CACHE_KEEP_FRAMES,
};

/// Where a mesh is: in a cache under its key, or at its index in this
/// frame's transient ones ([`gpu_mesh`]).
pub(super) type MeshRef = (Option<u64>, usize);

/// A list of triangles on the GPU.
pub(super) struct GpuMesh {
    pub(super) vertices: wgpu::Buffer,
    pub(super) indices: wgpu::Buffer,
    pub(super) count: u32,
    /// A closed solid: drawn one-sided where the pipeline may.
    pub(super) closed: bool,
    /// The box of its vertices as stored (ENU metres): smallest and
    /// largest corner.
    pub(super) bounds_enu: ([f32; 3], [f32; 3]),
    /// The box of where its vertices on the ground stand (their
    /// [`crate::draw::VertexPosition::ground`] points), if any do.
    pub(super) ground_xy: Option<([f32; 2], [f32; 2])>,
}

impl GpuMesh {
    /// Its box on the frame's ground `plane` ([`FrameDraw::ground_plane`]):
    /// the stored box with its heights moved by the least and the most the
    /// plane lifts a vertex on the ground (a plane's extremes over a box
    /// are at its corners), and by nothing for the others.
    pub(super) fn bounds_on(&self, plane: [f32; 3]) -> ([f32; 3], [f32; 3]) {
        let (mut lo, mut hi) = self.bounds_enu;
        if let Some((g0, g1)) = self.ground_xy {
            let lifts = [
                [g0[0], g0[1]],
                [g1[0], g0[1]],
                [g0[0], g1[1]],
                [g1[0], g1[1]],
            ]
            .map(|[x, y]| plane[0] * x + plane[1] * y + plane[2]);
            let least = lifts.iter().copied().fold(0.0f32, f32::min);
            let most = lifts.iter().copied().fold(0.0f32, f32::max);
            lo[2] += least;
            hi[2] += most;
        }
        (lo, hi)
    }
}

/// Where [`Renderer::triangle_refs`] put a list: in `cache` under its key,
/// or at its index in this frame's `transient` ones.
pub(super) fn gpu_mesh<'a>(
    cache: &'a HashMap<u64, GpuMesh>,
    transient: &'a [GpuMesh],
    r: &MeshRef,
) -> &'a GpuMesh {
    match r.0 {
        Some(key) => &cache[&key],
        None => &transient[r.1],
    }
}

/// A point set on the GPU.
pub(super) struct GpuPoints {
    pub(super) buffer: wgpu::Buffer,
    pub(super) count: u32,
}

/// Where a group of the frame pass may draw on a frame without a
/// background ([`bounds::OverlayRects`]).
#[derive(Debug, Clone, Copy)]
pub(super) enum Clip {
    /// The whole frame.
    Frame,
    /// The depth-tested overlays' rectangle.
    Depth,
    /// The screen-space shapes' and text's rectangle.
    Screen,
}

/// Where each kind of group may draw: the whole frame when a background
/// covers it; without one ("windowed"), nothing outside the overlays'
/// rectangles differs from the clear colour, so the groups are scissored
/// to theirs, and each skipped without one.
pub(super) struct Clips {
    /// The whole frame.
    pub(super) full: PixelRect,
    /// No background: the frame is its clear colour outside the overlays.
    pub(super) windowed: bool,
    /// The overlays' rectangles.
    pub(super) rects: OverlayRects,
}

impl Clips {
    /// Where a group of `kind` draws; `None`: nowhere.
    pub(super) fn rect(&self, kind: Clip) -> Option<PixelRect> {
        match (self.windowed, kind) {
            (false, _) | (true, Clip::Frame) => Some(self.full),
            (true, Clip::Depth) => self.rects.depth,
            (true, Clip::Screen) => self.rects.screen,
        }
    }
}

/// Where each of the frame's mesh lists is, cut to the meshes whose box
/// can reach where their group draws.
pub(super) struct MeshRefs {
    pub(super) under: Vec<MeshRef>,
    pub(super) colour: Vec<MeshRef>,
    pub(super) occluder: Vec<MeshRef>,
    pub(super) behind: Vec<MeshRef>,
    pub(super) highlight: Vec<MeshRef>,
    pub(super) solid: Vec<MeshRef>,
    pub(super) ghost: Vec<MeshRef>,
    pub(super) overlay: Vec<MeshRef>,
    /// In the silhouette cache.
    pub(super) silhouettes: Vec<MeshRef>,
}

/// Of each point set, the runs of its points that can reach where its
/// group draws.
pub(super) struct PointRuns {
    pub(super) flat: Vec<Vec<Range<u32>>>,
    pub(super) colour: Vec<Vec<Range<u32>>>,
    pub(super) occluder: Vec<Vec<Range<u32>>>,
    pub(super) highlight: Vec<Vec<Range<u32>>>,
}

impl PointRuns {
    /// The runs of `draw`'s point sets seen by `view` within `clips`.
    fn of(draw: &FrameDraw, view: &Projection, clips: &Clips) -> Self {
        let runs_in = |sets: &[PointSet], kind: Clip| match clips.rect(kind) {
            Some(rect) => sets.iter().map(|s| view.runs(s, rect)).collect(),
            None => vec![Vec::new(); sets.len()],
        };
        Self {
            flat: runs_in(&draw.flat_points, Clip::Frame),
            colour: runs_in(&draw.colour_points, Clip::Frame),
            occluder: runs_in(&draw.occluder_points, Clip::Depth),
            highlight: runs_in(&draw.highlight_points, Clip::Depth),
        }
    }

    /// Splats drawn, over all of them.
    fn count(&self) -> u64 {
        [&self.flat, &self.colour, &self.occluder, &self.highlight]
            .iter()
            .flat_map(|l| l.iter().flatten())
            .map(|r| u64::from(r.end - r.start))
            .sum()
    }
}

/// A frame ready for the passes.
pub(super) struct Prepared<'d> {
    /// What is drawn.
    pub(super) draw: &'d FrameDraw,
    /// Where each kind of group may draw.
    pub(super) clips: Clips,
    /// This frame's uploaded meshes ([`MeshRef`]s without a key).
    pub(super) transient: Vec<GpuMesh>,
    pub(super) meshes: MeshRefs,
    pub(super) runs: PointRuns,
    /// The highlight's surfaces write its fill straight (a frame cleared
    /// transparent with nothing under the overlays: what marking the
    /// stencil and filling the marked samples would leave, in one draw).
    pub(super) highlight_direct: bool,
    /// Else its fill: a quad over where the depth-tested layers may draw,
    /// kept to the marked samples by the stencil.
    pub(super) fill: Option<wgpu::Buffer>,
    /// The background image's bind group and quad.
    pub(super) background: Option<(wgpu::BindGroup, wgpu::Buffer)>,
    /// The screen-space shapes and their vertex count.
    pub(super) shapes: Option<(wgpu::Buffer, u32)>,
    pub(super) text: Option<TextDraw>,
}

impl Prepared<'_> {
    /// Splats drawn: the points of the clusters that could reach where
    /// their group draws.
    pub(super) fn points_drawn(&self) -> u64 {
        self.runs.count()
    }

    /// Pixels the overlays may touch (the frame's with a background).
    pub(super) fn overlay_px(&self) -> u64 {
        if self.clips.windowed {
            self.clips.rects.area()
        } else {
            self.clips.full.area()
        }
    }

    /// Whether a splat that reads the silhouettes is drawn (only the
    /// occluders' and highlight's do): else their pass is skipped.
    pub(super) fn clipped_splats(&self) -> bool {
        self.runs
            .occluder
            .iter()
            .chain(&self.runs.highlight)
            .any(|r| !r.is_empty())
    }
}

impl Renderer {
    /// Uploads what `draw` needs and cuts it to what can be seen on a
    /// `w` x `h` frame.
    pub(super) fn prepare<'d>(&mut self, draw: &'d FrameDraw, (w, h): (u32, u32)) -> Prepared<'d> {
        self.frames += 1;
        self.stamp_and_evict(draw);
        for set in draw.point_sets() {
            self.points_buffer(set);
        }
        let mut transient = Vec::new();
        let uploaded = self.upload_meshes(draw, &mut transient);
        let shapes = (!draw.shapes.is_empty()).then(|| {
            let b = buffer(
                &self.ctx.device,
                "shapes",
                bytemuck::cast_slice(&draw.shapes),
                wgpu::BufferUsages::VERTEX,
            );
            (b, draw.shapes.len() as u32)
        });
        let text = self.text_draw(draw);
        let text_vertices = text.as_ref().map_or(&[][..], |t| &t.vertices);
        let clips = Clips {
            full: PixelRect::full(w, h),
            windowed: !bounds::background_covers(draw),
            rects: bounds::overlay_rects(draw, text_vertices, w, h),
        };
        let view = Projection::of(draw, w, h);
        let meshes = self.cull_meshes(uploaded, &view, &clips, &transient);
        let runs = PointRuns::of(draw, &view, &clips);
        let highlight_direct = clips.windowed && draw.clear == [0.0; 4];
        let highlighted =
            !meshes.highlight.is_empty() || runs.highlight.iter().any(|r| !r.is_empty());
        let fill = match clips.rect(Clip::Depth) {
            Some(r) if !highlight_direct && highlighted => {
                Some(highlight_fill(&self.ctx, r, draw.highlight_colour))
            }
            _ => None,
        };
        let background = draw.background_image.as_ref().map(|img| {
            let view = texture_from_image(&self.ctx, img, "background");
            let bind = self.overlay.bind(&self.ctx.device, &view);
            (bind, full_frame_quad(&self.ctx, w, h))
        });
        Prepared {
            draw,
            clips,
            transient,
            meshes,
            runs,
            highlight_direct,
            fill,
            background,
            shapes,
            text,
        }
    }

    /// Uploads `draw`'s mesh lists: keyed ones into the caches (once),
    /// the rest into `transient`.
    fn upload_meshes(&mut self, draw: &FrameDraw, transient: &mut Vec<GpuMesh>) -> MeshRefs {
        let device = &self.ctx.device;
        let mut refs =
            |list: &[Mesh]| Self::triangle_refs(device, list, &mut self.mesh_cache, transient);
        MeshRefs {
            under: refs(&draw.colour_under),
            colour: refs(&draw.colour_meshes),
            occluder: refs(&draw.occluder_meshes),
            behind: refs(&draw.occluder_meshes_behind),
            highlight: refs(&draw.highlight_meshes),
            solid: refs(&draw.solid_meshes),
            ghost: refs(&draw.ghost_meshes),
            overlay: refs(&draw.overlay_meshes),
            silhouettes: Self::triangle_refs(
                device,
                &draw.silhouettes,
                &mut self.silhouette_cache,
                transient,
            ),
        }
    }

    /// Of each list of meshes, those whose box can reach where its group
    /// draws.
    fn cull_meshes(
        &self,
        m: MeshRefs,
        view: &Projection,
        clips: &Clips,
        transient: &[GpuMesh],
    ) -> MeshRefs {
        let seen = |refs: Vec<MeshRef>, cache: &HashMap<u64, GpuMesh>, kind: Clip| {
            let Some(rect) = clips.rect(kind) else {
                return Vec::new();
            };
            refs.into_iter()
                .filter(|r| {
                    let bounds = gpu_mesh(cache, transient, r).bounds_on(view.ground_plane);
                    view.box_reaches(bounds, rect)
                })
                .collect()
        };
        let meshes = &self.mesh_cache;
        MeshRefs {
            under: seen(m.under, meshes, Clip::Frame),
            colour: seen(m.colour, meshes, Clip::Frame),
            occluder: seen(m.occluder, meshes, Clip::Depth),
            behind: seen(m.behind, meshes, Clip::Depth),
            highlight: seen(m.highlight, meshes, Clip::Depth),
            solid: seen(m.solid, meshes, Clip::Depth),
            ghost: seen(m.ghost, meshes, Clip::Depth),
            overlay: seen(m.overlay, meshes, Clip::Depth),
            silhouettes: seen(m.silhouettes, &self.silhouette_cache, Clip::Depth),
        }
    }

    /// The cached buffer of `set`, uploaded the first time it is seen.
    fn points_buffer<'a>(&'a mut self, set: &PointSet) -> &'a GpuPoints {
        let device = &self.ctx.device;
        self.point_cache
            .entry(set.key)
            .or_insert_with(|| GpuPoints {
                buffer: buffer(
                    device,
                    "points",
                    bytemuck::cast_slice(&set.points),
                    wgpu::BufferUsages::VERTEX,
                ),
                count: set.points.len() as u32,
            })
    }

    /// Marks the keyed buffers `draw` uses as drawn in this frame, and
    /// every [`CACHE_KEEP_FRAMES`] / 4 frames drops the cached ones not
    /// drawn in the last [`CACHE_KEEP_FRAMES`].
    fn stamp_and_evict(&mut self, draw: &FrameDraw) {
        let now = self.frames;
        let points = draw.point_sets().map(|s| s.key);
        let meshes = [
            &draw.colour_under,
            &draw.colour_meshes,
            &draw.occluder_meshes,
            &draw.occluder_meshes_behind,
            &draw.highlight_meshes,
            &draw.solid_meshes,
            &draw.ghost_meshes,
            &draw.overlay_meshes,
        ]
        .into_iter()
        .flatten()
        .filter_map(|m| m.key);
        let silhouettes = draw.silhouettes.iter().filter_map(|m| m.key);
        for key in points.chain(meshes).chain(silhouettes) {
            self.last_drawn.insert(key, now);
        }
        if now % (CACHE_KEEP_FRAMES / 4) == 0 {
            let since = now.saturating_sub(CACHE_KEEP_FRAMES);
            let last = &mut self.last_drawn;
            last.retain(|_, f| *f >= since);
            self.point_cache.retain(|k, _| last.contains_key(k));
            self.mesh_cache.retain(|k, _| last.contains_key(k));
            self.silhouette_cache.retain(|k, _| last.contains_key(k));
        }
    }

    /// Uploads each non-empty list of triangles: a keyed one into `cache`
    /// (once), an unkeyed one into `transient` (this frame); gives where
    /// each is, for [`gpu_mesh`].
    fn triangle_refs<V: bytemuck::Pod + crate::draw::VertexPosition>(
        device: &wgpu::Device,
        list: &[TriangleMesh<V>],
        cache: &mut HashMap<u64, GpuMesh>,
        transient: &mut Vec<GpuMesh>,
    ) -> Vec<MeshRef> {
        let upload = |m: &TriangleMesh<V>| GpuMesh {
            vertices: buffer(
                device,
                "mesh vertices",
                bytemuck::cast_slice(&m.vertices),
                wgpu::BufferUsages::VERTEX,
            ),
            indices: buffer(
                device,
                "mesh indices",
                bytemuck::cast_slice(&m.indices),
                wgpu::BufferUsages::INDEX,
            ),
            count: m.indices.len() as u32,
            closed: m.closed,
            ground_xy: m
                .vertices
                .iter()
                .map(|v| v.ground())
                .filter(|g| g[2] != 0.0)
                .fold(None, |b: Option<([f32; 2], [f32; 2])>, g| {
                    let (lo, hi) = b.unwrap_or(([g[0], g[1]], [g[0], g[1]]));
                    Some((
                        [lo[0].min(g[0]), lo[1].min(g[1])],
                        [hi[0].max(g[0]), hi[1].max(g[1])],
                    ))
                }),
            bounds_enu: m.vertices.iter().fold(
                ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]),
                |(lo, hi), v| {
                    let p = v.pos_enu();
                    (
                        std::array::from_fn(|k| lo[k].min(p[k])),
                        std::array::from_fn(|k| hi[k].max(p[k])),
                    )
                },
            ),
        };
        list.iter()
            .filter(|m| !m.is_empty())
            .map(|m| match m.key {
                Some(key) => {
                    cache.entry(key).or_insert_with(|| upload(m));
                    (Some(key), 0)
                }
                None => {
                    transient.push(upload(m));
                    (None, transient.len() - 1)
                }
            })
            .collect()
    }
}

/// The highlight's fill quad over `r`, in its colour.
fn highlight_fill(ctx: &RenderContext, r: PixelRect, colour: [f32; 4]) -> wgpu::Buffer {
    let verts = quad(
        [r.x0 as f32, r.y0 as f32],
        [r.x1 as f32, r.y1 as f32],
        [0.0, 0.0],
        [1.0, 1.0],
        rgba8(colour),
    );
    buffer(
        &ctx.device,
        "highlight fill",
        bytemuck::cast_slice(&verts),
        wgpu::BufferUsages::VERTEX,
    )
}

/// A white quad over the whole `w` x `h` frame (the background image's).
fn full_frame_quad(ctx: &RenderContext, w: u32, h: u32) -> wgpu::Buffer {
    let verts = quad(
        [0.0, 0.0],
        [w as f32, h as f32],
        [0.0, 0.0],
        [1.0, 1.0],
        [255; 4],
    );
    buffer(
        &ctx.device,
        "background",
        bytemuck::cast_slice(&verts),
        wgpu::BufferUsages::VERTEX,
    )
}
