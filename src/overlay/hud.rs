//! The HUD: the instruction line at the bottom, and the weak-position
//! marker when the pose is too uncertain for world-anchored overlays.
//!
//! Takes the frame's context; gives the text, its backing and the marker,
//! and the instruction's record.

use super::geometry::c8;
use super::{instruction, push_text, FrameContext, FrameOut};
use crate::draw::text::TextItem;
use crate::draw::{quad, Vertex2d};

/// Draws the HUD; gives the instruction it drew.
pub(super) fn draw(f: &FrameContext, out: &mut FrameOut) -> Option<String> {
    let FrameContext {
        route,
        req,
        style,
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
    if req.layers.hud {
        let size_px = style.hud.size_fraction * h;
        let text = instruction(g, route);
        let tw = fonts.measure(&text, size_px, style.hud.weight);
        let x = 0.5 * (w - tw);
        let y = h - 0.06 * h;
        if style.hud.backing[3] > 0.0 {
            draw.shapes.extend_from_slice(&quad(
                [x - 0.4 * size_px, y - 1.1 * size_px],
                [x + tw + 0.4 * size_px, y + 0.4 * size_px],
                [0.0, 0.0],
                [0.0, 0.0],
                c8(style.hud.backing),
            ));
        }
        records.hud = Some(push_text(draw, fonts, text.clone(), [x, y], size_px, style));
        if weak {
            // A hollow ring (the fix is somewhere in there) and the spread.
            let (cx, cy, r) = (w - 0.06 * w, 0.09 * h, 0.04 * h);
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
        drawn.push("hud");
    }
    instruction_text
}
