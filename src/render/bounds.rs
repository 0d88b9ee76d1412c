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
use crate::draw::{FrameDraw, Mesh, PointSet, Vertex2d};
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

/// The frame's projection: clip from world, and the viewport.
struct Projection {
    clip_from_world: Mat4,
    size: Vec2,
    focal_px: f32,
    point_scale: f32,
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
            .map(|v| self.clip_from_world * Vec3::from(v.pos).extend(1.0))
            .collect();
        for t in m.indices.chunks_exact(3) {
            let get = |i: u32| clip.get(i as usize).copied();
            if let (Some(a), Some(bb), Some(c)) = (get(t[0]), get(t[1]), get(t[2])) {
                self.triangle(b, [a, bb, c]);
            }
        }
    }

    /// Adds splats as the points shader sizes them (`shaders/points.wgsl`).
    fn points(&self, b: &mut Bound, set: &PointSet) {
        for p in set.points.iter() {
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

/// The rectangles the overlays of `draw` and `text` (its screen-space
/// vertices) may touch ([`OverlayRects`]).
pub fn overlay_rects(draw: &FrameDraw, text: &[Vertex2d], w: u32, h: u32) -> OverlayRects {
    let k = draw.camera.intrinsics;
    let p = Projection {
        clip_from_world: draw.camera.clip_from_world(NEAR_M).as_mat4(),
        size: Vec2::new(w as f32, h as f32),
        focal_px: k.fx as f32,
        point_scale: draw.point_scale,
    };
    let mut b = Bound::empty();
    for m in draw
        .highlight_meshes
        .iter()
        .chain(&draw.solid_meshes)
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
        let v = |pos| MeshVertex {
            pos,
            colour: [255; 4],
        };
        Mesh {
            key: None,
            vertices: Arc::new(vec![v(a), v(b), v(c)]),
            indices: Arc::new(vec![0, 1, 2]),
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
}
