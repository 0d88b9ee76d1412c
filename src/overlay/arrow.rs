//! The turn arrow, in the style's kind: raised (a solid arrow standing in
//! the turn's gap, raised off the ground and tilted back, facing where the
//! walker stands and pointing as a sign does; its on-screen extent kept
//! within the style's bounds) or lying on the ground from before the turn,
//! round its corner, into the outgoing arm, its head at the turn's gap.
//!
//! Takes the frame's context (its turn); gives the arrow's mesh, its
//! record and anchors.

use glam::{DVec2, DVec3};

use super::geometry::{self, arrow_shape, c8, ribbon};
use super::style::ArrowKind;
use super::{project_in, screen_bbox, ArrowRecord, FrameContext, FrameOut, Layer};
use crate::camera::{Camera, Projection};
use crate::draw::{Mesh, MeshVertex};
use crate::guidance::NextTurn;
use crate::route::Turn;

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
    if req.layers.contains(Layer::Arrow)
        && !weak
        && !alarm_drawn
        && style.arrow.kind == ArrowKind::Raised
    {
        if let Some((t, turn)) = turn {
            raised(f, t, turn, out);
        }
        return;
    }
    if req.layers.contains(Layer::Arrow) && !weak && !alarm_drawn {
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
                        v.push(MeshVertex::new(
                            [p.x as f32, p.y as f32, p.z as f32],
                            colour,
                        ));
                    }
                    i.extend_from_slice(&[base, base + 1, base + 2]);
                }
                let lifted: Vec<DVec3> = shaft.iter().map(|p| *p + up).collect();
                ribbon(&lifted, width, fill_c, false, &mut v, &mut i);
                let base = 0.5 * (head[0] + head[2]);
                let tip_px = project_in(cam, head[1]).map(|(u, v)| [u, v]);
                if path.iter().any(|p| project_in(cam, *p).is_some()) {
                    drawn.insert(Layer::Arrow);
                    let direction_px = screen_vector(cam, base, head[1])
                        .and_then(DVec2::try_normalize)
                        .map(|d| [d.x, d.y]);
                    records.arrow = Some(ArrowRecord {
                        tip_enu: head[1].to_array(),
                        tip_px,
                        direction_px,
                        head_in_frame: head.iter().all(|p| project_in(cam, *p).is_some()),
                        length_px: None,
                        bbox_px: screen_bbox(
                            cam,
                            v.iter().map(|m| DVec3::from(m.pos.map(f64::from))),
                        ),
                        visible_px: None,
                        hidden_px: None,
                    });
                }
                anchors.arrow_tip_px = tip_px;
                anchors.arrow_tip_enu = Some([head[1].x, head[1].y]);
                anchors.arrow_bearing_deg =
                    Some(crate::frame::bearing_deg((head[1] - base).truncate()));
                if let Some((ghost_fill, ghost_rim)) = ghost_colours(&style.arrow) {
                    // The ghost: the same ribbons, the outline's and the
                    // fill's colours swapped for the hidden ones.
                    let ghost: Vec<MeshVertex> = v
                        .iter()
                        .map(|m| MeshVertex {
                            colour: if m.colour == outline_c {
                                ghost_rim
                            } else {
                                ghost_fill
                            },
                            ..*m
                        })
                        .collect();
                    draw.ghost_meshes.push(Mesh::new(ghost, i.clone()));
                }
                draw.solid_meshes.push(Mesh::new(v, i));
            }
        }
    }
}

/// The screen vector from `from`'s projection to `to`'s, pixels, when both
/// are in front of the eye.
fn screen_vector(cam: &Camera, from: DVec3, to: DVec3) -> Option<DVec2> {
    match (cam.project(from), cam.project(to)) {
        (Projection::InFront { u: u0, v: v0, .. }, Projection::InFront { u: u1, v: v1, .. }) => {
            Some(DVec2::new(u1 - u0, v1 - v0))
        }
        _ => None,
    }
}

