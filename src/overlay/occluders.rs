//! The occluders: what hides the overlays (depth only). The cloud near
//! the pose, with the extruded buildings (where the panoramas put them)
//! behind it where it is sparse; the buildings alone without one; as
//! mapped where no panorama is used. None in the virtual view with a
//! panorama's points: its colour pass writes the same depth.
//!
//! Takes the frame's context; gives depth-only points and meshes and the
//! silhouettes that clip the cloud's splats.

use super::{Background, FrameContext, FrameOut};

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
            // (Also for the highlight's splats; the renderer draws them
            // only for splats that read them.)
            draw.silhouettes.extend(scene.silhouettes.iter().cloned());
            // The virtual view's colour pass drew this depth already: the
            // layer's points above the ground (these among them, as deep)
            // and the buildings where the panoramas put them, pushed back
            // alike.
            let drawn = f.req.background == Background::Virtual && !l.all.points.is_empty();
            if !drawn {
                draw.occluder_points.push(l.occluders.clone());
                draw.occluder_meshes_behind
                    .extend(occluders.iter().cloned());
            }
        }
        None => draw.occluder_meshes.extend(occluders.iter().cloned()),
    }
}
