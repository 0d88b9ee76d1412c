//! The mesh pipeline (`shaders/mesh.wgsl`): world triangles with a colour
//! per vertex.

use super::FrameResources;
pub use crate::draw::MeshVertex;

/// How a mesh draw treats colour and depth.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MeshMode {
    /// Opaque colour, depth tested and written, pushed 0.5% back in depth
    /// so that a cloud's points win ties (the virtual view's fallback).
    Opaque,
    /// Depth only (occluders, and a highlight's depth pass).
    DepthOnly,
    /// Depth only, marking the stencil where it passes (the destination
    /// highlight's surfaces: [`super::StencilUse::Mark`]).
    DepthMark,
    /// Blended, depth tested, not written (arrows, contours).
    Overlay,
    /// Depth only, pushed 0.5% back like `Opaque` (fallback occluders that
    /// a cloud's points win ties against).
    DepthBehind,
    /// Blended, depth tested and written (solid overlays: the raised turn
    /// arrow, whose near faces hide its far ones).
    Solid,
    /// Blended, drawn only where something nearer was drawn before it (the
    /// depth test passes behind), not written: the turn arrow's ghost, its
    /// part a building hides.
    Ghost,
    /// The highlight's fill colour written straight (not blended), depth
    /// tested and written: the destination highlight's surfaces on a frame
    /// cleared transparent with nothing under them, where this is what
    /// marking the stencil and filling it would leave, in one draw
    /// ([`super::FrameUniform::highlight_rgba`]).
    Highlight,
}

impl MeshMode {
    /// Every mode, in the order of their discriminants: the pipelines are
    /// indexed by `mode as usize` (a test holds the two orders together).
    const ALL: [MeshMode; 8] = [
        MeshMode::Opaque,
        MeshMode::DepthOnly,
        MeshMode::DepthMark,
        MeshMode::Overlay,
        MeshMode::DepthBehind,
        MeshMode::Solid,
        MeshMode::Ghost,
        MeshMode::Highlight,
    ];

    /// Its depth write, depth test, blending and colour writes.
    fn state(
        self,
    ) -> (
        bool,
        wgpu::CompareFunction,
        Option<wgpu::BlendState>,
        wgpu::ColorWrites,
    ) {
        let blend = Some(wgpu::BlendState::PREMULTIPLIED_ALPHA_BLENDING);
        match self {
            MeshMode::Opaque | MeshMode::Highlight => (
                true,
                wgpu::CompareFunction::GreaterEqual,
                None,
                wgpu::ColorWrites::ALL,
            ),
            MeshMode::DepthOnly | MeshMode::DepthBehind | MeshMode::DepthMark => (
                true,
                wgpu::CompareFunction::GreaterEqual,
                None,
                wgpu::ColorWrites::empty(),
            ),
            MeshMode::Solid => (
                true,
                wgpu::CompareFunction::GreaterEqual,
                blend,
                wgpu::ColorWrites::ALL,
            ),
            MeshMode::Overlay => (
                false,
                wgpu::CompareFunction::GreaterEqual,
                blend,
                wgpu::ColorWrites::ALL,
            ),
            // Depth is reversed (nearer is greater): behind is less.
            MeshMode::Ghost => (
                false,
                wgpu::CompareFunction::Less,
                blend,
                wgpu::ColorWrites::ALL,
            ),
        }
    }
}

/// The pipelines of the modes, and of those where a closed solid's back
/// faces can be culled without changing the picture (its nearest surface
/// is all that counts: depth, opaque colour).
pub struct MeshPipeline {
    pipelines: [wgpu::RenderPipeline; 8],
    one_sided: [Option<wgpu::RenderPipeline>; 8],
}

impl MeshPipeline {
    /// Creates the pipelines.
    pub fn new(
        device: &wgpu::Device,
        frame: &FrameResources,
        depth_format: wgpu::TextureFormat,
        samples: u32,
    ) -> Self {
        let module =
            super::shader_module(device, "mesh.wgsl", include_str!("../../shaders/mesh.wgsl"));
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("mesh"),
            bind_group_layouts: &[Some(&frame.layout)],
            immediate_size: 0,
        });
        let attrs = wgpu::vertex_attr_array![0 => Float32x3, 1 => Unorm8x4, 2 => Float32x3];
        let make = |mode: MeshMode, cull_back: bool| {
            let buffers = [Some(wgpu::VertexBufferLayout {
                array_stride: std::mem::size_of::<MeshVertex>() as u64,
                step_mode: wgpu::VertexStepMode::Vertex,
                attributes: &attrs,
            })];
            let (write, compare, blend, mask) = mode.state();
            super::overlay_pipeline(
                device,
                "mesh",
                &layout,
                &module,
                if matches!(mode, MeshMode::Opaque | MeshMode::DepthBehind) {
                    "vs_behind"
                } else {
                    "vs_main"
                },
                &buffers,
                depth_format,
                samples,
                super::PassState {
                    depth_write: write,
                    depth_compare: compare,
                    stencil: if mode == MeshMode::DepthMark {
                        super::StencilUse::Mark
                    } else {
                        super::StencilUse::None
                    },
                    cull_back,
                    blend,
                    write_mask: mask,
                    fs_entry: if mode == MeshMode::Highlight {
                        "fs_highlight"
                    } else {
                        "fs_main"
                    },
                },
            )
        };
        Self {
            pipelines: MeshMode::ALL.map(|m| make(m, false)),
            // A blended mode shows what lies behind the nearest surface:
            // only the unblended ones may cull.
            one_sided: MeshMode::ALL.map(|m| m.state().2.is_none().then(|| make(m, true))),
        }
    }

    /// Draws `count` indices; of a closed solid, one-sided where the mode
    /// allows.
    pub fn draw(
        &self,
        pass: &mut wgpu::RenderPass<'_>,
        mode: MeshMode,
        closed: bool,
        vertices: &wgpu::Buffer,
        indices: &wgpu::Buffer,
        count: u32,
    ) {
        if count == 0 {
            return;
        }
        let one_sided = self.one_sided[mode as usize].as_ref().filter(|_| closed);
        pass.set_pipeline(one_sided.unwrap_or(&self.pipelines[mode as usize]));
        pass.set_vertex_buffer(0, vertices.slice(..));
        pass.set_index_buffer(indices.slice(..), wgpu::IndexFormat::Uint32);
        pass.draw_indexed(0..count, 0, 0..1);
    }
}

#[cfg(test)]
mod tests {
    use super::MeshMode;

    #[test]
    fn the_pipeline_table_follows_the_discriminants() {
        for (i, m) in MeshMode::ALL.iter().enumerate() {
            assert_eq!(*m as usize, i, "{m:?}");
        }
    }
}
