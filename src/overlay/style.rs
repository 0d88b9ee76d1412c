//! The style: every colour, alpha, size, font and threshold of the
//! overlays, in one file that `render`, `stream`, `demo` and the viewer
//! read (TOML or JSON; every field optional, defaults below).
//!
//! The defaults are for optical see-through displays, which add light:
//! bright, saturated colours, no dark fills (black is transparent there).

use serde::{Deserialize, Serialize};

use crate::draw::text::Weight;
use crate::guidance::GuidanceOptions;

/// A colour as straight RGBA, 0..1. A style file writes it as an array
/// (`[r, g, b, a]`, 0..1) or as hex (`"#rrggbb"`, `"#rrggbbaa"`, the
/// viewer's notation; alpha 1 when left out).
pub type Rgba = [f32; 4];

/// Reading a colour in either notation (see [`Rgba`]).
mod colour_serde {
    use serde::de::{self, Deserializer, SeqAccess, Visitor};

    use super::Rgba;

    struct V;

    impl<'de> Visitor<'de> for V {
        type Value = Rgba;

        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("a colour: [r, g, b, a] in 0..1, or \"#rrggbb\" or \"#rrggbbaa\"")
        }

        fn visit_str<E: de::Error>(self, s: &str) -> Result<Rgba, E> {
            super::parse_hex_colour(s).ok_or_else(|| {
                E::custom(format!(
                    "{:?} is not a colour: write \"#rrggbb\", \"#rrggbbaa\" or [r, g, b, a]",
                    crate::limits::echo(s)
                ))
            })
        }

        fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Rgba, A::Error> {
            let mut c = [0.0f32; 4];
            for (i, v) in c.iter_mut().enumerate() {
                *v = seq
                    .next_element()?
                    .ok_or_else(|| de::Error::invalid_length(i, &self))?;
            }
            if seq.next_element::<f32>()?.is_some() {
                return Err(de::Error::invalid_length(5, &self));
            }
            Ok(c)
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Rgba, D::Error> {
        d.deserialize_any(V)
    }

    pub fn serialize<S: serde::Serializer>(c: &Rgba, s: S) -> Result<S::Ok, S::Error> {
        serde::Serialize::serialize(c, s)
    }
}

/// Parses `#rrggbb` or `#rrggbbaa` (the `#` optional, white space around
/// ignored).
///
/// ```
/// use wayglass::overlay::style::{colour_to_hex, parse_hex_colour};
/// assert_eq!(parse_hex_colour("#ff000080"), Some([1.0, 0.0, 0.0, 128.0 / 255.0]));
/// assert_eq!(parse_hex_colour("00ff00"), Some([0.0, 1.0, 0.0, 1.0]));
/// assert_eq!(parse_hex_colour("#00ff0"), None);
/// assert_eq!(colour_to_hex([1.0, 0.0, 0.0, 0.5]), "#ff000080");
/// ```
pub fn parse_hex_colour(s: &str) -> Option<Rgba> {
    let h = s.trim();
    let h = h.strip_prefix('#').unwrap_or(h);
    if !(h.len() == 6 || h.len() == 8) || !h.bytes().all(|b| b.is_ascii_hexdigit()) {
        return None;
    }
    let byte = |i: usize| u8::from_str_radix(&h[2 * i..2 * i + 2], 16).ok();
    let a = if h.len() == 8 { byte(3)? } else { 255 };
    Some([byte(0)?, byte(1)?, byte(2)?, a].map(|v| v as f32 / 255.0))
}

/// `#rrggbbaa` of a colour (each channel clamped to 0..1 and rounded).
pub fn colour_to_hex(c: Rgba) -> String {
    let b = |v: f32| (v.clamp(0.0, 1.0) * 255.0).round() as u8;
    format!(
        "#{:02x}{:02x}{:02x}{:02x}",
        b(c[0]),
        b(c[1]),
        b(c[2]),
        b(c[3])
    )
}

/// How the turn arrow is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ArrowKind {
    /// A solid arrow standing in the outgoing arm's gap, raised off the
    /// ground and tilted back, facing the way the walker comes to the turn
    /// and pointing as a sign does (right, left, up for straight on): it
    /// reads within a 20-degree view from 5 to 40 m.
    #[default]
    Raised,
    /// A ribbon lying on the ground from before the turn into the arm
    /// (reads on a wide view, seen from above).
    Ground,
}

