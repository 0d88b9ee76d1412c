//! The finished frame into a caller's texture: the output pass
//! (`shaders/output.wgsl`), for a display pipeline that composes the
//! overlay on its own GPU instead of reading it back
//! ([`super::Renderer::render_to_texture`]).
//!
//! Takes the resolved frame (premultiplied, in [`super::Targets`]) and an
//! [`OutputTarget`]: the caller's texture, in one of the colour formats a
//! display pipeline presents ([`OUTPUT_FORMATS`]), with the alpha it wants
//! and whether the overlay replaces its content or is blended over it.
//! Gives one render pass into that texture (or, where the texture is the
//! frame's own format and wants its bytes, a texture copy), recorded into
//! the frame's encoder: no read-back, no wait.

use std::collections::HashMap;

use super::{FrameResources, RenderError};

/// The colour formats a caller's texture may have: RGBA8 and BGRA8, sRGB
/// or not.
pub const OUTPUT_FORMATS: [wgpu::TextureFormat; 4] = [
    wgpu::TextureFormat::Rgba8Unorm,
    wgpu::TextureFormat::Rgba8UnormSrgb,
    wgpu::TextureFormat::Bgra8Unorm,
    wgpu::TextureFormat::Bgra8UnormSrgb,
];

/// How the overlay's colours carry its alpha in the caller's texture.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum OutputAlpha {
    /// Colours multiplied by alpha (what compositors blend with `one,
    /// one-minus-src-alpha`). In an sRGB texture, premultiplied in linear
    /// light: the colour decoded, then multiplied.
    #[default]
    Premultiplied,
    /// Straight colours beside their alpha (PNG's; what the read-back path
    /// gives).
    Straight,
}

/// What becomes of the caller's texture's content.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum OutputBlend {
    /// The overlay replaces it (transparent where nothing was drawn).
    #[default]
    Replace,
    /// The overlay is blended over it (source over, by the texture's
    /// alpha convention; in an sRGB texture the hardware blends in linear
    /// light).
    Over,
}

/// A caller's texture to draw a frame into.
#[derive(Debug, Clone, Copy)]
pub struct OutputTarget<'t> {
    /// The texture: the frame's size, one of [`OUTPUT_FORMATS`], usable as
    /// a render attachment, on the renderer's device.
    pub texture: &'t wgpu::Texture,
    /// How its colours carry alpha.
    pub alpha: OutputAlpha,
    /// Replace its content or blend over it.
    pub blend: OutputBlend,
}

impl<'t> OutputTarget<'t> {
    /// `texture`, premultiplied, its content replaced.
    pub fn new(texture: &'t wgpu::Texture) -> Self {
        Self {
            texture,
            alpha: OutputAlpha::Premultiplied,
            blend: OutputBlend::Replace,
        }
    }

    /// With the given alpha convention.
    pub fn with_alpha(mut self, alpha: OutputAlpha) -> Self {
        self.alpha = alpha;
        self
    }

    /// With the given blending.
    pub fn with_blend(mut self, blend: OutputBlend) -> Self {
        self.blend = blend;
        self
    }

    /// Checks the texture against a `w` x `h` frame.
    pub(super) fn check(&self, (w, h): (u32, u32)) -> Result<(), RenderError> {
        let t = self.texture;
        let bad = |why: String| Err(RenderError::BadTarget(why));
        if !OUTPUT_FORMATS.contains(&t.format()) {
            return bad(format!(
                "its format is {:?}; the renderer draws into {OUTPUT_FORMATS:?}",
                t.format()
            ));
        }
        if (t.width(), t.height()) != (w, h) || t.depth_or_array_layers() != 1 {
            return bad(format!(
                "it is {} x {} x {}; the frame is {w} x {h} x 1",
                t.width(),
                t.height(),
                t.depth_or_array_layers()
            ));
        }
        if t.sample_count() != 1 || t.mip_level_count() != 1 {
            return bad(format!(
                "it has {} samples and {} mip levels; the renderer draws one of each",
                t.sample_count(),
                t.mip_level_count()
            ));
        }
        if !self.copies() && !t.usage().contains(wgpu::TextureUsages::RENDER_ATTACHMENT) {
            return bad(format!("its usage {:?} lacks RENDER_ATTACHMENT", t.usage()));
        }
        Ok(())
    }

    /// Whether the frame's bytes go over as they are, by a copy: the
    /// frame's own format, premultiplied, replaced, and the texture takes
    /// copies.
    fn copies(&self) -> bool {
        let t = self.texture;
        t.format() == super::Targets::COLOUR_FORMAT
            && self.alpha == OutputAlpha::Premultiplied
            && self.blend == OutputBlend::Replace
            && t.usage().contains(wgpu::TextureUsages::COPY_DST)
    }
}

