//! The destination highlight: the building's visible surfaces filled once
//! (its panorama points where there are enough, else its extrusion where
//! the panoramas placed it), with a crisp outline, its fill's alpha scaled
//! down where it would cover much of the frame (the street stays visible
//! through it), and its label, the name and the distance the HUD gives,
//! on a plate at the top of its visible part.
//!
//! Takes the frame's context; gives the highlight's points and meshes, the
//! outline, the label and their records.

use glam::{DVec2, DVec3};

use super::geometry::{self, c8};
use super::{
    project_in, push_plated_text, segments_bbox, shown_name, spoken_distance, text_record,
    view_wedge, FrameContext, FrameOut, HighlightRecord, HighlightSource, Layer,
    MIN_DESTINATION_POINTS,
};
use crate::camera::Projection;
use crate::draw::Mesh;

/// Whether the destination can be in the frame's view: within the style's
/// `max_distance_m` and a corner of its footprint (where the panoramas
/// placed it, else as mapped), at its base, middle or top, in the frame, or
/// (standing close to a long wall, every corner out of view) the footprint
/// inside the view's horizontal wedge.
pub(super) fn destination_in_view(f: &FrameContext) -> bool {
    let Some(d) = f.scene.destination else {
        return false;
    };
    let b = &f.map.buildings[d];
    use geo::{Distance, Euclidean};
    let dist = Euclidean.distance(
        &geo::Point::new(f.ground_pos.x, f.ground_pos.y),
        &b.footprint,
    );
    let footprint = f.destination_footprint(b);
    // Above the frame's ground under it.
    let dz = f.ground_z(super::geometry::centroid_of(footprint));
    let zs = base_middle_top(b).map(|z| z + dz);
    let max_m = f.style.highlight.max_distance_m;
    dist <= max_m
        && (footprint
            .0
            .iter()
            .flat_map(|p| p.exterior().0.iter())
            .any(|c| {
                zs.iter()
                    .any(|&z| project_in(f.cam, DVec3::new(c.x, c.y, z)).is_some())
            })
            || view_wedge(f.cam, max_m).is_some_and(|w| geo::Intersects::intersects(&w, footprint)))
}

/// A building's base, middle and top heights, metres.
fn base_middle_top(b: &crate::map::Building) -> [f64; 3] {
    [
        b.min_height_m,
        0.5 * (b.min_height_m + b.height_m),
        b.height_m,
    ]
}

/// The multiplier of the highlight's fill alpha for a highlight whose box
/// covers `cover` of the frame (0..1): 1 up to `max_cover`, then
/// `max_cover / cover`, but never below what keeps `min_alpha` of a fill
/// of `alpha`.
pub fn highlight_alpha_scale(cover: f32, max_cover: f32, alpha: f32, min_alpha: f32) -> f32 {
    if cover.is_nan() || cover <= max_cover || alpha <= 0.0 {
        return 1.0;
    }
    (max_cover / cover).max(min_alpha / alpha).min(1.0)
}

