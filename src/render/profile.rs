//! Where a frame's time went: the timings [`super::Renderer::render_into`]
//! gives, and the profiler that wraps each pass.
//!
//! With profiling on ([`super::Renderer::set_profiling`]), [`Profiler::pass`]
//! submits each pass alone and waits for it; the passes do not know of it.

use super::{RenderContext, RenderError};

/// Times passes: records each with the closure it is given, and with
/// profiling on submits it alone and waits for the GPU.
pub(super) struct Profiler {
    on: bool,
    started: std::time::Instant,
    passes: Vec<PassTiming>,
}

impl Profiler {
    /// A profiler, timing passes only when `on`.
    pub(super) fn new(on: bool) -> Self {
        Self {
            on,
            started: std::time::Instant::now(),
            passes: Vec::new(),
        }
    }

    /// Records a pass into `encoder` with `record`. With profiling on, the
    /// pass is then submitted and waited for, its time (since the pass
    /// before ended) kept under `name`, and `encoder` is a fresh one.
    pub(super) fn pass(
        &mut self,
        ctx: &RenderContext,
        encoder: &mut wgpu::CommandEncoder,
        name: &'static str,
        record: impl FnOnce(&mut wgpu::CommandEncoder),
    ) -> Result<(), RenderError> {
        record(encoder);
        if self.on {
            let done = std::mem::replace(
                encoder,
                ctx.device.create_command_encoder(&Default::default()),
            );
            ctx.queue.submit([done.finish()]);
            ctx.wait()?;
            self.add(name, ms_since(self.started));
            self.started = std::time::Instant::now();
        }
        Ok(())
    }

    /// Keeps a time measured outside a pass (the copy), when profiling.
    pub(super) fn add(&mut self, name: &'static str, ms: f64) {
        if self.on {
            self.passes.push(PassTiming { name, ms });
        }
    }

    /// The passes' times, in order (none without profiling).
    pub(super) fn finish(self) -> Vec<PassTiming> {
        self.passes
    }
}

/// The time of one pass when profiling ([`Renderer::set_profiling`]).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PassTiming {
    /// The pass: `silhouettes`, `background`, `cloud`, `occluders`,
    /// `highlight`, `overlays`, `fxaa`, `copy` (to the read-back buffer).
    pub name: &'static str,
    /// Milliseconds from its recording to the GPU's finishing it.
    pub ms: f64,
}

/// Where a frame's time went in [`Renderer::render_into`], milliseconds of
/// wall clock on the calling thread.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct RenderTimings {
    /// Uploading this frame's buffers and textures: meshes and clouds
    /// first seen (then cached), the frame's transient meshes and shapes,
    /// the text atlas when the texts changed, a background image.
    pub upload_ms: f64,
    /// Recording the passes (with profiling: recording, submitting and
    /// waiting for each).
    pub encode_ms: f64,
    /// Submitting, and waiting for the GPU to finish the passes and the
    /// copy to the read-back buffer.
    pub gpu_ms: f64,
    /// Copying the mapped buffer into the image, from premultiplied to
    /// straight alpha.
    pub readback_ms: f64,
    /// With profiling on: each pass alone, in order.
    pub passes: Vec<PassTiming>,
    /// Pixels the overlays may touch ([`bounds::overlay_rects`]): where a
    /// frame without a background is drawn and anti-aliased (the frame's
    /// with a background).
    pub overlay_px: u64,
    /// Splats drawn: the points of the clusters that could reach where
    /// their pass draws (`bounds::Projection::runs`), over all passes but the
    /// highlight's second.
    pub points_drawn: u64,
}

impl RenderTimings {
    /// The whole render, milliseconds.
    pub fn total_ms(&self) -> f64 {
        self.upload_ms + self.encode_ms + self.gpu_ms + self.readback_ms
    }
}

pub(super) fn ms_since(t: std::time::Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}