/// The output pass's pipelines, one per target format, alpha and blend
/// (made when first asked for), and the layout of the frame it reads.
pub struct OutputPipeline {
    module: wgpu::ShaderModule,
    layout: wgpu::PipelineLayout,
    /// The layout of the resolved frame's bind group (group 1).
    pub frame_layout: wgpu::BindGroupLayout,
    pipelines: HashMap<(wgpu::TextureFormat, OutputAlpha, OutputBlend), wgpu::RenderPipeline>,
}

impl OutputPipeline {
    /// The shader and layouts; no pipeline yet.
    pub fn new(device: &wgpu::Device, frame: &FrameResources) -> Self {
        let module = super::shader_module(
            device,
            "output.wgsl",
            include_str!("../../shaders/output.wgsl"),
        );
        let frame_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("output frame"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Texture {
                    sample_type: wgpu::TextureSampleType::Float { filterable: false },
                    view_dimension: wgpu::TextureViewDimension::D2,
                    multisampled: false,
                },
                count: None,
            }],
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("output"),
            bind_group_layouts: &[Some(&frame.layout), Some(&frame_layout)],
            immediate_size: 0,
        });
        Self {
            module,
            layout,
            frame_layout,
            pipelines: HashMap::new(),
        }
    }

    /// The bind group reading a resolved frame.
    pub(super) fn bind(&self, device: &wgpu::Device, view: &wgpu::TextureView) -> wgpu::BindGroup {
        device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("output frame"),
            layout: &self.frame_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: wgpu::BindingResource::TextureView(view),
            }],
        })
    }

    fn pipeline(
        &mut self,
        device: &wgpu::Device,
        target: &OutputTarget<'_>,
    ) -> &wgpu::RenderPipeline {
        let format = target.texture.format();
        let key = (format, target.alpha, target.blend);
        let (module, layout) = (&self.module, &self.layout);
        self.pipelines.entry(key).or_insert_with(|| {
            let fs_entry = match (target.alpha, format.is_srgb()) {
                (OutputAlpha::Premultiplied, false) => "fs_premultiplied",
                (OutputAlpha::Straight, false) => "fs_straight",
                (OutputAlpha::Premultiplied, true) => "fs_premultiplied_srgb",
                (OutputAlpha::Straight, true) => "fs_straight_srgb",
            };
            let blend = match (target.blend, target.alpha) {
                (OutputBlend::Replace, _) => None,
                (OutputBlend::Over, OutputAlpha::Premultiplied) => {
                    Some(wgpu::BlendState::PREMULTIPLIED_ALPHA_BLENDING)
                }
                (OutputBlend::Over, OutputAlpha::Straight) => {
                    Some(wgpu::BlendState::ALPHA_BLENDING)
                }
            };
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some("output"),
                layout: Some(layout),
                vertex: wgpu::VertexState {
                    module,
                    entry_point: Some("vs_full"),
                    compilation_options: Default::default(),
                    buffers: &[],
                },
                primitive: Default::default(),
                depth_stencil: None,
                multisample: Default::default(),
                fragment: Some(wgpu::FragmentState {
                    module,
                    entry_point: Some(fs_entry),
                    compilation_options: Default::default(),
                    targets: &[Some(wgpu::ColorTargetState {
                        format,
                        blend,
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                multiview_mask: None,
                cache: None,
            })
        })
    }

    /// Records the frame (`resolved`, read through `frame_bind`) into
    /// `target`: a copy where it takes the bytes as they are, else the
    /// output pass.
    pub(super) fn record(
        &mut self,
        device: &wgpu::Device,
        encoder: &mut wgpu::CommandEncoder,
        frame: &FrameResources,
        (resolved, frame_bind): (&wgpu::Texture, &wgpu::BindGroup),
        target: &OutputTarget<'_>,
    ) {
        if target.copies() {
            encoder.copy_texture_to_texture(
                resolved.as_image_copy(),
                target.texture.as_image_copy(),
                resolved.size(),
            );
            return;
        }
        let pipeline = self.pipeline(device, target);
        let view = target.texture.create_view(&Default::default());
        let load = match target.blend {
            OutputBlend::Replace => wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT),
            OutputBlend::Over => wgpu::LoadOp::Load,
        };
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("output"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: &view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load,
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: None,
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_pipeline(pipeline);
        pass.set_bind_group(0, &frame.bind_group, &[]);
        pass.set_bind_group(1, frame_bind, &[]);
        pass.draw(0..3, 0..1);
    }
}
