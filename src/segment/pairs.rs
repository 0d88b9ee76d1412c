//! Registering overlapping panoramas' clouds to each other.
//!
//! Takes two segmented clouds (their building points, ENU) and their
//! centres; gives the small rigid motion in the ground plane (a turn about
//! the midpoint of the centres and a shift) that lays the second cloud's
//! walls on the first's, with its information matrix ([`PanoPair`]). Two
//! panoramas a few metres apart see the same facades, and each cloud
//! places them by its own panorama's pose: the motion between the clouds
//! is the difference of the two panoramas' pose errors, measured to
//! centimetres where the map's footprints are off by a metre. Chained
//! along a route, the pairs tie every panorama's error to its
//! neighbours', so that the metadata's independent errors average out over
//! many panoramas instead of each cloud keeping its own
//! ([`super::align::panorama_motions`] solves them together with the
//! buildings' alignments).
//!
//! The method is point-to-line ICP in 2-D: the walls' points are thinned
//! to a grid, the first cloud's points get normals from their neighbours
//! (kept where the neighbourhood is a line: a wall), each point of the
//! second is matched to the nearest of the first within a gate that
//! narrows round by round, and the motion is the Huber-weighted
//! least-squares solution of the linearised point-to-line distances. A
//! straight street's parallel facades leave the shift along them free: the
//! information matrix says so, and the joint solution takes that direction
//! from elsewhere (cross streets, the priors).

use glam::DVec2;
use rstar::{primitives::GeomWithData, RTree};

use super::{Label, Segmentation};

/// A panorama's wall points for [`register_pair`]: building points of its
/// cloud between [`WALL_BAND_M`] above its ground, thinned to one a
/// [`GRID_M`] cell, within [`MAX_RANGE_M`] of its centre; and those of
/// them on a line (a wall) with its normal, indexed, for the pairs in
/// which it is the first cloud (made once, whatever the pairs).
#[derive(Debug, Clone, Default)]
pub struct WallPoints {
    points_enu: Vec<DVec2>,
    targets: Vec<Target>,
    index: RTree<Indexed>,
}

/// Heights above the cloud's ground counted as walls, metres: above the
/// kerb, the cars and the people; below the set-back tops and the roofs a
/// street-level cloud sees only at their edge.
pub const WALL_BAND_M: (f64, f64) = (1.0, 12.0);

/// The thinning grid, metres.
pub const GRID_M: f64 = 0.25;

/// Farthest wall point kept from a panorama's centre, metres: farther, a
/// depth map's planes are off by more than the pairs resolve.
pub const MAX_RANGE_M: f64 = 35.0;

/// Farthest apart two panoramas are registered, metres.
pub const MAX_PAIR_M: f64 = 25.0;

/// Fewest matched points a registration keeps (thinned to the grid, a
/// 15 m stretch of facade).
const MIN_MATCHES: usize = 60;

/// The matching gate round by round, metres.
const GATES_M: [f64; 8] = [2.0, 1.5, 1.0, 0.7, 0.5, 0.4, 0.4, 0.4];

/// Residuals beyond this weigh less (Huber), metres.
const HUBER_M: f64 = 0.1;

/// Neighbours within this radius give a point its normal, metres.
const NORMAL_RADIUS_M: f64 = 0.8;

/// The smallest residual spread the information counts, metres: a depth
/// map's planes are fitted to within a per cent or two of their range, so
/// points on one facade are off together by a decimetre at 10 m whatever
/// their scatter.
const SIGMA_FLOOR_M: f64 = 0.1;

/// How many independent measurements a pair's points count for at most:
/// each facade's points are off together (its plane's error), and a pair
/// sees a few dozen planes. The information is scaled down to this many.
const EFFECTIVE_POINTS: f64 = 25.0;

/// Largest motion between two clouds taken as a registration: larger is a
/// mismatch, not two poses a metre or two off (metres, degrees).
const MAX_MOTION: (f64, f64) = (3.0, 4.0);

