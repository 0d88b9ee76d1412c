//! The alarm: while the point to look at (the next turn's gap within
//! `alarm.within_m`, else the way ahead along the route, off route the way
//! back, on arrival the destination's nearest wall) is out of view, a
//! chevron at the frame's edge on
//! the side to turn the head to (up or down at the top or bottom edge's
//! middle), or from 150 degrees round the turn-around cue at the bottom
//! centre; never with the turn arrow.
//!
//! Takes the frame's context and the stream's hysteresis; gives whether
//! the alarm shows and where ([`decide`]), then its shapes, label and
//! record ([`draw`]).

use glam::{DVec2, DVec3};

use super::geometry::c8;
use super::{
    camera_angles_deg, push_plated_text, shapes_bbox, AlarmRecord, AlarmSide, AlarmTarget,
    FrameContext, FrameOut, FrameState, Layer, BEHIND_ENTER_DEG, BEHIND_EXIT_DEG,
};
use crate::draw::Vertex2d;
use crate::guidance::GuidanceState;

/// Whether the alarm shows this frame, decided before the arrow (they are
/// never drawn together).
#[derive(Debug, Clone, Copy)]
pub(super) struct AlarmDecision {
    /// The point to look at (ENU xy), its bearing from the heading,
    /// degrees, and what it is.
    look_at: Option<(DVec2, f64, AlarmTarget)>,
    /// Where it shows, when it shows.
    side: Option<AlarmSide>,
    /// Whether it is drawn (shown, asked for, and the heading not weak).
    pub(super) drawn: bool,
}

/// Decides the alarm: shown while the point to look at is out of view,
/// with hysteresis at the view's edge. That point is the next turn's gap
/// (within `alarm.within_m` along the route), else the way ahead (the
/// route's point `guidance.gap_lead_m` ahead), or, off route, the nearest
/// point of the route. Its side is the sign of that point's bearing from
/// the pose; from 150 degrees round (until back under 140) it is the
/// turn-around cue.
pub(super) fn decide(f: &FrameContext, state: &mut FrameState) -> AlarmDecision {
    let FrameContext {
        req,
        style,
        cam,
        ground_pos,
        ..
    } = *f;
    let k = cam.intrinsics;
    let g = &req.guidance;
    let weak_head = f.confidence.weak_head;
    let ground_z = |p: DVec2| f.ground_z(p);
    let look_at = match g.state {
        GuidanceState::OffRoute => g.back_to_route.map(|b| {
            let p = ground_pos + crate::frame::dir_from_bearing(b.bearing_deg) * b.distance_m;
            (p, b.relative_deg, AlarmTarget::Route)
        }),
        // Arrived: the building, while the highlight cannot show it.
        GuidanceState::Arrived => {
            if req.layers.contains(Layer::Highlight) && super::highlight::destination_in_view(f) {
                None
            } else {
                super::destination_look_at(f).map(|(p, rel)| (p, rel, AlarmTarget::Destination))
            }
        }
        _ => {
            let turn = g
                .next_turn
                .as_ref()
                .filter(|t| t.distance_m <= style.alarm.within_m)
                .map(|t| {
                    let p = DVec2::new(t.gap_enu[0], t.gap_enu[1]);
                    (p, t.gap_relative_deg, AlarmTarget::Turn)
                });
            turn.or_else(|| {
                g.way_ahead.as_ref().map(|a| {
                    let p = DVec2::new(a.point_enu[0], a.point_enu[1]);
                    (p, a.relative_deg, AlarmTarget::WayAhead)
                })
            })
        }
    };
    let mut alarm_now = false;
    let mut alarm_side = None;
    if let Some((target, relative_deg, _)) = look_at {
        let p = DVec3::new(target.x, target.y, ground_z(target) + 1.0);
        let (az, el) = camera_angles_deg(cam, p);
        let half = |c: f64, f: f64| c.max(0.0).atan2(f).to_degrees();
        let out_h = (az - half(k.width as f64 - k.cx, k.fx)).max(-half(k.cx, k.fx) - az);
        let out_v = (el - half(k.cy, k.fy)).max(-half(k.height as f64 - k.cy, k.fy) - el);
        let band = 0.5 * style.alarm.hysteresis_deg;
        let out = out_h.max(out_v);
        alarm_now = if state.alarm_shown {
            out > -band
        } else {
            out > band
        };
        let behind = alarm_now
            && if state.alarm_behind {
                relative_deg.abs() >= BEHIND_EXIT_DEG
            } else {
                relative_deg.abs() >= BEHIND_ENTER_DEG
            };
        if behind && !state.alarm_behind {
            state.behind_right = relative_deg > 0.0;
        }
        state.alarm_behind = behind;
        alarm_side = alarm_now.then_some({
            if behind {
                AlarmSide::Behind
            } else if out_h > 0.0 || out_v <= 0.0 {
                if relative_deg > 0.0 {
                    AlarmSide::Right
                } else {
                    AlarmSide::Left
                }
            } else if el > 0.0 {
                AlarmSide::Up
            } else {
                AlarmSide::Down
            }
        });
    } else {
        state.alarm_behind = false;
    }
    state.alarm_shown = alarm_now;
    let alarm_drawn = alarm_now && req.layers.contains(Layer::Alarm) && !weak_head;
    AlarmDecision {
        look_at,
        side: alarm_side,
        drawn: alarm_drawn,
    }
}

