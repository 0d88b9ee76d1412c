//! Where on the frame a frame's draws can land: the rectangle of pixels
//! that the depth-tested overlays (the highlight, the arrow, the contour)
//! and the screen-space shapes and text may touch.
//!
//! Takes a [`FrameDraw`] and the screen-space vertices of its text; gives
//! two [`PixelRect`]s ([`OverlayRects`]): the depth-tested overlays', and
//! the screen-space shapes' and text's. On a frame without a background
//! (see-through, or the black of an additive display) nothing outside
//! them differs from the clear colour, so the renderer scissors the
//! silhouettes, the occluders and the depth-tested overlays to the first,
//! the shapes and text to the second, and anti-aliases only inside them:
//! a small arrow costs a small rectangle, not the frame.
//! The bound is conservative: triangles are clipped at the near plane
//! before they are projected, a splat counts its largest screen size, and
//! a margin covers rasterisation and the anti-aliasing's reach.

use super::fxaa::PixelRect;
use super::NEAR_M;
use crate::draw::{FrameDraw, Mesh, PointCluster, PointSet, Vertex2d};
use glam::{Mat4, Vec2, Vec3, Vec4};

/// Pixels added round the bound (rasterisation rounding, FXAA's taps).
const MARGIN_PX: f32 = 3.0;

/// A growing bound in pixels.
#[derive(Debug, Clone, Copy)]
struct Bound {
    min: Vec2,
    max: Vec2,
}

impl Bound {
    fn empty() -> Self {
        Self {
            min: Vec2::splat(f32::INFINITY),
            max: Vec2::splat(f32::NEG_INFINITY),
        }
    }

    fn add(&mut self, p: Vec2, r: f32) {
        if p.is_finite() {
            self.min = self.min.min(p - r);
            self.max = self.max.max(p + r);
        }
    }

    /// Whether it meets `rect`.
    fn meets(&self, rect: PixelRect) -> bool {
        self.max.x >= rect.x0 as f32
            && self.min.x <= rect.x1 as f32
            && self.max.y >= rect.y0 as f32
            && self.min.y <= rect.y1 as f32
    }

    fn rect(&self, w: u32, h: u32) -> Option<PixelRect> {
        if !(self.min.x <= self.max.x && self.min.y <= self.max.y) {
            return None;
        }
        let lo = (self.min - MARGIN_PX).floor().max(Vec2::ZERO);
        let hi = (self.max + MARGIN_PX)
            .ceil()
            .min(Vec2::new(w as f32, h as f32));
        let r = PixelRect {
            x0: lo.x as u32,
            y0: lo.y as u32,
            x1: hi.x.max(0.0) as u32,
            y1: hi.y.max(0.0) as u32,
        };
        (!r.is_empty()).then_some(r)
    }
}

/// The frame's projection: clip from world, and the viewport; what the
/// renderer culls with ([`Projection::box_reaches`],
/// [`Projection::runs`]).
pub(crate) struct Projection {
    clip_from_world: Mat4,
    size: Vec2,
    focal_px: f32,
    point_scale: f32,
    /// The frame's ground ([`FrameDraw::ground_plane`]), which lifts the
    /// meshes on it.
    pub(crate) ground_plane: [f32; 3],
}

impl Projection {
    fn pixel(&self, clip: Vec4) -> Vec2 {
        let ndc = clip.truncate().truncate() / clip.w;
        Vec2::new(0.5 * (ndc.x + 1.0), 0.5 * (1.0 - ndc.y)) * self.size
    }

    /// Adds a triangle, clipped at the near plane.
    fn triangle(&self, b: &mut Bound, c: [Vec4; 3]) {
        let near = NEAR_M as f32;
        if c.iter().all(|v| v.w >= near) {
            for v in c {
                b.add(self.pixel(v), 0.0);
            }
            return;
        }
        // Sutherland-Hodgman against w = near.
        for i in 0..3 {
            let (p, q) = (c[i], c[(i + 1) % 3]);
            if p.w >= near {
                b.add(self.pixel(p), 0.0);
            }
            if (p.w >= near) != (q.w >= near) {
                let t = (near - p.w) / (q.w - p.w);
                b.add(self.pixel(p + (q - p) * t), 0.0);
            }
        }
    }

