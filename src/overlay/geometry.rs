//! Geometry of the overlays: extruded footprints, ribbons on the ground,
//! the turn arrow's outline.

use geo::MultiPolygon;
use glam::{DVec2, DVec3};

use crate::draw::MeshVertex;

/// A colour as bytes.
pub fn c8(c: [f32; 4]) -> [u8; 4] {
    crate::draw::rgba8(c)
}

/// A building's vertex at `p`, `z` metres above the frame's ground: a
/// foot (`z` at 0 or below) on the ground under itself, anything higher
/// on the ground under the building's `centroid` (a flat roof, as a
/// building on a slope has; [`MeshVertex::on_ground`]).
pub fn building_vertex(p: DVec2, z: f64, centroid: DVec2, colour: [u8; 4]) -> MeshVertex {
    let on = if z <= 0.0 { p } else { centroid };
    MeshVertex::on_ground(
        [p.x as f32, p.y as f32, z as f32],
        colour,
        [on.x as f32, on.y as f32],
    )
}

/// Appends the vertical quad of a building's wall over the ground segment
/// `a`-`b` from `z0` to `z1` metres above the ground (two triangles; its
/// vertices as [`building_vertex`] places them, about the building's
/// `centroid`).
#[allow(clippy::too_many_arguments)]
pub fn push_wall_quad(
    a: DVec2,
    b: DVec2,
    z0: f64,
    z1: f64,
    centroid: DVec2,
    colour: [u8; 4],
    vertices: &mut Vec<MeshVertex>,
    indices: &mut Vec<u32>,
) {
    let base = vertices.len() as u32;
    for (p, z) in [(a, z0), (b, z0), (b, z1), (a, z1)] {
        vertices.push(building_vertex(p, z, centroid, colour));
    }
    indices.extend_from_slice(&[base, base + 1, base + 2, base, base + 2, base + 3]);
}

/// A footprint's centroid (ENU metres; the origin for an empty one).
pub fn centroid_of(footprint: &MultiPolygon<f64>) -> DVec2 {
    geo::Centroid::centroid(footprint).map_or(DVec2::ZERO, |c| DVec2::new(c.x(), c.y()))
}

/// Appends the walls and the roof of a footprint extruded from `z0` to
/// `z1` metres above the frame's ground (a building's: its foot on the
/// ground, its roof flat over the ground under its centroid,
/// [`building_vertex`]); walls shaded by their orientation when `shade`
/// is set. Every triangle winds counter-clockwise seen from outside the
/// solid (the footprint oriented first, the roof's triangles facing up),
/// so that the mesh may be drawn one-sided ([`crate::draw::TriangleMesh::closed`]).
pub fn extrude(
    footprint: &MultiPolygon<f64>,
    z0: f64,
    z1: f64,
    colour: [f32; 4],
    shade: bool,
    vertices: &mut Vec<MeshVertex>,
    indices: &mut Vec<u32>,
) {
    let sun = DVec3::new(-0.3, -0.55, 0.78).normalize();
    // Exterior counter-clockwise, holes clockwise: each wall's outside on
    // its right.
    let footprint = geo::Orient::orient(footprint, geo::orient::Direction::Default);
    let centroid = centroid_of(&footprint);
    for poly in &footprint.0 {
        for ring in std::iter::once(poly.exterior()).chain(poly.interiors()) {
            for l in ring.lines() {
                let (a, b) = (
                    DVec2::new(l.start.x, l.start.y),
                    DVec2::new(l.end.x, l.end.y),
                );
                let d = b - a;
                if d.length() < 1e-6 {
                    continue;
                }
                let n = DVec2::new(d.y, -d.x).normalize();
                let f = if shade {
                    0.6 + 0.4 * DVec3::new(n.x, n.y, 0.0).dot(sun).max(0.0) as f32
                } else {
                    1.0
                };
                let c = c8([colour[0] * f, colour[1] * f, colour[2] * f, colour[3]]);
                push_wall_quad(a, b, z0, z1, centroid, c, vertices, indices);
            }
        }
        // The roof: earcut over the exterior and holes.
        if let Some((flat, tris)) = triangulate(poly) {
            let base = vertices.len() as u32;
            let f = if shade { 0.85 } else { 1.0 };
            let c = c8([colour[0] * f, colour[1] * f, colour[2] * f, colour[3]]);
            for p in flat.chunks_exact(2) {
                vertices.push(building_vertex(DVec2::new(p[0], p[1]), z1, centroid, c));
            }
            // Facing up: counter-clockwise seen from above.
            for t in tris.chunks_exact(3) {
                let p = |k: usize| DVec2::new(flat[2 * t[k]], flat[2 * t[k] + 1]);
                let up = (p(1) - p(0)).perp_dot(p(2) - p(0)) >= 0.0;
                let (b, c) = if up { (t[1], t[2]) } else { (t[2], t[1]) };
                indices.extend([t[0], b, c].map(|i| base + i as u32));
            }
        }
    }
}