/// The turn arrow.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ArrowStyle {
    /// Which arrow.
    pub kind: ArrowKind,
    /// The arrow (and the intersection's contour) is drawn once the next
    /// turn's gap is this near the walker in a straight line, metres, or
    /// once the guidance approaches the turn, whichever comes first: a gap
    /// in sight some 40 m ahead shows its arrow though the HUD still says
    /// "Continue".
    pub within_m: f64,
    /// Fill colour (the raised arrow's front face; its sides are darker).
    #[serde(with = "colour_serde", alias = "color")]
    pub colour: Rgba,
    /// Outline colour.
    #[serde(with = "colour_serde")]
    pub outline: Rgba,
    /// Where buildings or the panorama's cloud hide the arrow, its fill is
    /// drawn at this alpha (a ghost; 0: the hidden part is not drawn) ...
    pub hidden_alpha: f32,
    /// ... inside an outline of this colour (its alpha 0: none).
    #[serde(with = "colour_serde")]
    pub hidden_outline: Rgba,
    /// The raised arrow: its centre's height above the ground, metres.
    pub raise_m: f64,
    /// The raised arrow: its length, tail to tip, metres, before the
    /// on-screen limits below.
    pub length_m: f64,
    /// The raised arrow: how far its face leans back from upright,
    /// degrees (0: upright, 90: lying flat).
    pub tilt_deg: f64,
    /// The raised arrow: its length on screen is kept at least this
    /// fraction of the frame's width (it grows in the world when far) ...
    pub min_size_fraction: f64,
    /// ... and at most this one (it shrinks when near).
    pub max_size_fraction: f64,
    /// The raised arrow: brightness of its sides against its face, 0..1.
    pub shade: f32,
    /// The ground ribbon: shaft width as a fraction of the outgoing
    /// street's width ...
    pub width_fraction: f64,
    /// ... clamped to this range, metres.
    pub min_width_m: f64,
    /// See `min_width_m`.
    pub max_width_m: f64,
    /// The ground ribbon: height above the ground estimate, metres (never
    /// z-fights).
    pub lift_m: f64,
    /// Draw a small "straight on" chevron on straight stretches.
    pub straight_chevron: bool,
}

impl Default for ArrowStyle {
    fn default() -> Self {
        Self {
            kind: ArrowKind::Raised,
            within_m: 45.0,
            colour: [0.0, 0.9, 1.0, 0.85],
            outline: [1.0, 1.0, 1.0, 0.95],
            hidden_alpha: 0.3,
            hidden_outline: [1.0, 1.0, 1.0, 0.8],
            raise_m: 1.1,
            length_m: 1.6,
            tilt_deg: 25.0,
            min_size_fraction: 0.12,
            max_size_fraction: 0.3,
            shade: 0.55,
            width_fraction: 0.3,
            min_width_m: 1.2,
            max_width_m: 3.5,
            lift_m: 0.06,
            straight_chevron: false,
        }
    }
}

/// The intersection contour.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ContourStyle {
    /// Line colour.
    #[serde(with = "colour_serde", alias = "color")]
    pub colour: Rgba,
    /// Line width, metres.
    pub width_m: f64,
}

impl Default for ContourStyle {
    fn default() -> Self {
        Self {
            colour: [1.0, 0.85, 0.2, 0.7],
            width_m: 0.18,
        }
    }
}

/// The off-view alarm arrow.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AlarmStyle {
    /// Fill colour.
    #[serde(with = "colour_serde", alias = "color")]
    pub colour: Rgba,
    /// Size as a fraction of the frame's height.
    pub size_fraction: f32,
    /// Width of the band about the field of view's edge, degrees: the
    /// alarm comes when the gap is half of it outside the view and goes
    /// when it is half of it inside (hysteresis).
    pub hysteresis_deg: f64,
    /// Shown for a turn this far ahead along the route or nearer, metres.
    pub within_m: f64,
}