    fn mesh(&self, b: &mut Bound, m: &Mesh) {
        let clip: Vec<Vec4> = m
            .vertices
            .iter()
            .map(|v| {
                let p = crate::draw::VertexPosition::pos_on(v, self.ground_plane);
                self.clip_from_world * Vec3::from(p).extend(1.0)
            })
            .collect();
        for t in m.indices.chunks_exact(3) {
            let get = |i: u32| clip.get(i as usize).copied();
            if let (Some(a), Some(bb), Some(c)) = (get(t[0]), get(t[1]), get(t[2])) {
                self.triangle(b, [a, bb, c]);
            }
        }
    }

    /// The pixels a cluster's splats can reach: its box grown by its
    /// largest splat (a splat of half-size h at depth d spans h f / d
    /// pixels about its centre, as the box's corners h further out do),
    /// clipped at the near plane, plus the shader's least half-size of
    /// half a pixel. `None` when all of it is behind the near plane.
    fn cluster(&self, c: &PointCluster) -> Option<Bound> {
        let grow = c.max_half_size_m * self.point_scale;
        self.box_bound(Vec3::from(c.min_enu) - grow, Vec3::from(c.max_enu) + grow)
    }

    /// The pixels a box (smallest and largest corner, ENU metres) can
    /// reach: its corners in front of the near plane and its edges' crossings
    /// of it, projected, plus a pixel.
    fn box_bound(&self, lo: Vec3, hi: Vec3) -> Option<Bound> {
        if !(lo.is_finite() && hi.is_finite()) {
            return None;
        }
        let corner = |i: usize| {
            let p = Vec3::new(
                if i & 1 == 0 { lo.x } else { hi.x },
                if i & 2 == 0 { lo.y } else { hi.y },
                if i & 4 == 0 { lo.z } else { hi.z },
            );
            self.clip_from_world * p.extend(1.0)
        };
        let clip: [Vec4; 8] = std::array::from_fn(corner);
        let near = NEAR_M as f32;
        let mut b = Bound::empty();
        for (i, &p) in clip.iter().enumerate() {
            if p.w >= near {
                b.add(self.pixel(p), 1.0);
            }
            // The box's edges from this corner (to the corners one bit
            // up) where they cross the near plane.
            for bit in [1, 2, 4] {
                if i & bit == 0 {
                    let q = clip[i | bit];
                    if (p.w >= near) != (q.w >= near) {
                        let t = (near - p.w) / (q.w - p.w);
                        b.add(self.pixel(p + (q - p) * t), 1.0);
                    }
                }
            }
        }
        (b.min.x <= b.max.x).then_some(b)
    }

    /// Whether triangles within a box (smallest and largest corner, ENU
    /// metres) can reach `rect`.
    pub(crate) fn box_reaches(&self, bounds_enu: ([f32; 3], [f32; 3]), rect: PixelRect) -> bool {
        self.box_bound(Vec3::from(bounds_enu.0), Vec3::from(bounds_enu.1))
            .is_some_and(|b| b.meets(rect))
    }

    /// The runs of `set`'s points (index ranges into them) whose splats
    /// can reach `rect`: its [`PointCluster`]s that can, neighbours joined.
    /// The renderer draws only these; the cull is conservative (see
    /// [`Projection::cluster`]).
    pub(crate) fn runs(&self, set: &PointSet, rect: PixelRect) -> Vec<std::ops::Range<u32>> {
        let mut runs: Vec<std::ops::Range<u32>> = Vec::new();
        for c in set.clusters.iter() {
            if !self.cluster(c).is_some_and(|b| b.meets(rect)) {
                continue;
            }
            match runs.last_mut() {
                Some(r) if r.end == c.start => r.end = c.end,
                _ => runs.push(c.start..c.end),
            }
        }
        runs
    }

