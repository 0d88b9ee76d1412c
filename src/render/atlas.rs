//! The frame's text as the screen pass draws it: an atlas of its glyphs,
//! rasterised and uploaded only when what the texts say changes, and a
//! quad per glyph placed where this frame's items are.
//!
//! Takes a [`FrameDraw`]'s text items; gives a [`TextDraw`] (the atlas's
//! bind group and the glyphs' vertices).

use super::text;
use super::upload::{buffer, texture_from_image};
use super::{quad, rgba8, FrameDraw, Renderer, Vertex2d};

/// Size of the text atlas, pixels.
const ATLAS_SIZE: u32 = 1024;

impl Renderer {
    /// This frame's text: its atlas's bind group, vertices and their
    /// count. The atlas is rasterised and uploaded only when the frame's
    /// texts differ from the last frame's in what they say (text, size,
    /// weight): a HUD whose words stay reuses it, only its quads move.
    pub(super) fn text_draw(&mut self, draw: &FrameDraw) -> Option<TextDraw> {
        if draw.texts.is_empty() {
            return None;
        }
        let same_texts = |a: &TextAtlas| {
            a.key.len() == draw.texts.len()
                && a.key.iter().zip(&draw.texts).all(|(k, t)| k.matches(t))
        };
        if !self.text_atlas.as_ref().is_some_and(same_texts) {
            let key: Vec<TextKey> = draw.texts.iter().map(TextKey::of).collect();
            let (img, quads) = self
                .rasteriser
                .rasterise(&self.fonts, &draw.texts, ATLAS_SIZE);
            // Upload only the rows in use.
            let used = quads
                .iter()
                .map(|q| (q.max_uv[1] * ATLAS_SIZE as f32).ceil() as u32 + 1)
                .max()
                .unwrap_or(1)
                .clamp(1, ATLAS_SIZE);
            let scale = ATLAS_SIZE as f32 / used as f32;
            let quads: Vec<text::GlyphQuad> = quads
                .into_iter()
                .map(|mut q| {
                    q.min_uv[1] *= scale;
                    q.max_uv[1] *= scale;
                    q
                })
                .collect();
            let img = image::imageops::crop_imm(&img, 0, 0, ATLAS_SIZE, used).to_image();
            let view = texture_from_image(&self.ctx, &img, "text atlas");
            self.text_atlas = Some(TextAtlas {
                key,
                bind: self.overlay.bind(&self.ctx.device, &view),
                quads,
            });
        }
        let atlas = self.text_atlas.as_ref()?;
        let vertices: Vec<Vertex2d> = atlas
            .quads
            .iter()
            .filter_map(|g| {
                // Placed where this frame's item is, snapped as the
                // rasteriser snaps.
                let t = draw.texts.get(g.item)?;
                let o = t.origin_px;
                let min = [
                    (o[0] + g.offset_px[0]).round(),
                    (o[1] + g.offset_px[1]).round(),
                ];
                let max = [
                    min[0] + (g.max_px[0] - g.min_px[0]),
                    min[1] + (g.max_px[1] - g.min_px[1]),
                ];
                Some(quad(min, max, g.min_uv, g.max_uv, rgba8(t.colour)))
            })
            .flatten()
            .collect();
        if vertices.is_empty() {
            return None;
        }
        let buf = buffer(
            &self.ctx.device,
            "text",
            bytemuck::cast_slice(&vertices),
            wgpu::BufferUsages::VERTEX,
        );
        Some(TextDraw {
            bind: atlas.bind.clone(),
            buffer: buf,
            vertices,
        })
    }
}

/// What a text item's glyphs depend on: not its place or colour.
#[derive(Debug, Clone, PartialEq)]
struct TextKey {
    text: String,
    size_px: u32,
    weight: crate::draw::text::Weight,
}

impl TextKey {
    fn of(t: &crate::draw::text::TextItem) -> Self {
        Self {
            text: t.text.clone(),
            size_px: t.size_px.to_bits(),
            weight: t.weight,
        }
    }

    /// Whether `t` has these glyphs (compared without a copy).
    fn matches(&self, t: &crate::draw::text::TextItem) -> bool {
        self.text == t.text && self.size_px == t.size_px.to_bits() && self.weight == t.weight
    }
}

/// This frame's text: the atlas's bind group, the glyphs' vertices and
/// their buffer.
pub(super) struct TextDraw {
    pub(super) bind: wgpu::BindGroup,
    pub(super) buffer: wgpu::Buffer,
    pub(super) vertices: Vec<Vertex2d>,
}

/// The last frame's text atlas and its glyphs' quads (placed at the
/// origins of the frame that made it; [`text::GlyphQuad::offset_px`]
/// places them anew).
pub(super) struct TextAtlas {
    key: Vec<TextKey>,
    bind: wgpu::BindGroup,
    quads: Vec<text::GlyphQuad>,
}
