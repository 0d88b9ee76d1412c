//! The frame back on the CPU: the resolved frame copied into a mapped
//! buffer, then anti-aliased (with one sample a pixel) and turned from
//! premultiplied to straight alpha into the caller's image ([`super::fxaa`]).
//!
//! Takes the [`Targets`] the passes drew into and the [`Prepared`] frame
//! (where it may differ from its clear colour); gives an
//! `image::RgbaImage`.

use super::fxaa::{self, PixelRect};
use super::prepare::Prepared;
use super::{RenderContext, RenderError, Targets};

/// Records the copy of the resolved frame into read-back buffer `slot`
/// (0, or 1 for a pair's second eye).
pub(super) fn copy_to_readback(encoder: &mut wgpu::CommandEncoder, targets: &Targets, slot: usize) {
    let (w, h) = targets.size;
    encoder.copy_texture_to_buffer(
        wgpu::TexelCopyTextureInfo {
            texture: &targets.resolve,
            mip_level: 0,
            origin: wgpu::Origin3d::ZERO,
            aspect: wgpu::TextureAspect::All,
        },
        wgpu::TexelCopyBufferInfo {
            buffer: &targets.readback[slot],
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(targets.padded_row),
                rows_per_image: Some(h),
            },
        },
        wgpu::Extent3d {
            width: w,
            height: h,
            depth_or_array_layers: 1,
        },
    );
}

/// Maps read-back buffer `slot` once the queue has done `submission`
/// (waits for it alone: a later submission may still be drawing).
pub(super) fn wait_mapped(
    ctx: &RenderContext,
    targets: &Targets,
    slot: usize,
    submission: wgpu::SubmissionIndex,
) -> Result<(), RenderError> {
    let (tx, rx) = std::sync::mpsc::channel();
    targets.readback[slot]
        .slice(..)
        .map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
    ctx.wait_for(submission)?;
    rx.recv()
        .map_err(|e| RenderError::Readback(e.to_string()))?
        .map_err(|e| RenderError::Readback(e.to_string()))
}

/// Converts the frame mapped in read-back buffer `slot` into `out`
/// (resized only when its size differs) and unmaps it.
pub(super) fn resolve_into(
    targets: &Targets,
    slot: usize,
    p: &Prepared<'_>,
    out: &mut image::RgbaImage,
) -> Result<(), RenderError> {
    let (w, h) = targets.size;
    let multisampled = targets.samples > 1;
    // With one sample, anti-aliasing where something other than the clear
    // colour may be.
    let aa_rects: Vec<PixelRect> = if multisampled {
        Vec::new()
    } else if p.clips.windowed {
        p.clips.rects.list()
    } else {
        vec![p.clips.full]
    };
    // Outside them, a windowed frame is its clear colour: every draw was
    // scissored to them.
    let outside = if p.clips.windowed && !multisampled {
        fxaa::ResolveOutside::OneColour
    } else {
        fxaa::ResolveOutside::Copy
    };
    if out.dimensions() != (w, h) {
        *out = image::RgbaImage::new(w, h);
    }
    {
        let data = targets.readback[slot]
            .slice(..)
            .get_mapped_range()
            .map_err(|e| RenderError::Readback(e.to_string()))?;
        fxaa::resolve(
            &data,
            targets.padded_row as usize,
            w,
            h,
            &aa_rects,
            outside,
            out,
        );
    }
    targets.readback[slot].unmap();
    Ok(())
}
