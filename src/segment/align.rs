//! Registering the map's footprints to a cloud before labelling it.
//!
//! Takes a cloud's wall points (ENU xy, the ground left out) and the
//! buildings near them; gives, per building the cloud sees well enough, the
//! small rigid motion (a shift and a turn about the footprint's centre)
//! that best lays its footprint's outline on the walls the cloud found.
//! Real buildings differ from their OSM footprints by a metre or two (the
//! imagery the mappers traced was offset or skewed), more than the
//! labelling's tolerance allows for at the far corners of a big building.
//!
//! The method is point-to-line ICP in 2D: each wall point is matched to
//! the nearest outline edge of any nearby footprint (so that neighbours
//! compete for their own walls), and each building's motion is the
//! Huber-weighted least-squares solution of the linearised distances,
//! with a small ridge so that a single visible facade does not slide along
//! itself. A motion is kept only if it is within [`AlignOptions`]' bounds,
//! moves the building's outline by more than `min_motion_m` and lowers
//! the points' robust residual by a fifth.

use geo::{BoundingRect, MapCoords};
use glam::DVec2;
use nalgebra::{DMatrix, DVector, Matrix3, Vector2, Vector3};

use crate::map::Building;

/// Bounds of [`align_buildings`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AlignOptions {
    /// Largest shift, metres.
    pub max_shift_m: f64,
    /// Largest turn, degrees.
    pub max_rotate_deg: f64,
    /// Fewest matched wall points to align a building.
    pub min_points: usize,
    /// Smallest motion of the outline worth applying, metres.
    pub min_motion_m: f64,
}

impl Default for AlignOptions {
    fn default() -> Self {
        Self {
            max_shift_m: 3.0,
            max_rotate_deg: 4.0,
            min_points: 200,
            min_motion_m: 0.25,
        }
    }
}

/// A building's footprint laid on the cloud: `p -> R(rotate) (p - pivot) +
/// pivot + shift`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Alignment {
    /// Index of the building.
    pub building: usize,
    /// The centre of the turn (ENU metres).
    pub pivot_enu: [f64; 2],
    /// The shift (ENU metres).
    pub shift_enu: [f64; 2],
    /// The turn, degrees counter-clockwise seen from above.
    pub rotate_deg: f64,
    /// Wall points matched to it.
    pub points: usize,
    /// Robust RMS distance of those points to the outline before and after,
    /// metres.
    pub rms_before_m: f64,
    /// See `rms_before_m`.
    pub rms_after_m: f64,
    /// How well the points pin the shift down in its weakest direction:
    /// the smaller eigenvalue of the shift's normal equations, `sum w (n .
    /// u)^2` over the matched points (robust weights `w`, outline normals
    /// `n`), in points. Walls in two directions pin both; one straight wall
    /// leaves the shift along it free (near 0), however many points it has.
    pub weakest_points: f64,
}

impl Alignment {
    /// Moves a point of the footprint.
    pub fn apply(&self, p: DVec2) -> DVec2 {
        rigid(
            p,
            DVec2::from(self.pivot_enu),
            DVec2::from(self.shift_enu),
            self.rotate_deg.to_radians(),
        )
    }

    /// How precisely the points pin the shift down in its weakest
    /// direction: [`Self::weakest_points`] over the squared residual
    /// ([`Self::rms_after_m`], at least [`RMS_FLOOR_M`]), the inverse
    /// variance of a least-squares shift, 1/m². Of two alignments of one
    /// building, the greater places it better: more points seen across
    /// more directions, and points that fit the moved outline closer (a
    /// panorama near a long building sees many points of it, but over a
    /// short stretch of its walls, and leaves its turn loose).
    ///
    /// ```
    /// # use wayglass::segment::align::Alignment;
    /// let a = |weakest_points, rms_after_m| Alignment {
    ///     building: 0,
    ///     pivot_enu: [0.0; 2],
    ///     shift_enu: [0.0; 2],
    ///     rotate_deg: 0.0,
    ///     points: 1000,
    ///     rms_before_m: 0.5,
    ///     rms_after_m,
    ///     weakest_points,
    /// };
    /// // Three times the points at 2.5 times the residual: worse.
    /// assert!(a(600.0, 0.01).shift_precision() > a(1800.0, 0.025).shift_precision());
    /// // Below the floor a residual says nothing more.
    /// assert_eq!(a(600.0, 0.0001).shift_precision(), a(600.0, 0.01).shift_precision());
    /// ```
    pub fn shift_precision(&self) -> f64 {
        self.weakest_points / self.rms_after_m.max(RMS_FLOOR_M).powi(2)
    }

    /// The point that [`Alignment::apply`] moves to `q` (ENU metres): the
    /// inverse motion.
    ///
    /// ```
    /// # use wayglass::segment::align::Alignment;
    /// # use glam::DVec2;
    /// let a = Alignment {
    ///     building: 0,
    ///     pivot_enu: [3.0, -2.0],
    ///     shift_enu: [1.5, 0.5],
    ///     rotate_deg: 7.0,
    ///     points: 1000,
    ///     rms_before_m: 0.5,
    ///     rms_after_m: 0.02,
    ///     weakest_points: 600.0,
    /// };
    /// let p = DVec2::new(10.0, 4.0);
    /// assert!((a.unapply(a.apply(p)) - p).length() < 1e-12);
    /// ```
    pub fn unapply(&self, q: DVec2) -> DVec2 {
        rigid(
            q - DVec2::from(self.shift_enu),
            DVec2::from(self.pivot_enu),
            DVec2::ZERO,
            -self.rotate_deg.to_radians(),
        )
    }