/// A ring's points without its closing point (the first repeated last).
pub fn open_ring(ring: &geo::LineString<f64>) -> &[geo::Coord<f64>] {
    let pts = &ring.0;
    if pts.len() > 1 && pts.first() == pts.last() {
        &pts[..pts.len() - 1]
    } else {
        pts
    }
}

/// A polygon as triangles: its vertices flattened `[x0, y0, x1, y1, ...]`
/// (the exterior, then the holes, closing points dropped) and the vertex
/// indices of each triangle (earcut); `None` when earcut fails.
pub fn triangulate(poly: &geo::Polygon<f64>) -> Option<(Vec<f64>, Vec<usize>)> {
    let mut flat: Vec<f64> = Vec::new();
    let mut holes: Vec<usize> = Vec::new();
    for (k, ring) in std::iter::once(poly.exterior())
        .chain(poly.interiors())
        .enumerate()
    {
        if k > 0 {
            holes.push(flat.len() / 2);
        }
        for c in open_ring(ring) {
            flat.push(c.x);
            flat.push(c.y);
        }
    }
    let tris = earcutr::earcut(&flat, &holes, 2).ok()?;
    Some((flat, tris))
}

/// Appends a ribbon of `width_m` along a polyline (ENU, with heights),
/// mitred at the joints; closed rings when `closed`.
pub fn ribbon(
    points: &[DVec3],
    width_m: f64,
    colour: [u8; 4],
    closed: bool,
    vertices: &mut Vec<MeshVertex>,
    indices: &mut Vec<u32>,
) {
    ribbon_widths(points, &|_| width_m, colour, closed, vertices, indices);
}

/// [`ribbon`] with a width per point: `width_m(i)` at `points[i]`.
pub fn ribbon_widths(
    points: &[DVec3],
    width_m: &dyn Fn(usize) -> f64,
    colour: [u8; 4],
    closed: bool,
    vertices: &mut Vec<MeshVertex>,
    indices: &mut Vec<u32>,
) {
    let n = points.len();
    if n < 2 {
        return;
    }
    let dir = |i: usize, j: usize| {
        let d = points[j] - points[i];
        DVec2::new(d.x, d.y).try_normalize().unwrap_or(DVec2::X)
    };
    let base = vertices.len() as u32;
    for (i, &p) in points.iter().enumerate() {
        let (prev, next) = if closed {
            ((i + n - 1) % n, (i + 1) % n)
        } else {
            (i.saturating_sub(1), (i + 1).min(n - 1))
        };
        let d_in = if i == 0 && !closed {
            dir(0, 1)
        } else {
            dir(prev, i)
        };
        let d_out = if i == n - 1 && !closed {
            dir(n - 2, n - 1)
        } else {
            dir(i, next)
        };
        let t = (d_in + d_out).try_normalize().unwrap_or(d_out);
        let normal = DVec2::new(-t.y, t.x);
        // Mitre length, capped at sharp joints.
        let cos = normal.dot(DVec2::new(-d_out.y, d_out.x)).abs().max(0.35);
        let off = normal * (0.5 * width_m(i) / cos);
        for s in [1.0, -1.0] {
            vertices.push(MeshVertex::new(
                [
                    (p.x + off.x * s) as f32,
                    (p.y + off.y * s) as f32,
                    p.z as f32,
                ],
                colour,
            ));
        }
    }
    let segs = if closed { n } else { n - 1 };
    for i in 0..segs {
        let a = base + 2 * i as u32;
        let b = base + 2 * ((i + 1) % n) as u32;
        indices.extend_from_slice(&[a, a + 1, b + 1, a, b + 1, b]);
    }
}

