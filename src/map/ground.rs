//! Ground classes: which intersection or street a ground position is on.
//!
//! Takes a map (its intersection polygons and the buffers of its walkable
//! streets, half their width either side) and a region, gives a
//! [`GroundIndex`] that answers [`GroundIndex::classify`] in constant time:
//! a raster (1 m cells by default) holds the class of every cell that no
//! boundary crosses, and cells that a boundary crosses keep the few
//! polygons and street segments to test exactly. The answer is exact, not
//! quantised to the raster.

use geo::Contains;
use glam::DVec2;

use super::grid::{CellGrid, MAX_CELLS};
use super::Map;

/// The class of a ground position.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum GroundClass {
    /// Not on a street or intersection.
    Plain,
    /// On a walkable street (within half its width of its centre line),
    /// outside intersections.
    Street,
    /// Inside intersection `id`'s polygon (the lowest id where polygons
    /// overlap).
    Intersection(usize),
}

const BOUNDARY: u32 = 1 << 31;

/// A region's ground classes.
#[derive(Debug, Clone)]
pub struct GroundIndex {
    grid: CellGrid,
    /// Per cell: 0 plain, 1 street, 2 + k intersection k; or
    /// `BOUNDARY | i` with `i` an index into `candidates`.
    cells: Vec<u32>,
    /// Per boundary cell: intersections and street edges to test.
    candidates: Vec<(Vec<u32>, Vec<u32>)>,
    polygons: Vec<geo::MultiPolygon<f64>>,
    /// Street edges: end points and half width.
    segments: Vec<(DVec2, DVec2, f64)>,
}

impl GroundIndex {
    /// The index of the whole map.
    pub fn for_map(map: &Map) -> Self {
        let (lo, hi) = map.extent_enu();
        Self::new(map, lo - DVec2::splat(40.0), hi + DVec2::splat(40.0), 1.0)
    }

    /// The index of the region `min..max` (ENU metres) with cells of
    /// `cell_m`; positions outside the region are classified exactly by
    /// brute force.
    pub fn new(map: &Map, min: DVec2, max: DVec2, cell_m: f64) -> Self {
        let grid = CellGrid::covering(min, max, cell_m.max(0.05), MAX_CELLS);
        let (cell_m, dims) = (grid.cell_m, grid.dims);
        let n = grid.len();
        let mut cells = vec![0u32; n];
        // Cells wholly inside some street capsule.
        let mut street_full = vec![false; n];
        // (cell, candidate): polygon k as k, street edge s as STREET | s.
        const STREET: u32 = 1 << 31;
        let mut boundary: Vec<(u32, u32)> = Vec::new();
        let half_diag = cell_m * std::f64::consts::FRAC_1_SQRT_2;
        let centre = |cx: i64, cy: i64| grid.centre(cx, cy);
        let cell_range = |lo: DVec2, hi: DVec2| grid.cell_range(lo, hi);
        // Streets: cells whose centre is inside a capsule, and the cells the
        // capsule's outline crosses.
        let segments: Vec<(DVec2, DVec2, f64)> = map
            .graph
            .edges
            .iter()
            .map(|e| {
                (
                    map.graph.pos(e.a),
                    map.graph.pos(e.b),
                    0.5 * map.streets[e.street as usize].width_m,
                )
            })
            .collect();
        for (si, &(a, b, r)) in segments.iter().enumerate() {
            let pad = DVec2::splat(r + cell_m);
            let (x0, y0, x1, y1) = cell_range(a.min(b) - pad, a.max(b) + pad);
            for cy in y0..=y1 {
                for cx in x0..=x1 {
                    let d = seg_dist(centre(cx, cy), a, b);
                    let i = (cy * dims.0 + cx) as usize;
                    if (d - r).abs() <= half_diag {
                        boundary.push((i as u32, STREET | si as u32));
                    } else if d < r {
                        street_full[i] = true;
                        if cells[i] == 0 {
                            cells[i] = 1;
                        }
                    }
                }
            }
        }
        // Intersections: scanline fill at cell centres, and the cells the
        // outline passes within half a diagonal of.
        let polygons: Vec<geo::MultiPolygon<f64>> = map
            .intersections
            .iter()
            .map(|i| i.polygon.clone())
            .collect();
        let mut xs = Vec::new();
        for (k, poly) in polygons.iter().enumerate() {
            // Every ring of every part: the parts do not overlap, so the
            // scanline's even-odd crossings fill each part.
            let rings: Vec<&geo::LineString<f64>> = poly
                .0
                .iter()
                .flat_map(|p| std::iter::once(p.exterior()).chain(p.interiors()))
                .collect();
            let (mut plo, mut phi) = (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY));
            for c in poly.0.iter().flat_map(|p| p.exterior().0.iter()) {
                plo = plo.min(DVec2::new(c.x, c.y));
                phi = phi.max(DVec2::new(c.x, c.y));
            }
            let (x0, y0, x1, y1) =
                cell_range(plo - DVec2::splat(cell_m), phi + DVec2::splat(cell_m));
            for cy in y0..=y1 {
                let y = min.y + (cy as f64 + 0.5) * cell_m;
                xs.clear();
                for ring in &rings {
                    for l in ring.lines() {
                        let (a, b) = (l.start, l.end);
                        if (a.y <= y) != (b.y <= y) {
                            xs.push(a.x + (y - a.y) / (b.y - a.y) * (b.x - a.x));
                        }
                    }
                }
                xs.sort_by(|a, b| a.total_cmp(b));
                for pair in xs.chunks_exact(2) {
                    let c0 = (((pair[0] - min.x) / cell_m - 0.5).ceil() as i64).max(x0);
                    let c1 = (((pair[1] - min.x) / cell_m - 0.5).floor() as i64).min(x1);
                    for cx in c0..=c1 {
                        let i = (cy * dims.0 + cx) as usize;
                        if cells[i] < 2 {
                            cells[i] = 2 + k as u32;
                        }
                    }
                }
            }
            for ring in &rings {
                for l in ring.lines() {
                    let (a, b) = (
                        DVec2::new(l.start.x, l.start.y),
                        DVec2::new(l.end.x, l.end.y),
                    );
                    let pad = DVec2::splat(cell_m);
                    let (x0, y0, x1, y1) = cell_range(a.min(b) - pad, a.max(b) + pad);
                    for cy in y0..=y1 {
                        for cx in x0..=x1 {
                            if seg_dist(centre(cx, cy), a, b) <= half_diag {
                                boundary.push(((cy * dims.0 + cx) as u32, k as u32));
                            }
                        }
                    }
                }
            }
        }
        boundary.sort_unstable();
        boundary.dedup();
        let mut candidates = Vec::new();
        let mut at = 0;
        while at < boundary.len() {
            let i = boundary[at].0 as usize;
            let mut polys = Vec::new();
            let mut streets = Vec::new();
            while at < boundary.len() && boundary[at].0 as usize == i {
                let c = boundary[at].1;
                if c & STREET != 0 {
                    streets.push(c & !STREET);
                } else {
                    polys.push(c);
                }
                at += 1;
            }
            // A boundary cell may also lie wholly inside another polygon or
            // street: keep the raster's class as a candidate too.
            if cells[i] >= 2 && !polys.contains(&(cells[i] - 2)) {
                polys.push(cells[i] - 2);
                polys.sort_unstable();
            }
            if street_full[i] {
                // Marker: u32::MAX means "the whole cell is on a street".
                streets.push(u32::MAX);
            }
            cells[i] = BOUNDARY | candidates.len() as u32;
            candidates.push((polys, streets));
        }
        Self {
            grid,
            cells,
            candidates,
            polygons,
            segments,
        }
    }

    /// The ground class of a position.
    pub fn classify(&self, p: DVec2) -> GroundClass {
        let Some((cx, cy)) = self.grid.cell_of(p) else {
            return self.classify_exact(p, None);
        };
        let c = self.cells[self.grid.index(cx, cy)];
        match c {
            0 => GroundClass::Plain,
            1 => GroundClass::Street,
            c if c & BOUNDARY != 0 => self.classify_exact(p, Some((c & !BOUNDARY) as usize)),
            k => GroundClass::Intersection(k as usize - 2),
        }
    }

    fn classify_exact(&self, p: DVec2, candidates: Option<usize>) -> GroundClass {
        let pt = geo::Point::new(p.x, p.y);
        match candidates {
            Some(i) => {
                let (polys, streets) = &self.candidates[i];
                for &k in polys {
                    if self.polygons[k as usize].contains(&pt) {
                        return GroundClass::Intersection(k as usize);
                    }
                }
                for &s in streets {
                    if s == u32::MAX {
                        // The cell's centre was inside a capsule that no
                        // listed outline crosses: the whole cell is street.
                        return GroundClass::Street;
                    }
                    let (a, b, r) = self.segments[s as usize];
                    if seg_dist(p, a, b) <= r {
                        return GroundClass::Street;
                    }
                }
                GroundClass::Plain
            }
            None => {
                for (k, poly) in self.polygons.iter().enumerate() {
                    if poly.contains(&pt) {
                        return GroundClass::Intersection(k);
                    }
                }
                if self
                    .segments
                    .iter()
                    .any(|&(a, b, r)| seg_dist(p, a, b) <= r)
                {
                    GroundClass::Street
                } else {
                    GroundClass::Plain
                }
            }
        }
    }
}

