//! The occluders: what hides the overlays (depth only). The cloud near
//! the pose, with the extruded buildings (where the panoramas put them)
//! behind it where it is sparse; the buildings alone without one; as
//! mapped where no panorama is used.
//!
//! Takes the frame's context; gives depth-only points and meshes and the
//! silhouettes that clip the cloud's splats.

use super::{FrameContext, FrameOut};

/// Draws the occluders.
pub(super) fn draw(f: &FrameContext, out: &mut FrameOut) {
    let FrameContext {
        scene,
        pano,
        use_panoramas,
        ..
    } = *f;
    let draw = &mut out.draw;
    // Occluders: the cloud near the pose, with the extruded buildings
    // (where the panoramas put them) behind it where it is sparse; the
    // buildings alone without one; as mapped where no panorama is used.
    let occluders = if use_panoramas {
        &scene.buildings_occluders_aligned
    } else {
        &scene.buildings_occluders
    };
    match pano {
        Some(l) => {
            draw.silhouettes.extend(scene.silhouettes.iter().cloned());
            draw.occluder_points.push(l.occluders.clone());
            draw.occluder_meshes_behind
                .extend(occluders.iter().cloned());
        }
        None => draw.occluder_meshes.extend(occluders.iter().cloned()),
    }
}
