//! What every pass shares: the per-frame uniform (`shaders/frame.wgsl`,
//! joined before each pipeline's shader) and the offscreen targets of one
//! size.
//!
//! Takes a [`FrameDraw`]'s camera and highlight settings; gives the
//! [`FrameUniform`] written once a frame, and [`Targets`]: the
//! (multisampled) colour and depth-stencil targets, the silhouettes' id
//! image, the resolved frame and its read-back buffer.

use super::{rgba8, silhouettes, FrameDraw, RenderContext, NEAR_M};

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
    /// The frame's ground `[a, b, c, 0]`, `z = a x + b y + c`
    /// ([`FrameDraw::ground_plane`]): what lifts the vertices standing on
    /// it.
    pub ground_plane: [f32; 4],
}

const _: () = assert!(std::mem::size_of::<FrameUniform>() == 128);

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
    pub(super) buffer: wgpu::Buffer,
    pub(super) bind_group: wgpu::BindGroup,
}

impl FrameResources {
    pub(super) fn new(device: &wgpu::Device) -> Self {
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
    pub(super) size: (u32, u32),
    pub(super) samples: u32,
    /// The multisampled target the frame pass draws into, resolved into
    /// `resolve`; with one sample the pass draws into `resolve` itself.
    pub(super) colour_msaa: Option<wgpu::TextureView>,
    pub(super) depth: wgpu::TextureView,
    /// The silhouettes' id image, its depth, and the splats' bind group
    /// reading it.
    pub(super) ids: wgpu::TextureView,
    /// `None`: the id pass uses `depth` (one sample a pixel).
    pub(super) ids_depth: Option<wgpu::TextureView>,
    pub(super) ids_bind: wgpu::BindGroup,
    pub(super) resolve: wgpu::Texture,
    pub(super) resolve_view: wgpu::TextureView,
    /// The output pass's bind group reading `resolve`.
    pub(super) output_bind: wgpu::BindGroup,
    /// The read-back buffers: one, and a second once a stereo pair is
    /// drawn (its second eye is copied there while the first is still
    /// mapped and read: [`super::Renderer::render_pair`]).
    pub(super) readback: Vec<wgpu::Buffer>,
    pub(super) padded_row: u32,
}

impl Targets {
    /// Colour format of the frames.
    pub const COLOUR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
    // (Depth is a stencil format, float where the adapter has one: the
    // stencil marks where the highlight is seen, see [`StencilUse`].)

    pub(super) fn new(
        ctx: &RenderContext,
        silhouettes: &silhouettes::SilhouettesPipeline,
        output: &super::output::OutputPipeline,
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
            wgpu::TextureUsages::RENDER_ATTACHMENT
                | wgpu::TextureUsages::COPY_SRC
                | wgpu::TextureUsages::TEXTURE_BINDING,
        );
        let resolve_view = resolve.create_view(&Default::default());
        let padded_row = (w * 4).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT)
            * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let readback = vec![readback_buffer(device, padded_row, h)];
        Self {
            size: (w, h),
            samples,
            colour_msaa,
            depth: depth.create_view(&Default::default()),
            ids,
            ids_depth,
            ids_bind,
            output_bind: output.bind(device, &resolve_view),
            resolve_view,
            resolve,
            readback,
            padded_row,
        }
    }
}

impl Targets {
    /// Makes read-back buffers until there are `n`.
    pub(super) fn ensure_readbacks(&mut self, device: &wgpu::Device, n: usize) {
        while self.readback.len() < n {
            let b = readback_buffer(device, self.padded_row, self.size.1);
            self.readback.push(b);
        }
    }
}

/// A buffer to copy a frame of `h` rows of `padded_row` bytes into and
/// map.
fn readback_buffer(device: &wgpu::Device, padded_row: u32, h: u32) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("readback"),
        size: padded_row as u64 * h as u64,
        usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
        mapped_at_creation: false,
    })
}

impl FrameUniform {
    /// The uniform of `draw` on a `w` x `h` frame.
    pub fn of(draw: &FrameDraw, (w, h): (u32, u32)) -> Self {
        let m = draw.camera.clip_from_world(NEAR_M).as_mat4();
        Self {
            clip_from_world: m.to_cols_array_2d(),
            viewport_px: [w as f32, h as f32],
            focal_px: draw.camera.intrinsics.fx as f32,
            point_scale: draw.point_scale,
            highlight_alpha: draw.highlight_alpha.clamp(0.0, 1.0),
            _pad: [0.0; 3],
            highlight_rgba: highlight_rgba(draw.highlight_colour, draw.highlight_alpha),
            ground_plane: {
                let [a, b, c] = draw.ground_plane;
                [a, b, c, 0.0]
            },
        }
    }
}

/// The highlight's fill as the fill quad leaves it on a transparent pixel:
/// its colour in 8 bits (the quad's vertex colour), its alpha times
/// `alpha` (within 0..1), premultiplied.
fn highlight_rgba(colour: [f32; 4], alpha: f32) -> [f32; 4] {
    let c = rgba8(colour).map(|k| f32::from(k) / 255.0);
    let a = c[3] * alpha.clamp(0.0, 1.0);
    [c[0] * a, c[1] * a, c[2] * a, a]
}
