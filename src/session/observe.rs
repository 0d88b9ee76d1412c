//! Measuring outside the frame path: a [`FrameObserver`] is shown each
//! rendered eye (its draw data, its layers' records to fill in, and the
//! renderer), and may draw more passes with it.
//!
//! The frame path ([`super::Session::frame`]) draws what the wearer sees
//! and nothing more; a measurer passes an observer to
//! [`super::Session::frame_observed`]. [`PixelCounts`] is the one `eval`,
//! `render` and the viewer's export use: the pixels the destination
//! highlight and the turn arrow cover after occlusion, and the highlight
//! rendered alone.

use crate::camera::Eye;
use crate::draw::FrameDraw;
use crate::overlay::LayerRecords;
use crate::render::{RenderError, Renderer};

/// Shown each eye of a frame once it is rendered (not called where a
/// session builds frames without rendering them).
pub trait FrameObserver {
    /// Called before a frame's first eye.
    fn begin_frame(&mut self) {}

    /// One eye's frame: what was drawn, what each layer drew (for the
    /// observer to add to: the records go out with the frame), and the
    /// renderer that drew it, to render more with.
    fn rendered(
        &mut self,
        eye: Eye,
        draw: &FrameDraw,
        records: &mut LayerRecords,
        renderer: &mut Renderer,
    ) -> Result<(), RenderError>;
}

/// Counts the pixels the destination highlight and the turn arrow cover
/// once what stands nearer hides them (each rendered alone: one more
/// render per layer a frame draws, and one of the arrow's ghost where it
/// has one), into [`crate::overlay::HighlightRecord::pixels`],
/// [`crate::overlay::ArrowRecord::visible_px`] and `hidden_px`; and keeps
/// the highlight rendered alone where asked.
///
/// ```
/// use wayglass::session::PixelCounts;
/// let c = PixelCounts::all();
/// assert!(c.highlight && c.arrow && !c.keep_highlight);
/// assert!(PixelCounts::default().highlight_images.is_empty());
/// ```
#[derive(Debug, Clone, Default)]
pub struct PixelCounts {
    /// Count the highlight's pixels.
    pub highlight: bool,
    /// Count the arrow's seen and hidden pixels.
    pub arrow: bool,
    /// Keep the highlight rendered alone, per eye of the last frame, in
    /// [`PixelCounts::highlight_images`].
    pub keep_highlight: bool,
    /// With `keep_highlight`: the last frame's highlight rendered alone
    /// (behind the same occluders), per eye, `None` where it drew none.
    pub highlight_images: Vec<Option<image::RgbaImage>>,
}

impl PixelCounts {
    /// Counts the highlight's and the arrow's pixels (what `frames.jsonl`
    /// reports).
    pub fn all() -> Self {
        Self {
            highlight: true,
            arrow: true,
            ..Self::default()
        }
    }

    /// The last frame's first eye's highlight rendered alone, if kept.
    pub fn first_highlight_image(&self) -> Option<&image::RgbaImage> {
        self.highlight_images.first().and_then(|i| i.as_ref())
    }
}

/// The pixels of `img` that are not transparent.
fn covered(img: &image::RgbaImage) -> u64 {
    img.pixels().filter(|p| p[3] > 0).count() as u64
}

impl FrameObserver for PixelCounts {
    fn begin_frame(&mut self) {
        self.highlight_images.clear();
    }

    fn rendered(
        &mut self,
        _eye: Eye,
        draw: &FrameDraw,
        records: &mut LayerRecords,
        renderer: &mut Renderer,
    ) -> Result<(), RenderError> {
        let mut kept = None;
        if let (true, Some(h)) = (
            self.highlight || self.keep_highlight,
            records.highlight.as_mut(),
        ) {
            let alone = renderer.render(&draw.highlight_alone())?;
            if self.highlight {
                h.pixels = Some(covered(&alone));
            }
            kept = self.keep_highlight.then_some(alone);
        }
        if let (true, Some(a)) = (self.arrow, records.arrow.as_mut()) {
            a.visible_px = Some(covered(&renderer.render(&draw.arrow_alone())?));
            a.hidden_px = Some(if draw.ghost_meshes.is_empty() {
                0
            } else {
                covered(&renderer.render(&draw.ghost_alone())?)
            });
        }
        if self.keep_highlight {
            self.highlight_images.push(kept);
        }
        Ok(())
    }
}