    /// Adds splats as the points shader sizes them (`shaders/points.wgsl`),
    /// of the clusters that reach the frame.
    fn points(&self, b: &mut Bound, set: &PointSet) {
        let frame = PixelRect {
            x0: 0,
            y0: 0,
            x1: self.size.x as u32,
            y1: self.size.y as u32,
        };
        let runs = self.runs(set, frame);
        for p in runs.into_iter().flat_map(|r| {
            set.points
                .get(r.start as usize..r.end as usize)
                .unwrap_or(&[])
        }) {
            let clip = self.clip_from_world * Vec3::from(p.pos).extend(1.0);
            if clip.w <= 0.0 {
                continue;
            }
            let half_px = (p.half_size_m * self.focal_px / clip.w.max(0.05) * self.point_scale)
                .clamp(0.5, 96.0);
            b.add(self.pixel(clip), half_px);
        }
    }
}

/// Whether the frame's background covers it: an image, or the virtual
/// view's coloured cloud and meshes (then every pixel may differ from the
/// clear colour).
pub fn background_covers(draw: &FrameDraw) -> bool {
    draw.background_image.is_some()
        || draw.colour_under.iter().any(|m| !m.is_empty())
        || draw.colour_meshes.iter().any(|m| !m.is_empty())
        || draw.colour_points.iter().any(|s| !s.points.is_empty())
        || draw.flat_points.iter().any(|s| !s.points.is_empty())
}

/// Where a frame's overlays may touch, on a `w` x `h` frame: each `None`
/// when that kind draws nothing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct OverlayRects {
    /// The depth-tested overlays (the highlight, solid and overlay meshes):
    /// where the silhouettes and occluders matter.
    pub depth: Option<PixelRect>,
    /// The screen-space shapes and text, drawn over everything.
    pub screen: Option<PixelRect>,
}

impl OverlayRects {
    /// The pixels of both (overlaps counted once).
    pub fn area(&self) -> u64 {
        let a = |r: Option<PixelRect>| r.map_or(0, |r| r.area());
        let both = match (self.depth, self.screen) {
            (Some(d), Some(s)) => d.intersect(&s).map_or(0, |r| r.area()),
            _ => 0,
        };
        a(self.depth) + a(self.screen) - both
    }

    /// Both, as a list.
    pub fn list(&self) -> Vec<PixelRect> {
        self.depth.into_iter().chain(self.screen).collect()
    }
}

impl Projection {
    /// `draw`'s camera on a `w` x `h` frame.
    pub(crate) fn of(draw: &FrameDraw, w: u32, h: u32) -> Self {
        Self {
            clip_from_world: draw.camera.clip_from_world(NEAR_M).as_mat4(),
            size: Vec2::new(w as f32, h as f32),
            focal_px: draw.camera.intrinsics.fx as f32,
            point_scale: draw.point_scale,
            ground_plane: draw.ground_plane,
        }
    }
}