    /// The moved footprint.
    pub fn apply_footprint(&self, f: &geo::MultiPolygon<f64>) -> geo::MultiPolygon<f64> {
        f.map_coords(|c| {
            let q = self.apply(DVec2::new(c.x, c.y));
            geo::coord! { x: q.x, y: q.y }
        })
    }
}

/// `p` turned by `theta_rad` (counter-clockwise) about `pivot`, then
/// shifted.
fn rigid(p: DVec2, pivot: DVec2, shift: DVec2, theta_rad: f64) -> DVec2 {
    let (s, c) = theta_rad.sin_cos();
    let d = p - pivot;
    pivot + DVec2::new(c * d.x - s * d.y, s * d.x + c * d.y) + shift
}

/// The smallest residual [`Alignment::shift_precision`] counts, metres:
/// a wall's own roughness (real facades are not planes to the centimetre;
/// a synthetic one fits its outline exactly).
pub const RMS_FLOOR_M: f64 = 0.01;

/// Matches farther than this are not correspondences in the first round,
/// metres; the gate then narrows round by round.
const GATES_M: [f64; 5] = [3.5, 3.0, 2.5, 2.0, 2.0];

/// Residuals beyond this weigh less (Huber), metres.
const HUBER_M: f64 = 0.3;

/// Grid cell of the point index, metres.
const CELL_M: f64 = 2.0;

struct Edge {
    a: DVec2,
    b: DVec2,
    /// Index into the candidates.
    owner: usize,
}

/// Whether two footprints overlap (a vertex of one strictly inside the
/// other; outlines that only touch, as terraced neighbours', do not).
fn overlaps(a: &Building, b: &Building) -> bool {
    use geo::Contains;
    let inside = |x: &Building, y: &Building| {
        x.footprint
            .0
            .iter()
            .flat_map(|p| p.exterior().0.iter())
            .any(|c| y.footprint.contains(&geo::Point::new(c.x, c.y)))
    };
    inside(a, b) || inside(b, a)
}

/// Aligns the footprints of `candidates` (indices into `buildings`) to the
/// wall points `walls_enu`.
pub fn align_buildings(
    walls_enu: &[DVec2],
    buildings: &[Building],
    candidates: &[usize],
    options: &AlignOptions,
) -> Vec<Alignment> {
    align_and_confirm(walls_enu, buildings, candidates, options).0
}

/// Largest RMS distance of a building's matched wall points to its outline
/// as mapped for the outline to count as confirmed (see
/// [`align_and_confirm`]), metres.
pub const CONFIRM_RMS_M: f64 = 0.1;

/// [`align_buildings`], and the buildings the walls confirm where they are
/// mapped: not moved (the motion was too small to be worth it, or did not
/// fit clearly better), with at least `min_points` wall points matched
/// within [`CONFIRM_RMS_M`] RMS of the mapped outline.
pub fn align_and_confirm(
    walls_enu: &[DVec2],
    buildings: &[Building],
    candidates: &[usize],
    options: &AlignOptions,
) -> (Vec<Alignment>, Vec<usize>) {
    if walls_enu.is_empty() || candidates.is_empty() {
        return (Vec::new(), Vec::new());
    }
    let grid = PointGrid::new(walls_enu);
    let groups = Groups::of(buildings, candidates);
    // Current motion per group: (tx, ty, theta rad).
    let mut motion = vec![[0.0f64; 3]; groups.members.len()];
    let edges_of = |motion: &[[f64; 3]]| groups.edges(buildings, candidates, motion);
    let first_edges = edges_of(&motion);
    let before = groups.rms(
        &first_edges,
        &grid.matches(walls_enu, &first_edges, GATES_M[0]),
    );
    // The last iteration's shift information per group (see
    // `Alignment::weakest_points`).
    let mut weakest = vec![0.0f64; groups.members.len()];
    for &gate in &GATES_M {
        let edges = edges_of(&motion);
        let best = grid.matches(walls_enu, &edges, gate);
        let sys = groups.normal_equations(walls_enu, &edges, &best, &motion);
        groups.step(sys, &mut motion, &mut weakest, options);
    }
    let last_edges = edges_of(&motion);
    let after = groups.rms(
        &last_edges,
        &grid.matches(walls_enu, &last_edges, GATES_M[0]),
    );
    groups.verdicts(candidates, &motion, (&before, &after), &weakest, options)
}

/// The wall points in a grid of [`CELL_M`] cells: each cell's points are
/// `order[starts[c]..starts[c + 1]]`.
struct PointGrid {
    lo: DVec2,
    dims: (usize, usize),
    starts: Vec<u32>,
    order: Vec<u32>,
}

impl PointGrid {
    fn new(walls_enu: &[DVec2]) -> Self {
        let (mut lo, mut hi) = (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY));
        for p in walls_enu {
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
        let dims = (
            (((hi.x - lo.x) / CELL_M) as usize + 1).min(4096),
            (((hi.y - lo.y) / CELL_M) as usize + 1).min(4096),
        );
        let cell_of = |p: DVec2| {
            let c = ((p - lo) / CELL_M).floor();
            (c.x >= 0.0 && c.y >= 0.0 && (c.x as usize) < dims.0 && (c.y as usize) < dims.1)
                .then(|| c.y as usize * dims.0 + c.x as usize)
        };
        let mut starts = vec![0u32; dims.0 * dims.1 + 1];
        for p in walls_enu {
            if let Some(c) = cell_of(*p) {
                starts[c + 1] += 1;
            }
        }
        for i in 1..starts.len() {
            starts[i] += starts[i - 1];
        }
        let mut fill = starts.clone();
        let mut order = vec![0u32; walls_enu.len()];
        for (i, p) in walls_enu.iter().enumerate() {
            if let Some(c) = cell_of(*p) {
                order[fill[c] as usize] = i as u32;
                fill[c] += 1;
            }
        }

        Self {
            lo,
            dims,
            starts,
            order,
        }
    }

