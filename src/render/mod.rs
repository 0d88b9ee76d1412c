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
//! Each frame is two passes: the buildings' silhouettes into an id image
//! ([`silhouettes`]), which clips their point splats, then everything else.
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

pub mod bounds;
pub mod fxaa;
pub mod mesh;
pub mod overlay2d;
pub mod points;
pub mod silhouettes;
pub mod text;

use std::collections::HashMap;
use std::sync::Arc;

pub use crate::draw::{
    quad, rgba8, FrameDraw, Mesh, MeshVertex, PointInstance, PointSet, SilhouetteMesh,
    SilhouetteVertex, TriangleMesh, Vertex2d,
};
pub use mesh::MeshMode;
pub use points::PointMode;
use text::{Fonts, TextRasteriser};

/// Near plane, metres.
pub const NEAR_M: f64 = 0.05;

/// Frames a cached GPU buffer (a panorama's cloud, a tile of buildings)
/// stays after it was last drawn.
pub const CACHE_KEEP_FRAMES: u64 = 120;
/// Size of the per-frame text atlas, pixels.
const ATLAS_SIZE: u32 = 1024;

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
    /// Reading the frame back failed.
    #[error("reading the frame back failed: {0}")]
    Readback(String),
}

/// Which adapter to prefer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum AdapterPreference {
    /// A discrete or integrated GPU if there is one, else the CPU.
    #[default]
    Gpu,
    /// The CPU adapter (llvmpipe, lavapipe) if there is one: tests use it,
    /// with validation on, so that images are the same everywhere.
    Cpu,
}

/// The device and queue, and what adapter they came from.
pub struct RenderContext {
    /// The device.
    pub device: wgpu::Device,
    /// Its queue.
    pub queue: wgpu::Queue,
    /// The adapter's description.
    pub adapter_info: wgpu::AdapterInfo,
    /// The depth-stencil format of the frames.
    pub depth_format: wgpu::TextureFormat,
    /// Samples per pixel of the frames: 4 (multisampling) on a GPU, 1 on a
    /// CPU rasteriser, which then smooths edges with [`fxaa`] instead
    /// (`WAYGLASS_MSAA=1` or `4` overrides; see [`samples_for`]).
    pub samples: u32,
}

/// Samples per pixel for an adapter of `device_type`, given the value of
/// `WAYGLASS_MSAA` if set: `"1"` or `"4"` win, anything else is ignored;
/// else 1 on a CPU rasteriser (llvmpipe, lavapipe: multisampling there
/// quadruples every clear, depth test and resolve) and 4 elsewhere.
///
/// ```
/// use wayglass::render::samples_for;
/// assert_eq!(samples_for(wgpu::DeviceType::Cpu, None), 1);
/// assert_eq!(samples_for(wgpu::DeviceType::DiscreteGpu, None), 4);
/// assert_eq!(samples_for(wgpu::DeviceType::Cpu, Some("4")), 4);
/// assert_eq!(samples_for(wgpu::DeviceType::IntegratedGpu, Some("x")), 4);
/// ```
pub fn samples_for(device_type: wgpu::DeviceType, env: Option<&str>) -> u32 {
    match env.map(str::trim) {
        Some("1") => 1,
        Some("4") => 4,
        _ if device_type == wgpu::DeviceType::Cpu => 1,
        _ => 4,
    }
}

impl RenderContext {
    /// Picks an adapter deterministically and opens a device. The choice:
    /// `WAYGLASS_ADAPTER` (a substring of the adapter's name) if set;
    /// else by preference and device type, then backend (Vulkan before GL),
    /// then name.
    pub fn new(preference: AdapterPreference) -> Result<Self, RenderError> {
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
        // No draw here is indirect: the validation of indirect calls (a
        // compute pipeline, some 6 MB on llvmpipe) only where asked for.
        if std::env::var_os("WGPU_VALIDATION_INDIRECT_CALL").is_none() {
            desc.flags
                .remove(wgpu::InstanceFlags::VALIDATION_INDIRECT_CALL);
        }
        if preference == AdapterPreference::Cpu {
            desc.flags |= wgpu::InstanceFlags::VALIDATION | wgpu::InstanceFlags::DEBUG;
        }
        let backends = desc.backends;
        let instance = wgpu::Instance::new(desc);
        let mut adapters = pollster::block_on(instance.enumerate_adapters(backends));
        if adapters.is_empty() {
            return Err(RenderError::NoAdapter {
                tried: format!("{backends:?}"),
            });
        }
        let want = std::env::var("WAYGLASS_ADAPTER").ok();
        let rank = |a: &wgpu::Adapter| {
            let i = a.get_info();
            let named = want
                .as_ref()
                .is_some_and(|w| i.name.to_lowercase().contains(&w.to_lowercase()));
            let ty = match (preference, i.device_type) {
                (AdapterPreference::Cpu, wgpu::DeviceType::Cpu) => 0,
                (AdapterPreference::Gpu, wgpu::DeviceType::DiscreteGpu) => 0,
                (AdapterPreference::Gpu, wgpu::DeviceType::IntegratedGpu) => 1,
                (_, wgpu::DeviceType::Cpu) => 2,
                (_, wgpu::DeviceType::VirtualGpu) => 3,
                _ => 4,
            };
            let backend = match i.backend {
                wgpu::Backend::Vulkan => 0,
                wgpu::Backend::Metal => 1,
                wgpu::Backend::Dx12 => 2,
                wgpu::Backend::Gl => 3,
                _ => 4,
            };
            (!named, ty, backend, i.name.clone())
        };
        adapters.sort_by_key(|a| rank(a));
        let adapter = adapters.swap_remove(0);
        let adapter_info = adapter.get_info();
        // Float depth (reverse-Z keeps its precision far out) where the
        // adapter has it with a stencil; else 24-bit.
        let float_depth = adapter
            .features()
            .contains(wgpu::Features::DEPTH32FLOAT_STENCIL8);
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("wayglass"),
            required_features: if float_depth {
                wgpu::Features::DEPTH32FLOAT_STENCIL8
            } else {
                wgpu::Features::empty()
            },
            required_limits:
                wgpu::Limits::downlevel_webgl2_defaults().using_resolution(adapter.limits()),
            ..Default::default()
        }))
        .map_err(|e| RenderError::NoDevice {
            adapter: adapter_info.name.clone(),
            reason: e.to_string(),
        })?;
        let samples = samples_for(
            adapter_info.device_type,
            std::env::var("WAYGLASS_MSAA").ok().as_deref(),
        );
        Ok(Self {
            device,
            queue,
            samples,
            adapter_info,
            depth_format: if float_depth {
                wgpu::TextureFormat::Depth32FloatStencil8
            } else {
                wgpu::TextureFormat::Depth24PlusStencil8
            },
        })
    }

    /// "name (backend, type)", for logs.
    pub fn describe(&self) -> String {
        let i = &self.adapter_info;
        format!("{} ({:?}, {:?})", i.name, i.backend, i.device_type)
    }
}

