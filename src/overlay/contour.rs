//! The intersection's contour: the outline of its segmented points where a
//! panorama is near (thesis Fig. 23), its OSM polygon otherwise; on the
//! ground, hidden by what stands in front of it.
//!
//! Takes the frame's context (its turn); gives the contour's mesh.

use glam::{DVec2, DVec3};

use super::geometry::{c8, open_ring, ribbon_widths};
use super::{project_in, FrameContext, FrameOut, Layer};
use crate::draw::Mesh;

/// Draws the contour of the turn's intersection.
pub(super) fn draw(f: &FrameContext, out: &mut FrameOut) {
    let FrameContext {
        scene,
        map,
        req,
        style,
        cam,
        pano_index,
        turn,
        ..
    } = *f;
    let weak = f.confidence.weak();
    let ground_z = |p: DVec2| f.ground_z(p);
    let FrameOut { draw, drawn, .. } = out;
    // The intersection's contour: the outline of its segmented points where
    // a panorama is near (thesis Fig. 23), its OSM polygon otherwise; on
    // the ground, hidden by what stands in front of it.
    if req.layers.contains(Layer::Contour) && !weak {
        if let Some((_, turn)) = turn {
            // One ring from the panorama's points; else each part of the
            // polygon (a consolidated junction's separate paved parts).
            let rings: Vec<Vec<DVec2>> =
                match pano_index.and_then(|pi| scene.contours.get(&(pi, turn.intersection))) {
                    Some(ring) => vec![ring.clone()],
                    None => map.intersections[turn.intersection]
                        .polygon
                        .0
                        .iter()
                        .map(|part| {
                            open_ring(part.exterior())
                                .iter()
                                .map(|c| DVec2::new(c.x, c.y))
                                .collect()
                        })
                        .collect(),
                };
            let mut any_seen = false;
            for ring in rings.iter().filter(|r| r.len() >= 3) {
                let ring3: Vec<DVec3> = ring
                    .iter()
                    .map(|p| DVec3::new(p.x, p.y, ground_z(*p) + 0.03))
                    .collect();
                // Far off, a line on the ground foreshortens to under a pixel
                // and breaks into dashes where a frame is drawn with one
                // sample a pixel: the ribbon, cut every 2 m, is widened where
                // needed to stay MIN_LINE_PX thick on the frame (a line on
                // flat ground d metres off, seen from h metres up, is
                // width * fy * h / d^2 pixels thick).
                let fine = densify(&ring3, 2.0);
                let fy = cam.intrinsics.fy.max(1.0);
                let eye = cam.centre_enu;
                let width = |i: usize| {
                    let p = fine[i];
                    let d2 = (p.truncate() - eye.truncate()).length_squared();
                    let h = (eye.z - p.z).max(0.1);
                    style.contour.width_m.max(MIN_LINE_PX * d2 / (fy * h))
                };
                let (mut v, mut i) = (Vec::new(), Vec::new());
                ribbon_widths(
                    &fine,
                    &width,
                    c8(style.contour.colour),
                    true,
                    &mut v,
                    &mut i,
                );
                // Drawn if any part of it, sampled every metre, is in view.
                let seen = (0..ring3.len()).any(|i| {
                    let (a, b) = (ring3[i], ring3[(i + 1) % ring3.len()]);
                    let n = ((b - a).length().ceil() as usize).clamp(1, 200);
                    (0..=n).any(|k| project_in(cam, a.lerp(b, k as f64 / n as f64)).is_some())
                });
                any_seen |= seen;
                draw.overlay_meshes.push(Mesh::new(v, i));
            }
            if any_seen {
                drawn.insert(Layer::Contour);
            }
        }
    }
}

/// The thinnest the contour's line is drawn on the frame, pixels.
const MIN_LINE_PX: f64 = 1.5;

/// A closed ring with points added so that no side is longer than
/// `step_m`.
fn densify(ring: &[DVec3], step_m: f64) -> Vec<DVec3> {
    let mut out = Vec::with_capacity(ring.len() * 2);
    for (k, &a) in ring.iter().enumerate() {
        let b = ring[(k + 1) % ring.len()];
        let n = ((b - a).length() / step_m).ceil().clamp(1.0, 500.0) as usize;
        out.extend((0..n).map(|j| a.lerp(b, j as f64 / n as f64)));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn densify_keeps_the_corners_and_cuts_long_sides() {
        let ring = [
            DVec3::ZERO,
            DVec3::new(5.0, 0.0, 0.0),
            DVec3::new(5.0, 1.0, 0.0),
        ];
        let d = densify(&ring, 2.0);
        // 5 m: 3 pieces; 1 m: 1; the closing side (5.1 m): 3.
        assert_eq!(d.len(), 7);
        assert_eq!(d[0], ring[0]);
        assert_eq!(d[3], ring[1]);
        assert_eq!(d[4], ring[2]);
        for k in 0..d.len() {
            assert!((d[(k + 1) % d.len()] - d[k]).length() <= 2.0 + 1e-9);
        }
    }
}