/// Draws the alarm `d` decided.
pub(super) fn draw(f: &FrameContext, d: &AlarmDecision, state: &FrameState, out: &mut FrameOut) {
    let FrameContext {
        req,
        style,
        fonts,
        w,
        h,
        ..
    } = *f;
    let g = &req.guidance;
    let (alarm_drawn, alarm_side, look_at) = (d.drawn, d.side, d.look_at);
    let FrameOut {
        draw,
        drawn,
        anchors,
        records,
    } = out;
    if let (true, Some(side), Some((_, relative_deg, target))) = (alarm_drawn, alarm_side, look_at)
    {
        let size = (style.alarm.size_fraction * h).min(0.4 * w).min(0.4 * h);
        let hud_h = 1.3 * style.hud.size_fraction * h;
        let col = c8(style.alarm.colour);
        let rim = c8([1.0, 1.0, 1.0, style.alarm.colour[3]]);
        let margin = 0.5 * size + 0.02 * w + f.stereo_margin_px;
        let (cx, cy) = match side {
            AlarmSide::Left => (margin, 0.45 * h),
            AlarmSide::Right => (w - margin, 0.45 * h),
            AlarmSide::Up => (0.5 * w, margin),
            AlarmSide::Down | AlarmSide::Behind => {
                (0.5 * w, (h - hud_h - margin).max(margin.min(0.5 * h)))
            }
        };
        let first = draw.shapes.len();
        let direction_px: [f32; 2] = match side {
            AlarmSide::Left => [-1.0, 0.0],
            AlarmSide::Right => [1.0, 0.0],
            AlarmSide::Up => [0.0, -1.0],
            AlarmSide::Down => [0.0, 1.0],
            AlarmSide::Behind => [if state.behind_right { 1.0 } else { -1.0 }, 0.0],
        };
        if side == AlarmSide::Behind {
            for (grow, colour) in [(0.06 * size, rim), (0.0, col)] {
                draw.shapes.extend(turn_around_shape(
                    cx,
                    cy,
                    size,
                    state.behind_right,
                    grow,
                    colour,
                ));
            }
        } else {
            // A chevron arrow, head and shaft, with a white rim, pointing
            // along `direction_px`.
            let [dx, dy] = direction_px;
            let pt = |x: f32, y: f32, colour| Vertex2d {
                pos_px: [cx + (dx * x - dy * y) * size, cy + (dy * x + dx * y) * size],
                uv: [0.0, 0.0],
                colour,
            };
            for (sc, colour) in [(1.12, rim), (1.0, col)] {
                let q = |x: f32, y: f32| pt(x * sc, y * sc, colour);
                draw.shapes.extend_from_slice(&[
                    q(0.5, 0.0),
                    q(0.0, -0.5),
                    q(0.0, 0.5),
                    q(0.02, -0.2),
                    q(-0.5, -0.2),
                    q(-0.5, 0.2),
                    q(0.02, -0.2),
                    q(-0.5, 0.2),
                    q(0.02, 0.2),
                ]);
            }
        }
        let bbox_px = shapes_bbox(&draw.shapes[first..]);
        // What it points to, under it, inside the frame: the street's name
        // says why it may point against the turn's own direction (the
        // head turned past the gap).
        let text = match (side, target) {
            (AlarmSide::Behind, _) => "Turn around".to_string(),
            (_, AlarmTarget::Route) => "Route".to_string(),
            (_, AlarmTarget::Destination) => f
                .scene
                .destination
                .and_then(|d| super::shown_name(&f.map.buildings[d], style))
                .unwrap_or("Destination")
                .to_string(),
            (_, AlarmTarget::Turn) => g
                .next_turn
                .as_ref()
                .and_then(|t| t.out_street.clone())
                .unwrap_or_else(|| "Next turn".to_string()),
            (_, AlarmTarget::WayAhead) => g
                .way_ahead
                .as_ref()
                .and_then(|a| a.street.clone())
                .unwrap_or_else(|| "Way ahead".to_string()),
        };
        let size_px = 0.7 * style.hud.size_fraction * h;
        let tw = fonts.measure(&text, size_px, style.hud.weight);
        // Below it; above it at the bottom (clear of the HUD).
        let y = if matches!(side, AlarmSide::Behind | AlarmSide::Down) {
            bbox_px[1] - 0.35 * size_px
        } else {
            bbox_px[3] + 1.1 * size_px
        };
        let origin_px = [
            (cx - 0.5 * tw)
                .min(w - tw - 4.0 - f.stereo_margin_px)
                .max(4.0 + f.stereo_margin_px),
            y.min(h - 4.0).max(size_px),
        ];
        let label = push_plated_text(draw, fonts, text, origin_px, size_px, style);
        anchors.alarm_px = Some([cx, cy]);
        anchors.alarm_side = Some(side);
        records.alarm = Some(AlarmRecord {
            side,
            target,
            centre_px: [cx, cy],
            direction_px,
            bbox_px,
            gap_relative_deg: relative_deg,
            label,
        });
        drawn.insert(Layer::Alarm);
    }
}