/// The per-frame uniform: keep in sync with `Frame` in
/// `shaders/frame.wgsl` (a test checks naga's layout of it against this).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct FrameUniform {
    /// Clip from world (column-major).
    pub clip_from_world: [[f32; 4]; 4],
    /// Viewport, pixels.
    pub viewport_px: [f32; 2],
    /// Focal length, pixels (for splat sizes).
    pub focal_px: f32,
    /// Multiplier of splat radii.
    pub point_scale: f32,
    /// Multiplier of the destination highlight's fill alpha.
    pub highlight_alpha: f32,
    /// Padding to the next field's 16-byte alignment.
    pub _pad: [f32; 3],
    /// The highlight's fill as it lands on a transparent pixel,
    /// premultiplied ([`MeshMode::Highlight`]).
    pub highlight_rgba: [f32; 4],
}

const _: () = assert!(std::mem::size_of::<FrameUniform>() == 112);

/// `shaders/frame.wgsl`: the [`FrameUniform`] and its binding, joined
/// before every pipeline's shader.
pub const FRAME_WGSL: &str = include_str!("../../shaders/frame.wgsl");

/// A pipeline's shader (`body`, one of `shaders/`) with [`FRAME_WGSL`]
/// joined before it.
pub fn shader_source(body: &str) -> String {
    format!("{FRAME_WGSL}\n{body}")
}

/// Compiles a pipeline's shader ([`shader_source`]).
pub fn shader_module(device: &wgpu::Device, label: &str, body: &str) -> wgpu::ShaderModule {
    device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(label),
        source: wgpu::ShaderSource::Wgsl(shader_source(body).into()),
    })
}

/// The frame uniform's buffer, layout and bind group.
pub struct FrameResources {
    /// The bind group layout every pipeline takes at group 0.
    pub layout: wgpu::BindGroupLayout,
    buffer: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
}

impl FrameResources {
    fn new(device: &wgpu::Device) -> Self {
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("frame"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            }],
        });
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("frame"),
            size: std::mem::size_of::<FrameUniform>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("frame"),
            layout: &layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: buffer.as_entire_binding(),
            }],
        });
        Self {
            layout,
            buffer,
            bind_group,
        }
    }
}

/// The offscreen targets of one size and sample count.
pub struct Targets {
    size: (u32, u32),
    samples: u32,
    /// The multisampled target the frame pass draws into, resolved into
    /// `resolve`; with one sample the pass draws into `resolve` itself.
    colour_msaa: Option<wgpu::TextureView>,
    depth: wgpu::TextureView,
    /// The silhouettes' id image, its depth, and the splats' bind group
    /// reading it.
    ids: wgpu::TextureView,
    /// `None`: the id pass uses `depth` (one sample a pixel).
    ids_depth: Option<wgpu::TextureView>,
    ids_bind: wgpu::BindGroup,
    resolve: wgpu::Texture,
    resolve_view: wgpu::TextureView,
    readback: wgpu::Buffer,
    padded_row: u32,
}

impl Targets {
    /// Colour format of the frames.
    pub const COLOUR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
    // (Depth is a stencil format, float where the adapter has one: the
    // stencil marks where the highlight is seen, see [`StencilUse`].)