impl Default for AlarmStyle {
    fn default() -> Self {
        Self {
            colour: [1.0, 0.35, 0.2, 0.95],
            size_fraction: 0.22,
            hysteresis_deg: 2.0,
            within_m: 45.0,
        }
    }
}

/// The destination highlight and its legend.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HighlightStyle {
    /// Fill colour (its alpha is the fill's).
    #[serde(with = "colour_serde", alias = "color")]
    pub colour: Rgba,
    /// Outline colour.
    #[serde(with = "colour_serde")]
    pub outline: Rgba,
    /// Shown within this distance of the destination, metres.
    pub max_distance_m: f64,
    /// The street must stay visible through it: where the highlight's box
    /// covers more than this fraction of the frame, its fill's alpha is
    /// scaled down by that ratio ...
    pub max_cover_fraction: f32,
    /// ... but not below this alpha.
    pub min_alpha: f32,
}

impl Default for HighlightStyle {
    fn default() -> Self {
        Self {
            colour: [1.0, 0.2, 0.85, 0.45],
            outline: [1.0, 0.55, 0.95, 1.0],
            max_distance_m: 150.0,
            max_cover_fraction: 0.3,
            min_alpha: 0.15,
        }
    }
}

/// The HUD's text and the legend's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HudStyle {
    /// Text colour.
    #[serde(with = "colour_serde", alias = "color")]
    pub colour: Rgba,
    /// Text size as a fraction of the frame's height.
    pub size_fraction: f32,
    /// Weight.
    pub weight: Weight,
    /// The plate behind every line of text (the instruction, the label,
    /// the alarm's name): dark and mostly opaque, so that white text keeps
    /// a contrast of 4.5:1 or more over the brightest background.
    #[serde(with = "colour_serde")]
    pub backing: Rgba,
    /// In stereo, the distance the screen-anchored layers (the HUD, the
    /// alarm, the label) are drawn at in both eyes, metres: their
    /// disparity is that of a point this far ahead.
    pub vergence_m: f64,
    /// Use the system's fonts too (after the shipped ones). Off: frames are
    /// the same on every machine.
    pub system_fonts: bool,
    /// Show names in this language when the map has them (`name:xx`),
    /// else `name`.
    pub name_language: Option<String>,
}

impl Default for HudStyle {
    fn default() -> Self {
        Self {
            colour: [1.0, 1.0, 1.0, 1.0],
            size_fraction: 0.055,
            weight: Weight::Bold,
            backing: [0.03, 0.04, 0.06, 0.72],
            vergence_m: 2.5,
            system_fonts: false,
            name_language: None,
        }
    }
}

/// The virtual view (a designer's stand-in for the camera): muted and
/// neutral, so that nothing in it is taken for an overlay.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VirtualViewStyle {
    /// How much of the panoramas' colour saturation is kept, 0..1 (0:
    /// grey): a facade never shows a hue near the highlight's.
    pub saturation: f32,
    /// The ground, one smooth plane (the ground's points are not drawn:
    /// their splats band at a grazing view).
    #[serde(with = "colour_serde")]
    pub ground: Rgba,
    /// The sky.
    #[serde(with = "colour_serde")]
    pub sky: Rgba,
}

impl Default for VirtualViewStyle {
    fn default() -> Self {
        Self {
            saturation: 0.2,
            ground: [0.5, 0.5, 0.49, 1.0],
            sky: [0.7, 0.78, 0.88, 1.0],
        }
    }
}

/// When the pose is too uncertain to anchor overlays in the world.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ConfidenceStyle {
    /// World-anchored overlays come back below this position accuracy ...
    pub show_below_m: f64,
    /// ... and go above this one (metres, the pose's `accuracy_m`).
    pub hide_above_m: f64,
    /// They come back below this heading accuracy ...
    pub show_below_deg: f64,
    /// ... and go above this one (degrees, `heading_accuracy_deg`).
    pub hide_above_deg: f64,
    /// The weak-position marker's colour.
    #[serde(with = "colour_serde")]
    pub marker: Rgba,
}

