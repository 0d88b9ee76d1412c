//! How the pipelines are made: the shape every draw pipeline shares (the
//! frame's uniform at group 0, its depth-stencil and colour targets) and
//! the stencil's uses.
//!
//! Takes a pipeline's shader module, vertex layouts and [`PassState`];
//! gives the `wgpu::RenderPipeline` that [`super::points`],
//! [`super::mesh`] and [`super::overlay2d`] draw with.

use super::Targets;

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