/// The rectangles the overlays of `draw` and `text` (its screen-space
/// vertices) may touch ([`OverlayRects`]).
pub fn overlay_rects(draw: &FrameDraw, text: &[Vertex2d], w: u32, h: u32) -> OverlayRects {
    let p = Projection::of(draw, w, h);
    let mut b = Bound::empty();
    for m in draw
        .highlight_meshes
        .iter()
        .chain(&draw.solid_meshes)
        .chain(&draw.ghost_meshes)
        .chain(&draw.overlay_meshes)
    {
        p.mesh(&mut b, m);
    }
    for s in &draw.highlight_points {
        p.points(&mut b, s);
    }
    let mut screen = Bound::empty();
    for v in draw.shapes.iter().chain(text) {
        screen.add(Vec2::from(v.pos_px), 0.0);
    }
    OverlayRects {
        depth: b.rect(w, h),
        screen: screen.rect(w, h),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{Camera, DisplayProfile, Eye};
    use crate::draw::MeshVertex;
    use crate::pose::Pose;
    use std::sync::Arc;

    fn draw_looking_north() -> FrameDraw {
        // At the origin, 1.6 m up, looking north, level.
        let pose = Pose::from_angles(0.0, glam::DVec2::ZERO, 1.6, 0.0, 0.0, 0.0);
        let k = DisplayProfile::MoverioBt300.intrinsics();
        FrameDraw::new(Camera::new(&pose, k, Eye::Mono, 0.063))
    }

    fn tri(a: [f32; 3], b: [f32; 3], c: [f32; 3]) -> Mesh {
        let v = |pos| MeshVertex::new(pos, [255; 4]);
        Mesh {
            key: None,
            vertices: Arc::new(vec![v(a), v(b), v(c)]),
            indices: Arc::new(vec![0, 1, 2]),
            closed: false,
        }
    }

    #[test]
    fn nothing_drawn_no_rect() {
        assert_eq!(
            overlay_rects(&draw_looking_north(), &[], 1280, 720),
            OverlayRects::default()
        );
    }

    fn depth_rect(d: &FrameDraw) -> Option<PixelRect> {
        let r = overlay_rects(d, &[], 1280, 720);
        assert_eq!(r.screen, None);
        r.depth
    }

    #[test]
    fn a_triangle_ahead_projects_where_the_camera_puts_it() {
        let mut d = draw_looking_north();
        // 10 m ahead, 1 m either side, at eye height and 1 m above it.
        d.overlay_meshes
            .push(tri([-1.0, 10.0, 1.6], [1.0, 10.0, 1.6], [0.0, 10.0, 2.6]));
        let r = depth_rect(&d).unwrap();
        let k = d.camera.intrinsics;
        // x: cx +- fx / 10, y: from cy - fy / 10 to cy, plus the margin.
        let (dx, dy) = (k.fx / 10.0, k.fy / 10.0);
        let near = |got: u32, want: f64| (got as f64 - want).abs() <= MARGIN_PX as f64 + 1.0;
        assert!(near(r.x0, k.cx - dx), "{r:?}");
        assert!(near(r.x1, k.cx + dx), "{r:?}");
        assert!(near(r.y0, k.cy - dy), "{r:?}");
        assert!(near(r.y1, k.cy), "{r:?}");
    }

    #[test]
    fn a_triangle_reaching_behind_is_clipped_not_dropped() {
        let mut d = draw_looking_north();
        // A sliver on the ground from 5 m behind to 50 m ahead: its part
        // in front runs from the bottom of the frame up to its tip, fy *
        // 1.6 / 50 pixels below the horizon.
        d.overlay_meshes
            .push(tri([-0.5, -5.0, 0.0], [0.5, -5.0, 0.0], [0.0, 50.0, 0.0]));
        let r = depth_rect(&d).unwrap();
        assert_eq!(r.y1, 720, "{r:?}");
        let k = d.camera.intrinsics;
        let tip = k.cy + k.fy * 1.6 / 50.0;
        assert!(
            (r.y0 as f64 - tip).abs() <= MARGIN_PX as f64 + 1.0,
            "{r:?}, tip {tip}"
        );
        // Wholly behind: nothing.
        let mut d = draw_looking_north();
        d.overlay_meshes
            .push(tri([-1.0, -5.0, 0.0], [1.0, -5.0, 0.0], [0.0, -6.0, 0.0]));
        assert_eq!(depth_rect(&d), None);
    }

    #[test]
    fn shapes_and_text_count_and_the_rect_is_clamped() {
        let mut d = draw_looking_north();
        let v = |x: f32, y: f32| Vertex2d {
            pos_px: [x, y],
            uv: [0.0; 2],
            colour: [255; 4],
        };
        d.shapes = vec![v(100.0, 50.0), v(200.0, 50.0), v(150.0, 80.0)];
        let text = [v(-20.0, 700.0), v(30.0, 760.0)];
        let r = overlay_rects(&d, &text, 1280, 720);
        assert_eq!(r.depth, None);
        let want = PixelRect {
            x0: 0,
            y0: 47,
            x1: 203,
            y1: 720,
        };
        assert_eq!(r.screen, Some(want));
        assert_eq!(r.area(), want.area());
    }
    fn splat(x: f32, y: f32, z: f32, half: f32) -> crate::draw::PointInstance {
        crate::draw::PointInstance {
            pos: [x, y, z],
            half_size_m: half,
            colour: [255; 4],
            building: 0,
        }
    }

    /// A wall of points `across_m` wide, `y_m` north of the camera,
    /// centred `x_m` east of it.
    fn wall(x_m: f32, y_m: f32, across_m: f32) -> Vec<crate::draw::PointInstance> {
        (0..400)
            .map(|i| splat(x_m + across_m * (i as f32 / 399.0 - 0.5), y_m, 1.6, 0.05))
            .collect()
    }

    #[test]
    fn clusters_are_culled_outside_the_view_and_the_rect() {
        let d = draw_looking_north();
        let k = d.camera.intrinsics;
        let full = PixelRect::full(1280, 720);
        // Ahead, behind, and 10 m ahead but 30 m to the east (a half
        // field of view of atan(640 / fx) is about 12 degrees).
        let ahead = PointSet::spatial(1, wall(0.0, 10.0, 2.0));
        let behind = PointSet::spatial(2, wall(0.0, -10.0, 2.0));
        let aside = PointSet::spatial(3, wall(30.0, 10.0, 2.0));
        let view = Projection::of(&d, 1280, 720);
        assert_eq!(
            view.runs(&ahead, full),
            vec![0..400],
            "all of the wall ahead"
        );
        assert!(view.runs(&behind, full).is_empty());
        assert!(view.runs(&aside, full).is_empty());
        // The wall ahead spans cx +- fx / 10 (+- the splats): a rect left of
        // it misses it, one over its left end takes only the runs there.
        let left = PixelRect {
            x0: 0,
            y0: 0,
            x1: (k.cx - k.fx / 10.0 - k.fx * 0.05 / 10.0 - 4.0) as u32,
            y1: 720,
        };
        assert!(view.runs(&ahead, left).is_empty());
        let over_left_end = PixelRect {
            x1: (k.cx - k.fx / 20.0) as u32,
            ..left
        };
        let some = view.runs(&ahead, over_left_end);
        let drawn: u32 = some.iter().map(|r| r.end - r.start).sum();
        assert!(drawn > 0 && drawn < 400, "{some:?}");
    }

    #[test]
    fn a_cluster_round_the_camera_is_kept() {
        // A ring of points 1.5 m round the camera at eye height: its box
        // holds the camera (corners behind the near plane), and its front
        // is seen (the ring at the feet would be below the view: the
        // display's vertical field of view is about 13 degrees).
        let d = draw_looking_north();
        let view = Projection::of(&d, 1280, 720);
        let ring = |key: u64, z: f32| {
            let points = (0..200)
                .map(|i| {
                    let a = i as f32 / 200.0 * std::f32::consts::TAU;
                    splat(1.5 * a.sin(), 1.5 * a.cos(), z, 0.02)
                })
                .collect();
            PointSet::in_order(key, points)
        };
        let eye = ring(1, 1.6);
        assert_eq!(eye.clusters.len(), 1);
        let full = PixelRect::full(1280, 720);
        assert_eq!(view.runs(&eye, full), vec![0..200]);
        // At the feet, it is below the view.
        let feet = view.runs(&ring(2, 0.0), full);
        assert!(feet.is_empty(), "{feet:?}");
    }
}
