//! Text as draw data: the faces (the shipped fallbacks and the system's
//! font database), their measuring and layout, and the strings to draw.
//!
//! Takes strings in any script the fonts hold; gives their width and the
//! glyphs' placement (what the overlay lays its HUD out with) and
//! [`TextItem`]s, which `render::text` rasterises.

use ab_glyph::{Font, FontArc, GlyphId, PxScale, ScaleFont};

static DEJAVU: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
static DEJAVU_BOLD: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans-Bold.ttf");
static NOTO_CJK: &[u8] = include_bytes!("../../assets/fonts/NotoSansCJKjp-JIS1.otf");

/// Which weight to draw with.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum Weight {
    /// Regular.
    #[default]
    Regular,
    /// Bold.
    Bold,
}

/// The faces text is drawn with, in fallback order.
pub struct Fonts {
    regular: Vec<FontArc>,
    bold: Vec<FontArc>,
    /// Names of the faces, for logs.
    pub names: Vec<String>,
}

impl std::fmt::Debug for Fonts {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Fonts").field("names", &self.names).finish()
    }
}

impl Fonts {
    /// The shipped faces only (deterministic).
    pub fn shipped() -> Self {
        let load = |b: &'static [u8]| FontArc::try_from_slice(b).ok();
        let dejavu = load(DEJAVU);
        let dejavu_bold = load(DEJAVU_BOLD);
        let cjk = load(NOTO_CJK);
        let regular: Vec<FontArc> = [dejavu.clone(), cjk.clone()]
            .into_iter()
            .flatten()
            .collect();
        let bold: Vec<FontArc> = [dejavu_bold, dejavu, cjk].into_iter().flatten().collect();
        Self {
            regular,
            bold,
            names: vec![
                "DejaVu Sans (shipped)".into(),
                "Noto Sans CJK JP subset (shipped)".into(),
            ],
        }
    }

    /// The shipped faces, then every face the system's font database
    /// finds, for characters the shipped ones lack.
    pub fn with_system() -> Self {
        let mut f = Self::shipped();
        let mut db = fontdb::Database::new();
        db.load_system_fonts();
        let mut faces: Vec<(String, u32, fontdb::ID)> = db
            .faces()
            .map(|face| {
                let name = face
                    .families
                    .first()
                    .map(|(n, _)| n.clone())
                    .unwrap_or_default();
                (name, face.index, face.id)
            })
            .collect();
        // A stable order, whatever order the directories were read in.
        faces.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.cmp(&b.1)));
        for (name, _, id) in faces {
            let font = db.with_face_data(id, |data, index| {
                ab_glyph::FontVec::try_from_vec_and_index(data.to_vec(), index).ok()
            });
            if let Some(Some(font)) = font {
                let arc = FontArc::new(font);
                f.regular.push(arc.clone());
                f.bold.push(arc);
                f.names.push(name);
            }
        }
        f
    }

    pub(crate) fn faces(&self, weight: Weight) -> &[FontArc] {
        match weight {
            Weight::Regular => &self.regular,
            Weight::Bold => &self.bold,
        }
    }

    /// The face index and glyph for a character (the first face with it;
    /// the first face's notdef glyph when none has it).
    pub(crate) fn glyph(&self, c: char, weight: Weight) -> (usize, GlyphId) {
        let faces = self.faces(weight);
        for (i, f) in faces.iter().enumerate() {
            let g = f.glyph_id(c);
            if g.0 != 0 {
                return (i, g);
            }
        }
        (0, GlyphId(0))
    }

    /// Whether every character of `text` has a glyph in some face.
    pub fn covers(&self, text: &str) -> bool {
        text.chars().filter(|c| !c.is_whitespace()).all(|c| {
            self.faces(Weight::Regular)
                .iter()
                .any(|f| f.glyph_id(c).0 != 0)
        })
    }

    /// Width of `text` at `size_px`, pixels.
    pub fn measure(&self, text: &str, size_px: f32, weight: Weight) -> f32 {
        self.layout(text, size_px, weight).1
    }

    /// Glyph positions `(face, glyph, x)` along the baseline and the width.
    pub(crate) fn layout(
        &self,
        text: &str,
        size_px: f32,
        weight: Weight,
    ) -> (Vec<(usize, GlyphId, f32)>, f32) {
        let faces = self.faces(weight);
        let mut x = 0.0f32;
        let mut out = Vec::with_capacity(text.len());
        let mut prev: Option<(usize, GlyphId)> = None;
        for c in text.chars() {
            let (fi, g) = self.glyph(c, weight);
            let Some(face) = faces.get(fi) else { continue };
            let scaled = face.as_scaled(PxScale::from(size_px));
            if let Some((pf, pg)) = prev {
                if pf == fi {
                    x += scaled.kern(pg, g);
                }
            }
            out.push((fi, g, x));
            x += scaled.h_advance(g);
            prev = Some((fi, g));
        }
        (out, x)
    }

    /// Ascent of the first face at `size_px`.
    pub fn ascent(&self, size_px: f32) -> f32 {
        self.regular.first().map_or(0.8 * size_px, |f| {
            f.as_scaled(PxScale::from(size_px)).ascent()
        })
    }
}

/// A string to draw.
#[derive(Debug, Clone, PartialEq)]
pub struct TextItem {
    /// The text.
    pub text: String,
    /// The left end of its baseline, pixels.
    pub origin_px: [f32; 2],
    /// Font size (em), pixels.
    pub size_px: f32,
    /// Colour, straight RGBA 0..1.
    pub colour: [f32; 4],
    /// Weight.
    pub weight: Weight,
}
