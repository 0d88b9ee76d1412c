//! The background layer: what is under the overlay (nothing on see-through
//! glasses, black, a camera picture, or the virtual view: the panorama's
//! cloud, muted, and the extruded buildings on one smooth ground plane
//! under a sky; the style's `virtual_view`).
//!
//! Takes the frame's context; gives the clear colour, the background image
//! or the virtual view's meshes and points.

use glam::DVec2;

use super::geometry::c8;
use super::{Background, FrameContext, FrameOut};
use crate::draw::{Mesh, MeshVertex};

/// Draws the background the request asks for.
pub(super) fn draw(f: &FrameContext, out: &mut FrameOut) {
    let FrameContext {
        scene,
        req,
        cam,
        pano,
        style,
        ..
    } = *f;
    let ground_z = |p: DVec2| f.ground_z(p);
    let draw = &mut out.draw;
    // Background.
    match &req.background {
        Background::Transparent => {}
        Background::Black => draw.clear = [0.0, 0.0, 0.0, 1.0],
        Background::Image(img) => {
            draw.clear = [0.0, 0.0, 0.0, 1.0];
            draw.background_image = Some(img.clone());
        }
        Background::Virtual => {
            let vs = &style.virtual_view;
            draw.clear = vs.sky;
            if let Some(l) = pano {
                draw.colour_points.push(l.all.clone());
            }
            draw.colour_meshes
                .extend(scene.buildings_virtual.iter().cloned());
            // The ground: the panorama's ground plane (it slopes with it),
            // 2 cm under it so that what stands on it wins.
            let col = c8(vs.ground);
            let c = DVec2::new(cam.centre_enu.x, cam.centre_enu.y);
            let v = |dx: f64, dy: f64| {
                let p = c + DVec2::new(dx, dy);
                MeshVertex::new([p.x as f32, p.y as f32, (ground_z(p) - 0.02) as f32], col)
            };
            draw.colour_under.push(Mesh::new(
                vec![
                    v(-400.0, -400.0),
                    v(400.0, -400.0),
                    v(400.0, 400.0),
                    v(-400.0, 400.0),
                ],
                vec![0, 1, 2, 0, 2, 3],
            ));
        }
    }
}