/// A colour's red, green and blue times `k`, its alpha kept.
fn shaded(c: [f32; 4], k: f32) -> [f32; 4] {
    [c[0] * k, c[1] * k, c[2] * k, c[3]]
}

/// The raised arrow's outline in its own plane (x along the arrow, tip at
/// `+length / 2`; y across), counter-clockwise: the shaft's tail, the head's
/// barbs, the tip. Shaft 0.34, head 0.72 wide and 0.46 long, of the length.
pub(super) fn raised_outline(length: f64) -> [DVec2; 7] {
    let (sw, hw, hl) = (0.17 * length, 0.36 * length, 0.46 * length);
    let (x0, xh, x1) = (-0.5 * length, 0.5 * length - hl, 0.5 * length);
    [
        DVec2::new(x0, -sw),
        DVec2::new(xh, -sw),
        DVec2::new(xh, -hw),
        DVec2::new(x1, 0.0),
        DVec2::new(xh, hw),
        DVec2::new(xh, sw),
        DVec2::new(x0, sw),
    ]
}

/// The polygon `p` (counter-clockwise) grown by `by` on every side: each
/// vertex where its two edges' outward offsets meet (mitred), so that the
/// rim between the two is as wide everywhere.
pub(super) fn grow_polygon(p: &[DVec2], by: f64) -> Vec<DVec2> {
    let n = p.len();
    (0..n)
        .map(|i| {
            let (a, b, c) = (p[(i + n - 1) % n], p[i], p[(i + 1) % n]);
            let outward = |d: DVec2| DVec2::new(d.y, -d.x).normalize_or_zero();
            let (n1, n2) = (outward(b - a), outward(c - b));
            let m = (n1 + n2).normalize_or_zero();
            let cos = m.dot(n1).max(0.25);
            b + m * (by / cos)
        })
        .collect()
}

