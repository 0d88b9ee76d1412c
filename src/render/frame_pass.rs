//! The frame pass: everything but the silhouettes, drawn into the frame's
//! (multisampled) colour and depth-stencil targets, in groups: background,
//! cloud, occluders, highlight, overlays, screen.
//!
//! Takes a [`Prepared`] frame; records its groups' draws with the point
//! (`shaders/points.wgsl`), mesh (`shaders/mesh.wgsl`) and screen-space
//! (`shaders/overlay2d.wgsl`) pipelines, each group scissored to where it
//! may draw ([`Clips`]). Normally one pass; a pass a group when profiling
//! ([`runs`]), each after the first loading what the one before stored.

use std::ops::Range;

use super::fxaa::PixelRect;
use super::prepare::{gpu_mesh, Clip, MeshRef, Prepared};
use super::{MeshMode, PointMode, PointSet, Renderer, Targets};

/// One draw of the frame pass.
pub(super) enum Step<'d> {
    Background,
    Meshes(&'d [MeshRef], MeshMode),
    /// Sets, each with the runs of its points to draw.
    Points(&'d [PointSet], &'d [Vec<Range<u32>>], PointMode),
    /// The highlight's fill where its depth pass marked the stencil.
    HighlightFill,
    Shapes,
    Text,
}

/// A group of the frame pass's draws: a name (its pass's, when
/// profiling), where it may draw, its draws in order.
pub(super) struct Group<'p> {
    pub(super) name: &'static str,
    clip: Clip,
    steps: Vec<Step<'p>>,
}

/// The frame pass's draws, in order, in groups.
pub(super) fn groups<'p>(p: &'p Prepared<'_>) -> [Group<'p>; 6] {
    let (d, m, r) = (p.draw, &p.meshes, &p.runs);
    let group = |name, clip, steps| Group { name, clip, steps };
    let highlight = if p.highlight_direct {
        vec![
            Step::Points(&d.highlight_points, &r.highlight, PointMode::Highlight),
            Step::Meshes(&m.highlight, MeshMode::Highlight),
        ]
    } else {
        vec![
            Step::Points(&d.highlight_points, &r.highlight, PointMode::DepthMark),
            Step::Meshes(&m.highlight, MeshMode::DepthMark),
            Step::HighlightFill,
        ]
    };
    [
        group("background", Clip::Frame, vec![Step::Background]),
        group(
            "cloud",
            Clip::Frame,
            vec![
                Step::Meshes(&m.under, MeshMode::Opaque),
                Step::Points(&d.flat_points, &r.flat, PointMode::Flat),
                Step::Points(&d.colour_points, &r.colour, PointMode::Opaque),
                Step::Meshes(&m.colour, MeshMode::Opaque),
            ],
        ),
        group(
            "occluders",
            Clip::Depth,
            vec![
                Step::Points(&d.occluder_points, &r.occluder, PointMode::DepthOnly),
                Step::Meshes(&m.occluder, MeshMode::DepthOnly),
                Step::Meshes(&m.behind, MeshMode::DepthBehind),
            ],
        ),
        group("highlight", Clip::Depth, highlight),
        group(
            "overlays",
            Clip::Depth,
            vec![
                Step::Meshes(&m.ghost, MeshMode::Ghost),
                Step::Meshes(&m.solid, MeshMode::Solid),
                Step::Meshes(&m.overlay, MeshMode::Overlay),
            ],
        ),
        group("screen", Clip::Screen, vec![Step::Shapes, Step::Text]),
    ]
}

/// The groups each frame pass draws: all of them in one, or with
/// profiling one a pass.
pub(super) fn runs(groups: usize, profiling: bool) -> Vec<Range<usize>> {
    if profiling {
        (0..groups).map(|i| i..i + 1).collect()
    } else {
        std::iter::once(0..groups).collect()
    }
}