    fn new(
        ctx: &RenderContext,
        silhouettes: &silhouettes::SilhouettesPipeline,
        w: u32,
        h: u32,
    ) -> Self {
        let device = &ctx.device;
        let samples = ctx.samples;
        let tex = |label, format, samples, usage| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size: wgpu::Extent3d {
                    width: w,
                    height: h,
                    depth_or_array_layers: 1,
                },
                mip_level_count: 1,
                sample_count: samples,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        let colour_msaa = (samples > 1).then(|| {
            tex(
                "colour",
                Self::COLOUR_FORMAT,
                samples,
                wgpu::TextureUsages::RENDER_ATTACHMENT,
            )
            .create_view(&Default::default())
        });
        let depth = tex(
            "depth",
            ctx.depth_format,
            samples,
            wgpu::TextureUsages::RENDER_ATTACHMENT,
        );
        let ids = tex(
            "silhouette ids",
            silhouettes::ID_FORMAT,
            1,
            wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
        )
        .create_view(&Default::default());
        // With one sample the id pass borrows the frame's depth (cleared
        // by each); multisampled, that one cannot serve a one-sample pass.
        let ids_depth = (samples > 1).then(|| {
            tex(
                "silhouette depth",
                ctx.depth_format,
                1,
                wgpu::TextureUsages::RENDER_ATTACHMENT,
            )
            .create_view(&Default::default())
        });
        let ids_bind = silhouettes.bind(device, &ids);
        let resolve = tex(
            "resolve",
            Self::COLOUR_FORMAT,
            1,
            wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        );
        let padded_row = (w * 4).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT)
            * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let readback = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: padded_row as u64 * h as u64,
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        Self {
            size: (w, h),
            samples,
            colour_msaa,
            depth: depth.create_view(&Default::default()),
            ids,
            ids_depth,
            ids_bind,
            resolve_view: resolve.create_view(&Default::default()),
            resolve,
            readback,
            padded_row,
        }
    }
}

struct GpuMesh {
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    count: u32,
    /// A closed solid: drawn one-sided where the pipeline may.
    closed: bool,
    /// The box of its vertices (ENU metres): smallest and largest corner.
    bounds_enu: ([f32; 3], [f32; 3]),
}

/// Where [`Renderer::triangle_refs`] put a list: in `cache` under its key,
/// or at its index in this frame's `transient` ones.
fn gpu_mesh<'a>(
    cache: &'a HashMap<u64, GpuMesh>,
    transient: &'a [GpuMesh],
    r: &(Option<u64>, usize),
) -> &'a GpuMesh {
    match r.0 {
        Some(key) => &cache[&key],
        None => &transient[r.1],
    }
}

struct GpuPoints {
    buffer: wgpu::Buffer,
    count: u32,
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
    text_atlas: Option<TextAtlas>,
    profiling: bool,
    timings: RenderTimings,
    /// Fonts for text.
    pub fonts: Fonts,
    rasteriser: TextRasteriser,
}

fn buffer(
    device: &wgpu::Device,
    label: &str,
    bytes: &[u8],
    usage: wgpu::BufferUsages,
) -> wgpu::Buffer {
    use wgpu::util::DeviceExt;
    device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some(label),
        contents: if bytes.is_empty() { &[0u8; 16] } else { bytes },
        usage,
    })
}

fn texture_from_image(
    ctx: &RenderContext,
    img: &image::RgbaImage,
    label: &str,
) -> wgpu::TextureView {
    let size = wgpu::Extent3d {
        width: img.width().max(1),
        height: img.height().max(1),
        depth_or_array_layers: 1,
    };
    let tex = ctx.device.create_texture(&wgpu::TextureDescriptor {
        label: Some(label),
        size,
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: wgpu::TextureFormat::Rgba8Unorm,
        usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
        view_formats: &[],
    });
    if img.width() > 0 && img.height() > 0 {
        ctx.queue.write_texture(
            wgpu::TexelCopyTextureInfo {
                texture: &tex,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            img.as_raw(),
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(4 * img.width()),
                rows_per_image: Some(img.height()),
            },
            size,
        );
    }
    tex.create_view(&Default::default())
}

/// The highlight's fill as the fill quad leaves it on a transparent pixel:
/// its colour in 8 bits (the quad's vertex colour), its alpha times
/// `alpha` (within 0..1), premultiplied.
fn highlight_rgba(colour: [f32; 4], alpha: f32) -> [f32; 4] {
    let c = rgba8(colour).map(|k| f32::from(k) / 255.0);
    let a = c[3] * alpha.clamp(0.0, 1.0);
    [c[0] * a, c[1] * a, c[2] * a, a]
}

/// How a pipeline uses the stencil, which marks where the destination
/// highlight is seen (cleared to 0 each frame).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StencilUse {
    /// Leaves it alone.
    None,
    /// Counts each fragment that passes the depth test (the highlight's
    /// depth pass: a sample whose count is not 0 is where a highlighted
    /// surface stands in front of every occluder).
    Mark,
    /// Draws only where it is not 0 (the highlight's fill, once a
    /// sample).
    Marked,
}

/// The stencil state of a pipeline ([`StencilUse`]).
pub fn stencil_state(use_: StencilUse) -> wgpu::StencilState {
    let face = match use_ {
        StencilUse::None => return wgpu::StencilState::default(),
        StencilUse::Mark => wgpu::StencilFaceState {
            compare: wgpu::CompareFunction::Always,
            fail_op: wgpu::StencilOperation::Keep,
            depth_fail_op: wgpu::StencilOperation::Keep,
            pass_op: wgpu::StencilOperation::IncrementClamp,
        },
        // (Against the reference 0.)
        StencilUse::Marked => wgpu::StencilFaceState {
            compare: wgpu::CompareFunction::NotEqual,
            fail_op: wgpu::StencilOperation::Keep,
            depth_fail_op: wgpu::StencilOperation::Keep,
            pass_op: wgpu::StencilOperation::Keep,
        },
    };
    wgpu::StencilState {
        front: face,
        back: face,
        read_mask: 0xff,
        write_mask: 0xff,
    }
}

