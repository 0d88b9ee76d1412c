//! The background layer: what is under the overlay (nothing on see-through
//! glasses, black, a camera picture, or the virtual view: the panorama's
//! cloud and the extruded buildings on a ground plane under a sky).
//!
//! Takes the frame's context; gives the clear colour, the background image
//! or the virtual view's meshes and points.

use glam::DVec2;

use super::geometry::c8;
use super::{Background, FrameContext, FrameOut};
use crate::draw::{Mesh, MeshVertex};

/// Sky colour of the virtual view.
const SKY: [f32; 4] = [0.62, 0.75, 0.92, 1.0];

/// Draws the background the request asks for.
pub(super) fn draw(f: &FrameContext, out: &mut FrameOut) {
    let FrameContext {
        scene,
        req,
        cam,
        ground_pos,
        pano,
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
            draw.clear = SKY;
            if let Some(l) = pano {
                draw.flat_points.push(l.ground.clone());
                draw.colour_points.push(l.all.clone());
            }
            draw.colour_meshes.push(scene.buildings_virtual.clone());
            let z = ground_z(ground_pos) as f32 - 0.02;
            let col = c8([0.55, 0.54, 0.5, 1.0]);
            let (x, y) = (cam.centre_enu.x as f32, cam.centre_enu.y as f32);
            let v = |dx: f32, dy: f32| MeshVertex {
                pos: [x + dx, y + dy, z],
                colour: col,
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