    /// For each point, its nearest edge within the gate: (distance, edge;
    /// `u32::MAX` for none).
    fn matches(&self, walls_enu: &[DVec2], edges: &[Edge], gate: f64) -> Vec<(f64, u32)> {
        let (lo, dims, starts, order) = (self.lo, self.dims, &self.starts, &self.order);
        let mut best: Vec<(f64, u32)> = vec![(f64::INFINITY, u32::MAX); walls_enu.len()];
        for (ei, e) in edges.iter().enumerate() {
            let (mn, mx) = (
                e.a.min(e.b) - DVec2::splat(gate),
                e.a.max(e.b) + DVec2::splat(gate),
            );
            let c0 = ((mn - lo) / CELL_M).floor().max(DVec2::ZERO);
            let c1 = ((mx - lo) / CELL_M).floor();
            if c1.x < 0.0 || c1.y < 0.0 {
                continue;
            }
            let (x0, y0) = (c0.x as usize, c0.y as usize);
            let (x1, y1) = (
                (c1.x as usize).min(dims.0 - 1),
                (c1.y as usize).min(dims.1 - 1),
            );
            for cy in y0..=y1 {
                for cx in x0..=x1 {
                    let c = cy * dims.0 + cx;
                    for &pi in &order[starts[c] as usize..starts[c + 1] as usize] {
                        let d = crate::map::ground::seg_dist(walls_enu[pi as usize], e.a, e.b);
                        if d <= gate && d < best[pi as usize].0 {
                            best[pi as usize] = (d, ei as u32);
                        }
                    }
                }
            }
        }
        best
    }
}

/// A group's fit: the robust RMS distance of its matched points, and how
/// many there are.
type Fit = (f64, usize);

/// A normal-equation system of one group in (tx, ty, theta * size): the
/// matrix, the right-hand side, the weights' sum and the points.
type System = ([[f64; 3]; 3], [f64; 3], f64, usize);

/// The candidates grouped: footprints that overlap (a building mapped
/// inside another, parts of one structure) move as one.
struct Groups {
    /// Each candidate's group.
    group_of: Vec<usize>,
    /// Each group's candidates.
    members: Vec<Vec<usize>>,
    /// Each group's pivot (its box's centre) and size (half its diagonal,
    /// at least 1 m).
    pivots: Vec<(DVec2, f64)>,
}

/// The robust weight of a residual (Huber at [`HUBER_M`]).
fn huber(r: f64) -> f64 {
    if r.abs() <= HUBER_M {
        1.0
    } else {
        HUBER_M / r.abs()
    }
}