/// Distance from `p` to the segment `a..b`.
pub fn seg_dist(p: DVec2, a: DVec2, b: DVec2) -> f64 {
    let ab = b - a;
    let t = ((p - a).dot(ab) / ab.length_squared().max(1e-18)).clamp(0.0, 1.0);
    (a + ab * t - p).length()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::LatLon;
    use crate::map::osm::OsmBuilder;
    use crate::map::MapOptions;
    use std::collections::HashMap;

    #[test]
    fn raster_answers_equal_brute_force() {
        let mut b = OsmBuilder::new(LatLon::new(60.17, 24.94));
        b.building(100.0, 100.0, 120.0, 120.0, &[]);
        let c = b.node(0.0, 0.0);
        for (e, n) in [(0.0, 60.0), (55.0, -10.0), (-40.0, -30.0)] {
            let o = b.node(e, n);
            b.way(&[c, o], &[("highway", "residential")]);
        }
        b.way_at(&[(-50.0, 40.0), (50.0, 45.0)], &[("highway", "footway")]);
        let map = crate::map::Map::build(&b.finish(), &MapOptions::default(), "t").unwrap();
        assert_eq!(map.intersections.len(), 1);
        let idx = GroundIndex::new(&map, DVec2::splat(-70.0), DVec2::splat(70.0), 1.0);
        let mut state = 12345u64;
        let mut counts = HashMap::new();
        for _ in 0..20000 {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let x = ((state >> 11) as f64 / (1u64 << 53) as f64) * 160.0 - 80.0;
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let y = ((state >> 11) as f64 / (1u64 << 53) as f64) * 160.0 - 80.0;
            let p = DVec2::new(x, y);
            let fast = idx.classify(p);
            assert_eq!(fast, idx.classify_exact(p, None), "{p}");
            *counts.entry(fast).or_insert(0) += 1;
        }
        assert!(counts[&GroundClass::Intersection(0)] > 10);
        assert!(counts[&GroundClass::Street] > 100);
    }
}