impl Default for ConfidenceStyle {
    fn default() -> Self {
        Self {
            show_below_m: 10.0,
            hide_above_m: 20.0,
            show_below_deg: 15.0,
            hide_above_deg: 25.0,
            marker: [1.0, 0.8, 0.1, 1.0],
        }
    }
}

/// Every look and threshold of the overlays.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct Style {
    /// The turn arrow.
    pub arrow: ArrowStyle,
    /// The intersection contour.
    pub contour: ContourStyle,
    /// The alarm arrow.
    pub alarm: AlarmStyle,
    /// The destination highlight.
    pub highlight: HighlightStyle,
    /// The HUD.
    pub hud: HudStyle,
    /// Guidance thresholds.
    pub guidance: GuidanceOptions,
    /// Hiding overlays when the pose is uncertain.
    pub confidence: ConfidenceStyle,
    /// The virtual view.
    pub virtual_view: VirtualViewStyle,
    /// Smoothing of the pose stream.
    pub smoothing: crate::pose::smooth::SmoothingOptions,
}

/// What is wrong with a style file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StyleError {
    /// Not valid TOML or JSON for a style.
    #[error("bad style: {0}")]
    Parse(String),
    /// A value out of range.
    #[error("bad style: {0}")]
    Range(String),
}

impl Style {
    /// Parses a style from TOML or JSON (JSON if it starts with `{`).
    pub fn parse(text: &str) -> Result<Self, StyleError> {
        let s: Style = if text.trim_start().starts_with('{') {
            serde_json::from_str(text)
                .map_err(|e| StyleError::Parse(crate::limits::clip_message(&e.to_string())))?
        } else {
            toml::from_str(text)
                .map_err(|e| StyleError::Parse(crate::limits::clip_message(&e.to_string())))?
        };
        s.validate()?;
        Ok(s)
    }