/// The raised arrow: standing in the gap at `arrow.raise_m` over the
/// ground, its face towards where the walker stands (turned by their
/// position, never by their head: it does not swim as they look about),
/// leaning back by `arrow.tilt_deg`, pointing where the route
/// leaves as seen on that face. Its length is `arrow.length_m`, grown or
/// shrunk about its centre so that it spans `arrow.min_size_fraction` to
/// `arrow.max_size_fraction` of the frame along its own axis
/// ([`raised_length_m`]). A solid with a face, darker sides by the face's tilt, and an
/// even rim round the face.
fn raised(f: &FrameContext, t: &NextTurn, turn: &Turn, out: &mut FrameOut) {
    let FrameContext {
        route, style, cam, ..
    } = *f;
    let a = &style.arrow;
    let gap = DVec2::new(t.gap_enu[0], t.gap_enu[1]);
    // It faces the walker: the way from where they stand to the gap (not
    // the way they look, so it does not swim with the head), or along the
    // route into the turn when they stand in the gap itself.
    let d = turn.distance_m;
    let along_route = (route.point_at(d) - route.point_at(d - 6.0))
        .try_normalize()
        .unwrap_or_else(|| crate::frame::dir_from_bearing(route.bearing_at(d)));
    let into = Some(gap - f.head_ground)
        .filter(|v| v.length() >= 1.0)
        .and_then(DVec2::try_normalize)
        .unwrap_or(along_route);
    let out_dir = (gap - route.point_at(t.gap_along_m - 2.0))
        .try_normalize()
        .unwrap_or(into);
    let centre = gap.extend(f.ground_z(gap) + a.raise_m);
    let Some(frame) = RaisedFrame::new(into, out_dir, a.tilt_deg) else {
        return;
    };
    let length = raised_length_m(cam, centre, frame.along, a);
    let outline = raised_outline(length);
    let rim = grow_polygon(&outline, 0.06 * length);
    let thick = 0.14 * length;
    let at =
        |p: DVec2, back: f64| centre + frame.along * p.x + frame.across * p.y - frame.normal * back;
    let (mut v, mut i) = (Vec::new(), Vec::new());
    let push = |pts: &[DVec3], colour: [u8; 4], v: &mut Vec<MeshVertex>, i: &mut Vec<u32>| {
        let base = v.len() as u32;
        v.extend(
            pts.iter()
                .map(|p| MeshVertex::new([p.x as f32, p.y as f32, p.z as f32], colour)),
        );
        for k in 1..pts.len() as u32 - 1 {
            i.extend_from_slice(&[base, base + k, base + k + 1]);
        }
    };
    let fill = c8(a.colour);
    // Front to back, so that the face (written first) hides what is behind
    // it: the face (shaft, head), the rim about it, the sides, the back.
    let face = |o: &[DVec2], back: f64| o.iter().map(|p| at(*p, back)).collect::<Vec<_>>();
    let front = face(&outline, 0.0);
    let grown = face(&rim, 0.0);
    // The face (shaft, head) in one colour and the rim about it in another.
    let face_and_rim =
        |fill: [u8; 4], rim_c: [u8; 4], v: &mut Vec<MeshVertex>, i: &mut Vec<u32>| {
            push(&[front[0], front[1], front[5], front[6]], fill, v, i);
            push(&[front[2], front[3], front[4]], fill, v, i);
            for k in 0..7 {
                let n = (k + 1) % 7;
                push(&[front[k], grown[k], grown[n], front[n]], rim_c, v, i);
            }
        };
    let outline_c = c8(a.outline);
    face_and_rim(fill, outline_c, &mut v, &mut i);
    // The ghost: the face and its rim again, drawn only where something
    // nearer hides them (the hidden part, seen through).
    let (mut gv, mut gi) = (Vec::new(), Vec::new());
    if let Some((ghost_fill, ghost_rim)) = ghost_colours(a) {
        face_and_rim(ghost_fill, ghost_rim, &mut gv, &mut gi);
    }
    let back = face(&outline, thick);
    for k in 0..7 {
        let n = (k + 1) % 7;
        // Lit from above: a side facing up is brighter.
        let side_normal = (front[n] - front[k])
            .cross(frame.normal)
            .normalize_or_zero();
        let lit = a.shade + (1.0 - a.shade) * 0.6 * side_normal.z.abs() as f32;
        let c = shaded(a.colour, lit);
        push(
            &[front[k], back[k], back[n], front[n]],
            c8(c),
            &mut v,
            &mut i,
        );
    }
    let dark = shaded(a.colour, a.shade);
    push(
        &[back[0], back[1], back[5], back[6]],
        c8(dark),
        &mut v,
        &mut i,
    );
    push(&[back[2], back[3], back[4]], c8(dark), &mut v, &mut i);

    let (tip, head_base) = (front[3], 0.5 * (front[2] + front[4]));
    let tip_px = project_in(cam, tip).map(|(u, v)| [u, v]);
    let FrameOut {
        draw,
        drawn,
        anchors,
        records,
    } = out;
    if front.iter().any(|p| project_in(cam, *p).is_some()) {
        drawn.insert(Layer::Arrow);
        let direction_px = screen_vector(cam, head_base, tip)
            .and_then(DVec2::try_normalize)
            .map(|d| [d.x, d.y]);
        let tail = 0.5 * (front[0] + front[6]);
        let length_px = screen_vector(cam, tail, tip).map(DVec2::length);
        records.arrow = Some(ArrowRecord {
            tip_enu: tip.to_array(),
            tip_px,
            direction_px,
            head_in_frame: [front[2], front[3], front[4]]
                .iter()
                .all(|p| project_in(cam, *p).is_some()),
            length_px,
            bbox_px: screen_bbox(cam, v.iter().map(|m| DVec3::from(m.pos.map(f64::from)))),
            visible_px: None,
            hidden_px: None,
        });
    }
    anchors.arrow_tip_px = tip_px;
    anchors.arrow_tip_enu = Some([tip.x, tip.y]);
    anchors.arrow_bearing_deg = Some(crate::frame::bearing_deg(out_dir));
    draw.solid_meshes.push(Mesh::new(v, i));
    if !gi.is_empty() {
        draw.ghost_meshes.push(Mesh::new(gv, gi));
    }
}