/// Draws the destination's highlight and legend.
pub(super) fn draw(f: &FrameContext, out: &mut FrameOut) {
    let FrameContext {
        scene,
        map,
        req,
        style,
        cam,
        fonts,
        w,
        h,
        pano,
        use_panoramas,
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
    // The destination highlight: its visible surfaces filled once, with a
    // crisp outline, and its name in the legend.
    if req.layers.contains(Layer::Highlight) && !weak {
        if let (Some(d), Some(mesh)) = (scene.destination, &scene.destination_mesh) {
            let b = &map.buildings[d];
            // Where the panoramas put it (where the highlight stands), else
            // as mapped.
            let footprint = f.destination_footprint(b);
            // The map's heights are above the building's own ground: the
            // frame's ground under its centre (0 on flat ground, and where
            // the scene has no panorama). Its meshes stand on it as every
            // building's do (the renderer lifts them); the outline and the
            // label are placed here.
            let dz = ground_z(geometry::centroid_of(footprint));
            let zs = base_middle_top(b).map(|z| z + dz);
            let in_view = destination_in_view(f);
            if in_view {
                // The panorama's own points of the destination are its true
                // surfaces: where it has enough of them, they are the
                // highlight; else the OSM extrusion, hidden by what stands
                // in front of it.
                // Where the building is as the panoramas aligned it: the
                // panorama that pins it best, else this pose's; none where
                // the request uses no panorama.
                let aligned = scene
                    .destination_aligned_best
                    .as_ref()
                    .filter(|_| use_panoramas)
                    .or(pano.and_then(|l| l.destination_aligned.as_ref()));
                match pano.filter(|l| l.destination.points.len() >= MIN_DESTINATION_POINTS) {
                    Some(l) => {
                        // Its points, and the walls they miss: the aligned
                        // extrusion where there is one, else the patch of
                        // the walls this panorama saw too sparsely.
                        draw.highlight_points.push(l.destination.clone());
                        // Its skirt closes the steps at the bottom.
                        if let Some(m) = &scene.destination_skirt {
                            draw.highlight_meshes.push(m.clone());
                        }
                        anchors.highlight_source = Some(HighlightSource::Cloud);
                        if let Some(m) = aligned {
                            draw.highlight_meshes.push(m.clone());
                            anchors.highlight_source =
                                Some(HighlightSource::CloudAndAlignedExtrusion);
                        } else if let Some(patch) = l
                            .destination_patch
                            .as_ref()
                            // Only where no panorama aligned it.
                            .filter(|_| scene.destination_placed.is_none())
                        {
                            draw.highlight_meshes.push(patch.clone());
                            anchors.highlight_source = Some(HighlightSource::CloudAndPatch);
                        }
                    }
                    None => {
                        draw.highlight_meshes.push(aligned.unwrap_or(mesh).clone());
                        anchors.highlight_source = Some(match aligned {
                            Some(_) => HighlightSource::AlignedExtrusion,
                            None => HighlightSource::Extrusion,
                        });
                    }
                }
                // Outline: the footprint's (where the highlight stands) top
                // and bottom edges and its corners.
                let mut segs = Vec::new();
                for poly in &footprint.0 {
                    for ring in std::iter::once(poly.exterior()).chain(poly.interiors()) {
                        let lines: Vec<(DVec2, DVec2)> = ring
                            .lines()
                            .map(|l| {
                                (
                                    DVec2::new(l.start.x, l.start.y),
                                    DVec2::new(l.end.x, l.end.y),
                                )
                            })
                            .filter(|(a, c)| (*c - *a).length() > 0.05)
                            .collect();
                        let bottom = |a: DVec2| {
                            if b.min_height_m > 0.0 {
                                b.min_height_m + dz
                            } else {
                                ground_z(a)
                            }
                        };
                        for (k, &(a, c)) in lines.iter().enumerate() {
                            for z in [bottom(a), b.height_m + dz] {
                                segs.push((a.extend(z), c.extend(z)));
                            }
                            // A corner only where the outline turns.
                            let (pa, _) = lines[(k + lines.len() - 1) % lines.len()];
                            let turn = (a - pa)
                                .normalize_or_zero()
                                .dot((c - a).normalize_or_zero());
                            if turn < 20f64.to_radians().cos() {
                                segs.push((a.extend(bottom(a)), a.extend(b.height_m + dz)));
                            }
                        }
                    }
                }
                let (mut v, mut i) = (Vec::new(), Vec::new());
                geometry::screen_lines(
                    cam,
                    &segs,
                    2.5,
                    0.15,
                    c8(style.highlight.outline),
                    &mut v,
                    &mut i,
                );
                draw.overlay_meshes.push(Mesh::new(v, i));
                drawn.insert(Layer::Highlight);
                let bbox_px = segments_bbox(cam, &segs);
                // The fill's alpha, bounded by how much of the frame the
                // highlight's box covers.
                let hs = &style.highlight;
                let cover = bbox_px.map_or(0.0, |[x0, y0, x1, y1]| {
                    ((x1 - x0) * (y1 - y0) / (w as f64 * h as f64).max(1.0)) as f32
                });
                draw.highlight_colour = hs.colour;
                draw.highlight_alpha =
                    highlight_alpha_scale(cover, hs.max_cover_fraction, hs.colour[3], hs.min_alpha);
                if let Some(source) = anchors.highlight_source {
                    records.highlight = Some(HighlightRecord {
                        source,
                        bbox_px,
                        fill_alpha: hs.colour[3] * draw.highlight_alpha,
                        pixels: None,
                    });
                }
                use geo::Centroid;
                if let Some(cen) = footprint.centroid() {
                    if let Projection::InFront { u, v, .. } =
                        cam.project(DVec3::new(cen.x(), cen.y(), zs[1]))
                    {
                        anchors.highlight_centre_px = Some([u, v]);
                    }
                }
                // The label: the name and the distance the HUD speaks of
                // (the route's, rounded the same way), centred over the
                // top of the building's visible part, inside the frame.
                let size_px = 0.8 * style.hud.size_fraction * h;
                let name = shown_name(b, style).unwrap_or("Destination");
                let text = match req.guidance.state {
                    // There: the name alone (no "0 m").
                    crate::guidance::GuidanceState::Arrived => name.to_string(),
                    _ => format!("{name}  {}", spoken_distance(req.guidance.remaining_m)),
                };
                let tw = text_record(fonts, &text, [0.0, 0.0], size_px, style).bbox_px[2];
                let pad = 0.5 * size_px;
                // (Laid out from the head's view, so that both eyes agree.)
                let head_box = segments_bbox(&f.head_cam, &segs);
                let (cx, top) = head_box.map_or((0.5 * w, 0.0), |[x0, y0, x1, _]| {
                    (0.5 * (x0 + x1) as f32, y0 as f32)
                });
                let side = pad + f.stereo_margin_px;
                let x = (cx - 0.5 * tw).min(w - tw - side).max(side);
                let y = (top - pad).min(h - pad).max(1.3 * size_px);
                records.label = Some(push_plated_text(draw, fonts, text, [x, y], size_px, style));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::highlight_alpha_scale;

    #[test]
    fn the_fill_fades_as_it_covers_more() {
        // Under the 30% bound: as styled.
        assert_eq!(highlight_alpha_scale(0.2, 0.3, 0.45, 0.15), 1.0);
        // At 60%: half, so cover x alpha stays 0.3 x 0.45.
        let s = highlight_alpha_scale(0.6, 0.3, 0.45, 0.15);
        assert!((s - 0.5).abs() < 1e-6 && (0.6 * 0.45 * s - 0.135).abs() < 1e-6);
        // The whole frame: 0.3, floored at 0.15 / 0.45 = 1/3.
        let s = highlight_alpha_scale(1.0, 0.3, 0.45, 0.15);
        assert!((s * 0.45 - 0.15).abs() < 1e-6, "{s}");
        // Nothing to scale, NaN cover: as styled, never a panic.
        assert_eq!(highlight_alpha_scale(0.9, 0.3, 0.0, 0.15), 1.0);
        assert_eq!(highlight_alpha_scale(f32::NAN, 0.3, 0.45, 0.15), 1.0);
    }
}
