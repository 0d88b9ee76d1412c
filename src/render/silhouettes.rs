//! The silhouette pipeline (`shaders/silhouettes.wgsl`): the buildings'
//! extrusions as an id image, so that point splats can be clipped at their
//! building's outline (see [`super::points`]).
//!
//! A panorama's cloud has one point per depth-map cell (512 around a turn,
//! 0.7 degrees), and each splat covers its cell: at a building's vertical
//! edge the splats overhang the true edge by up to half a cell, which hides
//! up to half a cell of whatever stands behind (seen from the panorama; on
//! a 320-pixel frame 20 degrees across, 5 pixels). Where a panorama
//! aligned the building's footprint onto its walls, the outline ends within
//! centimetres of the wall's: a splat whose centre lies inside its
//! building's silhouette is clipped to it. A splat whose centre lies outside (the building is bigger than
//! mapped, or taller) is kept whole: the cloud knows better there.

use std::collections::HashMap;

use super::frame_pass::set_scissor;
use super::prepare::{gpu_mesh, Clip, GpuMesh, Prepared};
use super::{FrameResources, Targets};
pub use crate::draw::{SilhouetteMesh, SilhouetteVertex};

/// The id target's format.
pub const ID_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R32Uint;

/// The pipeline, and the layout the splats read the id image through.
pub struct SilhouettesPipeline {
    pipeline: wgpu::RenderPipeline,
    /// For closed solids: back faces culled (the nearest surface's id is
    /// the same).
    one_sided: wgpu::RenderPipeline,
    /// The layout of the id image's bind group (group 1 of `points.wgsl`).
    pub ids_layout: wgpu::BindGroupLayout,
}

impl SilhouettesPipeline {
    /// Creates the pipeline, its depth in `depth_format` (the frame's: with
    /// one sample a pixel the id pass uses the frame's depth target before
    /// the frame pass clears it).
    pub fn new(
        device: &wgpu::Device,
        frame: &FrameResources,
        depth_format: wgpu::TextureFormat,
    ) -> Self {
        let module = super::shader_module(
            device,
            "silhouettes.wgsl",
            include_str!("../../shaders/silhouettes.wgsl"),
        );
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("silhouettes"),
            bind_group_layouts: &[Some(&frame.layout)],
            immediate_size: 0,
        });
        let attrs = wgpu::vertex_attr_array![0 => Float32x3, 1 => Uint32, 2 => Float32x3];
        let make = |cull_mode| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some("silhouettes"),
                layout: Some(&layout),
                vertex: wgpu::VertexState {
                    module: &module,
                    entry_point: Some("vs_main"),
                    compilation_options: Default::default(),
                    buffers: &[Some(wgpu::VertexBufferLayout {
                        array_stride: std::mem::size_of::<SilhouetteVertex>() as u64,
                        step_mode: wgpu::VertexStepMode::Vertex,
                        attributes: &attrs,
                    })],
                },
                primitive: wgpu::PrimitiveState {
                    cull_mode,
                    ..Default::default()
                },
                depth_stencil: Some(wgpu::DepthStencilState {
                    format: depth_format,
                    depth_write_enabled: Some(true),
                    depth_compare: Some(wgpu::CompareFunction::GreaterEqual),
                    stencil: Default::default(),
                    bias: Default::default(),
                }),
                multisample: Default::default(),
                fragment: Some(wgpu::FragmentState {
                    module: &module,
                    entry_point: Some("fs_main"),
                    compilation_options: Default::default(),
                    targets: &[Some(wgpu::ColorTargetState {
                        format: ID_FORMAT,
                        blend: None,
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let pipeline = make(None);
        let one_sided = make(Some(wgpu::Face::Back));
        let ids_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("silhouette ids"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                // The points' vertex stage reads their centres' ids, the
                // fragment stage each fragment's.
                visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                ty: wgpu::BindingType::Texture {
                    sample_type: wgpu::TextureSampleType::Uint,
                    view_dimension: wgpu::TextureViewDimension::D2,
                    multisampled: false,
                },
                count: None,
            }],
        });
        Self {
            pipeline,
            one_sided,
            ids_layout,
        }
    }

    /// The bind group through which the splats read `ids`.
    pub fn bind(&self, device: &wgpu::Device, ids: &wgpu::TextureView) -> wgpu::BindGroup {
        device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("silhouette ids"),
            layout: &self.ids_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: wgpu::BindingResource::TextureView(ids),
            }],
        })
    }

    /// Draws `count` indices; of a closed solid, one-sided.
    pub fn draw(
        &self,
        pass: &mut wgpu::RenderPass<'_>,
        closed: bool,
        vertices: &wgpu::Buffer,
        indices: &wgpu::Buffer,
        count: u32,
    ) {
        if count == 0 {
            return;
        }
        pass.set_pipeline(if closed {
            &self.one_sided
        } else {
            &self.pipeline
        });
        pass.set_vertex_buffer(0, vertices.slice(..));
        pass.set_index_buffer(indices.slice(..), wgpu::IndexFormat::Uint32);
        pass.draw_indexed(0..count, 0, 0..1);
    }

    /// Records the silhouettes' pass into their id image (cleared to
    /// "none", so that nothing is clipped where none is drawn), scissored
    /// to where the depth-tested overlays may draw.
    pub(super) fn record_pass(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        targets: &Targets,
        frame: &FrameResources,
        p: &Prepared<'_>,
        cache: &HashMap<u64, GpuMesh>,
    ) {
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
                // The stencil cleared too, though the id pass does not use
                // it: a depth-only clear of a depth-stencil target keeps
                // the stencil, which llvmpipe does pixel by pixel (1.4-1.6
                // ms of a 1280 x 720 frame, against a fill).
                stencil_ops: Some(wgpu::Operations {
                    load: wgpu::LoadOp::Clear(0),
                    store: wgpu::StoreOp::Discard,
                }),
            }),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_bind_group(0, &frame.bind_group, &[]);
        if let Some(rect) = p.clips.rect(Clip::Depth) {
            set_scissor(&mut pass, rect);
            for r in &p.meshes.silhouettes {
                let g = gpu_mesh(cache, &p.transient, r);
                self.draw(
                    &mut pass,
                    g.closed && p.draw.one_sided,
                    &g.vertices,
                    &g.indices,
                    g.count,
                );
            }
        }
    }
}