/// The motion that lays cloud `b`'s walls on cloud `a`'s: `x -> R(theta)
/// (x - pivot) + pivot + shift` for a point `x` of `b`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PanoPair {
    /// The first panorama's index.
    pub a: usize,
    /// The second panorama's index.
    pub b: usize,
    /// The centre of the turn: the midpoint of the two centres (ENU
    /// metres).
    pub pivot_enu: DVec2,
    /// The shift, ENU metres.
    pub shift_enu: DVec2,
    /// The turn, radians counter-clockwise seen from above.
    pub rotate_rad: f64,
    /// The information of `(shift x, shift y, turn)`: the inverse of its
    /// covariance (1/m², 1/(m rad), 1/rad²).
    pub information: [[f64; 3]; 3],
    /// Points matched in the last round.
    pub matches: usize,
    /// Robust RMS of their point-to-line distances, metres.
    pub rms_m: f64,
}

impl WallPoints {
    /// The wall points of a segmented cloud taken at `centre_enu`.
    pub fn of(seg: &Segmentation, centre_enu: DVec2) -> Self {
        let mut cells = std::collections::HashSet::new();
        let mut points_enu = Vec::new();
        for (i, p) in seg.cloud.positions.iter().enumerate() {
            if seg.labels.labels.get(i) != Some(&(Label::Building as u8)) {
                continue;
            }
            let (x, y, z) = (p[0] as f64, p[1] as f64, p[2] as f64);
            let above = z - seg.ground.z_at(x, y);
            let q = DVec2::new(x, y);
            if !(WALL_BAND_M.0..=WALL_BAND_M.1).contains(&above)
                || !q.is_finite()
                || (q - centre_enu).length() > MAX_RANGE_M
            {
                continue;
            }
            let cell = ((x / GRID_M).floor() as i64, (y / GRID_M).floor() as i64);
            if cells.insert(cell) {
                points_enu.push(q);
            }
        }
        Self::from_points(points_enu)
    }

    /// Wall points given as they are (ENU xy metres, thinned already).
    pub fn from_points(points_enu: Vec<DVec2>) -> Self {
        let (targets, index) = targets(&points_enu);
        Self {
            points_enu,
            targets,
            index,
        }
    }

    /// The points, ENU xy metres.
    pub fn points_enu(&self) -> &[DVec2] {
        &self.points_enu
    }
}

type Indexed = GeomWithData<[f64; 2], usize>;

/// A point of the first cloud with its wall's normal.
#[derive(Debug, Clone, Copy)]
struct Target {
    p: DVec2,
    n: DVec2,
}

/// The points that lie on a line (a wall), with its normal, indexed.
fn targets(points_enu: &[DVec2]) -> (Vec<Target>, RTree<Indexed>) {
    let all: RTree<Indexed> = RTree::bulk_load(
        points_enu
            .iter()
            .enumerate()
            .map(|(i, p)| GeomWithData::new([p.x, p.y], i))
            .collect(),
    );
    let mut out = Vec::new();
    for &p in points_enu {
        let near: Vec<DVec2> = all
            .locate_within_distance([p.x, p.y], NORMAL_RADIUS_M * NORMAL_RADIUS_M)
            .map(|g| DVec2::new(g.geom()[0], g.geom()[1]))
            .collect();
        if near.len() < 4 {
            continue;
        }
        let mean = near.iter().copied().sum::<DVec2>() / near.len() as f64;
        let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
        for q in &near {
            let d = *q - mean;
            sxx += d.x * d.x;
            sxy += d.x * d.y;
            syy += d.y * d.y;
        }
        // The scatter's directions: a wall's points spread along it, its
        // normal is across.
        let (big, small, along) = eigen2(sxx, sxy, syy);
        if big <= 0.0 || small > 0.05 * big {
            continue;
        }
        out.push(Target { p, n: perp(along) });
    }
    let tree = RTree::bulk_load(
        out.iter()
            .enumerate()
            .map(|(i, t)| GeomWithData::new([t.p.x, t.p.y], i))
            .collect(),
    );
    (out, tree)
}

