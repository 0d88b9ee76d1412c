//! The intersection's contour: the outline of its segmented points where a
//! panorama is near (thesis Fig. 23), its OSM polygon otherwise; on the
//! ground, hidden by what stands in front of it.
//!
//! Takes the frame's context (its turn); gives the contour's mesh.

use glam::{DVec2, DVec3};

use super::geometry::{c8, ribbon};
use super::{project_in, FrameContext, FrameOut};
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
    if req.layers.contour && !weak {
        if let Some((_, turn)) = turn {
            let ring: Vec<DVec2> = pano_index
                .and_then(|pi| scene.contours.get(&(pi, turn.intersection)).cloned())
                .unwrap_or_else(|| {
                    let ext = &map.intersections[turn.intersection].polygon.exterior().0;
                    let n = if ext.len() > 1 && ext.first() == ext.last() {
                        ext.len() - 1
                    } else {
                        ext.len()
                    };
                    ext[..n].iter().map(|c| DVec2::new(c.x, c.y)).collect()
                });
            let ring3: Vec<DVec3> = ring
                .iter()
                .map(|p| DVec3::new(p.x, p.y, ground_z(*p) + 0.03))
                .collect();
            let (mut v, mut i) = (Vec::new(), Vec::new());
            ribbon(
                &ring3,
                style.contour.width_m,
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
            if seen {
                drawn.push("contour");
            }
            draw.overlay_meshes.push(Mesh::new(v, i));
        }
    }
}
