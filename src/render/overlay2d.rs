//! The screen-space pipeline (`shaders/overlay2d.wgsl`): textured triangles
//! in pixels, drawn over everything.

use super::FrameResources;
pub use crate::draw::Vertex2d;

/// The pipeline and its texture binding layout.
pub struct Overlay2dPipeline {
    pipeline: wgpu::RenderPipeline,
    /// The destination highlight's fill: blended where the stencil is
    /// marked ([`super::StencilUse::Marked`]).
    fill: wgpu::RenderPipeline,
    /// The layout of a texture and its sampler.
    pub texture_layout: wgpu::BindGroupLayout,
    sampler: wgpu::Sampler,
}

impl Overlay2dPipeline {
    /// Creates the pipeline.
    pub fn new(
        device: &wgpu::Device,
        frame: &FrameResources,
        depth_format: wgpu::TextureFormat,
        samples: u32,
    ) -> Self {
        let module = super::shader_module(
            device,
            "overlay2d.wgsl",
            include_str!("../../shaders/overlay2d.wgsl"),
        );
        let texture_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("overlay2d texture"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: true },
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                    count: None,
                },
            ],
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("overlay2d"),
            bind_group_layouts: &[Some(&frame.layout), Some(&texture_layout)],
            immediate_size: 0,
        });
        let attrs = wgpu::vertex_attr_array![0 => Float32x2, 1 => Float32x2, 2 => Unorm8x4];
        let buffers = [Some(wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<Vertex2d>() as u64,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &attrs,
        })];
        let make = |stencil, fs_entry| {
            super::overlay_pipeline(
                device,
                "overlay2d",
                &layout,
                &module,
                "vs_main",
                &buffers,
                depth_format,
                samples,
                super::PassState {
                    depth_write: false,
                    depth_compare: wgpu::CompareFunction::Always,
                    stencil,
                    cull_back: false,
                    blend: Some(wgpu::BlendState::PREMULTIPLIED_ALPHA_BLENDING),
                    write_mask: wgpu::ColorWrites::ALL,
                    fs_entry,
                },
            )
        };
        let pipeline = make(super::StencilUse::None, "fs_main");
        let fill = make(super::StencilUse::Marked, "fs_fill");
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("overlay2d"),
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            ..Default::default()
        });
        Self {
            pipeline,
            fill,
            texture_layout,
            sampler,
        }
    }

    /// A bind group for a texture.
    pub fn bind(&self, device: &wgpu::Device, view: &wgpu::TextureView) -> wgpu::BindGroup {
        device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("overlay2d texture"),
            layout: &self.texture_layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: wgpu::BindingResource::TextureView(view),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::Sampler(&self.sampler),
                },
            ],
        })
    }

    /// Draws `count` vertices with a texture.
    pub fn draw(
        &self,
        pass: &mut wgpu::RenderPass<'_>,
        texture: &wgpu::BindGroup,
        vertices: &wgpu::Buffer,
        count: u32,
    ) {
        Self::draw_with(&self.pipeline, pass, texture, vertices, count);
    }

    /// Draws the highlight's fill: `vertices` (a quad over where it may
    /// be, in its colour, with the white texture) where the stencil is
    /// marked.
    pub fn draw_fill(
        &self,
        pass: &mut wgpu::RenderPass<'_>,
        white: &wgpu::BindGroup,
        vertices: &wgpu::Buffer,
        count: u32,
    ) {
        // (Marked: not equal to this reference.)
        pass.set_stencil_reference(0);
        Self::draw_with(&self.fill, pass, white, vertices, count);
    }

    fn draw_with(
        pipeline: &wgpu::RenderPipeline,
        pass: &mut wgpu::RenderPass<'_>,
        texture: &wgpu::BindGroup,
        vertices: &wgpu::Buffer,
        count: u32,
    ) {
        if count == 0 {
            return;
        }
        pass.set_pipeline(pipeline);
        pass.set_bind_group(1, texture, &[]);
        pass.set_vertex_buffer(0, vertices.slice(..));
        pass.draw(0..count, 0..1);
    }
}