/// How a pipeline meets the depth-stencil target and the colour target.
#[derive(Debug, Clone, Copy)]
pub struct PassState {
    /// Whether it writes depth.
    pub depth_write: bool,
    /// Its depth test.
    pub depth_compare: wgpu::CompareFunction,
    /// Its use of the stencil.
    pub stencil: StencilUse,
    /// Whether back faces are culled (closed solids,
    /// [`crate::draw::TriangleMesh::closed`]).
    pub cull_back: bool,
    /// Its colour blending.
    pub blend: Option<wgpu::BlendState>,
    /// Its fragment entry point.
    pub fs_entry: &'static str,
    /// Which colour channels it writes.
    pub write_mask: wgpu::ColorWrites,
}

/// A pipeline of the renderer's shape: `vs_entry` and `pass.fs_entry` of
/// `module`, the given vertex buffers, the frame's depth-stencil target and
/// its colour target, with `samples` per pixel.
#[allow(clippy::too_many_arguments)]
pub fn overlay_pipeline(
    device: &wgpu::Device,
    label: &str,
    layout: &wgpu::PipelineLayout,
    module: &wgpu::ShaderModule,
    vs_entry: &str,
    buffers: &[Option<wgpu::VertexBufferLayout<'_>>],
    depth_format: wgpu::TextureFormat,
    samples: u32,
    pass: PassState,
) -> wgpu::RenderPipeline {
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some(label),
        layout: Some(layout),
        vertex: wgpu::VertexState {
            module,
            entry_point: Some(vs_entry),
            compilation_options: Default::default(),
            buffers,
        },
        primitive: wgpu::PrimitiveState {
            cull_mode: pass.cull_back.then_some(wgpu::Face::Back),
            ..Default::default()
        },
        depth_stencil: Some(wgpu::DepthStencilState {
            format: depth_format,
            depth_write_enabled: Some(pass.depth_write),
            depth_compare: Some(pass.depth_compare),
            stencil: stencil_state(pass.stencil),
            bias: Default::default(),
        }),
        multisample: wgpu::MultisampleState {
            count: samples,
            ..Default::default()
        },
        fragment: Some(wgpu::FragmentState {
            module,
            entry_point: Some(pass.fs_entry),
            compilation_options: Default::default(),
            targets: &[Some(wgpu::ColorTargetState {
                format: Targets::COLOUR_FORMAT,
                blend: pass.blend,
                write_mask: pass.write_mask,
            })],
        }),
        multiview_mask: None,
        cache: None,
    })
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
        let white_img = image::RgbaImage::from_pixel(1, 1, image::Rgba([255, 255, 255, 255]));
        let white_view = texture_from_image(&ctx, &white_img, "white");
        let white = overlay.bind(&ctx.device, &white_view);
        Self {
            ctx,
            errors,
            frame,
            points,
            silhouettes,
            mesh,
            overlay,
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
    ) -> Vec<(Option<u64>, usize)> {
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
        let started = std::time::Instant::now();
        let mut timings = RenderTimings::default();
        let k = draw.camera.intrinsics;
        let (w, h) = (k.width, k.height);
        let side = 1..=crate::limits::MAX_FRAME_SIDE;
        if !side.contains(&w)
            || !side.contains(&h)
            || w as u64 * h as u64 > crate::limits::MAX_FRAME_PIXELS
        {
            return Err(RenderError::BadSize(w, h));
        }
        if self
            .targets
            .as_ref()
            .is_none_or(|t| t.size != (w, h) || t.samples != self.ctx.samples)
        {
            self.targets = Some(Targets::new(&self.ctx, &self.silhouettes, w, h));
        }
        let m = draw.camera.clip_from_world(NEAR_M).as_mat4();
        let uniform = FrameUniform {
            clip_from_world: m.to_cols_array_2d(),
            viewport_px: [w as f32, h as f32],
            focal_px: k.fx as f32,
            point_scale: draw.point_scale,
            highlight_alpha: draw.highlight_alpha.clamp(0.0, 1.0),
            _pad: [0.0; 3],
            highlight_rgba: highlight_rgba(draw.highlight_colour, draw.highlight_alpha),
        };
        self.ctx
            .queue
            .write_buffer(&self.frame.buffer, 0, bytemuck::bytes_of(&uniform));

        // Static buffers into the caches, per-frame ones uploaded now;
        // those not drawn for a while dropped.
        self.frames += 1;
        self.stamp_and_evict(draw);
        for set in draw.point_sets() {
            self.points_buffer(set);
        }
        let device = &self.ctx.device;
        let mut transient: Vec<GpuMesh> = Vec::new();
        let mut mesh_refs =
            |list: &[Mesh]| Self::triangle_refs(device, list, &mut self.mesh_cache, &mut transient);
        let under_meshes = mesh_refs(&draw.colour_under);
        let colour_meshes = mesh_refs(&draw.colour_meshes);
        let occluder_meshes = mesh_refs(&draw.occluder_meshes);
        let behind_meshes = mesh_refs(&draw.occluder_meshes_behind);
        let highlight_meshes = mesh_refs(&draw.highlight_meshes);
        let solid_meshes = mesh_refs(&draw.solid_meshes);
        let ghost_meshes = mesh_refs(&draw.ghost_meshes);
        let overlay_meshes = mesh_refs(&draw.overlay_meshes);
        let silhouette_refs = Self::triangle_refs(
            device,
            &draw.silhouettes,
            &mut self.silhouette_cache,
            &mut transient,
        );

        // Screen-space shapes and text.
        let shapes_buf = (!draw.shapes.is_empty()).then(|| {
            buffer(
                device,
                "shapes",
                bytemuck::cast_slice(&draw.shapes),
                wgpu::BufferUsages::VERTEX,
            )
        });
        let text = self.text_draw(draw);
        // Without a background, nothing outside the overlays' rectangles
        // differs from the clear colour: the silhouettes, occluders and
        // depth-tested overlays are scissored to theirs, the shapes and
        // text to theirs (and each skipped without one).
        let windowed = !bounds::background_covers(draw);
        let rects =
            bounds::overlay_rects(draw, text.as_ref().map_or(&[][..], |t| &t.vertices), w, h);
        let full = fxaa::PixelRect::full(w, h);
        let clip_to = |kind: Clip| match (windowed, kind) {
            (false, _) | (true, Clip::Frame) => Some(full),
            (true, Clip::Depth) => rects.depth,
            (true, Clip::Screen) => rects.screen,
        };
        timings.overlay_px = if windowed { rects.area() } else { full.area() };
        // Of each point set, the runs of points that can reach where its
        // group draws (the frame, or the depth-tested overlays' rectangle).
        let view = bounds::Projection::of(draw, w, h);
        let runs_in = |sets: &[PointSet], kind: Clip| match clip_to(kind) {
            Some(rect) => sets.iter().map(|s| view.runs(s, rect)).collect(),
            None => vec![Vec::new(); sets.len()],
        };
        // Of each list of meshes, those whose box can reach where its
        // group draws.
        let seen = |refs: Vec<(Option<u64>, usize)>,
                    cache: &HashMap<u64, GpuMesh>,
                    kind: Clip|
         -> Vec<(Option<u64>, usize)> {
            let Some(rect) = clip_to(kind) else {
                return Vec::new();
            };
            refs.into_iter()
                .filter(|r| view.box_reaches(gpu_mesh(cache, &transient, r).bounds_enu, rect))
                .collect()
        };
        let meshes = &self.mesh_cache;
        let under_meshes = seen(under_meshes, meshes, Clip::Frame);
        let colour_meshes = seen(colour_meshes, meshes, Clip::Frame);
        let occluder_meshes = seen(occluder_meshes, meshes, Clip::Depth);
        let behind_meshes = seen(behind_meshes, meshes, Clip::Depth);
        let highlight_meshes = seen(highlight_meshes, meshes, Clip::Depth);
        let solid_meshes = seen(solid_meshes, meshes, Clip::Depth);
        let ghost_meshes = seen(ghost_meshes, meshes, Clip::Depth);
        let overlay_meshes = seen(overlay_meshes, meshes, Clip::Depth);
        let silhouette_refs = seen(silhouette_refs, &self.silhouette_cache, Clip::Depth);
        let flat_runs = runs_in(&draw.flat_points, Clip::Frame);
        let colour_runs = runs_in(&draw.colour_points, Clip::Frame);
        let occluder_runs = runs_in(&draw.occluder_points, Clip::Depth);
        let highlight_runs = runs_in(&draw.highlight_points, Clip::Depth);
        timings.points_drawn = [&flat_runs, &colour_runs, &occluder_runs, &highlight_runs]
            .iter()
            .flat_map(|l| l.iter().flatten())
            .map(|r| u64::from(r.end - r.start))
            .sum();
        // On a frame cleared transparent with nothing under the overlays,
        // the highlight's surfaces write its fill straight: what marking
        // the stencil and filling the marked samples would leave there (the
        // fill over a transparent pixel is the fill), in one draw.
        let highlight_direct = windowed && draw.clear == [0.0; 4];
        // Else its fill: a quad over where the depth-tested layers may
        // draw, kept to the marked samples by the stencil.
        let fill_buf = match clip_to(Clip::Depth) {
            Some(r)
                if !highlight_direct
                    && (!highlight_meshes.is_empty()
                        || highlight_runs.iter().any(|r| !r.is_empty())) =>
            {
                let verts = quad(
                    [r.x0 as f32, r.y0 as f32],
                    [r.x1 as f32, r.y1 as f32],
                    [0.0, 0.0],
                    [1.0, 1.0],
                    rgba8(draw.highlight_colour),
                );
                Some(buffer(
                    &self.ctx.device,
                    "highlight fill",
                    bytemuck::cast_slice(&verts),
                    wgpu::BufferUsages::VERTEX,
                ))
            }
            _ => None,
        };
        // Only the occluders' and highlight's splats read the silhouettes.
        let clipped_splats = occluder_runs
            .iter()
            .chain(&highlight_runs)
            .any(|r| !r.is_empty());

        let background = draw.background_image.as_ref().map(|img| {
            let view = texture_from_image(&self.ctx, img, "background");
            let bind = self.overlay.bind(&self.ctx.device, &view);
            let verts = quad(
                [0.0, 0.0],
                [w as f32, h as f32],
                [0.0, 0.0],
                [1.0, 1.0],
                [255; 4],
            );
            (
                bind,
                buffer(
                    &self.ctx.device,
                    "background",
                    bytemuck::cast_slice(&verts),
                    wgpu::BufferUsages::VERTEX,
                ),
            )
        });
        timings.upload_ms = ms_since(started);

        // The frame pass's draws, in order, in groups (a pass each when
        // profiling).
        let groups: [(&'static str, Clip, Vec<Step<'_>>); 6] = [
            ("background", Clip::Frame, vec![Step::Background]),
            (
                "cloud",
                Clip::Frame,
                vec![
                    Step::Meshes(&under_meshes, MeshMode::Opaque),
                    Step::Points(&draw.flat_points, &flat_runs, PointMode::Flat),
                    Step::Points(&draw.colour_points, &colour_runs, PointMode::Opaque),
                    Step::Meshes(&colour_meshes, MeshMode::Opaque),
                ],
            ),
            (
                "occluders",
                Clip::Depth,
                vec![
                    Step::Points(&draw.occluder_points, &occluder_runs, PointMode::DepthOnly),
                    Step::Meshes(&occluder_meshes, MeshMode::DepthOnly),
                    Step::Meshes(&behind_meshes, MeshMode::DepthBehind),
                ],
            ),
            (
                "highlight",
                Clip::Depth,
                if highlight_direct {
                    vec![
                        Step::Points(
                            &draw.highlight_points,
                            &highlight_runs,
                            PointMode::Highlight,
                        ),
                        Step::Meshes(&highlight_meshes, MeshMode::Highlight),
                    ]
                } else {
                    vec![
                        Step::Points(
                            &draw.highlight_points,
                            &highlight_runs,
                            PointMode::DepthMark,
                        ),
                        Step::Meshes(&highlight_meshes, MeshMode::DepthMark),
                        Step::HighlightFill,
                    ]
                },
            ),
            (
                "overlays",
                Clip::Depth,
                vec![
                    Step::Meshes(&ghost_meshes, MeshMode::Ghost),
                    Step::Meshes(&solid_meshes, MeshMode::Solid),
                    Step::Meshes(&overlay_meshes, MeshMode::Overlay),
                ],
            ),
            ("screen", Clip::Screen, vec![Step::Shapes, Step::Text]),
        ];
        let frame_draws = FrameDraws {
            transient: &transient,
            background: background.as_ref(),
            shapes: shapes_buf.as_ref().map(|b| (b, draw.shapes.len() as u32)),
            fill: fill_buf.as_ref(),
            one_sided: draw.one_sided,
            text: text
                .as_ref()
                .map(|t| (&t.bind, &t.buffer, t.vertices.len() as u32)),
        };
        let targets = self.targets.as_ref().ok_or(RenderError::BadSize(w, h))?;
        let profiling = self.profiling;
        let mut encoder = self.ctx.device.create_command_encoder(&Default::default());
        let mut pass_started = std::time::Instant::now();
        // With profiling, ends the pass just recorded: submits and waits.
        let mut end_pass =
            |encoder: &mut wgpu::CommandEncoder, name: &'static str| -> Result<(), RenderError> {
                if profiling {
                    let done = std::mem::replace(
                        encoder,
                        self.ctx.device.create_command_encoder(&Default::default()),
                    );
                    self.ctx.queue.submit([done.finish()]);
                    self.wait()?;
                    timings.passes.push(PassTiming {
                        name,
                        ms: ms_since(pass_started),
                    });
                    pass_started = std::time::Instant::now();
                }
                Ok(())
            };
        // The silhouettes first, into their own id image (cleared to
        // "none" even when there are none, so that nothing is clipped);
        // skipped when no splat that reads them is drawn.
        if clipped_splats {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("silhouettes"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &targets.ids,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT),
                        store: wgpu::StoreOp::Store,
                    },
                })],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: targets.ids_depth.as_ref().unwrap_or(&targets.depth),
                    depth_ops: Some(wgpu::Operations {
                        load: wgpu::LoadOp::Clear(0.0),
                        store: wgpu::StoreOp::Discard,
                    }),
                    // The stencil cleared too, though the id pass does not
                    // use it: a depth-only clear of a depth-stencil target
                    // keeps the stencil, which llvmpipe does pixel by pixel
                    // (1.4-1.6 ms of a 1280 x 720 frame, against a fill).
                    stencil_ops: Some(wgpu::Operations {
                        load: wgpu::LoadOp::Clear(0),
                        store: wgpu::StoreOp::Discard,
                    }),
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_bind_group(0, &self.frame.bind_group, &[]);
            if let Some(rect) = clip_to(Clip::Depth) {
                set_scissor(&mut pass, rect);
                for r in &silhouette_refs {
                    let g = gpu_mesh(&self.silhouette_cache, &transient, r);
                    self.silhouettes.draw(
                        &mut pass,
                        g.closed && draw.one_sided,
                        &g.vertices,
                        &g.indices,
                        g.count,
                    );
                }
            }
        }
        end_pass(&mut encoder, "silhouettes")?;
        // The frame pass: one, or one per group when profiling (each after
        // the first loading what the one before stored).
        let multisampled = targets.samples > 1;
        // With one sample, anti-aliasing on the read-back frame, where
        // something other than the clear colour may be.
        let aa_rects = if multisampled {
            Vec::new()
        } else if windowed {
            rects.list()
        } else {
            vec![full]
        };
        // Outside them, a windowed frame is its clear colour: every draw
        // was scissored to them.
        let outside = if windowed && !multisampled {
            fxaa::ResolveOutside::OneColour
        } else {
            fxaa::ResolveOutside::Copy
        };
        let runs: Vec<std::ops::Range<usize>> = if profiling {
            (0..groups.len()).map(|i| i..i + 1).collect()
        } else {
            std::iter::once(0..groups.len()).collect()
        };
        let last_run = runs.len() - 1;
        for (run, range) in runs.into_iter().enumerate() {
            let (first, last) = (run == 0, run == last_run);
            let c = draw.clear;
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
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some(groups[range.start].0),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: targets
                        .colour_msaa
                        .as_ref()
                        .unwrap_or(&targets.resolve_view),
                    depth_slice: None,
                    resolve_target: (last && multisampled).then_some(&targets.resolve_view),
                    ops: wgpu::Operations {
                        load: if first {
                            wgpu::LoadOp::Clear(wgpu::Color {
                                r: (c[0] * c[3]) as f64,
                                g: (c[1] * c[3]) as f64,
                                b: (c[2] * c[3]) as f64,
                                a: c[3] as f64,
                            })
                        } else {
                            wgpu::LoadOp::Load
                        },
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
            for (_, clip, steps) in &groups[range.clone()] {
                let Some(rect) = clip_to(*clip) else {
                    continue;
                };
                set_scissor(&mut pass, rect);
                for step in steps {
                    self.draw_step(&mut pass, targets, &frame_draws, step);
                }
            }
            // The whole frame again before the pass ends: GL resolves the
            // multisampled target with a blit, which the scissor clips.
            set_scissor(&mut pass, full);
            drop(pass);
            end_pass(&mut encoder, groups[range.start].0)?;
        }
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &targets.resolve,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &targets.readback,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(targets.padded_row),
                    rows_per_image: Some(h),
                },
            },
            wgpu::Extent3d {
                width: w,
                height: h,
                depth_or_array_layers: 1,
            },
        );
        let submit_started = std::time::Instant::now();
        timings.encode_ms = ms_since(started) - timings.upload_ms;
        self.ctx.queue.submit([encoder.finish()]);
        let slice = targets.readback.slice(..);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.wait()?;
        rx.recv()
            .map_err(|e| RenderError::Readback(e.to_string()))?
            .map_err(|e| RenderError::Readback(e.to_string()))?;
        timings.gpu_ms = ms_since(submit_started);
        if profiling {
            timings.passes.push(PassTiming {
                name: "copy",
                ms: timings.gpu_ms,
            });
        }
        let convert_started = std::time::Instant::now();
        if out.dimensions() != (w, h) {
            *out = image::RgbaImage::new(w, h);
        }
        {
            let data = slice
                .get_mapped_range()
                .map_err(|e| RenderError::Readback(e.to_string()))?;
            fxaa::resolve(
                &data,
                targets.padded_row as usize,
                w,
                h,
                &aa_rects,
                outside,
                out,
            );
        }
        targets.readback.unmap();
        timings.readback_ms = ms_since(convert_started);
        self.timings = timings;
        match self.take_errors() {
            Some(e) => Err(RenderError::Gpu(e)),
            None => Ok(()),
        }
    }

    /// Waits for the queue's work.
    fn wait(&self) -> Result<(), RenderError> {
        self.ctx
            .device
            .poll(wgpu::PollType::Wait {
                submission_index: None,
                timeout: None,
            })
            .map(|_| ())
            .map_err(|e| RenderError::Readback(e.to_string()))
    }

    /// This frame's text: its atlas's bind group, vertices and their
    /// count. The atlas is rasterised and uploaded only when the frame's
    /// texts differ from the last frame's in what they say (text, size,
    /// weight): a HUD whose words stay reuses it, only its quads move.
    fn text_draw(&mut self, draw: &FrameDraw) -> Option<TextDraw> {
        if draw.texts.is_empty() {
            return None;
        }
        let same_texts = |a: &TextAtlas| {
            a.key.len() == draw.texts.len()
                && a.key.iter().zip(&draw.texts).all(|(k, t)| k.matches(t))
        };
        if !self.text_atlas.as_ref().is_some_and(same_texts) {
            let key: Vec<TextKey> = draw.texts.iter().map(TextKey::of).collect();
            let (img, quads) = self
                .rasteriser
                .rasterise(&self.fonts, &draw.texts, ATLAS_SIZE);
            // Upload only the rows in use.
            let used = quads
                .iter()
                .map(|q| (q.max_uv[1] * ATLAS_SIZE as f32).ceil() as u32 + 1)
                .max()
                .unwrap_or(1)
                .clamp(1, ATLAS_SIZE);
            let scale = ATLAS_SIZE as f32 / used as f32;
            let quads: Vec<text::GlyphQuad> = quads
                .into_iter()
                .map(|mut q| {
                    q.min_uv[1] *= scale;
                    q.max_uv[1] *= scale;
                    q
                })
                .collect();
            let img = image::imageops::crop_imm(&img, 0, 0, ATLAS_SIZE, used).to_image();
            let view = texture_from_image(&self.ctx, &img, "text atlas");
            self.text_atlas = Some(TextAtlas {
                key,
                bind: self.overlay.bind(&self.ctx.device, &view),
                quads,
            });
        }
        let atlas = self.text_atlas.as_ref()?;
        let vertices: Vec<Vertex2d> = atlas
            .quads
            .iter()
            .filter_map(|g| {
                // Placed where this frame's item is, snapped as the
                // rasteriser snaps.
                let t = draw.texts.get(g.item)?;
                let o = t.origin_px;
                let min = [
                    (o[0] + g.offset_px[0]).round(),
                    (o[1] + g.offset_px[1]).round(),
                ];
                let max = [
                    min[0] + (g.max_px[0] - g.min_px[0]),
                    min[1] + (g.max_px[1] - g.min_px[1]),
                ];
                Some(quad(min, max, g.min_uv, g.max_uv, rgba8(t.colour)))
            })
            .flatten()
            .collect();
        if vertices.is_empty() {
            return None;
        }
        let buf = buffer(
            &self.ctx.device,
            "text",
            bytemuck::cast_slice(&vertices),
            wgpu::BufferUsages::VERTEX,
        );
        Some(TextDraw {
            bind: atlas.bind.clone(),
            buffer: buf,
            vertices,
        })
    }

    fn draw_step(
        &self,
        pass: &mut wgpu::RenderPass<'_>,
        targets: &Targets,
        d: &FrameDraws<'_>,
        step: &Step<'_>,
    ) {
        match step {
            Step::Background => {
                if let Some((bind, buf)) = d.background {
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
                    let g = gpu_mesh(&self.mesh_cache, d.transient, r);
                    self.mesh.draw(
                        pass,
                        *mode,
                        g.closed && d.one_sided,
                        &g.vertices,
                        &g.indices,
                        g.count,
                    );
                }
            }
            Step::HighlightFill => {
                if let Some(buf) = d.fill {
                    self.overlay.draw_fill(pass, &self.white, buf, 6);
                }
            }
            Step::Shapes => {
                if let Some((buf, n)) = d.shapes {
                    self.overlay.draw(pass, &self.white, buf, n);
                }
            }
            Step::Text => {
                if let Some((bind, buf, n)) = d.text {
                    self.overlay.draw(pass, bind, buf, n);
                }
            }
        }
    }
}