    /// The style as TOML.
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).unwrap_or_default()
    }

    /// Checks every value is in range (colours in 0..=1, sizes positive,
    /// thresholds ordered).
    pub fn validate(&self) -> Result<(), StyleError> {
        for (name, c) in self.colours() {
            if c.iter().any(|v| !(0.0..=1.0).contains(v)) {
                return Err(StyleError::Range(format!(
                    "{name} {c:?} has a component outside 0..=1"
                )));
            }
        }
        for (name, v, hi, zero_ok) in self.ranges() {
            let above = if zero_ok { v >= 0.0 } else { v > 0.0 };
            if !(v.is_finite() && above && v <= hi) {
                let kind = if !v.is_finite() {
                    "is not a finite number".to_string()
                } else if v > hi {
                    format!("is more than {hi}")
                } else if zero_ok {
                    "is negative".to_string()
                } else {
                    "is not positive".to_string()
                };
                return Err(StyleError::Range(format!("{name} {v} {kind}")));
            }
        }
        self.check_orders()
    }

    /// Every colour, by its name in the file.
    fn colours(&self) -> [(&'static str, [f32; 4]); 12] {
        [
            ("arrow.colour", self.arrow.colour),
            ("arrow.outline", self.arrow.outline),
            ("arrow.hidden_outline", self.arrow.hidden_outline),
            ("contour.colour", self.contour.colour),
            ("alarm.colour", self.alarm.colour),
            ("highlight.colour", self.highlight.colour),
            ("highlight.outline", self.highlight.outline),
            ("hud.colour", self.hud.colour),
            ("hud.backing", self.hud.backing),
            ("confidence.marker", self.confidence.marker),
            ("virtual_view.ground", self.virtual_view.ground),
            ("virtual_view.sky", self.virtual_view.sky),
        ]
    }

    /// Every number's range, by its name in the file: (name, value, the
    /// most, whether 0 is allowed). Every number must be finite and inside
    /// a range a display can use.
    fn ranges(&self) -> Vec<(&'static str, f64, f64, bool)> {
        let g = &self.guidance;
        let (sm, fu) = (&self.smoothing, &self.smoothing.fusion);
        let pos = |name: &'static str, v: f64, most: f64| (name, v, most, false);
        let non_neg = |name: &'static str, v: f64, most: f64| (name, v, most, true);
        vec![
            pos("arrow.within_m", self.arrow.within_m, 10_000.0),
            pos("arrow.width_fraction", self.arrow.width_fraction, 1.0),
            pos("arrow.min_width_m", self.arrow.min_width_m, 50.0),
            pos("arrow.max_width_m", self.arrow.max_width_m, 50.0),
            non_neg("arrow.lift_m", self.arrow.lift_m, 10.0),
            pos("arrow.raise_m", self.arrow.raise_m, 20.0),
            pos("arrow.length_m", self.arrow.length_m, 50.0),
            non_neg("arrow.tilt_deg", self.arrow.tilt_deg, 90.0),
            pos("arrow.min_size_fraction", self.arrow.min_size_fraction, 1.0),
            pos("arrow.max_size_fraction", self.arrow.max_size_fraction, 1.0),
            non_neg("arrow.shade", self.arrow.shade as f64, 1.0),
            non_neg("arrow.hidden_alpha", self.arrow.hidden_alpha as f64, 1.0),
            pos("contour.width_m", self.contour.width_m, 10.0),
            pos("alarm.size_fraction", self.alarm.size_fraction as f64, 0.5),
            non_neg("alarm.hysteresis_deg", self.alarm.hysteresis_deg, 90.0),
            pos("alarm.within_m", self.alarm.within_m, 10_000.0),
            pos(
                "highlight.max_distance_m",
                self.highlight.max_distance_m,
                10_000.0,
            ),
            pos(
                "highlight.max_cover_fraction",
                self.highlight.max_cover_fraction as f64,
                1.0,
            ),
            non_neg("highlight.min_alpha", self.highlight.min_alpha as f64, 1.0),
            pos("hud.size_fraction", self.hud.size_fraction as f64, 0.25),
            pos("hud.vergence_m", self.hud.vergence_m, 1_000.0),
            non_neg(
                "virtual_view.saturation",
                self.virtual_view.saturation as f64,
                1.0,
            ),
            pos("guidance.off_route_m", g.off_route_m, 10_000.0),
            non_neg("guidance.rejoin_m", g.rejoin_m, 10_000.0),
            non_neg("guidance.approach_m", g.approach_m, 10_000.0),
            non_neg("guidance.approach_exit_m", g.approach_exit_m, 10_000.0),
            non_neg("guidance.at_turn_m", g.at_turn_m, 10_000.0),
            non_neg("guidance.at_turn_exit_m", g.at_turn_exit_m, 10_000.0),
            pos("guidance.arrive_m", g.arrive_m, 10_000.0),
            pos("guidance.arrive_exit_m", g.arrive_exit_m, 10_000.0),
            non_neg("guidance.window_back_m", g.window_back_m, 10_000.0),
            pos("guidance.window_ahead_m", g.window_ahead_m, 10_000.0),
            non_neg("guidance.turn_done_m", g.turn_done_m, 10_000.0),
            non_neg("guidance.heading_done_m", g.heading_done_m, 10_000.0),
            non_neg("guidance.heading_done_deg", g.heading_done_deg, 180.0),
            non_neg(
                "guidance.heading_done_offset_m",
                g.heading_done_offset_m,
                10_000.0,
            ),
            non_neg("guidance.kerb_radius_m", g.kerb_radius_m, 1_000.0),
            pos("guidance.max_exit_m", g.max_exit_m, 1_000.0),
            non_neg("guidance.wrong_arm_m", g.wrong_arm_m, 10_000.0),
            non_neg(
                "guidance.wrong_arm_offset_m",
                g.wrong_arm_offset_m,
                10_000.0,
            ),
            non_neg("guidance.gap_m", g.gap_m, 10_000.0),
            non_neg("guidance.gap_lead_m", g.gap_lead_m, 10_000.0),
            non_neg("confidence.show_below_m", self.confidence.show_below_m, 1e6),
            non_neg("confidence.hide_above_m", self.confidence.hide_above_m, 1e6),
            non_neg(
                "confidence.show_below_deg",
                self.confidence.show_below_deg,
                360.0,
            ),
            non_neg(
                "confidence.hide_above_deg",
                self.confidence.hide_above_deg,
                360.0,
            ),
            pos(
                "smoothing.position_min_cutoff_hz",
                sm.position_min_cutoff_hz,
                1_000.0,
            ),
            pos(
                "smoothing.heading_min_cutoff_hz",
                sm.heading_min_cutoff_hz,
                1_000.0,
            ),
            pos(
                "smoothing.derivative_cutoff_hz",
                sm.derivative_cutoff_hz,
                1_000.0,
            ),
            non_neg("smoothing.position_beta", sm.position_beta, 1e6),
            non_neg("smoothing.heading_beta", sm.heading_beta, 1e6),
            pos("smoothing.position_jitter_m", sm.position_jitter_m, 1e4),
            pos("smoothing.heading_jitter_deg", sm.heading_jitter_deg, 360.0),
            non_neg(
                "smoothing.fusion.heading_drift_deg_per_sqrt_s",
                fu.heading_drift_deg_per_sqrt_s,
                1e4,
            ),
            non_neg(
                "smoothing.fusion.position_drift_m_per_sqrt_m",
                fu.position_drift_m_per_sqrt_m,
                1e4,
            ),
            pos(
                "smoothing.fusion.unclaimed_accuracy_m",
                fu.unclaimed_accuracy_m,
                1e6,
            ),
            pos(
                "smoothing.fusion.unclaimed_heading_accuracy_deg",
                fu.unclaimed_heading_accuracy_deg,
                360.0,
            ),
            pos("smoothing.fusion.gate_sigma", fu.gate_sigma, 1e3),
            pos(
                "smoothing.fusion.max_speed_m_per_s",
                fu.max_speed_m_per_s,
                1e4,
            ),
        ]
    }

    /// The thresholds that come in pairs are in order: each way out of a
    /// guidance state no nearer than its way in, each confidence marker's
    /// show below its hide, the arrow's least size and width below its
    /// most.
    fn check_orders(&self) -> Result<(), StyleError> {
        let g = &self.guidance;
        for (enter, exit, a, b) in [
            (
                "guidance.rejoin_m",
                "guidance.off_route_m",
                g.rejoin_m,
                g.off_route_m,
            ),
            (
                "guidance.approach_m",
                "guidance.approach_exit_m",
                g.approach_m,
                g.approach_exit_m,
            ),
            (
                "guidance.at_turn_m",
                "guidance.at_turn_exit_m",
                g.at_turn_m,
                g.at_turn_exit_m,
            ),
            (
                "guidance.arrive_m",
                "guidance.arrive_exit_m",
                g.arrive_m,
                g.arrive_exit_m,
            ),
        ] {
            if a > b {
                return Err(StyleError::Range(format!(
                    "{enter} {a} exceeds {exit} {b}: the way out must be no nearer than the way in"
                )));
            }
        }
        let c = &self.confidence;
        if !(c.show_below_m <= c.hide_above_m && c.show_below_deg <= c.hide_above_deg) {
            return Err(StyleError::Range(
                "confidence: a show_below threshold exceeds its hide_above".into(),
            ));
        }
        if self.arrow.min_size_fraction > self.arrow.max_size_fraction
            || self.arrow.max_size_fraction > 1.0
        {
            return Err(StyleError::Range(
                "arrow: min_size_fraction must not exceed max_size_fraction, nor that 1".into(),
            ));
        }
        if self.arrow.min_width_m > self.arrow.max_width_m {
            return Err(StyleError::Range(
                "arrow.min_width_m exceeds arrow.max_width_m".into(),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_and_partial_files() {
        let s = Style::default();
        assert_eq!(Style::parse(&s.to_toml()).unwrap(), s);
        let json = serde_json::to_string(&s).unwrap();
        assert_eq!(Style::parse(&json).unwrap(), s);
        let e = Style::parse("[smoothing]\nheading_jitter_deg = -1\n").unwrap_err();
        assert!(
            e.to_string().contains("smoothing.heading_jitter_deg"),
            "{e}"
        );
        let e = Style::parse("[smoothing]\nheading_beta = -0.5\n").unwrap_err();
        assert!(e.to_string().contains("smoothing.heading_beta"), "{e}");
        let e =
            Style::parse("[smoothing.fusion]\nheading_drift_deg_per_sqrt_s = -1\n").unwrap_err();
        assert!(
            e.to_string()
                .contains("heading_drift_deg_per_sqrt_s -1 is negative"),
            "{e}"
        );
        let e = Style::parse("[smoothing.fusion]\ngate_sigma = 0\n").unwrap_err();
        assert!(
            e.to_string().contains("gate_sigma 0 is not positive"),
            "{e}"
        );
        let s = Style::parse("[smoothing.fusion]\nposition_drift_m_per_sqrt_m = 0.3\n").unwrap();
        assert_eq!(s.smoothing.fusion.position_drift_m_per_sqrt_m, 0.3);
        let p = Style::parse("[highlight]\ncolour = [0.0, 1.0, 0.0, 0.5]\n").unwrap();
        assert_eq!(p.highlight.colour, [0.0, 1.0, 0.0, 0.5]);
        assert_eq!(p.arrow, ArrowStyle::default());
    }

    #[test]
    fn colours_are_read_as_arrays_or_hex_and_color_is_colour() {
        let a = Style::parse("[arrow]\ncolour = [0.0, 0.2, 1.0, 0.5]\n").unwrap();
        let b = Style::parse("[arrow]\ncolor = \"#0033ff80\"\n").unwrap();
        for (x, y) in a.arrow.colour.iter().zip(b.arrow.colour) {
            assert!(
                (x - y).abs() <= 1.0 / 255.0,
                "{:?} {:?}",
                a.arrow.colour,
                b.arrow.colour
            );
        }
        let c = Style::parse("{\"hud\": {\"color\": \"#ffffff\", \"backing\": \"#00000080\"}}")
            .unwrap();
        assert_eq!(c.hud.colour, [1.0; 4]);
        assert_eq!(c.hud.backing[3], 128.0 / 255.0);
        for bad in [
            "[arrow]\ncolour = \"#12345\"\n",
            "[arrow]\ncolour = \"red\"\n",
            "[arrow]\ncolour = [1, 0, 0]\n",
            "[arrow]\ncolour = [1, 0, 0, 1, 1]\n",
            "[arrow]\ncolour = [1, 0, 0, 1]\ncolor = [1, 0, 0, 1]\n",
        ] {
            let e = Style::parse(bad).unwrap_err().to_string();
            assert!(e.contains("colo"), "{bad}: {e}");
        }
    }

    #[test]
    fn the_docs_list_the_defaults() {
        let readme = include_str!("../../docs/overlays.md");
        let start = readme
            .find("```toml\n[arrow]")
            .expect("style block in docs/overlays.md")
            + 8;
        let len = readme[start..].find("```").expect("end of the style block");
        assert_eq!(
            Style::parse(&readme[start..start + len]).unwrap(),
            Style::default()
        );
    }

    #[test]
    fn bad_styles() {
        assert!(Style::parse("[arrow]\ncolour = [2.0, 0, 0, 1]\n")
            .unwrap_err()
            .to_string()
            .contains("arrow.colour"));
        assert!(Style::parse("[arrow]\nbogus = 1\n").is_err());
        assert!(Style::parse("[contour]\nwidth_m = -1\n").is_err());
        assert!(Style::parse("{ not json").is_err());
    }
}
