//! The turn arrow: lying on the ground from before the turn, round its
//! corner, into the outgoing arm, its head at the turn's gap.
//!
//! Takes the frame's context (its turn); gives the arrow's mesh, its
//! record and anchors.

use glam::{DVec2, DVec3};

use super::geometry::{self, arrow_shape, c8, ribbon};
use super::{project_in, screen_bbox, ArrowRecord, FrameContext, FrameOut};
use crate::camera::Projection;
use crate::draw::{Mesh, MeshVertex};

/// Draws the turn arrow (not with the alarm, `alarm_drawn`, nor on a weak
/// pose).
pub(super) fn draw(f: &FrameContext, alarm_drawn: bool, out: &mut FrameOut) {
    let FrameContext {
        map,
        route,
        req,
        style,
        cam,
        turn,
        ..
    } = *f;
    let weak = f.confidence.weak();
    let ground_z = |p: DVec2| f.ground_z(p);
    let FrameOut {
        draw,
        drawn,
        anchors,
        records,
    } = out;
    // The turn arrow, lying on the ground from inside the intersection into
    // the outgoing arm, its head at the turn's gap.
    if req.layers.arrow && !weak && !alarm_drawn {
        if let Some((t, turn)) = turn {
            let out = &map.intersections[turn.intersection].arms[turn.out_arm];
            // Along the route: from 6 m before the turn, round its corner,
            // to the gap, the head lying along the route there.
            let d = turn.distance_m;
            let gap = DVec2::new(t.gap_enu[0], t.gap_enu[1]);
            let start2 = route.point_at(d - 6.0);
            let into = (route.point_at(d) - start2).normalize_or_zero();
            let out_dir = (gap - route.point_at(t.gap_along_m - 2.0)).normalize_or_zero();
            let lift = style.arrow.lift_m;
            let at = |p: DVec2| DVec3::new(p.x, p.y, ground_z(p) + lift);
            let width = (style.arrow.width_fraction * out.width_m)
                .clamp(style.arrow.min_width_m, style.arrow.max_width_m);
            // The head (as long as `arrow_shape` makes it) lies straight
            // along the route, so that it points where the route goes
            // however near the gap is.
            let straight = (geometry::ARROW_HEAD_LENGTH * width).min(0.5 * (gap - start2).length());
            let head_base = gap - out_dir * straight;
            let c1 = start2 + into * 3.6;
            let c2 = head_base - out_dir * 0.6 * (t.gap_along_m - d).max(1.0);
            let mut path = geometry::cubic(at(start2), at(c1), at(c2), at(head_base), 24);
            path.extend((1..=4).map(|k| at(head_base + out_dir * straight * k as f64 / 4.0)));
            if let Some((shaft, head)) = arrow_shape(&path, width) {
                let (mut v, mut i) = (Vec::new(), Vec::new());
                // Outline first (wider, below), the fill on top of it.
                let rim = 0.12 * width;
                let outline_c = c8(style.arrow.outline);
                ribbon(&shaft, width + 2.0 * rim, outline_c, false, &mut v, &mut i);
                let grow = |p: DVec3, from: DVec3, by: f64| {
                    p + (p - from).truncate().normalize_or_zero().extend(0.0) * by
                };
                let hc = (head[0] + head[1] + head[2]) / 3.0;
                let big = [
                    grow(head[0], hc, 2.0 * rim),
                    grow(head[1], hc, 2.0 * rim),
                    grow(head[2], hc, 2.0 * rim),
                ];
                let fill_c = c8(style.arrow.colour);
                let up = DVec3::new(0.0, 0.0, 0.005);
                for (tri, colour, dz) in [(big, outline_c, DVec3::ZERO), (head, fill_c, up)] {
                    let base = v.len() as u32;
                    for p in tri {
                        let p = p + dz;
                        v.push(MeshVertex {
                            pos: [p.x as f32, p.y as f32, p.z as f32],
                            colour,
                        });
                    }
                    i.extend_from_slice(&[base, base + 1, base + 2]);
                }
                let lifted: Vec<DVec3> = shaft.iter().map(|p| *p + up).collect();
                ribbon(&lifted, width, fill_c, false, &mut v, &mut i);
                let base = 0.5 * (head[0] + head[2]);
                let tip_px = project_in(cam, head[1]).map(|(u, v)| [u, v]);
                if path.iter().any(|p| project_in(cam, *p).is_some()) {
                    drawn.push("arrow");
                    let direction_px = match (cam.project(base), cam.project(head[1])) {
                        (
                            Projection::InFront { u: u0, v: v0, .. },
                            Projection::InFront { u: u1, v: v1, .. },
                        ) => DVec2::new(u1 - u0, v1 - v0)
                            .try_normalize()
                            .map(|d| [d.x, d.y]),
                        _ => None,
                    };
                    records.arrow = Some(ArrowRecord {
                        tip_enu: head[1].to_array(),
                        tip_px,
                        direction_px,
                        bbox_px: screen_bbox(
                            cam,
                            v.iter().map(|m| DVec3::from(m.pos.map(f64::from))),
                        ),
                    });
                }
                anchors.arrow_tip_px = tip_px;
                anchors.arrow_tip_enu = Some([head[1].x, head[1].y]);
                anchors.arrow_bearing_deg =
                    Some(crate::frame::bearing_deg((head[1] - base).truncate()));
                draw.overlay_meshes.push(Mesh::new(v, i));
            }
        }
    }
}