impl Groups {
    fn of(buildings: &[Building], candidates: &[usize]) -> Self {
        fn root(g: &mut [usize], mut i: usize) -> usize {
            while g[i] != i {
                g[i] = g[g[i]];
                i = g[i];
            }
            i
        }
        let mut group: Vec<usize> = (0..candidates.len()).collect();
        for i in 0..candidates.len() {
            for j in i + 1..candidates.len() {
                if overlaps(&buildings[candidates[i]], &buildings[candidates[j]]) {
                    let (a, b) = (root(&mut group, i), root(&mut group, j));
                    group[a] = b;
                }
            }
        }
        let roots: Vec<usize> = (0..candidates.len()).map(|i| root(&mut group, i)).collect();
        let mut ids = vec![usize::MAX; candidates.len()];
        let mut members: Vec<Vec<usize>> = Vec::new();
        for i in 0..candidates.len() {
            if ids[roots[i]] == usize::MAX {
                ids[roots[i]] = members.len();
                members.push(Vec::new());
            }
            members[ids[roots[i]]].push(i);
        }
        let group_of: Vec<usize> = (0..candidates.len()).map(|i| ids[roots[i]]).collect();
        let pivots: Vec<(DVec2, f64)> = members
            .iter()
            .map(|m| {
                let (mut mn, mut mx) =
                    (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY));
                for &k in m {
                    if let Some(r) = buildings[candidates[k]].footprint.bounding_rect() {
                        mn = mn.min(DVec2::new(r.min().x, r.min().y));
                        mx = mx.max(DVec2::new(r.max().x, r.max().y));
                    }
                }
                if mn.is_finite() {
                    (0.5 * (mn + mx), (0.5 * (mx - mn).length()).max(1.0))
                } else {
                    (DVec2::ZERO, 1.0)
                }
            })
            .collect();
        Self {
            group_of,
            members,
            pivots,
        }
    }

    /// The outline's point `p` of group `k` moved by `m`.
    fn moved(&self, k: usize, m: &[f64; 3], p: DVec2) -> DVec2 {
        rigid(p, self.pivots[k].0, DVec2::new(m[0], m[1]), m[2])
    }

    /// The candidates' outline edges (longer than 0.3 m), moved.
    fn edges(
        &self,
        buildings: &[Building],
        candidates: &[usize],
        motion: &[[f64; 3]],
    ) -> Vec<Edge> {
        let group_of = &self.group_of;
        let moved = |k: usize, m: &[f64; 3], p: DVec2| self.moved(k, m, p);
        let mut edges = Vec::new();
        for (ci, &b) in candidates.iter().enumerate() {
            let k = group_of[ci];
            for poly in &buildings[b].footprint.0 {
                for ring in std::iter::once(poly.exterior()).chain(poly.interiors()) {
                    for l in ring.lines() {
                        let a = moved(k, &motion[k], DVec2::new(l.start.x, l.start.y));
                        let e = moved(k, &motion[k], DVec2::new(l.end.x, l.end.y));
                        if (e - a).length() > 0.3 {
                            edges.push(Edge { a, b: e, owner: k });
                        }
                    }
                }
            }
        }
        edges
    }

    /// Robust RMS per group for a set of matches, and its matched points.
    fn rms(&self, edges: &[Edge], best: &[(f64, u32)]) -> Vec<Fit> {
        let members = &self.members;
        let mut acc = vec![(0.0f64, 0.0f64, 0usize); members.len()];
        for &(d, ei) in best {
            if ei != u32::MAX {
                let k = edges[ei as usize].owner;
                let w = huber(d);
                acc[k].0 += w * d * d;
                acc[k].1 += w;
                acc[k].2 += 1;
            }
        }
        acc.iter()
            .map(|&(s, w, n)| {
                (
                    if w > 0.0 {
                        (s / w).sqrt()
                    } else {
                        f64::INFINITY
                    },
                    n,
                )
            })
            .collect::<Vec<_>>()
    }

    /// Each group's normal equations for the matched points.
    fn normal_equations(
        &self,
        walls_enu: &[DVec2],
        edges: &[Edge],
        best: &[(f64, u32)],
        motion: &[[f64; 3]],
    ) -> Vec<System> {
        let (members, pivots) = (&self.members, &self.pivots);
        // Normal equations per candidate in (tx, ty, theta * size).
        let mut sys: Vec<System> =
            vec![([[0.0f64; 3]; 3], [0.0f64; 3], 0.0f64, 0usize); members.len()];
        for (pi, &(_, ei)) in best.iter().enumerate() {
            if ei == u32::MAX {
                continue;
            }
            let e = &edges[ei as usize];
            let k = e.owner;
            let p = walls_enu[pi];
            let ab = e.b - e.a;
            let t = ((p - e.a).dot(ab) / ab.length_squared()).clamp(0.0, 1.0);
            let q = e.a + ab * t;
            let off = p - q;
            // Point-to-line: the edge's normal (or the direction to the
            // end point beyond it).
            let n = if t > 0.0 && t < 1.0 {
                DVec2::new(ab.y, -ab.x).normalize()
            } else {
                off.try_normalize()
                    .unwrap_or(DVec2::new(ab.y, -ab.x).normalize())
            };
            let r = off.dot(n);
            let (c, size) = pivots[k];
            // The turn is about the pivot as moved by the current shift.
            let lever = q - c - DVec2::new(motion[k][0], motion[k][1]);
            // Moving the outline by (t, theta): q -> q + t + theta perp(q - c).
            let j = [n.x, n.y, n.dot(DVec2::new(-lever.y, lever.x)) / size];
            let w = huber(r);
            let s = &mut sys[k];
            for a in 0..3 {
                for b in 0..3 {
                    s.0[a][b] += w * j[a] * j[b];
                }
                s.1[a] += w * j[a] * r;
            }
            s.2 += w;
            s.3 += 1;
        }
        sys
    }

    /// One Gauss-Newton step per group (with a small ridge), the motion
    /// clamped to the options' largest shift and turn; a group with too few
    /// points stays where it is mapped. Keeps each group's weakest shift
    /// information in `weakest`.
    fn step(
        &self,
        sys: Vec<System>,
        motion: &mut [[f64; 3]],
        weakest: &mut [f64],
        options: &AlignOptions,
    ) {
        let pivots = &self.pivots;
        for (k, (mut m, rhs, wsum, n)) in sys.into_iter().enumerate() {
            // The smaller eigenvalue of the 2 x 2 shift block.
            let (a, b, c) = (m[0][0], m[0][1], m[1][1]);
            weakest[k] = (0.5 * (a + c) - (0.25 * (a - c).powi(2) + b * b).sqrt()).max(0.0);
            if n < options.min_points {
                motion[k] = [0.0; 3];
                continue;
            }
            let ridge = 0.02 * wsum;
            for (a, row) in m.iter_mut().enumerate() {
                row[a] += ridge;
            }
            let Some(dx) = super::solve3(m, rhs) else {
                continue;
            };
            let size = pivots[k].1;
            let cur = &mut motion[k];
            // The step moves the outline on top of the current motion
            // (small angles: the turn about the pivot composes additively).
            cur[0] += dx[0];
            cur[1] += dx[1];
            cur[2] += dx[2] / size;
            let shift = DVec2::new(cur[0], cur[1]);
            let limit = options.max_shift_m;
            if shift.length() > limit {
                let s = shift * (limit / shift.length());
                cur[0] = s.x;
                cur[1] = s.y;
            }
            let max_rot = options.max_rotate_deg.to_radians();
            cur[2] = cur[2].clamp(-max_rot, max_rot);
        }
    }

    /// The alignments worth making (far enough, fitting clearly better)
    /// and the buildings the walls confirm as mapped.
    fn verdicts(
        &self,
        candidates: &[usize],
        motion: &[[f64; 3]],
        (before, after): (&[Fit], &[Fit]),
        weakest: &[f64],
        options: &AlignOptions,
    ) -> (Vec<Alignment>, Vec<usize>) {
        let (members, pivots) = (&self.members, &self.pivots);
        let (mut out, mut confirmed) = (Vec::new(), Vec::new());
        for (k, m) in motion.iter().enumerate() {
            let (c, size) = pivots[k];
            let reach = DVec2::new(m[0], m[1]).length() + m[2].abs() * size;
            let (rb, nb) = before[k];
            let (ra, na) = after[k];
            // Far enough to be worth moving, and fitting clearly better moved.
            let worth = reach >= options.min_motion_m && ra < 0.8 * rb;
            if !worth && nb >= options.min_points && rb <= CONFIRM_RMS_M {
                confirmed.extend(members[k].iter().map(|&ci| candidates[ci]));
            } else if worth && na >= options.min_points {
                for &ci in &members[k] {
                    out.push(Alignment {
                        building: candidates[ci],
                        pivot_enu: [c.x, c.y],
                        shift_enu: [m[0], m[1]],
                        rotate_deg: m[2].to_degrees(),
                        points: na.max(nb),
                        rms_before_m: rb,
                        rms_after_m: ra,
                        weakest_points: weakest[k],
                    });
                }
            }
        }
        (out, confirmed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::{Building, HeightSource, OsmId};

    fn building(rect: [f64; 4]) -> Building {
        let [x0, y0, x1, y1] = rect;
        Building {
            osm_id: OsmId::Way(1),
            name: None,
            names: Default::default(),
            kind: "yes".into(),
            height_m: 10.0,
            height_source: HeightSource::Default,
            min_height_m: 0.0,
            footprint: geo::MultiPolygon(vec![geo::Polygon::new(
                geo::LineString::from(vec![(x0, y0), (x1, y0), (x1, y1), (x0, y1), (x0, y0)]),
                vec![],
            )]),
            entrances_enu: Vec::new(),
        }
    }

    /// Points along the outline of `rect` moved by `shift` and turned by
    /// `deg` about its centre, every 0.2 m, on the sides facing south and
    /// west (what a camera south-west of it sees).
    fn walls(rect: [f64; 4], shift: DVec2, deg: f64) -> Vec<DVec2> {
        let [x0, y0, x1, y1] = rect;
        let a = Alignment {
            building: 0,
            pivot_enu: [0.5 * (x0 + x1), 0.5 * (y0 + y1)],
            shift_enu: [shift.x, shift.y],
            rotate_deg: deg,
            points: 0,
            rms_before_m: 0.0,
            rms_after_m: 0.0,
            weakest_points: 0.0,
        };
        let mut v = Vec::new();
        let mut x = x0;
        while x <= x1 {
            v.push(a.apply(DVec2::new(x, y0)));
            x += 0.2;
        }
        let mut y = y0;
        while y <= y1 {
            v.push(a.apply(DVec2::new(x0, y)));
            y += 0.2;
        }
        v
    }

    #[test]
    fn finds_a_known_shift_and_turn_and_leaves_a_good_footprint_alone() {
        let rect = [0.0, 0.0, 40.0, 30.0];
        let b = vec![building(rect)];
        let shift = DVec2::new(1.2, -0.8);
        let pts = walls(rect, shift, 1.5);
        let a = align_buildings(&pts, &b, &[0], &AlignOptions::default());
        assert_eq!(a.len(), 1, "{a:?}");
        let a = a[0];
        assert!((DVec2::from(a.shift_enu) - shift).length() < 0.1, "{a:?}");
        assert!((a.rotate_deg - 1.5).abs() < 0.2, "{a:?}");
        assert!(a.rms_after_m < 0.05 && a.rms_before_m > 0.5, "{a:?}");
        // Moved back onto the walls: a corner lands where the world's is.
        let corner = a.apply(DVec2::new(0.0, 0.0));
        assert!((corner - pts[0]).length() < 0.1, "{corner} vs {}", pts[0]);
        // Moved, it is not confirmed where it is mapped.
        let (_, confirmed) = align_and_confirm(&pts, &b, &[0], &AlignOptions::default());
        assert!(confirmed.is_empty());
        // Walls where the map has them: nothing to do, and the outline is
        // confirmed as mapped.
        let pts = walls(rect, DVec2::ZERO, 0.0);
        let (a, confirmed) = align_and_confirm(&pts, &b, &[0], &AlignOptions::default());
        assert!(a.is_empty() && confirmed == [0], "{a:?} {confirmed:?}");
        // 5 cm off: too little to move it, and within CONFIRM_RMS_M, so
        // confirmed too.
        let near = walls(rect, DVec2::new(0.05, 0.0), 0.0);
        let (a, confirmed) = align_and_confirm(&near, &b, &[0], &AlignOptions::default());
        assert!(a.is_empty() && confirmed == [0], "{a:?} {confirmed:?}");
        // Too few points: nothing either.
        let few: Vec<DVec2> = walls(rect, shift, 1.5).into_iter().take(100).collect();
        assert!(align_buildings(&few, &b, &[0], &AlignOptions::default()).is_empty());
        let few: Vec<DVec2> = walls(rect, DVec2::ZERO, 0.0)
            .into_iter()
            .take(100)
            .collect();
        assert_eq!(
            align_and_confirm(&few, &b, &[0], &AlignOptions::default()),
            (Vec::new(), Vec::new())
        );
    }

    #[test]
    fn a_chain_of_registered_panoramas_keeps_only_the_mean_of_their_errors() {
        // Eight panoramas 10 m apart, each off by its own shift; each
        // neighbour pair registered to the centimetre, no building seen.
        // The pairs fix every difference, the equal priors the rest: the
        // least-squares solution is each error less the errors' mean, so
        // what is left of each panorama's error is that mean.
        let errs = [
            (0.8, -0.5),
            (-1.1, 0.3),
            (0.4, 1.2),
            (-0.3, -0.9),
            (1.3, 0.6),
            (-0.6, 0.7),
            (0.9, -1.0),
            (-0.7, 0.4),
        ];
        let errs: Vec<DVec2> = errs.iter().map(|&(x, y)| DVec2::new(x, y)).collect();
        let centres: Vec<DVec2> = (0..8).map(|i| DVec2::new(10.0 * i as f64, 0.0)).collect();
        let pairs: Vec<crate::segment::pairs::PanoPair> = (0..7)
            .map(|i| crate::segment::pairs::PanoPair {
                a: i,
                b: i + 1,
                pivot_enu: 0.5 * (centres[i] + centres[i + 1]),
                shift_enu: errs[i] - errs[i + 1],
                rotate_rad: 0.0,
                information: [[1e4, 0.0, 0.0], [0.0, 1e4, 0.0], [0.0, 0.0, 1e6]],
                matches: 500,
                rms_m: 0.01,
            })
            .collect();
        let m = panorama_motions_with(&[], &pairs, &centres);
        let mean = errs.iter().copied().sum::<DVec2>() / 8.0;
        assert!(mean.length() > 0.1, "{mean}");
        for (p, e) in errs.iter().enumerate() {
            let got = m[p].expect("paired");
            let want = *e - mean;
            let got_shift = DVec2::from(got.shift_enu);
            assert!(
                (got_shift - want).length() < 0.01,
                "{p}: {got:?} want {want}"
            );
            assert!(got.rotate_deg.abs() < 0.01, "{got:?}");
        }
        // Alone (no pairs, no buildings), nothing is known of any of them.
        assert!(panorama_motions(&[], &centres).iter().all(|m| m.is_none()));
    }

    #[test]
    fn one_facade_does_not_slide_along_itself() {
        // Only the south facade seen, 1 m north of the map's: the shift is
        // north, nothing along the facade.
        let rect = [0.0, 0.0, 40.0, 30.0];
        let b = vec![building(rect)];
        let pts: Vec<DVec2> = (0..=200).map(|i| DVec2::new(i as f64 * 0.2, 1.0)).collect();
        let a = align_buildings(&pts, &b, &[0], &AlignOptions::default());
        assert_eq!(a.len(), 1);
        let s = DVec2::from(a[0].shift_enu);
        assert!((s.y - 1.0).abs() < 0.1 && s.x.abs() < 0.1, "{s}");
        assert!(a[0].rotate_deg.abs() < 0.2, "{:?}", a[0]);
        // And it says the shift along the facade is free: no point's
        // normal has an east component (the end points' few at most).
        assert!(a[0].weakest_points < 5.0, "{:?}", a[0]);
        // Two facades pin it: about the 151 points of the west one (30 m
        // every 0.2 m), the south one's 201 pinning north-south.
        let two = walls(rect, DVec2::new(1.2, -0.8), 0.0);
        let a = align_buildings(&two, &b, &[0], &AlignOptions::default());
        let w = a[0].weakest_points;
        assert!((130.0..=160.0).contains(&w), "{w}");
    }
}

/// A panorama's own pose error, as the buildings aligned on its cloud show
/// it: the motion common to them all, a turn about the panorama's centre
/// and a shift ([`panorama_motions`]).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CommonMotion {
    /// The shift, ENU metres: the cloud lies this far from where the map
    /// puts its buildings.
    pub shift_enu: [f64; 2],
    /// The turn about the panorama's centre, degrees counter-clockwise
    /// seen from above.
    pub rotate_deg: f64,
    /// The buildings it was fitted to (aligned and confirmed).
    pub buildings: usize,
    /// Robust RMS of the buildings' own motions about it, metres.
    pub residual_m: f64,
}