/// An arrow head's length as a multiple of the arrow's width.
pub const ARROW_HEAD_LENGTH: f64 = 1.6;

/// The outline of a turn arrow: a shaft along `path` (ENU, ground
/// heights) of `width_m`, ending in a head whose tip is the path's last
/// point. Returns the left and right sides of the shaft and the head's
/// triangle.
pub fn arrow_shape(path: &[DVec3], width_m: f64) -> Option<(Vec<DVec3>, [DVec3; 3])> {
    if path.len() < 2 {
        return None;
    }
    let head_len = ARROW_HEAD_LENGTH * width_m;
    // Walk back from the tip by the head's length.
    let mut pts: Vec<DVec3> = path.to_vec();
    let tip = *pts.last()?;
    let mut remain = head_len;
    let mut base = tip;
    while pts.len() >= 2 {
        let a = pts[pts.len() - 2];
        let b = pts[pts.len() - 1];
        let seg = (b - a).truncate().length();
        if seg >= remain {
            base = b + (a - b) * (remain / seg.max(1e-9));
            pts.pop();
            pts.push(base);
            break;
        }
        remain -= seg;
        pts.pop();
        if pts.len() < 2 {
            return None;
        }
    }
    let d = (tip - base).truncate().try_normalize()?;
    let n = DVec2::new(-d.y, d.x) * width_m;
    let head = [
        base + DVec3::new(n.x, n.y, 0.0),
        tip,
        base - DVec3::new(n.x, n.y, 0.0),
    ];
    Some((pts, head))
}

/// A cubic Bezier curve sampled at `n + 1` points.
pub fn cubic(a: DVec3, c1: DVec3, c2: DVec3, b: DVec3, n: usize) -> Vec<DVec3> {
    (0..=n)
        .map(|i| {
            let t = i as f64 / n as f64;
            let u = 1.0 - t;
            a * u * u * u + c1 * 3.0 * u * u * t + c2 * 3.0 * u * t * t + b * t * t * t
        })
        .collect()
}

