//! Uploads: a buffer of bytes, a texture of an image. The frame's own
//! buffers ([`super::prepare`]), the text atlas ([`super::atlas`]) and the
//! renderer's white texture are made with these.

use super::RenderContext;

/// A buffer holding `bytes` (16 zero bytes when empty: wgpu takes no
/// empty buffer).
pub(super) fn buffer(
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

/// A texture holding `img` (one pixel when empty), for sampling.
pub(super) fn texture_from_image(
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
