//! The point-splat pipeline (`shaders/points.wgsl`): clouds as
//! screen-facing squares sized by their footprint and depth.

use super::silhouettes::SilhouettesPipeline;
use super::FrameResources;
pub use crate::draw::PointInstance;

/// How a splat draw treats colour and depth.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PointMode {
    /// Opaque colour, depth tested and written (the virtual view).
    Opaque,
    /// Depth only (occluders).
    DepthOnly,
    /// Opaque colour, depth tested, not written: points on the ground,
    /// whose screen-facing squares must not hide what lies on the ground.
    Flat,
    /// Depth only, marking the stencil where it passes (the destination
    /// highlight's points: [`super::StencilUse::Mark`]).
    DepthMark,
    /// The highlight's fill colour written straight, depth tested and
    /// written (the highlight's points where
    /// [`super::mesh::MeshMode::Highlight`] draws its surfaces).
    Highlight,
}

/// The pipelines of the modes.
pub struct PointsPipeline {
    opaque: wgpu::RenderPipeline,
    depth_only: wgpu::RenderPipeline,
    flat: wgpu::RenderPipeline,
    depth_mark: wgpu::RenderPipeline,
    highlight: wgpu::RenderPipeline,
}

impl PointsPipeline {
    /// Creates the pipelines.
    pub fn new(
        device: &wgpu::Device,
        frame: &FrameResources,
        silhouettes: &SilhouettesPipeline,
        depth_format: wgpu::TextureFormat,
        samples: u32,
    ) -> Self {
        let module = super::shader_module(
            device,
            "points.wgsl",
            include_str!("../../shaders/points.wgsl"),
        );
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("points"),
            bind_group_layouts: &[Some(&frame.layout), Some(&silhouettes.ids_layout)],
            immediate_size: 0,
        });
        let attrs =
            wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32, 2 => Unorm8x4, 3 => Uint32];
        let make = |mode: PointMode| {
            let buffers = [Some(wgpu::VertexBufferLayout {
                array_stride: std::mem::size_of::<PointInstance>() as u64,
                step_mode: wgpu::VertexStepMode::Instance,
                attributes: &attrs,
            })];
            let (write, compare, blend, mask) = match mode {
                PointMode::Opaque | PointMode::Highlight => (
                    true,
                    wgpu::CompareFunction::GreaterEqual,
                    None,
                    wgpu::ColorWrites::ALL,
                ),
                PointMode::DepthOnly | PointMode::DepthMark => (
                    true,
                    wgpu::CompareFunction::GreaterEqual,
                    None,
                    wgpu::ColorWrites::empty(),
                ),
                PointMode::Flat => (
                    false,
                    wgpu::CompareFunction::GreaterEqual,
                    None,
                    wgpu::ColorWrites::ALL,
                ),
            };
            super::overlay_pipeline(
                device,
                "points",
                &layout,
                &module,
                "vs_main",
                &buffers,
                depth_format,
                samples,
                super::PassState {
                    depth_write: write,
                    depth_compare: compare,
                    stencil: if mode == PointMode::DepthMark {
                        super::StencilUse::Mark
                    } else {
                        super::StencilUse::None
                    },
                    cull_back: false,
                    blend,
                    write_mask: mask,
                    fs_entry: if mode == PointMode::Highlight {
                        "fs_highlight"
                    } else {
                        "fs_main"
                    },
                },
            )
        };
        Self {
            opaque: make(PointMode::Opaque),
            depth_only: make(PointMode::DepthOnly),
            flat: make(PointMode::Flat),
            depth_mark: make(PointMode::DepthMark),
            highlight: make(PointMode::Highlight),
        }
    }

    /// Draws the instances of `runs` (ranges within `0..count`) from
    /// `buffer`, clipped by the silhouettes' id image bound in `ids`
    /// ([`SilhouettesPipeline::bind`]).
    pub fn draw(
        &self,
        pass: &mut wgpu::RenderPass<'_>,
        mode: PointMode,
        ids: &wgpu::BindGroup,
        buffer: &wgpu::Buffer,
        count: u32,
        runs: &[std::ops::Range<u32>],
    ) {
        let runs = runs
            .iter()
            .map(|r| r.start.min(count)..r.end.min(count))
            .filter(|r| !r.is_empty());
        let mut runs = runs.peekable();
        if runs.peek().is_none() {
            return;
        }
        pass.set_pipeline(match mode {
            PointMode::Opaque => &self.opaque,
            PointMode::DepthOnly => &self.depth_only,
            PointMode::Flat => &self.flat,
            PointMode::DepthMark => &self.depth_mark,
            PointMode::Highlight => &self.highlight,
        });
        pass.set_bind_group(1, ids, &[]);
        pass.set_vertex_buffer(0, buffer.slice(..));
        for r in runs {
            pass.draw(0..6, r);
        }
    }
}