/// Where a group of the frame pass may draw on a frame without a
/// background ([`bounds::OverlayRects`]).
#[derive(Debug, Clone, Copy)]
enum Clip {
    Frame,
    Depth,
    Screen,
}

/// One draw of the frame pass.
enum Step<'d> {
    Background,
    Meshes(&'d [(Option<u64>, usize)], MeshMode),
    /// Sets, each with the runs of its points to draw.
    Points(&'d [PointSet], &'d [Vec<std::ops::Range<u32>>], PointMode),
    /// The highlight's fill where its depth pass marked the stencil.
    HighlightFill,
    Shapes,
    Text,
}

/// This frame's GPU buffers the steps draw from.
struct FrameDraws<'d> {
    transient: &'d [GpuMesh],
    background: Option<&'d (wgpu::BindGroup, wgpu::Buffer)>,
    shapes: Option<(&'d wgpu::Buffer, u32)>,
    /// The highlight's fill quad.
    fill: Option<&'d wgpu::Buffer>,
    /// [`FrameDraw::one_sided`].
    one_sided: bool,
    text: Option<(&'d wgpu::BindGroup, &'d wgpu::Buffer, u32)>,
}

/// What a text item's glyphs depend on: not its place or colour.
#[derive(Debug, Clone, PartialEq)]
struct TextKey {
    text: String,
    size_px: u32,
    weight: crate::draw::text::Weight,
}

