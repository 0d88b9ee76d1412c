//! The headless wgpu renderer.
//!
//! Takes a [`FrameDraw`] (the per-frame draw data the overlay stage builds:
//! the camera, the background, occluders, the highlight, overlay meshes,
//! screen-space shapes and text) and gives an RGBA image: rendered into an
//! offscreen multisampled target, resolved and read back. No window; any
//! adapter, the CPU's included (Mesa's llvmpipe through GL/EGL, lavapipe
//! through Vulkan).
//!
//! The shape is re_renderer's: a long-lived [`Renderer`] owns the device,
//! the pipelines (each in its own file, paired with `shaders/<name>.wgsl`)
//! and caches of static GPU buffers (a panorama's cloud, the extruded
//! buildings), keyed by the caller; the draw data is rebuilt every frame.
//!
//! A frame ([`Renderer::render_into`]) is:
//! 1. [`prepare`]: the draw data's buffers uploaded (static ones cached by
//!    key, dropped once not drawn for a while) and cut to where each group
//!    of draws can reach;
//! 2. the silhouettes' pass: the buildings as an id image
//!    ([`silhouettes`]), which clips their point splats;
//! 3. the frame pass ([`frame_pass`]): background, cloud, occluders,
//!    highlight, overlays and screen, each group scissored to where it may
//!    draw;
//! 4. the read-back ([`readback`]): copied to the CPU, anti-aliased
//!    ([`fxaa`]) with one sample a pixel, to straight alpha; or, for a
//!    display pipeline that composes on its own GPU
//!    ([`Renderer::render_to_texture`]), the output pass ([`output`]) into
//!    the caller's texture, in its format and alpha convention.
//!
//! A pipeline per draw-data kind, each paired with its shader: splats
//! ([`points`]), meshes ([`mesh`]), screen-space shapes and text
//! ([`overlay2d`], the glyphs from [`atlas`]), silhouettes. Profiling
//! ([`profile`]) wraps the passes; they do not know of it.
//! The destination's highlight marks the stencil where its surfaces stand
//! in front of every occluder, and one quad fills the marked samples
//! ([`StencilUse`]); on a frame cleared transparent with nothing under the
//! overlays (see-through), its surfaces write the fill straight instead
//! ([`MeshMode::Highlight`]), the same picture in one draw. Closed solids
//! (the extruded buildings) are drawn one-sided unless the camera may be
//! inside one ([`FrameDraw::one_sided`]).
//!
//! Depth is reverse-Z with an infinite far plane (1 at 5 cm, 0 at infinity),
//! cleared to 0 and tested with `GreaterEqual`. Colours blend premultiplied;
//! the image read back has straight alpha (PNG's), transparent where
//! nothing was drawn.

mod atlas;
pub mod bounds;
mod context;
mod frame_pass;
pub mod fxaa;
pub mod mesh;
pub mod overlay2d;
pub mod output;
mod pipeline;
pub mod points;
mod prepare;
mod profile;
mod readback;
pub mod silhouettes;
mod targets;
pub mod text;
mod upload;

use std::collections::HashMap;
use std::sync::Arc;

use prepare::{GpuMesh, GpuPoints};
use profile::{ms_since, Profiler};

pub use crate::draw::{
    quad, rgba8, FrameDraw, Mesh, MeshVertex, PointInstance, PointSet, SilhouetteMesh,
    SilhouetteVertex, TriangleMesh, Vertex2d,
};
pub use context::{required_limits, samples_for, AdapterPreference, RenderContext};
pub use mesh::MeshMode;
pub use output::{OutputAlpha, OutputBlend, OutputTarget, OUTPUT_FORMATS};
pub use pipeline::{overlay_pipeline, stencil_state, PassState, StencilUse};
pub use points::PointMode;
pub use profile::{PassTiming, RenderTimings};
pub use targets::{
    shader_module, shader_source, FrameResources, FrameUniform, Targets, FRAME_WGSL,
};
use text::{Fonts, TextRasteriser};

/// Near plane, metres.
pub const NEAR_M: f64 = 0.05;

/// Frames a cached GPU buffer (a panorama's cloud, a tile of buildings)
/// stays after it was last drawn.
pub const CACHE_KEEP_FRAMES: u64 = 120;

