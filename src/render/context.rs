//! The device: which adapter a renderer runs on, and its queue.
//!
//! Takes an [`AdapterPreference`] (and the `WAYGLASS_ADAPTER`,
//! `WAYGLASS_MSAA` and wgpu's `WGPU_*` environment variables); gives a
//! [`RenderContext`]: the device, its queue, the depth-stencil format and
//! the samples per pixel the frames use.

use super::RenderError;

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
        Self::on_backends(preference, None)
    }

    /// [`RenderContext::new`] on the given backends only (`None`: those
    /// `WGPU_BACKEND` names, else all): the tests run on each of Mesa's
    /// CPU backends in turn, GL (llvmpipe) and Vulkan (lavapipe).
    pub fn on_backends(
        preference: AdapterPreference,
        backends: Option<wgpu::Backends>,
    ) -> Result<Self, RenderError> {
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
        if let Some(b) = backends {
            desc.backends = b;
        }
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
        // What it was asked for is what the renderer needs: the checks
        // pass, and the depth and samples are chosen as for any device.
        Self::from_device(device, queue, adapter_info, None)
    }

    /// "name (backend, type)", for logs.
    pub fn describe(&self) -> String {
        let i = &self.adapter_info;
        format!("{} ({:?}, {:?})", i.name, i.backend, i.device_type)
    }
}

impl RenderContext {
    /// A context on a device and queue the caller already has (a display
    /// pipeline that owns the GPU): `adapter_info` is the adapter they came
    /// from, `samples` the samples per pixel (`None`: [`samples_for`] its
    /// device type). The device must meet the limits the renderer's
    /// pipelines need, those of `wgpu::Limits::downlevel_webgl2_defaults`
    /// with textures of at least 1024 a side; [`RenderError::DeviceLacks`]
    /// names each it falls short of. Depth is float where the device has
    /// `DEPTH32FLOAT_STENCIL8`, else 24-bit; a frame wider or taller than
    /// the device's textures is [`RenderError::TooLargeForDevice`].
    pub fn from_device(
        device: wgpu::Device,
        queue: wgpu::Queue,
        adapter_info: wgpu::AdapterInfo,
        samples: Option<u32>,
    ) -> Result<Self, RenderError> {
        let needed = required_limits();
        let mut lacks = Vec::new();
        needed.check_limits_with_fail_fn(&device.limits(), false, |name, need, have| {
            lacks.push(format!("{name} is {have}, the renderer needs {need}"));
        });
        if let Some(n) = samples.filter(|n| ![1, 4].contains(n)) {
            lacks.push(format!(
                "{n} samples a pixel: the renderer draws with 1 or 4"
            ));
        }
        if !lacks.is_empty() {
            return Err(RenderError::DeviceLacks {
                adapter: adapter_info.name.clone(),
                lacks: lacks.join("; "),
            });
        }
        let float_depth = device
            .features()
            .contains(wgpu::Features::DEPTH32FLOAT_STENCIL8);
        let samples = samples.unwrap_or_else(|| {
            samples_for(
                adapter_info.device_type,
                std::env::var("WAYGLASS_MSAA").ok().as_deref(),
            )
        });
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

    /// Waits for one submission's work (not those after it).
    pub(super) fn wait_for(&self, submission: wgpu::SubmissionIndex) -> Result<(), RenderError> {
        self.device
            .poll(wgpu::PollType::Wait {
                submission_index: Some(submission),
                timeout: None,
            })
            .map(|_| ())
            .map_err(|e| RenderError::Readback(e.to_string()))
    }

    /// Waits for all the queue's work.
    pub(super) fn wait(&self) -> Result<(), RenderError> {
        self.device
            .poll(wgpu::PollType::Wait {
                submission_index: None,
                timeout: None,
            })
            .map(|_| ())
            .map_err(|e| RenderError::Readback(e.to_string()))
    }
}

/// The limits the renderer's pipelines need of a device: WebGL 2's, with
/// textures of at least 1024 a side (the text atlas). Frames need their
/// own size, checked as each is drawn.
pub fn required_limits() -> wgpu::Limits {
    wgpu::Limits {
        max_texture_dimension_1d: 1024,
        max_texture_dimension_2d: 1024,
        ..wgpu::Limits::downlevel_webgl2_defaults()
    }
}