impl TextKey {
    fn of(t: &crate::draw::text::TextItem) -> Self {
        Self {
            text: t.text.clone(),
            size_px: t.size_px.to_bits(),
            weight: t.weight,
        }
    }

    /// Whether `t` has these glyphs (compared without a copy).
    fn matches(&self, t: &crate::draw::text::TextItem) -> bool {
        self.text == t.text && self.size_px == t.size_px.to_bits() && self.weight == t.weight
    }
}

/// This frame's text: the atlas's bind group, the glyphs' vertices and
/// their buffer.
struct TextDraw {
    bind: wgpu::BindGroup,
    buffer: wgpu::Buffer,
    vertices: Vec<Vertex2d>,
}

/// Scissors a pass to `r`.
fn set_scissor(pass: &mut wgpu::RenderPass<'_>, r: fxaa::PixelRect) {
    pass.set_scissor_rect(r.x0, r.y0, r.x1 - r.x0, r.y1 - r.y0);
}

/// The last frame's text atlas and its glyphs' quads (placed at the
/// origins of the frame that made it; [`text::GlyphQuad::offset_px`]
/// places them anew).
struct TextAtlas {
    key: Vec<TextKey>,
    bind: wgpu::BindGroup,
    quads: Vec<text::GlyphQuad>,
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

fn ms_since(t: std::time::Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}