/// The information a pair's fit gives, made what it can claim: the shift
/// along a direction the walls pin [`WEAK_RATIO`] times less than across
/// them is dropped (parallel facades' points slide along them, and the
/// few perpendicular walls, seen at a glance, put it off by a metre or
/// more), and the rest carries at least [`SHIFT_FLOOR_M`] and
/// [`TURN_FLOOR_DEG`] of error (each depth-map plane's own tilt and
/// distance, shared by all its points), the shift and the turn taken as
/// independent.
fn floored_information(h: [[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let (big, small, strong) = eigen2(h[0][0], h[0][1], h[1][1]);
    let weak = perp(strong);
    let floor = |lambda: f64, f: f64| {
        if lambda > 0.0 {
            1.0 / (1.0 / lambda + f * f)
        } else {
            0.0
        }
    };
    let ls = floor(big, SHIFT_FLOOR_M);
    let lw = if small >= WEAK_RATIO * big {
        floor(small, SHIFT_FLOOR_M)
    } else {
        0.0
    };
    let lt = floor(h[2][2], TURN_FLOOR_DEG.to_radians());
    let mut out = [[0.0f64; 3]; 3];
    for (i, row) in out.iter_mut().take(2).enumerate() {
        for (j, v) in row.iter_mut().take(2).enumerate() {
            *v = ls * strong[i] * strong[j] + lw * weak[i] * weak[j];
        }
    }
    out[2][2] = lt;
    out
}

/// The weak direction of a pair's shift is dropped when the walls pin it
/// this many times less than the strong one.
const WEAK_RATIO: f64 = 0.2;

/// The least error of a pair's shift in a direction its walls pin,
/// metres: a facade's plane in a depth map is off by a per cent or two
/// of its range, all its points together.
const SHIFT_FLOOR_M: f64 = 0.1;

/// The least error of a pair's turn, degrees: each facade's plane is
/// tilted by its fit, and a pair sees a few facades.
const TURN_FLOOR_DEG: f64 = 0.4;

/// The eigenvalues of the symmetric 2 x 2 matrix `[[a, b], [b, c]]`, the
/// larger first, and the larger's unit eigenvector (the smaller's is it
/// turned a quarter).
fn eigen2(a: f64, b: f64, c: f64) -> (f64, f64, DVec2) {
    let disc = (0.25 * (a - c) * (a - c) + b * b).sqrt();
    let (big, small) = (0.5 * (a + c) + disc, 0.5 * (a + c) - disc);
    // (M - big I) v = 0 gives v = (b, big - a).
    let v = if b.abs() > 1e-12 {
        DVec2::new(b, big - a).normalize()
    } else if a >= c {
        DVec2::X
    } else {
        DVec2::Y
    };
    (big, small, v)
}

/// `v` turned a quarter counter-clockwise.
fn perp(v: DVec2) -> DVec2 {
    DVec2::new(-v.y, v.x)
}

/// Registers cloud `b`'s walls (panorama `ib`, centre `cb`) onto cloud
/// `a`'s (panorama `ia`, centre `ca`). None where they share too few walls,
/// the fit does not settle, or the motion is beyond a pose error's.
pub fn register_pair(
    (ia, a, ca): (usize, &WallPoints, DVec2),
    (ib, b, cb): (usize, &WallPoints, DVec2),
) -> Option<PanoPair> {
    let (tg, tree) = (&a.targets, &a.index);
    if tg.len() < MIN_MATCHES || b.points_enu.len() < MIN_MATCHES {
        return None;
    }
    let pivot = 0.5 * (ca + cb);
    let (mut shift, mut theta) = (DVec2::ZERO, 0.0f64);
    let mut last = None;
    for (round, &gate) in GATES_M.iter().enumerate() {
        // The turn's sine and cosine once a round, not once a point.
        let (s, c) = theta.sin_cos();
        let mut h = [[0.0f64; 3]; 3];
        let mut g = [0.0f64; 3];
        let (mut n, mut sw, mut swr2) = (0usize, 0.0, 0.0);
        for &q in &b.points_enu {
            let d = q - pivot;
            let x = pivot + DVec2::new(c * d.x - s * d.y, s * d.x + c * d.y) + shift;
            let Some(t) = tree.nearest_neighbor([x.x, x.y]) else {
                continue;
            };
            let t = &tg[t.data];
            if (x - t.p).length() > gate {
                continue;
            }
            let r = t.n.dot(x - t.p);
            let w = if r.abs() <= HUBER_M {
                1.0
            } else {
                HUBER_M / r.abs()
            };
            let j = [t.n.x, t.n.y, t.n.dot(perp(x - pivot - shift))];
            for i in 0..3 {
                for k in 0..3 {
                    h[i][k] += w * j[i] * j[k];
                }
                g[i] -= w * j[i] * r;
            }
            n += 1;
            sw += w;
            swr2 += w * r * r;
        }
        if n < MIN_MATCHES {
            return None;
        }
        // A small ridge: a direction no wall pins stays where it is.
        let mut hr = h;
        for (i, row) in hr.iter_mut().enumerate() {
            row[i] += 1e-3 * n as f64;
        }
        let delta = super::solve3(hr, g)?;
        shift += DVec2::new(delta[0], delta[1]);
        theta += delta[2];
        last = Some((h, n, (swr2 / sw.max(1e-9)).sqrt()));
        if round >= 4 && delta[0].abs().max(delta[1].abs()) < 1e-3 && delta[2].abs() < 1e-5 {
            break;
        }
    }
    let (h, n, rms) = last?;
    if shift.length() > MAX_MOTION.0
        || theta.to_degrees().abs() > MAX_MOTION.1
        || !shift.is_finite()
    {
        return None;
    }
    let sigma = rms.max(SIGMA_FLOOR_M);
    let scale = (EFFECTIVE_POINTS / n as f64).min(1.0) / (sigma * sigma);
    let information = floored_information(h.map(|row| row.map(|v| v * scale)));
    Some(PanoPair {
        a: ia,
        b: ib,
        pivot_enu: pivot,
        shift_enu: shift,
        rotate_rad: theta,
        information,
        matches: n,
        rms_m: rms,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The walls of an L of streets: a facade along y = 6 from x = -30 to
    /// 30, one along x = 12 from y = 6 to 30, and one along y = -6, every
    /// 5 cm.
    fn walls() -> Vec<DVec2> {
        let mut v = Vec::new();
        for i in 0..=1200 {
            let x = -30.0 + i as f64 * 0.05;
            v.push(DVec2::new(x, 6.0));
            v.push(DVec2::new(x, -6.0));
        }
        for i in 0..=480 {
            v.push(DVec2::new(12.0, 6.0 + i as f64 * 0.05));
        }
        v
    }

    /// The walls as a cloud moved by `(shift, theta)` about `centre` sees
    /// them, within range of it, thinned as [`WallPoints::of`] thins.
    fn seen(centre: DVec2, shift: DVec2, theta: f64) -> WallPoints {
        let (s, c) = theta.sin_cos();
        let mut cells = std::collections::HashSet::new();
        let points_enu = walls()
            .into_iter()
            .filter(|p| (*p - centre).length() <= MAX_RANGE_M)
            .map(|p| {
                let d = p - centre;
                centre + DVec2::new(c * d.x - s * d.y, s * d.x + c * d.y) + shift
            })
            .filter(|q| {
                cells.insert(((q.x / GRID_M).floor() as i64, (q.y / GRID_M).floor() as i64))
            })
            .collect();
        WallPoints::from_points(points_enu)
    }

    #[test]
    fn two_clouds_off_by_their_poses_register_to_the_difference() {
        // Panorama 0 at the origin is off by (0.4, -0.3) m and 0.5 deg;
        // panorama 1, 10 m east, by (-0.5, 0.6) m and -0.7 deg. A point x of
        // the world is at m0(x) in the first cloud and m1(x) in the second:
        // the pair's motion takes m1(x) to m0(x), hand-computed at the
        // pivot (5, 0): the shift m0(p) - m1(p) and the turn t0 - t1.
        let (c0, c1) = (DVec2::ZERO, DVec2::new(10.0, 0.0));
        let (s0, t0) = (DVec2::new(0.4, -0.3), 0.5f64.to_radians());
        let (s1, t1) = (DVec2::new(-0.5, 0.6), (-0.7f64).to_radians());
        let a = seen(c0, s0, t0);
        let b = seen(c1, s1, t1);
        let pair = register_pair((0, &a, c0), (1, &b, c1)).expect("registers");
        let p = DVec2::new(5.0, 0.0);
        let turn = |v: DVec2, t: f64| {
            DVec2::new(t.cos() * v.x - t.sin() * v.y, t.sin() * v.x + t.cos() * v.y)
        };
        // The world point the second cloud shows at p, where the first
        // shows it.
        let x = c1 + turn(p - c1 - s1, -t1);
        let want = c0 + turn(x - c0, t0) + s0 - p;
        assert!(
            (pair.shift_enu - want).length() < 0.03,
            "{pair:?} want {want}"
        );
        assert!(
            (pair.rotate_rad - (t0 - t1)).abs() < 0.05f64.to_radians(),
            "{} deg",
            pair.rotate_rad.to_degrees()
        );
        assert!(pair.rms_m < 0.02, "{pair:?}");
    }

    #[test]
    fn parallel_facades_leave_the_shift_along_them_free() {
        // Only the two long facades: the shift along x is not pinned,
        // across them it is.
        let only = |w: WallPoints| {
            WallPoints::from_points(w.points_enu.into_iter().filter(|p| p.x < 11.0).collect())
        };
        let (c0, c1) = (DVec2::new(-10.0, 0.0), DVec2::new(0.0, 0.0));
        let a = only(seen(c0, DVec2::ZERO, 0.0));
        let b = only(seen(c1, DVec2::new(0.0, 0.5), 0.0));
        let pair = register_pair((0, &a, c0), (1, &b, c1)).expect("registers");
        assert!((pair.shift_enu.y + 0.5).abs() < 0.02, "{pair:?}");
        let i = pair.information;
        assert!(i[0][0] < 1e-3 * i[1][1], "{i:?}");
    }

    #[test]
    fn a_symmetric_two_by_two_s_eigen_pairs() {
        // [[2, 1], [1, 2]]: 3 along (1, 1), 1 across.
        let (big, small, v) = eigen2(2.0, 1.0, 2.0);
        assert!((big - 3.0).abs() < 1e-12 && (small - 1.0).abs() < 1e-12);
        assert!(
            (v - DVec2::new(1.0, 1.0).normalize()).length() < 1e-12,
            "{v}"
        );
        // Diagonal: the larger entry's axis.
        assert_eq!(eigen2(1.0, 0.0, 4.0), (4.0, 1.0, DVec2::Y));
        assert_eq!(eigen2(4.0, 0.0, 1.0), (4.0, 1.0, DVec2::X));
    }

    #[test]
    fn clouds_with_no_walls_in_common_do_not_register() {
        let a =
            WallPoints::from_points((0..400).map(|i| DVec2::new(i as f64 * 0.05, 6.0)).collect());
        let b = WallPoints::from_points(
            (0..400)
                .map(|i| DVec2::new(i as f64 * 0.05, 16.0))
                .collect(),
        );
        assert!(register_pair((0, &a, DVec2::ZERO), (1, &b, DVec2::X)).is_none());
        let empty = WallPoints::default();
        assert!(register_pair((0, &empty, DVec2::ZERO), (1, &b, DVec2::X)).is_none());
    }
}