impl Renderer {
    /// Records a frame pass drawing `groups[run]`. The first pass clears
    /// the targets; the last resolves the multisampled colour into the
    /// frame and lets the rest go; the others store for the next.
    pub(super) fn record_frame_pass(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        targets: &Targets,
        p: &Prepared<'_>,
        groups: &[Group<'_>],
        run: Range<usize>,
    ) {
        let (first, last) = (run.start == 0, run.end == groups.len());
        let multisampled = targets.samples > 1;
        let c = p.draw.clear;
        let keep = if last && multisampled {
            wgpu::StoreOp::Discard
        } else {
            wgpu::StoreOp::Store
        };
        let keep_depth = if last {
            wgpu::StoreOp::Discard
        } else {
            wgpu::StoreOp::Store
        };
        let load_or = |clear| {
            if first {
                wgpu::LoadOp::Clear(clear)
            } else {
                wgpu::LoadOp::Load
            }
        };
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some(groups[run.start].name),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: targets
                    .colour_msaa
                    .as_ref()
                    .unwrap_or(&targets.resolve_view),
                depth_slice: None,
                resolve_target: (last && multisampled).then_some(&targets.resolve_view),
                ops: wgpu::Operations {
                    load: load_or(wgpu::Color {
                        r: (c[0] * c[3]) as f64,
                        g: (c[1] * c[3]) as f64,
                        b: (c[2] * c[3]) as f64,
                        a: c[3] as f64,
                    }),
                    store: keep,
                },
            })],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &targets.depth,
                depth_ops: Some(wgpu::Operations {
                    load: if first {
                        wgpu::LoadOp::Clear(0.0)
                    } else {
                        wgpu::LoadOp::Load
                    },
                    store: keep_depth,
                }),
                stencil_ops: Some(wgpu::Operations {
                    load: if first {
                        wgpu::LoadOp::Clear(0)
                    } else {
                        wgpu::LoadOp::Load
                    },
                    store: keep_depth,
                }),
            }),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_bind_group(0, &self.frame.bind_group, &[]);
        // (A pass runs even with nothing to draw: it clears the frame.)
        for g in &groups[run] {
            let Some(rect) = p.clips.rect(g.clip) else {
                continue;
            };
            set_scissor(&mut pass, rect);
            for step in &g.steps {
                self.draw_step(&mut pass, targets, p, step);
            }
        }
        // The whole frame again before the pass ends: GL resolves the
        // multisampled target with a blit, which the scissor clips.
        set_scissor(&mut pass, p.clips.full);
    }

    fn draw_step(
        &self,
        pass: &mut wgpu::RenderPass<'_>,
        targets: &Targets,
        p: &Prepared<'_>,
        step: &Step<'_>,
    ) {
        match step {
            Step::Background => {
                if let Some((bind, buf)) = &p.background {
                    self.overlay.draw(pass, bind, buf, 6);
                }
            }
            Step::Points(sets, runs, mode) => {
                for (s, runs) in sets.iter().zip(*runs) {
                    let g = &self.point_cache[&s.key];
                    self.points
                        .draw(pass, *mode, &targets.ids_bind, &g.buffer, g.count, runs);
                }
            }
            Step::Meshes(refs, mode) => {
                for r in *refs {
                    let g = gpu_mesh(&self.mesh_cache, &p.transient, r);
                    self.mesh.draw(
                        pass,
                        *mode,
                        g.closed && p.draw.one_sided,
                        &g.vertices,
                        &g.indices,
                        g.count,
                    );
                }
            }
            Step::HighlightFill => {
                if let Some(buf) = &p.fill {
                    self.overlay.draw_fill(pass, &self.white, buf, 6);
                }
            }
            Step::Shapes => {
                if let Some((buf, n)) = &p.shapes {
                    self.overlay.draw(pass, &self.white, buf, *n);
                }
            }
            Step::Text => {
                if let Some(t) = &p.text {
                    let n = t.vertices.len() as u32;
                    self.overlay.draw(pass, &t.bind, &t.buffer, n);
                }
            }
        }
    }
}

/// Scissors a pass to `r`.
pub(super) fn set_scissor(pass: &mut wgpu::RenderPass<'_>, r: PixelRect) {
    pass.set_scissor_rect(r.x0, r.y0, r.x1 - r.x0, r.y1 - r.y0);
}
