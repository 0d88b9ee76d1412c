//! Mesa's two CPU backends, which the rendering suites run on in turn:
//! llvmpipe through GL (on every fresh Debian machine: `libegl1
//! libgl1-mesa-dri`) and lavapipe through Vulkan (`mesa-vulkan-drivers`,
//! which `.ci/run` installs where it runs as root). A backend without a
//! CPU adapter here is skipped with a message saying what to install.

use wayglass::render::text::Fonts;
use wayglass::render::{AdapterPreference, RenderContext, Renderer};

/// One CPU backend.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CpuBackend {
    /// Its name in messages: `gl` or `vulkan`.
    pub name: &'static str,
    /// The wgpu backend.
    pub backends: wgpu::Backends,
    /// Whether the snapshot references are its images (GL's are).
    pub references: bool,
    /// Of an image's pixels, how many in 10,000 may differ from the GL
    /// references by more than the channel tolerance (at least 10 an
    /// image); see `tests/common/snapshot.rs`.
    pub allowed_per_10k: usize,
    /// What to install where it is missing.
    pub package: &'static str,
}

/// llvmpipe through GL: the references' backend.
pub const GL: CpuBackend = CpuBackend {
    name: "gl",
    backends: wgpu::Backends::GL,
    references: true,
    allowed_per_10k: 4,
    package: "libegl1 libgl1-mesa-dri",
};

/// lavapipe through Vulkan. Its rasteriser places some edge pixels of
/// point splats and triangles otherwise than llvmpipe's GL path: measured
/// on the canonical frames against the GL references (December 23, Mesa
/// 22.3.6), at most 3.8 pixels in 10,000 fail (`destination_partial`, as
/// many as on GL itself; 3.6 on `phone_straight_into_gap`, where GL has
/// none), so it needs no allowance of its own: the same 4 as GL.
pub const VULKAN: CpuBackend = CpuBackend {
    name: "vulkan",
    backends: wgpu::Backends::VULKAN,
    references: false,
    allowed_per_10k: 4,
    package: "mesa-vulkan-drivers",
};

/// Both, in order.
pub const ALL: [CpuBackend; 2] = [GL, VULKAN];

impl CpuBackend {
    /// A context on this backend's CPU adapter, or `None` (with a message
    /// on stderr) where it has none here.
    pub fn context(&self) -> Option<RenderContext> {
        match RenderContext::on_backends(AdapterPreference::Cpu, Some(self.backends)) {
            Ok(ctx) if ctx.adapter_info.device_type == wgpu::DeviceType::Cpu => Some(ctx),
            Ok(ctx) => {
                eprintln!(
                    "skipping the {} backend: no CPU adapter (found {}); install {}",
                    self.name,
                    ctx.describe(),
                    self.package
                );
                None
            }
            Err(e) => {
                eprintln!(
                    "skipping the {} backend: {e}; install {}",
                    self.name, self.package
                );
                None
            }
        }
    }

    /// A renderer on this backend's CPU adapter, or `None` where it has
    /// none.
    pub fn renderer(&self) -> Option<Renderer> {
        Some(Renderer::with_context(self.context()?, Fonts::shipped()))
    }
}

/// Renderers on each backend present, with their backend; GL must be
/// present (every machine the tests run on has it).
pub fn renderers() -> Vec<(CpuBackend, Renderer)> {
    let out: Vec<_> = ALL
        .iter()
        .filter_map(|b| Some((*b, b.renderer()?)))
        .collect();
    assert!(
        out.iter().any(|(b, _)| *b == GL),
        "no llvmpipe GL adapter: install {}",
        GL.package
    );
    out
}