/// A quadratic Bezier curve sampled at `n + 1` points.
pub fn bezier(a: DVec3, c: DVec3, b: DVec3, n: usize) -> Vec<DVec3> {
    (0..=n)
        .map(|i| {
            let t = i as f64 / n as f64;
            a * (1.0 - t) * (1.0 - t) + c * 2.0 * t * (1.0 - t) + b * t * t
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn extrusion_counts() {
        let fp = MultiPolygon::new(vec![geo::Polygon::new(
            geo::LineString::from(vec![
                (0.0, 0.0),
                (10.0, 0.0),
                (10.0, 5.0),
                (0.0, 5.0),
                (0.0, 0.0),
            ]),
            vec![],
        )]);
        let (mut v, mut i) = (Vec::new(), Vec::new());
        extrude(&fp, 0.0, 12.0, [1.0; 4], true, &mut v, &mut i);
        // Four walls of two triangles, a roof of two.
        assert_eq!(i.len(), (4 * 2 + 2) * 3);
        assert!(v.iter().any(|p| p.pos[2] == 12.0));
    }

    /// Every triangle of an extrusion faces out of the solid: a step
    /// along its counter-clockwise normal from its centre leaves the
    /// solid, a step against it enters it; for a footprint given clockwise,
    /// with a hole given counter-clockwise (neither as geo orients them).
    #[test]
    fn extrusions_wind_counter_clockwise_seen_from_outside() {
        use geo::Contains;
        let ring = |pts: &[(f64, f64)]| geo::LineString::from(pts.to_vec());
        let fp = MultiPolygon::new(vec![geo::Polygon::new(
            ring(&[(0.0, 0.0), (0.0, 8.0), (12.0, 8.0), (12.0, 0.0), (0.0, 0.0)]),
            vec![ring(&[
                (4.0, 3.0),
                (8.0, 3.0),
                (8.0, 5.0),
                (4.0, 5.0),
                (4.0, 3.0),
            ])],
        )]);
        let (z0, z1) = (0.0, 10.0);
        let (mut v, mut i) = (Vec::new(), Vec::new());
        extrude(&fp, z0, z1, [1.0; 4], false, &mut v, &mut i);
        let inside = |p: DVec3| p.z > z0 && p.z < z1 && fp.contains(&geo::Point::new(p.x, p.y));
        assert_eq!(i.len() % 3, 0);
        for t in i.chunks_exact(3) {
            let p = |k: usize| {
                let q = v[t[k] as usize].pos;
                DVec3::new(q[0] as f64, q[1] as f64, q[2] as f64)
            };
            let n = (p(1) - p(0)).cross(p(2) - p(0)).normalize();
            let c = (p(0) + p(1) + p(2)) / 3.0;
            assert!(
                !inside(c + 0.01 * n) && inside(c - 0.01 * n),
                "{t:?} at {c}: {n}"
            );
        }
        // Eight walls, the roof over the ring round the hole.
        assert!(i.len() >= (8 * 2 + 8) * 3);
    }

    #[test]
    fn arrow_tip_is_the_path_end() {
        let path = [
            DVec3::ZERO,
            DVec3::new(0.0, 10.0, 0.0),
            DVec3::new(10.0, 10.0, 0.0),
        ];
        let (shaft, head) = arrow_shape(&path, 2.0).unwrap();
        assert_eq!(head[1], DVec3::new(10.0, 10.0, 0.0));
        // The shaft ends where the head begins, 3.2 m before the tip.
        assert!((shaft.last().unwrap().x - 6.8).abs() < 1e-9);
        assert!((head[0] - head[2]).length() - 4.0 < 1e-9);
    }
}

/// The outline of the region covered by points (ENU xy): cells of
/// `cell_m` holding a point, closed by one cell (holes between samples
/// filled), traced along the cell edges; the longest ring, simplified to
/// `cell_m`. Empty when fewer than three cells are covered.
pub fn region_outline(points: &[DVec2], cell_m: f64) -> Vec<DVec2> {
    use std::collections::{HashMap, HashSet};
    if points.is_empty() {
        return Vec::new();
    }
    let key = |p: DVec2| ((p.x / cell_m).floor() as i64, (p.y / cell_m).floor() as i64);
    let occupied: HashSet<(i64, i64)> = points.iter().map(|p| key(*p)).collect();
    if occupied.len() < 3 {
        return Vec::new();
    }
    // Closing: dilate by one cell, then erode by one.
    let n8 =
        |(x, y): (i64, i64)| (-1..=1).flat_map(move |dx| (-1..=1).map(move |dy| (x + dx, y + dy)));
    let dilated: HashSet<(i64, i64)> = occupied.iter().flat_map(|&c| n8(c)).collect();
    let cells: HashSet<(i64, i64)> = dilated
        .iter()
        .copied()
        .filter(|&c| n8(c).all(|m| dilated.contains(&m)))
        .collect();
    // Directed boundary edges, counter-clockwise round each cell.
    // Sorted, so that where two boundary paths meet at a corner the trace
    // takes the same one every run.
    let mut sorted: Vec<(i64, i64)> = cells.iter().copied().collect();
    sorted.sort_unstable();
    let mut next: HashMap<(i64, i64), Vec<(i64, i64)>> = HashMap::new();
    for &(x, y) in &sorted {
        let edges = [
            ((x, y), (x + 1, y), (x, y - 1)),
            ((x + 1, y), (x + 1, y + 1), (x + 1, y)),
            ((x + 1, y + 1), (x, y + 1), (x, y + 1)),
            ((x, y + 1), (x, y), (x - 1, y)),
        ];
        for (a, b, nb) in edges {
            if !cells.contains(&nb) {
                next.entry(a).or_default().push(b);
            }
        }
    }
    let mut rings: Vec<Vec<(i64, i64)>> = Vec::new();
    let mut starts: Vec<(i64, i64)> = next.keys().copied().collect();
    starts.sort_unstable();
    for s in starts {
        while next.get(&s).is_some_and(|v| !v.is_empty()) {
            let mut ring = vec![s];
            let mut cur = s;
            while let Some(n) = next.get_mut(&cur).and_then(|v| v.pop()) {
                cur = n;
                if cur == s || ring.len() > 1_000_000 {
                    break;
                }
                ring.push(cur);
            }
            rings.push(ring);
        }
    }
    let Some(best) = rings.into_iter().max_by_key(|r| r.len()) else {
        return Vec::new();
    };
    let mut ls: Vec<geo::Coord<f64>> = best
        .iter()
        .map(|&(x, y)| geo::coord! { x: x as f64 * cell_m, y: y as f64 * cell_m })
        .collect();
    ls.push(ls[0]);
    use geo::Simplify;
    let simple = geo::LineString::new(ls).simplify(cell_m);
    let mut out: Vec<DVec2> = simple.0.iter().map(|c| DVec2::new(c.x, c.y)).collect();
    if out.len() > 1 && out.first() == out.last() {
        out.pop();
    }
    out
}

/// Appends screen-facing ribbons of `width_px` along world segments, as a
/// camera sees them (for crisp outlines), moved `toward_m` towards the
/// camera so that they win against the surface they outline.
pub fn screen_lines(
    camera: &crate::camera::Camera,
    segments: &[(DVec3, DVec3)],
    width_px: f64,
    toward_m: f64,
    colour: [u8; 4],
    vertices: &mut Vec<MeshVertex>,
    indices: &mut Vec<u32>,
) {
    let f = camera.intrinsics.fx;
    for &(a, b) in segments {
        let mid = 0.5 * (a + b);
        let to_cam = camera.centre_enu - mid;
        let dist = to_cam.length();
        if dist < 0.3 {
            continue;
        }
        let view = to_cam / dist;
        let side = (b - a).cross(view).try_normalize();
        let Some(side) = side else { continue };
        let za = (camera.centre_enu - a).length().max(0.1);
        let zb = (camera.centre_enu - b).length().max(0.1);
        let (ha, hb) = (0.5 * width_px * za / f, 0.5 * width_px * zb / f);
        let (a2, b2) = (
            a + (camera.centre_enu - a).normalize() * toward_m,
            b + (camera.centre_enu - b).normalize() * toward_m,
        );
        let base = vertices.len() as u32;
        for p in [
            a2 + side * ha,
            a2 - side * ha,
            b2 - side * hb,
            b2 + side * hb,
        ] {
            vertices.push(MeshVertex::new(
                [p.x as f32, p.y as f32, p.z as f32],
                colour,
            ));
        }
        indices.extend_from_slice(&[base, base + 1, base + 2, base, base + 2, base + 3]);
    }
}

#[cfg(test)]
mod outline_tests {
    use super::*;

    #[test]
    fn outline_of_a_filled_square() {
        // Points every 0.3 m over a 10 x 6 m rectangle.
        let pts: Vec<DVec2> = (0..34)
            .flat_map(|i| (0..21).map(move |j| DVec2::new(i as f64 * 0.3, j as f64 * 0.3)))
            .collect();
        let ring = region_outline(&pts, 0.5);
        assert!(ring.len() >= 4 && ring.len() <= 8, "{ring:?}");
        let (mut lo, mut hi) = (DVec2::splat(f64::MAX), DVec2::splat(f64::MIN));
        for p in &ring {
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
        assert!(
            lo.x.abs() < 0.6
                && lo.y.abs() < 0.6
                && (hi.x - 10.0).abs() < 0.6
                && (hi.y - 6.0).abs() < 0.6,
            "{lo} {hi}"
        );
        assert!(region_outline(&pts[..2], 0.5).is_empty());
    }
}
