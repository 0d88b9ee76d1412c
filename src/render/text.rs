//! Text rasterised on the CPU into a coverage atlas.
//!
//! Takes strings ([`TextItem`]) laid out with the [`Fonts`] of
//! [`crate::draw::text`], gives glyph quads (pixel rectangles with atlas
//! coordinates) and the atlas image. Each character is
//! drawn with the first face that has it: the shipped DejaVu Sans (Latin,
//! Greek, Cyrillic: Helsinki's ä, ö, å), then the shipped Noto Sans CJK JP
//! subset (kana and the common kanji), then, when asked for, the system's
//! faces through `fontdb`. With the system's faces off (the default for
//! snapshot tests) frames are the same on every machine.

use std::collections::HashMap;

use ab_glyph::{Font, GlyphId, PxScale};

/// The largest glyph rasterised, pixels a side (no atlas is larger); a
/// larger one is left out before its bitmap is allocated.
const MAX_GLYPH_PX: u32 = 4096;

pub use crate::draw::text::{Fonts, TextItem, Weight};

/// A glyph's quad: pixel rectangle and atlas rectangle (0..1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GlyphQuad {
    /// Top-left, pixels.
    pub min_px: [f32; 2],
    /// Bottom-right, pixels.
    pub max_px: [f32; 2],
    /// Top-left in the atlas, 0..1.
    pub min_uv: [f32; 2],
    /// Bottom-right in the atlas, 0..1.
    pub max_uv: [f32; 2],
    /// Colour, straight RGBA.
    pub colour: [f32; 4],
    /// The text item it belongs to (its index in the items given).
    pub item: usize,
    /// Its top-left from the item's origin before snapping to whole
    /// pixels: `min_px` is `(origin_px + offset_px).round()`.
    pub offset_px: [f32; 2],
}

#[derive(Clone)]
struct Bitmap {
    w: u32,
    h: u32,
    /// Offset of the bitmap's top-left from the pen position, pixels.
    left: f32,
    top: f32,
    coverage: Vec<u8>,
}

/// Rasterises text into an atlas, keeping glyph bitmaps between frames.
pub struct TextRasteriser {
    cache: HashMap<(usize, u16, u32, Weight), Bitmap>,
}

impl Default for TextRasteriser {
    fn default() -> Self {
        Self::new()
    }
}

impl TextRasteriser {
    /// An empty rasteriser.
    pub fn new() -> Self {
        Self {
            cache: HashMap::new(),
        }
    }

    fn bitmap(
        &mut self,
        fonts: &Fonts,
        face: usize,
        g: GlyphId,
        size_px: f32,
        weight: Weight,
    ) -> Option<&Bitmap> {
        let key = (face, g.0, (size_px * 16.0).round() as u32, weight);
        if let std::collections::hash_map::Entry::Vacant(slot) = self.cache.entry(key) {
            let font = fonts.faces(weight).get(face)?;
            let glyph =
                g.with_scale_and_position(PxScale::from(size_px), ab_glyph::point(0.0, 0.0));
            let bm = match font.outline_glyph(glyph) {
                Some(o) => {
                    let b = o.px_bounds();
                    let (w, h) = (b.width().ceil() as u32, b.height().ceil() as u32);
                    if w > MAX_GLYPH_PX || h > MAX_GLYPH_PX {
                        // Larger than any atlas: left out, as a glyph that
                        // does not fit is.
                        slot.insert(Bitmap {
                            w: 0,
                            h: 0,
                            left: 0.0,
                            top: 0.0,
                            coverage: Vec::new(),
                        });
                        return self.cache.get(&key);
                    }
                    let mut coverage = vec![0u8; w as usize * h as usize];
                    o.draw(|x, y, c| {
                        if x < w && y < h {
                            coverage[(y * w + x) as usize] =
                                (c.clamp(0.0, 1.0) * 255.0).round() as u8;
                        }
                    });
                    Bitmap {
                        w,
                        h,
                        left: b.min.x,
                        top: b.min.y,
                        coverage,
                    }
                }
                None => Bitmap {
                    w: 0,
                    h: 0,
                    left: 0.0,
                    top: 0.0,
                    coverage: Vec::new(),
                },
            };
            slot.insert(bm);
        }
        self.cache.get(&key)
    }