/// One building's alignment on one panorama's cloud, for
/// [`panorama_motions`]: where its footprint's pivot is and how far the
/// cloud moved it (0 for a building the cloud confirms as mapped).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PanoObservation {
    /// The panorama's index.
    pub pano: usize,
    /// The building's index.
    pub building: usize,
    /// The footprint's pivot (ENU metres).
    pub pivot_enu: DVec2,
    /// The shift that laid the footprint on the cloud (ENU metres).
    pub shift_enu: DVec2,
}

/// Spread of a building's own offset from its footprint (the map's
/// tracing), metres: the prior that keeps the solution where the map is on
/// average.
const OWN_OFFSET_SIGMA_M: f64 = 1.0;
/// Prior spread of a panorama's position error, metres.
const PANO_SHIFT_SIGMA_M: f64 = 1.5;
/// Prior spread of a panorama's heading error, degrees.
const PANO_TURN_SIGMA_DEG: f64 = 2.0;
/// Spread of an alignment's shift about the model, metres (the Huber
/// threshold is twice it).
const SHIFT_SIGMA_M: f64 = 0.3;

/// The panoramas' own pose errors, from how their clouds moved the
/// buildings they saw. A building that is off its footprint moves the same
/// on every panorama that sees it; a panorama placed or turned wrongly
/// moves every building it sees, by a shift plus a turn about its centre.
/// Each observed shift is modelled as `t_p + theta_p x (pivot - c_p) +
/// o_b` (panorama `p` at `centres[p]`, building `b`), and the model is
/// solved by alternating Huber-weighted least squares with priors on each
/// unknown (a building's own offset of 1 m, a panorama's shift of 1.5 m
/// and turn of 2 degrees: where the panoramas see no building in common,
/// the map's buildings are right on average). Gives, per panorama seen in
/// `obs`, its motion.
///
/// ```
/// # use glam::DVec2;
/// # use wayglass::segment::align::{panorama_motions, PanoObservation};
/// // Two panoramas see the same four buildings; the second is placed
/// // 1.2 m east of where it was taken, and the first building is 1 m off
/// // its footprint to the north.
/// let pivots = [(20.0, 0.0), (0.0, 25.0), (-30.0, 5.0), (5.0, -20.0)];
/// let mut obs = Vec::new();
/// for pano in 0..2 {
///     for (b, &(x, y)) in pivots.iter().enumerate() {
///         let own = if b == 0 { DVec2::new(0.0, 1.0) } else { DVec2::ZERO };
///         let err = if pano == 1 { DVec2::new(1.2, 0.0) } else { DVec2::ZERO };
///         obs.push(PanoObservation {
///             pano,
///             building: b,
///             pivot_enu: DVec2::new(x, y),
///             shift_enu: own + err,
///         });
///     }
/// }
/// let m = panorama_motions(&obs, &[DVec2::ZERO, DVec2::new(10.0, 0.0)]);
/// let second = m[1].unwrap();
/// assert!((second.shift_enu[0] - 1.2).abs() < 0.2, "{second:?}");
/// assert!(m[0].unwrap().shift_enu[0].abs() < 0.2);
/// ```
pub fn panorama_motions(obs: &[PanoObservation], centres: &[DVec2]) -> Vec<Option<CommonMotion>> {
    panorama_motions_with(obs, &[], centres)
}