/// The ghost's fill and outline colours (the arrow's fill at
/// `hidden_alpha`, the `hidden_outline`), or none when both are
/// transparent.
fn ghost_colours(a: &super::style::ArrowStyle) -> Option<([u8; 4], [u8; 4])> {
    let [r, g, b, _] = a.colour;
    let fill = [r, g, b, a.hidden_alpha];
    (a.hidden_alpha > 0.0 || a.hidden_outline[3] > 0.0).then(|| (c8(fill), c8(a.hidden_outline)))
}

/// The raised arrow's axes in the world: its face's `normal` (towards the
/// walker, leaning back), the way it points on that face (`along`) and
/// `across` it.
#[derive(Debug, Clone, Copy)]
pub(super) struct RaisedFrame {
    pub(super) normal: DVec3,
    pub(super) along: DVec3,
    pub(super) across: DVec3,
}

impl RaisedFrame {
    /// For a walker looking along `into` (ENU xy) at a turn leaving along
    /// `out_dir`, the face leaning back `tilt_deg` from upright. The arrow
    /// points as a road sign does: `out_dir`'s part across the way the
    /// walker looks is left or right on the face, its part away from them
    /// up the face (right or left for a turn, up for straight on, up and
    /// right for a bear right); a part back towards them is not shown (a
    /// sign's arrow never points down), and a turn straight back points up.
    pub(super) fn new(into: DVec2, out_dir: DVec2, tilt_deg: f64) -> Option<Self> {
        let into = into.try_normalize()?;
        let tilt = tilt_deg.to_radians();
        let normal = (-into.extend(0.0) * tilt.cos() + DVec3::Z * tilt.sin()).normalize();
        let o = out_dir.try_normalize()?;
        let up_face = (DVec3::Z - normal * normal.z).try_normalize()?;
        let right = DVec2::new(into.y, -into.x);
        let (across, away) = (o.dot(right), o.dot(into).max(0.0));
        let along = (right.extend(0.0) * across + up_face * away)
            .try_normalize()
            .unwrap_or(up_face);
        Some(Self {
            normal,
            along,
            across: normal.cross(along),
        })
    }
}