/// What went wrong in the renderer.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RenderError {
    /// No adapter at all.
    #[error("no graphics adapter found (tried {tried}); on Debian, Mesa's llvmpipe comes with libgl1-mesa-dri and libegl1 (GL) or mesa-vulkan-drivers (Vulkan)")]
    NoAdapter {
        /// The backends tried.
        tried: String,
    },
    /// The adapter would not give a device.
    #[error("the adapter {adapter} gave no device: {reason}")]
    NoDevice {
        /// The adapter's name.
        adapter: String,
        /// Why.
        reason: String,
    },
    /// A frame's size is unusable.
    #[error("frame size {0} x {1} is outside 1..=8192 a side or past 4096 x 4096 pixels (limits::MAX_FRAME_SIDE, MAX_FRAME_PIXELS)")]
    BadSize(u32, u32),
    /// The GPU reported an error.
    #[error("the GPU reported an error: {0}")]
    Gpu(String),
    /// A device given to [`RenderContext::from_device`] falls short of
    /// what the renderer needs.
    #[error("the device on {adapter} cannot run the renderer: {lacks}")]
    DeviceLacks {
        /// The adapter's name.
        adapter: String,
        /// What it lacks, each with what it has and what is needed.
        lacks: String,
    },
    /// A frame larger than the device's textures.
    #[error("frame size {width} x {height} is past the device's {max} pixels a side (max_texture_dimension_2d)")]
    TooLargeForDevice {
        /// The frame's width.
        width: u32,
        /// Its height.
        height: u32,
        /// The device's largest texture side.
        max: u32,
    },
    /// A caller's texture given to [`Renderer::render_to_texture`] cannot
    /// take the frame.
    #[error("the texture given to draw into cannot take the frame: {0}")]
    BadTarget(String),
    /// Reading the frame back failed.
    #[error("reading the frame back failed: {0}")]
    Readback(String),
}

/// A frame's passes recorded, not yet submitted
/// ([`Renderer::record_passes`]).
struct Recorded<'d> {
    encoder: wgpu::CommandEncoder,
    plan: prepare::Prepared<'d>,
    timings: RenderTimings,
    profiler: Profiler,
    started: std::time::Instant,
}

/// A frame submitted with the copy into a read-back buffer, not yet
/// waited for.
struct Submitted<'d> {
    plan: prepare::Prepared<'d>,
    timings: RenderTimings,
    profiler: Profiler,
    slot: usize,
    index: wgpu::SubmissionIndex,
    submitted: std::time::Instant,
}

/// The long-lived renderer.
pub struct Renderer {
    ctx: RenderContext,
    /// wgpu errors not caught by a scope land here instead of panicking.
    errors: Arc<std::sync::Mutex<Vec<String>>>,
    frame: FrameResources,
    points: points::PointsPipeline,
    silhouettes: silhouettes::SilhouettesPipeline,
    mesh: mesh::MeshPipeline,
    overlay: overlay2d::Overlay2dPipeline,
    output: output::OutputPipeline,
    targets: Option<Targets>,
    point_cache: HashMap<u64, GpuPoints>,
    mesh_cache: HashMap<u64, GpuMesh>,
    silhouette_cache: HashMap<u64, GpuMesh>,
    /// The frame each cached key was last drawn in: a buffer not drawn for
    /// [`CACHE_KEEP_FRAMES`] is dropped (a stream that walks past its
    /// panoramas keeps its memory flat).
    last_drawn: HashMap<u64, u64>,
    /// Frames rendered.
    frames: u64,
    white: wgpu::BindGroup,
    text_atlas: Option<atlas::TextAtlas>,
    profiling: bool,
    timings: RenderTimings,
    /// Fonts for text.
    pub fonts: Fonts,
    rasteriser: TextRasteriser,
}

impl Renderer {
    /// A renderer on a new device.
    pub fn new(preference: AdapterPreference, fonts: Fonts) -> Result<Self, RenderError> {
        let r = Self::with_context(RenderContext::new(preference)?, fonts);
        match r.take_errors() {
            Some(e) => Err(RenderError::Gpu(e)),
            None => Ok(r),
        }
    }