/// [`panorama_motions`] with the panoramas' clouds registered to each
/// other too ([`super::pairs::register_pair`]): each pair says how much
/// the two panoramas' errors differ (its shift and turn, weighed by its
/// information), so that panoramas that see the same walls are corrected
/// together and the metadata's independent errors average out along the
/// chain, where alone each panorama keeps whatever its few buildings'
/// offsets make of it. The model is linear: the buildings' offsets are
/// eliminated (each is seen only by its own observations), the
/// panoramas' motions solved at once, and the robust weights (Huber on
/// the observations, on the pairs' Mahalanobis distances) refined over
/// a few rounds. Gives, per panorama seen in `obs` or a pair, its motion.
///
/// ```
/// # use glam::DVec2;
/// # use wayglass::segment::align::{panorama_motions_with, PanoObservation};
/// # use wayglass::segment::pairs::PanoPair;
/// // Panorama 0 sees a building 15 m east and is off by 1 m east;
/// // panorama 1, 10 m north, sees another 15 m east of it, whose own
/// // footprint is 1 m west of the map's, and is exact. Their clouds,
/// // registered, say that 0 is 1 m east of 1.
/// let obs = [
///     PanoObservation { pano: 0, building: 0, pivot_enu: DVec2::new(15.0, 0.0), shift_enu: DVec2::new(1.0, 0.0) },
///     PanoObservation { pano: 1, building: 1, pivot_enu: DVec2::new(15.0, 10.0), shift_enu: DVec2::new(-1.0, 0.0) },
/// ];
/// let pair = PanoPair {
///     a: 0,
///     b: 1,
///     pivot_enu: DVec2::new(0.0, 5.0),
///     shift_enu: DVec2::new(1.0, 0.0),
///     rotate_rad: 0.0,
///     information: [[400.0, 0.0, 0.0], [0.0, 400.0, 0.0], [0.0, 0.0, 1e5]],
///     matches: 500,
///     rms_m: 0.02,
/// };
/// let centres = [DVec2::ZERO, DVec2::new(0.0, 10.0)];
/// let m = panorama_motions_with(&obs, &[pair], &centres);
/// let (m0, m1) = (m[0].unwrap(), m[1].unwrap());
/// // The pair keeps them 1 m apart...
/// assert!((m0.shift_enu[0] - m1.shift_enu[0] - 1.0).abs() < 0.05, "{m0:?} {m1:?}");
/// // ...and alone, each would have taken its building's shift.
/// let alone = wayglass::segment::align::panorama_motions(&obs, &centres);
/// assert!(alone[1].unwrap().shift_enu[0] < -0.5);
/// ```
pub fn panorama_motions_with(
    obs: &[PanoObservation],
    pairs: &[super::pairs::PanoPair],
    centres: &[DVec2],
) -> Vec<Option<CommonMotion>> {
    let np = centres.len();
    let nb = obs.iter().map(|o| o.building + 1).max().unwrap_or(0);
    let obs: Vec<&PanoObservation> = obs
        .iter()
        .filter(|o| o.pano < np && o.pivot_enu.is_finite() && o.shift_enu.is_finite())
        .collect();
    let pairs: Vec<&super::pairs::PanoPair> = pairs
        .iter()
        .filter(|q| {
            q.a < np
                && q.b < np
                && q.a != q.b
                && q.pivot_enu.is_finite()
                && q.shift_enu.is_finite()
                && q.rotate_rad.is_finite()
                && q.information.iter().flatten().all(|v| v.is_finite())
        })
        .collect();
    let mut by_building: Vec<Vec<usize>> = vec![Vec::new(); nb];
    for (i, o) in obs.iter().enumerate() {
        by_building[o.building].push(i);
    }
    // An observation's rows: its shift is J m_p + own_b, J the lever's
    // first two rows.
    let jac = |o: &PanoObservation| lever(o.pivot_enu, centres[o.pano]).remove_row(2);
    let pair_delta =
        |q: &super::pairs::PanoPair| Vector3::new(q.shift_enu.x, q.shift_enu.y, q.rotate_rad);
    let pair_information =
        |q: &super::pairs::PanoPair| Matrix3::from_fn(|a, b| q.information[a][b]);
    let ws = 1.0 / (SHIFT_SIGMA_M * SHIFT_SIGMA_M);
    let own_prior = OWN_OFFSET_SIGMA_M.powi(-2);
    let prior = Matrix3::from_diagonal(&Vector3::new(
        PANO_SHIFT_SIGMA_M.powi(-2),
        PANO_SHIFT_SIGMA_M.powi(-2),
        PANO_TURN_SIGMA_DEG.to_radians().powi(-2),
    ));
    let mut motion = vec![Vector3::zeros(); np];
    let mut own = vec![Vector2::zeros(); nb];
    let mut weight = vec![1.0f64; obs.len()];
    let mut pair_weight = vec![1.0f64; pairs.len()];
    let n = 3 * np;
    for _ in 0..12 {
        let mut s = DMatrix::<f64>::zeros(n, n);
        let mut r = DVector::<f64>::zeros(n);
        for p in 0..np {
            add_block(&mut s, (p, p), &prior);
        }
        // The buildings, their offsets eliminated: own_b = (g_b - sum W J
        // m) / d_b.
        for list in &by_building {
            if list.is_empty() {
                continue;
            }
            let d_b: f64 = list.iter().map(|&i| ws * weight[i]).sum::<f64>() + own_prior;
            let g_b: Vector2<f64> = list
                .iter()
                .map(|&i| vec2(obs[i].shift_enu) * (ws * weight[i]))
                .sum();
            for &i in list {
                let (o, w) = (obs[i], ws * weight[i]);
                let jt = jac(o).transpose();
                add_rows(&mut r, o.pano, &(jt * (vec2(o.shift_enu) - g_b / d_b) * w));
                add_block(&mut s, (o.pano, o.pano), &(jt * jac(o) * w));
                for &k in list {
                    let f = w * ws * weight[k] / d_b;
                    add_block(&mut s, (o.pano, obs[k].pano), &(jt * jac(obs[k]) * -f));
                }
            }
        }
        for (q, &w) in pairs.iter().zip(&pair_weight) {
            let (ka, kb) = (
                lever(q.pivot_enu, centres[q.a]),
                lever(q.pivot_enu, centres[q.b]),
            );
            let h = pair_information(q) * w;
            let (kta, ktb) = (ka.transpose() * h, kb.transpose() * h);
            let delta = pair_delta(q);
            add_rows(&mut r, q.a, &(kta * delta));
            add_rows(&mut r, q.b, &(ktb * delta * -1.0));
            add_block(&mut s, (q.a, q.a), &(kta * ka));
            add_block(&mut s, (q.b, q.b), &(ktb * kb));
            add_block(&mut s, (q.a, q.b), &(kta * kb * -1.0));
            add_block(&mut s, (q.b, q.a), &(ktb * ka * -1.0));
        }
        let Some(x) = s.cholesky().map(|c| c.solve(&r)) else {
            break;
        };
        if x.iter().any(|v| !v.is_finite()) {
            break;
        }
        for (p, m) in motion.iter_mut().enumerate() {
            *m = Vector3::new(x[3 * p], x[3 * p + 1], x[3 * p + 2]);
        }
        for (b, list) in by_building.iter().enumerate() {
            let d_b: f64 = list.iter().map(|&i| ws * weight[i]).sum::<f64>() + own_prior;
            let sum: Vector2<f64> = list
                .iter()
                .map(|&i| {
                    (vec2(obs[i].shift_enu) - jac(obs[i]) * motion[obs[i].pano]) * (ws * weight[i])
                })
                .sum();
            own[b] = sum / d_b;
        }
        for (o, w) in obs.iter().zip(weight.iter_mut()) {
            let e = (vec2(o.shift_enu) - jac(o) * motion[o.pano] - own[o.building]).norm();
            *w = if e <= 2.0 * SHIFT_SIGMA_M {
                1.0
            } else {
                2.0 * SHIFT_SIGMA_M / e
            };
        }
        for (q, w) in pairs.iter().zip(pair_weight.iter_mut()) {
            let (ka, kb) = (
                lever(q.pivot_enu, centres[q.a]),
                lever(q.pivot_enu, centres[q.b]),
            );
            let e = pair_delta(q) - (ka * motion[q.a] - kb * motion[q.b]);
            let m = (e.transpose() * pair_information(q) * e)[(0, 0)]
                .max(0.0)
                .sqrt();
            *w = if m <= PAIR_HUBER { 1.0 } else { PAIR_HUBER / m };
        }
    }
    let paired: Vec<bool> = (0..np)
        .map(|p| pairs.iter().any(|q| q.a == p || q.b == p))
        .collect();
    (0..np)
        .map(|p| {
            let mut mine: Vec<f64> = obs
                .iter()
                .filter(|o| o.pano == p)
                .map(|o| (vec2(o.shift_enu) - jac(o) * motion[p] - own[o.building]).norm())
                .collect();
            if mine.is_empty() && !paired[p] {
                return None;
            }
            mine.sort_by(|a, b| a.total_cmp(b));
            Some(CommonMotion {
                shift_enu: [motion[p][0], motion[p][1]],
                rotate_deg: motion[p][2].to_degrees(),
                buildings: mine.len(),
                residual_m: mine.get(mine.len() / 2).map_or(0.0, |m| 1.4826 * m),
            })
        })
        .collect()
}