/// The raised arrow's length, metres: `length_m`, scaled about its
/// `centre` so that its extent on screen along its own axis (`along`) is
/// between the style's smallest and largest fraction of the frame (of its
/// width across, of its height up and down: a fraction of a frame's own
/// side, whichever way the arrow points). Where tail or tip is behind the
/// eye, by its range and the width.
pub(super) fn raised_length_m(
    cam: &Camera,
    centre: DVec3,
    along: DVec3,
    a: &super::style::ArrowStyle,
) -> f64 {
    let k = cam.intrinsics;
    let (w, h) = (k.width as f64, k.height as f64);
    let half = 0.5 * a.length_m * along;
    let extent = match screen_vector(cam, centre - half, centre + half) {
        Some(d) => (d.x.abs() / w.max(1.0)).max(d.y.abs() / h.max(1.0)),
        None => {
            let range = (centre - cam.centre_enu).length().max(0.5);
            a.length_m * k.fx / range / w.max(1.0)
        }
    };
    if extent.is_nan() || extent <= 1e-9 {
        return a.length_m;
    }
    // (max then min: never a panic, whatever the style says.)
    let want = extent.max(a.min_size_fraction).min(a.max_size_fraction);
    a.length_m * want / extent
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Intrinsics;

    fn close(a: DVec3, b: DVec3) -> bool {
        (a - b).length() < 1e-9
    }

    #[test]
    fn the_face_turns_to_the_walker_and_points_as_a_sign() {
        // Looking north at the gap, the face leans back 25 degrees: its
        // normal is south and up (-cos 25, sin 25).
        let north = DVec2::new(0.0, 1.0);
        let f = RaisedFrame::new(north, DVec2::new(1.0, 0.0), 25.0).unwrap();
        let t = 25f64.to_radians();
        assert!(close(f.normal, DVec3::new(0.0, -t.cos(), t.sin())));
        // A right turn (east) points right: east, level.
        assert!(close(f.along, DVec3::X));
        // A left turn points left.
        let l = RaisedFrame::new(north, DVec2::new(-1.0, 0.0), 25.0).unwrap();
        assert!(close(l.along, -DVec3::X));
        // Straight on points up the face: up and away (sin 25 north, cos 25
        // up).
        let s = RaisedFrame::new(north, north, 25.0).unwrap();
        assert!(close(s.along, DVec3::new(0.0, t.sin(), t.cos())));
        // A bear right: right and up the face, equally.
        let b = RaisedFrame::new(north, DVec2::new(1.0, 1.0), 25.0).unwrap();
        let want = (DVec3::X + DVec3::new(0.0, t.sin(), t.cos())).normalize();
        assert!(close(b.along, want), "{:?}", b.along);
        // A turn back towards the walker (south-east) shows only its right:
        // never pointing down.
        let back = RaisedFrame::new(north, DVec2::new(1.0, -1.0), 25.0).unwrap();
        assert!(close(back.along, DVec3::X));
        // Straight back: up.
        let u = RaisedFrame::new(north, -north, 25.0).unwrap();
        assert!(close(u.along, s.along));
        // Every axis on the face, perpendicular to its normal.
        for f in [f, l, s, b, back, u] {
            assert!(f.along.dot(f.normal).abs() < 1e-12);
            assert!(f.across.dot(f.normal).abs() < 1e-12);
            assert!((f.across.length() - 1.0).abs() < 1e-12);
        }
        assert!(RaisedFrame::new(DVec2::ZERO, north, 25.0).is_none());
    }

    #[test]
    fn the_rim_is_as_wide_everywhere() {
        let o = raised_outline(2.0);
        let g = grow_polygon(&o, 0.1);
        // Each grown edge lies on its edge's line moved out by 0.1.
        for i in 0..7 {
            let (a, b) = (o[i], o[(i + 1) % 7]);
            let n = DVec2::new((b - a).y, -(b - a).x).normalize();
            for p in [g[i], g[(i + 1) % 7]] {
                assert!(((p - a).dot(n) - 0.1).abs() < 1e-9, "edge {i}: {p:?}");
            }
        }
        // The tip is 2 / 2 = 1 m out, the tail 1 m back.
        assert!((o[3].x - 1.0).abs() < 1e-12 && (o[0].x + 1.0).abs() < 1e-12);
    }

    #[test]
    fn the_arrow_keeps_a_readable_size() {
        // A camera at the origin looking north, fx 1000 over 1000 x 500.
        let cam = Camera {
            centre_enu: DVec3::ZERO,
            world_from_camera: crate::pose::world_from_camera(0.0, 0.0, 0.0),
            intrinsics: Intrinsics {
                width: 1000,
                height: 500,
                fx: 1000.0,
                fy: 1000.0,
                cx: 500.0,
                cy: 250.0,
            },
        };
        let a = super::super::style::ArrowStyle::default();
        // Across the view at 20 m: 1.6 m spans 80 px, 8% of the width, under
        // the 12% floor: grown to 2.4 m.
        let far = raised_length_m(&cam, DVec3::new(0.0, 20.0, 0.0), DVec3::X, &a);
        assert!((far - 2.4).abs() < 1e-9, "{far}");
        // At 8 m it spans 20%: as it is.
        let mid = raised_length_m(&cam, DVec3::new(0.0, 8.0, 0.0), DVec3::X, &a);
        assert!((mid - 1.6).abs() < 1e-9, "{mid}");
        // At 4 m 40%, over the 30% ceiling: 1.2 m.
        let near = raised_length_m(&cam, DVec3::new(0.0, 4.0, 0.0), DVec3::X, &a);
        assert!((near - 1.2).abs() < 1e-9, "{near}");
        // Pointing up, the height is the side: at 8 m, 200 px of 500 is
        // 40%: 1.2 m.
        let up = raised_length_m(&cam, DVec3::new(0.0, 8.0, 0.0), DVec3::Z, &a);
        assert!((up - 1.2).abs() < 1e-9, "{up}");
    }
}