    /// Lays out and rasterises `items` into an atlas of `atlas_size`
    /// square pixels (coverage in alpha, white colour); gives the quads.
    /// Glyphs that do not fit are left out.
    pub fn rasterise(
        &mut self,
        fonts: &Fonts,
        items: &[TextItem],
        atlas_size: u32,
    ) -> (image::RgbaImage, Vec<GlyphQuad>) {
        let mut atlas =
            image::RgbaImage::from_pixel(atlas_size, atlas_size, image::Rgba([255, 255, 255, 0]));
        let mut quads = Vec::new();
        // Shelf packing, one pixel of padding.
        let (mut sx, mut sy, mut shelf_h) = (1u32, 1u32, 0u32);
        let mut placed: HashMap<(usize, u16, u32, Weight), (u32, u32)> = HashMap::new();
        for (index, item) in items.iter().enumerate() {
            let (glyphs, _) = fonts.layout(&item.text, item.size_px, item.weight);
            for (face, g, x) in glyphs {
                let key = (face, g.0, (item.size_px * 16.0).round() as u32, item.weight);
                let Some(bm) = self
                    .bitmap(fonts, face, g, item.size_px, item.weight)
                    .cloned()
                else {
                    continue;
                };
                if bm.w == 0 || bm.h == 0 {
                    continue;
                }
                let at = match placed.get(&key) {
                    Some(&p) => p,
                    None => {
                        if sx + bm.w + 1 > atlas_size {
                            sx = 1;
                            sy += shelf_h + 1;
                            shelf_h = 0;
                        }
                        if sy + bm.h + 1 > atlas_size {
                            continue;
                        }
                        let p = (sx, sy);
                        for yy in 0..bm.h {
                            for xx in 0..bm.w {
                                let a = bm.coverage[(yy * bm.w + xx) as usize];
                                atlas.put_pixel(
                                    p.0 + xx,
                                    p.1 + yy,
                                    image::Rgba([255, 255, 255, a]),
                                );
                            }
                        }
                        sx += bm.w + 1;
                        shelf_h = shelf_h.max(bm.h);
                        placed.insert(key, p);
                        p
                    }
                };
                // Snap to whole pixels: crisp glyphs, the same bytes every time.
                let min = [
                    (item.origin_px[0] + x + bm.left).round(),
                    (item.origin_px[1] + bm.top).round(),
                ];
                let s = atlas_size as f32;
                quads.push(GlyphQuad {
                    min_px: min,
                    max_px: [min[0] + bm.w as f32, min[1] + bm.h as f32],
                    min_uv: [at.0 as f32 / s, at.1 as f32 / s],
                    max_uv: [(at.0 + bm.w) as f32 / s, (at.1 + bm.h) as f32 / s],
                    colour: item.colour,
                    item: index,
                    offset_px: [x + bm.left, bm.top],
                });
            }
        }
        (atlas, quads)
    }
}

/// Paints `items` straight into `img` on the CPU (for contact sheets and
/// other pictures made without the GPU), blending each glyph's coverage in
/// its colour over what is there. Glyphs off the image are clipped.
pub fn paint(img: &mut image::RgbaImage, fonts: &Fonts, items: &[TextItem]) {
    let mut r = TextRasteriser::new();
    let (atlas, quads) = r.rasterise(fonts, items, 1024);
    let s = atlas.width() as f32;
    for q in quads {
        let (ax, ay) = ((q.min_uv[0] * s) as i64, (q.min_uv[1] * s) as i64);
        let (w, h) = (
            (q.max_px[0] - q.min_px[0]) as i64,
            (q.max_px[1] - q.min_px[1]) as i64,
        );
        for yy in 0..h {
            for xx in 0..w {
                let (x, y) = (q.min_px[0] as i64 + xx, q.min_px[1] as i64 + yy);
                if x < 0 || y < 0 || x >= img.width() as i64 || y >= img.height() as i64 {
                    continue;
                }
                let cov = atlas.get_pixel((ax + xx) as u32, (ay + yy) as u32)[3] as f32 / 255.0;
                let a = cov * q.colour[3];
                let p = img.get_pixel_mut(x as u32, y as u32);
                for c in 0..3 {
                    let v = q.colour[c] * 255.0 * a + p[c] as f32 * (1.0 - a);
                    p[c] = v.round().clamp(0.0, 255.0) as u8;
                }
                p[3] = (a * 255.0 + p[3] as f32 * (1.0 - a))
                    .round()
                    .clamp(0.0, 255.0) as u8;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paints_text_on_the_cpu() {
        let f = Fonts::shipped();
        let mut img = image::RgbaImage::from_pixel(200, 40, image::Rgba([0, 0, 0, 255]));
        paint(
            &mut img,
            &f,
            &[TextItem {
                text: "at_turn".into(),
                origin_px: [4.0, 28.0],
                size_px: 20.0,
                colour: [1.0, 1.0, 1.0, 1.0],
                weight: Weight::Regular,
            }],
        );
        // White ink on black, inside the text's advance (about 70 px), none
        // past it; the bytes the same again.
        let lit = |x0: u32, x1: u32| {
            img.enumerate_pixels()
                .filter(|(x, _, p)| (x0..x1).contains(x) && p[0] > 128)
                .count()
        };
        assert!(lit(0, 90) > 80, "{}", lit(0, 90));
        assert_eq!(lit(100, 200), 0);
        // Glyphs past the edge are clipped, not a panic.
        paint(
            &mut img,
            &f,
            &[TextItem {
                text: "edge".into(),
                origin_px: [190.0, 50.0],
                size_px: 30.0,
                colour: [1.0, 1.0, 1.0, 1.0],
                weight: Weight::Bold,
            }],
        );
    }

    #[test]
    fn shipped_fonts_cover_finnish_russian_and_japanese() {
        let f = Fonts::shipped();
        assert!(f.covers("Helsingin päärautatieasema Åbo"));
        assert!(f.covers("Музей Атенеум"));
        assert!(f.covers("アテネウム美術館 東京駅"));
        assert!(!f.covers("ᚠᚢᚦ"));
        assert!(f.measure("Ateneum", 20.0, Weight::Regular) > 50.0);
    }

    #[test]
    fn rasterises_into_the_atlas() {
        let f = Fonts::shipped();
        let mut r = TextRasteriser::new();
        let items = [TextItem {
            text: "Ää 駅".into(),
            origin_px: [10.0, 40.0],
            size_px: 24.0,
            colour: [1.0, 1.0, 1.0, 1.0],
            weight: Weight::Bold,
        }];
        let (atlas, quads) = r.rasterise(&f, &items, 256);
        assert_eq!(quads.len(), 3);
        assert!(atlas.pixels().filter(|p| p[3] > 128).count() > 50);
        // The kanji comes from the CJK face and is drawn, not a box.
        let q = quads[2];
        assert!(q.max_px[0] - q.min_px[0] > 10.0);
        // Same input, same atlas.
        let (atlas2, _) = r.rasterise(&f, &items, 256);
        assert_eq!(atlas, atlas2);
    }
}