    /// The GPU errors reported since the last call, if any.
    pub fn take_errors(&self) -> Option<String> {
        let mut e = self.errors.lock().ok()?;
        if e.is_empty() {
            return None;
        }
        let msg = e.join("; ");
        e.clear();
        Some(msg)
    }

    /// A renderer on a given device.
    pub fn with_context(ctx: RenderContext, fonts: Fonts) -> Self {
        let errors: Arc<std::sync::Mutex<Vec<String>>> = Arc::default();
        let sink = errors.clone();
        ctx.device
            .on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
                if let Ok(mut v) = sink.lock() {
                    v.push(e.to_string());
                }
            }));
        let frame = FrameResources::new(&ctx.device);
        let (df, n) = (ctx.depth_format, ctx.samples);
        let silhouettes =
            silhouettes::SilhouettesPipeline::new(&ctx.device, &frame, ctx.depth_format);
        let points = points::PointsPipeline::new(&ctx.device, &frame, &silhouettes, df, n);
        let mesh = mesh::MeshPipeline::new(&ctx.device, &frame, df, n);
        let overlay = overlay2d::Overlay2dPipeline::new(&ctx.device, &frame, df, n);
        let output = output::OutputPipeline::new(&ctx.device, &frame);
        let white_img = image::RgbaImage::from_pixel(1, 1, image::Rgba([255, 255, 255, 255]));
        let white_view = upload::texture_from_image(&ctx, &white_img, "white");
        let white = overlay.bind(&ctx.device, &white_view);
        Self {
            ctx,
            errors,
            frame,
            points,
            silhouettes,
            mesh,
            overlay,
            output,
            targets: None,
            point_cache: HashMap::new(),
            mesh_cache: HashMap::new(),
            silhouette_cache: HashMap::new(),
            last_drawn: HashMap::new(),
            frames: 0,
            white,
            text_atlas: None,
            profiling: false,
            timings: RenderTimings::default(),
            fonts,
            rasteriser: TextRasteriser::new(),
        }
    }

    /// The device's context.
    pub fn context(&self) -> &RenderContext {
        &self.ctx
    }

    /// How many static GPU buffers are cached (point sets, meshes and
    /// silhouettes, by key): what a long stream's memory follows.
    pub fn cached_buffers(&self) -> usize {
        self.point_cache.len() + self.mesh_cache.len() + self.silhouette_cache.len()
    }

    /// Drops the cached GPU buffers (a new map, new panoramas).
    pub fn clear_caches(&mut self) {
        self.text_atlas = None;
        self.point_cache.clear();
        self.mesh_cache.clear();
        self.silhouette_cache.clear();
        self.last_drawn.clear();
    }

    /// Turns [`Renderer::render`]'s per-pass profiling on or off: with it
    /// on, each pass (and each group of the frame pass: background, cloud,
    /// occluders, highlight, overlays, screen) is submitted and waited for alone,
    /// its time in [`RenderTimings::passes`]. That costs the stores and
    /// loads between passes and the lost overlap, so a profiled frame is
    /// slower than a plain one; use it to see where the time goes.
    pub fn set_profiling(&mut self, on: bool) {
        self.profiling = on;
    }

    /// Where the last frame's time went.
    pub fn last_timings(&self) -> &RenderTimings {
        &self.timings
    }

    /// Renders a frame and reads it back (straight alpha) into a new image.
    pub fn render(&mut self, draw: &FrameDraw) -> Result<image::RgbaImage, RenderError> {
        let mut img = image::RgbaImage::new(0, 0);
        self.render_into(draw, &mut img)?;
        Ok(img)
    }

    /// Renders a frame and reads it back (straight alpha) into `out`,
    /// which is resized to the frame only when its size differs (a frame
    /// loop passes the same image back each frame and allocates nothing).
    pub fn render_into(
        &mut self,
        draw: &FrameDraw,
        out: &mut image::RgbaImage,
    ) -> Result<(), RenderError> {
        let rec = self.record_passes(draw)?;
        let submitted = self.submit_for_readback(rec, 0)?;
        self.timings = self.read_back(submitted, out)?;
        match self.take_errors() {
            Some(e) => Err(RenderError::Gpu(e)),
            None => Ok(()),
        }
    }

    /// Renders a stereo pair (two frames of one size) and reads each back
    /// (straight alpha), handing each eye's image to `on_eye` (0, then 1,
    /// with its timings) as soon as it is read back. Both are submitted
    /// before either is waited for: the first eye's read-back and
    /// anti-aliasing run while the second is drawn. The images are
    /// [`Renderer::render_into`]'s, byte for byte.
    ///
    /// With profiling on, or frames of two sizes, the eyes go one after
    /// the other.
    pub fn render_pair(
        &mut self,
        draws: [&FrameDraw; 2],
        images: [image::RgbaImage; 2],
        on_eye: &mut dyn FnMut(usize, image::RgbaImage, &RenderTimings),
    ) -> Result<(), RenderError> {
        let size = |d: &FrameDraw| (d.camera.intrinsics.width, d.camera.intrinsics.height);
        let [mut first, mut second] = images;
        if self.profiling || size(draws[0]) != size(draws[1]) {
            for (i, (draw, mut img)) in draws.into_iter().zip([first, second]).enumerate() {
                self.render_into(draw, &mut img)?;
                on_eye(i, img, &self.timings);
            }
            return Ok(());
        }
        // The second eye's passes are recorded after the first's are
        // submitted: they share the targets and the frame's uniform, whose
        // writes the queue orders between the two submissions.
        let rec = self.record_passes(draws[0])?;
        if let Some(t) = self.targets.as_mut() {
            t.ensure_readbacks(&self.ctx.device, 2);
        }
        let left = self.submit_for_readback(rec, 0)?;
        let rec = self.record_passes(draws[1])?;
        let right = self.submit_for_readback(rec, 1)?;
        let timings = self.read_back(left, &mut first)?;
        on_eye(0, first, &timings);
        self.timings = self.read_back(right, &mut second)?;
        on_eye(1, second, &self.timings);
        match self.take_errors() {
            Some(e) => Err(RenderError::Gpu(e)),
            None => Ok(()),
        }
    }

    /// Records the copy of a frame's passes into read-back buffer `slot`
    /// and submits them.
    fn submit_for_readback<'d>(
        &mut self,
        rec: Recorded<'d>,
        slot: usize,
    ) -> Result<Submitted<'d>, RenderError> {
        let Recorded {
            mut encoder,
            plan,
            mut timings,
            profiler,
            started,
        } = rec;
        let targets = self.targets.as_ref().ok_or(RenderError::BadSize(0, 0))?;
        readback::copy_to_readback(&mut encoder, targets, slot);
        timings.encode_ms = ms_since(started) - timings.upload_ms;
        let submitted = std::time::Instant::now();
        let index = self.ctx.queue.submit([encoder.finish()]);
        Ok(Submitted {
            plan,
            timings,
            profiler,
            slot,
            index,
            submitted,
        })
    }

    /// Waits for a submitted frame and reads it back into `out`; its
    /// timings.
    fn read_back(
        &self,
        s: Submitted<'_>,
        out: &mut image::RgbaImage,
    ) -> Result<RenderTimings, RenderError> {
        let Submitted {
            plan,
            mut timings,
            mut profiler,
            slot,
            index,
            submitted,
        } = s;
        let targets = self.targets.as_ref().ok_or(RenderError::BadSize(0, 0))?;
        readback::wait_mapped(&self.ctx, targets, slot, index)?;
        timings.gpu_ms = ms_since(submitted);
        profiler.add("copy", timings.gpu_ms);
        let converting = std::time::Instant::now();
        readback::resolve_into(targets, slot, &plan, out)?;
        timings.readback_ms = ms_since(converting);
        timings.passes = profiler.finish();
        Ok(timings)
    }

    /// Renders a frame straight into a caller's texture ([`OutputTarget`]:
    /// the frame's size, one of [`OUTPUT_FORMATS`], on this renderer's
    /// device), with no read-back: the passes and the output pass are
    /// submitted and not waited for, so the caller's next submission on
    /// the queue sees the frame. [`RenderTimings::gpu_ms`] is then the
    /// submission's alone.
    ///
    /// With one sample a pixel (a CPU rasteriser's default,
    /// [`RenderContext::samples`]), edges are not smoothed: the read-back
    /// path's anti-aliasing ([`fxaa`]) runs on the CPU. A context with 4
    /// samples gives the read-back path's pixels.
    pub fn render_to_texture(
        &mut self,
        draw: &FrameDraw,
        target: &OutputTarget<'_>,
    ) -> Result<(), RenderError> {
        let size = (draw.camera.intrinsics.width, draw.camera.intrinsics.height);
        target.check(size)?;
        let mut rec = self.record_passes(draw)?;
        let targets = self.targets.as_ref().ok_or(RenderError::BadSize(0, 0))?;
        let (device, frame, output) = (&self.ctx.device, &self.frame, &mut self.output);
        let resolved = (&targets.resolve, &targets.output_bind);
        rec.profiler
            .pass(&self.ctx, &mut rec.encoder, "output", |e| {
                output.record(device, e, frame, resolved, target)
            })?;
        rec.timings.encode_ms = ms_since(rec.started) - rec.timings.upload_ms;
        let submitted = std::time::Instant::now();
        self.ctx.queue.submit([rec.encoder.finish()]);
        rec.timings.gpu_ms = ms_since(submitted);
        rec.timings.passes = rec.profiler.finish();
        self.timings = rec.timings;
        match self.take_errors() {
            Some(e) => Err(RenderError::Gpu(e)),
            None => Ok(()),
        }
    }

    /// What both ends of a frame share: the uniform written, the draw
    /// data prepared, and the silhouettes' and frame passes recorded (with
    /// profiling, submitted one by one) into the encoder they give.
    fn record_passes<'d>(&mut self, draw: &'d FrameDraw) -> Result<Recorded<'d>, RenderError> {
        let started = std::time::Instant::now();
        let size = self.frame_targets(draw)?;
        let uniform = FrameUniform::of(draw, size);
        self.ctx
            .queue
            .write_buffer(&self.frame.buffer, 0, bytemuck::bytes_of(&uniform));
        let plan = self.prepare(draw, size);
        let timings = RenderTimings {
            upload_ms: ms_since(started),
            overlay_px: plan.overlay_px(),
            points_drawn: plan.points_drawn(),
            ..Default::default()
        };
        let targets = self
            .targets
            .as_ref()
            .ok_or(RenderError::BadSize(size.0, size.1))?;
        let groups = frame_pass::groups(&plan);
        let mut profiler = Profiler::new(self.profiling);
        let mut encoder = self.ctx.device.create_command_encoder(&Default::default());
        profiler.pass(&self.ctx, &mut encoder, "silhouettes", |e| {
            if plan.clipped_splats() {
                let cache = &self.silhouette_cache;
                self.silhouettes
                    .record_pass(e, targets, &self.frame, &plan, cache);
            }
        })?;
        for run in frame_pass::runs(groups.len(), self.profiling) {
            let name = groups[run.start].name;
            profiler.pass(&self.ctx, &mut encoder, name, |e| {
                self.record_frame_pass(e, targets, &plan, &groups, run)
            })?;
        }
        Ok(Recorded {
            encoder,
            plan,
            timings,
            profiler,
            started,
        })
    }

    /// Checks the size of `draw`'s frame, and makes targets of that size
    /// (and the context's samples) unless there are.
    fn frame_targets(&mut self, draw: &FrameDraw) -> Result<(u32, u32), RenderError> {
        let k = draw.camera.intrinsics;
        let (w, h) = (k.width, k.height);
        let side = 1..=crate::limits::MAX_FRAME_SIDE;
        if !side.contains(&w)
            || !side.contains(&h)
            || w as u64 * h as u64 > crate::limits::MAX_FRAME_PIXELS
        {
            return Err(RenderError::BadSize(w, h));
        }
        let max = self.ctx.device.limits().max_texture_dimension_2d;
        if w > max || h > max {
            return Err(RenderError::TooLargeForDevice {
                width: w,
                height: h,
                max,
            });
        }
        if self
            .targets
            .as_ref()
            .is_none_or(|t| t.size != (w, h) || t.samples != self.ctx.samples)
        {
            self.targets = Some(Targets::new(
                &self.ctx,
                &self.silhouettes,
                &self.output,
                w,
                h,
            ));
        }
        Ok((w, h))
    }
}