/// The turn-around cue: a hook (a bar up, a half turn over, a bar down
/// ending in a head) centred on `(cx, cy)`, `size` high; its head on the
/// right when `right`; every stroke `grow` pixels fatter on each side (its
/// rim).
fn turn_around_shape(
    cx: f32,
    cy: f32,
    size: f32,
    right: bool,
    grow: f32,
    colour: [u8; 4],
) -> Vec<Vertex2d> {
    let s = if right { 1.0 } else { -1.0 };
    let (r, t) = (0.24 * size, 0.09 * size + grow);
    let top = cy - 0.14 * size;
    let leg = 0.36 * size;
    let mut out = Vec::new();
    let mut quad = |a: [f32; 2], b: [f32; 2], c: [f32; 2], d: [f32; 2]| {
        let v = |p: [f32; 2]| Vertex2d {
            pos_px: p,
            uv: [0.0, 0.0],
            colour,
        };
        out.extend_from_slice(&[v(a), v(b), v(c), v(a), v(c), v(d)]);
    };
    // The leg it starts from, the half turn, the leg it ends on.
    let x_from = cx - s * r;
    let x_to = cx + s * r;
    quad(
        [x_from - t, top],
        [x_from + t, top],
        [x_from + t, top + leg + grow],
        [x_from - t, top + leg + grow],
    );
    let n = 16;
    for i in 0..n {
        let a0 = std::f32::consts::PI * i as f32 / n as f32;
        let a1 = std::f32::consts::PI * (i + 1) as f32 / n as f32;
        let p = |a: f32, rr: f32| [cx - s * rr * a.cos(), top - rr * a.sin()];
        quad(p(a0, r - t), p(a0, r + t), p(a1, r + t), p(a1, r - t));
    }
    let head_y = top + 0.42 * leg;
    quad(
        [x_to - t, top],
        [x_to + t, top],
        [x_to + t, head_y],
        [x_to - t, head_y],
    );
    let hw = 0.2 * size + 1.5 * grow;
    let v = |p: [f32; 2]| Vertex2d {
        pos_px: p,
        uv: [0.0, 0.0],
        colour,
    };
    out.extend_from_slice(&[
        v([x_to - hw, head_y - 0.2 * grow]),
        v([x_to + hw, head_y - 0.2 * grow]),
        v([x_to, top + leg + 1.5 * grow]),
    ]);
    out
}
