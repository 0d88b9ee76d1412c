//! The HUD: the instruction line on its plate, at the bottom or, where
//! that would cover the turn arrow, the alarm or the destination's label,
//! at the top; on arrival it says where the building is. And the
//! weak-position marker when the pose is too uncertain for world-anchored
//! overlays.
//!
//! Takes the frame's context and what the other layers drew; gives the
//! text, its plate and the marker, and the instruction's record.

use super::geometry::c8;
use super::{
    destination_look_at, instruction, overlap_px2, plate_box, push_plated_text, text_record,
    FrameContext, FrameOut, Layer,
};
use crate::draw::text::TextItem;
use crate::draw::Vertex2d;
use crate::guidance::GuidanceState;

/// Where the arrived walker finds the building, for the HUD: "ahead"
/// within 25 degrees of the heading, "behind you" from 150, else "on your
/// left" or "on your right".
pub fn arrival_side_words(relative_deg: f64) -> &'static str {
    match relative_deg {
        r if r.abs() <= 25.0 => "ahead",
        r if r.abs() >= 150.0 => "behind you",
        r if r > 0.0 => "on your right",
        _ => "on your left",
    }
}

/// Draws the HUD; gives the instruction it drew.
pub(super) fn draw(f: &FrameContext, out: &mut FrameOut) -> Option<String> {
    let FrameContext {
        route,
        req,
        style,
        cam,
        fonts,
        w,
        h,
        ..
    } = *f;
    let super::Confidence {
        weak_pos,
        acc,
        hacc,
        ..
    } = f.confidence;
    let weak = f.confidence.weak();
    let g = &req.guidance;
    let c = &style.confidence;
    let FrameOut {
        draw,
        drawn,
        records,
        ..
    } = out;
    // The instruction line, and the weak-position marker.
    let mut instruction_text = None;
    if req.layers.contains(Layer::Hud) {
        let mut text = instruction(g, route);
        if g.state == GuidanceState::Arrived {
            if let Some((_, rel)) = destination_look_at(f) {
                text = format!("{text}, {}", arrival_side_words(rel));
            }
        }
        // As large as the style says, but never wider than the frame.
        let mut size_px = style.hud.size_fraction * h;
        let tw = fonts.measure(&text, size_px, style.hud.weight);
        let room = 0.92 * w - 2.0 * f.stereo_margin_px;
        if tw > room && tw > 0.0 && room > 0.0 {
            size_px *= room / tw;
        }
        let tw = fonts.measure(&text, size_px, style.hud.weight);
        let x = 0.5 * (w - tw);
        // What the instruction must not cover: the arrow, the alarm (and
        // its name) and the destination's label. In stereo the other
        // layers' boxes differ between the eyes by their disparity: grown
        // by what an arrow 3 m off gives, so that both eyes choose alike.
        let slack = (cam.intrinsics.fx * 2.0 * req.eye_offset_m.abs() / 3.0) as f32;
        let taken: Vec<[f32; 4]> = [
            records
                .arrow
                .as_ref()
                .and_then(|a| a.bbox_px)
                .map(|b| b.map(|v| v as f32)),
            records.alarm.as_ref().map(|a| a.bbox_px),
            records
                .alarm
                .as_ref()
                .map(|a| a.label.plate_px.unwrap_or(a.label.bbox_px)),
            records
                .label
                .as_ref()
                .map(|l| l.plate_px.unwrap_or(l.bbox_px)),
        ]
        .into_iter()
        .flatten()
        .map(|[x0, y0, x1, y1]| [x0 - slack, y0, x1 + slack, y1])
        .collect();
        let covered = |y: f32| {
            let b = plate_box(
                &text_record(fonts, &text, [x, y], size_px, style).bbox_px,
                size_px,
            );
            taken.iter().map(|t| overlap_px2(&b, t)).sum::<f32>()
        };
        // The bottom, the top, then just under or over each box taken:
        // the first that covers nothing, else the one covering least.
        let (bottom, top) = (h - 0.06 * h, 0.06 * h + 0.8 * size_px);
        // The plate's reach above and below the baseline.
        let reach = plate_box(
            &text_record(fonts, &text, [x, 0.0], size_px, style).bbox_px,
            size_px,
        );
        let (rise, drop) = (-reach[1], reach[3]);
        let gap = 0.2 * size_px;
        let mut candidates = vec![bottom, top];
        for t in &taken {
            candidates.push(t[3] + gap + rise);
            candidates.push(t[1] - gap - drop);
        }
        let fits = |y: &f32| *y - rise >= 0.0 && *y + drop <= h;
        let fitting: Vec<f32> = candidates.into_iter().filter(fits).collect();
        let y = fitting
            .iter()
            .copied()
            .find(|&y| covered(y) == 0.0)
            .or_else(|| {
                // (`min_by` keeps the first of equals: the bottom first.)
                std::iter::once(bottom)
                    .chain(fitting.iter().copied())
                    .min_by(|a, b| covered(*a).total_cmp(&covered(*b)))
            })
            .unwrap_or(bottom);
        records.hud = Some(push_plated_text(
            draw,
            fonts,
            text.clone(),
            [x, y],
            size_px,
            style,
        ));
        if weak {
            // A hollow ring (the fix is somewhere in there) and the spread.
            let (cx, cy, r) = (w - 0.06 * w - f.stereo_margin_px, 0.09 * h, 0.04 * h);
            let col = c8(c.marker);
            for k in 0..32 {
                let a0 = k as f32 / 32.0 * std::f32::consts::TAU;
                let a1 = (k + 1) as f32 / 32.0 * std::f32::consts::TAU;
                let p = |a: f32, rr: f32| Vertex2d {
                    pos_px: [cx + rr * a.cos(), cy + rr * a.sin()],
                    uv: [0.0, 0.0],
                    colour: col,
                };
                let (ri, ro) = (0.7 * r, r);
                draw.shapes.extend_from_slice(&[
                    p(a0, ri),
                    p(a0, ro),
                    p(a1, ro),
                    p(a0, ri),
                    p(a1, ro),
                    p(a1, ri),
                ]);
            }
            let what = if weak_pos {
                format!("Weak position ±{:.0} m", acc)
            } else {
                format!("Weak heading ±{:.0}°", hacc)
            };
            let sz = 0.7 * size_px;
            let tw = fonts.measure(&what, sz, style.hud.weight);
            draw.texts.push(TextItem {
                text: what,
                origin_px: [w - 0.06 * w - r - 0.3 * sz - tw, cy + 0.35 * sz],
                size_px: sz,
                colour: c.marker,
                weight: style.hud.weight,
            });
        }
        instruction_text = Some(text);
        drawn.insert(Layer::Hud);
    }
    instruction_text
}

#[cfg(test)]
mod tests {
    use super::arrival_side_words;

    #[test]
    fn arrival_says_where_the_building_is() {
        assert_eq!(arrival_side_words(10.0), "ahead");
        assert_eq!(arrival_side_words(-25.0), "ahead");
        assert_eq!(arrival_side_words(60.0), "on your right");
        assert_eq!(arrival_side_words(-100.0), "on your left");
        assert_eq!(arrival_side_words(170.0), "behind you");
        assert_eq!(arrival_side_words(-150.0), "behind you");
    }
}