/// A panorama's motion `(t, theta)` (about its centre `centre`) as it is
/// seen at `at`: the shift `t + theta x (at - centre)` there and the turn.
fn lever(at: DVec2, centre: DVec2) -> Matrix3<f64> {
    let d = at - centre;
    Matrix3::new(1.0, 0.0, -d.y, 0.0, 1.0, d.x, 0.0, 0.0, 1.0)
}

/// `v` as nalgebra's.
fn vec2(v: DVec2) -> Vector2<f64> {
    Vector2::new(v.x, v.y)
}

/// Adds `m` to the 3 x 3 block of panoramas `(p, q)` of `s`.
fn add_block(s: &mut DMatrix<f64>, (p, q): (usize, usize), m: &Matrix3<f64>) {
    for a in 0..3 {
        for b in 0..3 {
            s[(3 * p + a, 3 * q + b)] += m[(a, b)];
        }
    }
}

/// Adds `v` to panorama `p`'s three rows of `r`.
fn add_rows(r: &mut DVector<f64>, p: usize, v: &Vector3<f64>) {
    for a in 0..3 {
        r[3 * p + a] += v[a];
    }
}

/// A pair's Mahalanobis distance beyond which it weighs less (Huber, in
/// standard deviations).
const PAIR_HUBER: f64 = 3.0;
