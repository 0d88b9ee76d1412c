//! The guidance judge: what a walker should be shown, from the true pose
//! and the route alone.
//!
//! Takes a [`Route`] (its polyline and where along it its turns are) and
//! true poses; gives, per pose, a [`Verdict`]: the progress along the
//! route, the next manoeuvre not yet completed with its direction from the
//! polyline's own geometry, the gap's bearing relative to the heading and
//! whether it lies in the display's field of view, and the turn completed
//! last. It uses no part of the pipeline's guidance, intersections or
//! renderer: its projection onto the route, its turn directions and its
//! view test are written here from the geometry, so that `eval` can
//! check the pipeline's frames against it.
//!
//! Definitions (each a plain reading of what a walker needs):
//! - **progress**: the nearest point of the polyline, searched within
//!   [`WINDOW_BACK_M`] behind and [`WINDOW_AHEAD_M`] ahead of the last
//!   progress (a route that doubles back), else anywhere.
//! - **direction**: the polyline's bearing over the 12 m after a turn
//!   (from 3 m past it) against its bearing over the 12 m before it (up
//!   to 3 m before it): straight under [`STRAIGHT_DEG`], else left or
//!   right. An instruction may also agree with the same angle over the
//!   stretches from [`FAR_FROM_M`] to [`FAR_M`] either side (within
//!   half-way to the neighbouring turns): a junction's jogs within a few
//!   metres of its vertex turn the near stretches, not the far.
//! - **completed**: a turn is completed once the progress is
//!   [`COMPLETED_M`] past it (the walker is in the outgoing street), and
//!   stays so unless the walker goes back before the turn.
//! - **gap**: the point of the route [`GAP_M`] past the turn, or
//!   [`LEAD_M`] ahead of the walker's progress once nearer, 1 m above the
//!   ground (z = 0); its azimuth and elevation in the eye's frame (x right,
//!   y down, z forward, from the pose's rotation); in view when inside the
//!   display's half-angles `atan(cx / fx)` and so on.
//! - **way ahead**: the point of the route [`LEAD_M`] ahead of the
//!   walker's progress (its end at most), seen as the gap is; what a cue
//!   should point to while no manoeuvre is within [`NEAR_TURN_M`].
//!
//! Where the pipeline's guidance (`crate::guidance`) differs, and why: it
//! counts a turn done at the gap too, but not while the walker stands
//! inside the junction's polygon (the judge knows no junctions: a walker
//! crossing a wide street is still turning), and already 4 m past the turn
//! when the head looks along the outgoing street (the judge's
//! [`NextVerdict::following`] allows for that).

use glam::{DVec2, DVec3};
use serde::Serialize;

use crate::camera::Intrinsics;
use crate::pose::Pose;
use crate::route::Route;

/// Progress window behind the last progress, metres.
pub const WINDOW_BACK_M: f64 = 20.0;
/// Progress window ahead of the last progress, metres.
pub const WINDOW_AHEAD_M: f64 = 40.0;
/// A turn under this angle is straight on, degrees.
pub const STRAIGHT_DEG: f64 = 20.0;
/// The far stretches of a turn's direction begin this far from its vertex ...
pub const FAR_FROM_M: f64 = 10.0;
/// ... and end at most this far.
pub const FAR_M: f64 = 30.0;
/// A turn is completed this far past it along the route, metres.
pub const COMPLETED_M: f64 = 8.0;
/// The gap: this far past the turn along the route, metres ...
pub const GAP_M: f64 = 8.0;
/// ... or this far ahead of the walker, once nearer; the way ahead is this
/// far ahead of the walker too.
pub const LEAD_M: f64 = 10.0;
/// A manoeuvre within this distance along the route is near: the cue is
/// about it, not about the way ahead, metres.
pub const NEAR_TURN_M: f64 = 45.0;

/// Which way a manoeuvre goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    /// Left, by [`STRAIGHT_DEG`] or more.
    Left,
    /// Right, by [`STRAIGHT_DEG`] or more.
    Right,
    /// Within [`STRAIGHT_DEG`] of straight on.
    Straight,
}

/// A manoeuvre of the route, as the judge sees it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Manoeuvre {
    /// Its index in [`Route::turns`].
    pub index: usize,
    /// Distance along the route, metres.
    pub distance_m: f64,
    /// The polyline's turn there, degrees (positive right).
    pub angle_deg: f64,
    /// The polyline's turn over its farther stretches (10 to 30 m either
    /// side, each kept within half-way to the neighbouring manoeuvre and
    /// the route's ends), past the junction's own jogs: a dual
    /// carriageway's link or a crossing's kink within a few metres of the
    /// vertex can turn the near stretches' bearings by tens of degrees.
    /// `None` where there is no room for it.
    pub angle_far_deg: Option<f64>,
    /// Its direction.
    pub direction: Direction,
}

/// The next manoeuvre seen from a true pose.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct NextVerdict {
    /// The manoeuvre.
    pub manoeuvre: Manoeuvre,
    /// Distance along the route to it (negative once past), metres.
    pub to_go_m: f64,
    /// The gap (ENU metres, 1 m above the ground).
    pub gap_enu: [f64; 3],
    /// The gap's azimuth from the eye, degrees (positive right; the sign is
    /// the side the walker must turn their head to).
    pub gap_azimuth_deg: f64,
    /// The gap's elevation from the eye, degrees (positive up).
    pub gap_elevation_deg: f64,
    /// How far inside the field of view the gap lies, degrees: positive
    /// inside (by the nearer edge), negative outside.
    pub in_view_by_deg: f64,
    /// The manoeuvre after it, once the walker is past this one's vertex
    /// (not yet [`COMPLETED_M`] past it): what a guide that has counted
    /// the turn done may already be about.
    pub following: Option<Manoeuvre>,
}

/// Where a point of the route lies in the view from a true pose.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Sighting {
    /// The point (ENU metres, 1 m above the ground).
    pub point_enu: [f64; 3],
    /// Its azimuth from the eye, degrees (positive right).
    pub azimuth_deg: f64,
    /// Its elevation from the eye, degrees (positive up).
    pub elevation_deg: f64,
    /// How far inside the field of view it lies, degrees: positive inside
    /// (by the nearer edge), negative outside.
    pub in_view_by_deg: f64,
}

/// What the judge says of one pose.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Verdict {
    /// Progress along the route, metres.
    pub progress_m: f64,
    /// Distance from the route, metres.
    pub off_route_m: f64,
    /// The next manoeuvre not completed, if any.
    pub next: Option<NextVerdict>,
    /// The manoeuvre completed last, and how far past it the walker is
    /// (metres along the route).
    pub completed: Option<(Manoeuvre, f64)>,
    /// Distance along the route to its end, metres.
    pub remaining_m: f64,
    /// The way ahead, [`LEAD_M`] ahead along the route.
    pub way_ahead: Option<Sighting>,
}

/// Follows a walk along a route.
#[derive(Debug, Clone)]
pub struct Judge {
    points: Vec<DVec2>,
    cum_m: Vec<f64>,
    manoeuvres: Vec<Manoeuvre>,
    intrinsics: Intrinsics,
    progress_m: Option<f64>,
}

impl Judge {
    /// A judge for `route`, seen through a display of intrinsics `k`.
    pub fn new(route: &Route, k: Intrinsics) -> Self {
        let points = route.points_enu.clone();
        let mut cum_m = Vec::with_capacity(points.len());
        let mut acc = 0.0;
        for (i, p) in points.iter().enumerate() {
            if i > 0 {
                acc += (*p - points[i - 1]).length();
            }
            cum_m.push(acc);
        }
        let mut judge = Self {
            points,
            cum_m,
            manoeuvres: Vec::new(),
            intrinsics: k,
            progress_m: None,
        };
        judge.manoeuvres = route
            .turns
            .iter()
            .enumerate()
            .map(|(index, t)| {
                let d = t.distance_m;
                let angle_deg = judge.turn_deg(d, 3.0, 15.0, 15.0);
                // The far stretches, within half-way to the neighbours.
                let back = index
                    .checked_sub(1)
                    .map_or(d, |k| 0.5 * (d - route.turns[k].distance_m));
                let ahead = route
                    .turns
                    .get(index + 1)
                    .map_or(judge.length_m() - d, |n| 0.5 * (n.distance_m - d));
                let reach = back.min(ahead).min(FAR_M);
                let angle_far_deg = (reach >= FAR_FROM_M + 5.0)
                    .then(|| judge.turn_deg(d, FAR_FROM_M, reach, reach));
                let direction = if angle_deg.abs() < STRAIGHT_DEG {
                    Direction::Straight
                } else if angle_deg > 0.0 {
                    Direction::Right
                } else {
                    Direction::Left
                };
                Manoeuvre {
                    index,
                    distance_m: d,
                    angle_deg,
                    angle_far_deg,
                    direction,
                }
            })
            .collect();
        judge
    }

    /// The route's manoeuvres.
    pub fn manoeuvres(&self) -> &[Manoeuvre] {
        &self.manoeuvres
    }

    /// The polyline's turn at `d` metres along it, degrees (positive
    /// right): its bearing from `far_back_m` to `near_m` before `d` against
    /// its bearing from `near_m` to `far_ahead_m` after.
    fn turn_deg(&self, d: f64, near_m: f64, far_back_m: f64, far_ahead_m: f64) -> f64 {
        let before = self.at(d - near_m) - self.at(d - far_back_m);
        let after = self.at(d + far_ahead_m) - self.at(d + near_m);
        // Signed angle from `before` to `after`, positive clockwise (right)
        // in a frame with y north.
        let cross = before.x * after.y - before.y * after.x;
        (-cross).atan2(before.dot(after)).to_degrees()
    }

    fn length_m(&self) -> f64 {
        self.cum_m.last().copied().unwrap_or(0.0)
    }

    /// The polyline's point `s` metres along it (clamped to its ends).
    fn at(&self, s: f64) -> DVec2 {
        let n = self.points.len();
        if n == 0 {
            return DVec2::ZERO;
        }
        if n == 1 || s <= 0.0 {
            return self.points[0];
        }
        for i in 1..n {
            if self.cum_m[i] >= s {
                let seg = self.cum_m[i] - self.cum_m[i - 1];
                let f = if seg > 0.0 {
                    (s - self.cum_m[i - 1]) / seg
                } else {
                    0.0
                };
                return self.points[i - 1].lerp(self.points[i], f);
            }
        }
        self.points[n - 1]
    }

    /// The nearest point of the polyline between `from_m` and `to_m` along
    /// it: (distance along, distance from it).
    fn nearest(&self, p: DVec2, from_m: f64, to_m: f64) -> Option<(f64, f64)> {
        let mut best: Option<(f64, f64)> = None;
        for i in 1..self.points.len() {
            let (a, b) = (self.points[i - 1], self.points[i]);
            let (s0, s1) = (self.cum_m[i - 1], self.cum_m[i]);
            if s1 < from_m || s0 > to_m {
                continue;
            }
            let ab = b - a;
            let len2 = ab.length_squared();
            let mut f = if len2 > 0.0 {
                ((p - a).dot(ab) / len2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let seg = s1 - s0;
            if seg > 0.0 {
                f = f.clamp(
                    ((from_m - s0) / seg).clamp(0.0, 1.0),
                    ((to_m - s0) / seg).clamp(0.0, 1.0),
                );
            }
            let q = a + ab * f;
            let d = (p - q).length();
            if best.is_none_or(|(_, bd)| d < bd) {
                best = Some((s0 + f * seg, d));
            }
        }
        best
    }

    /// The verdict for the next true pose of the walk.
    pub fn judge(&mut self, pose: &Pose) -> Verdict {
        let p = pose.pos_enu.truncate();
        let global = self.nearest(p, f64::NEG_INFINITY, f64::INFINITY);
        let (progress_m, off_route_m) = match self.progress_m {
            Some(last) => {
                match self.nearest(p, last - WINDOW_BACK_M, last + WINDOW_AHEAD_M) {
                    // Far from the window's stretch but near another: there.
                    Some(w) => match global {
                        Some(g) if w.1 > 15.0 && g.1 + 5.0 < w.1 => g,
                        _ => w,
                    },
                    None => global.unwrap_or((last, f64::INFINITY)),
                }
            }
            None => global.unwrap_or((0.0, f64::INFINITY)),
        };
        self.progress_m = Some(progress_m);
        let completed = self
            .manoeuvres
            .iter()
            .rev()
            .find(|m| progress_m >= m.distance_m + COMPLETED_M)
            .map(|m| (*m, progress_m - m.distance_m));
        let next = self
            .manoeuvres
            .iter()
            .find(|m| progress_m < m.distance_m + COMPLETED_M)
            .map(|m| {
                let s = (m.distance_m + GAP_M).max(progress_m + LEAD_M);
                let sight = self.sight(pose, s);
                let following = (progress_m >= m.distance_m)
                    .then(|| self.manoeuvres.get(m.index + 1).copied())
                    .flatten();
                NextVerdict {
                    following,
                    manoeuvre: *m,
                    to_go_m: m.distance_m - progress_m,
                    gap_enu: sight.point_enu,
                    gap_azimuth_deg: sight.azimuth_deg,
                    gap_elevation_deg: sight.elevation_deg,
                    in_view_by_deg: sight.in_view_by_deg,
                }
            });
        let way_ahead = (self.points.len() >= 2)
            .then(|| self.sight(pose, (progress_m + LEAD_M).min(self.length_m())));
        Verdict {
            progress_m,
            off_route_m,
            next,
            completed,
            remaining_m: self.length_m() - progress_m,
            way_ahead,
        }
    }

    /// Where the route's point `along_m` metres along it, 1 m above the
    /// ground, lies in the view from `pose`.
    fn sight(&self, pose: &Pose, along_m: f64) -> Sighting {
        let g2 = self.at(along_m);
        let p = DVec3::new(g2.x, g2.y, 1.0);
        let d = pose.world_from_camera.inverse() * (p - pose.pos_enu);
        let az = d.x.atan2(d.z).to_degrees();
        let el = (-d.y).atan2(d.x.hypot(d.z)).to_degrees();
        let k = &self.intrinsics;
        let half = |c: f64, f: f64| c.max(0.0).atan2(f).to_degrees();
        let inside_h = if az >= 0.0 {
            half(k.width as f64 - k.cx, k.fx) - az
        } else {
            half(k.cx, k.fx) + az
        };
        let inside_v = if el >= 0.0 {
            half(k.cy, k.fy) - el
        } else {
            half(k.height as f64 - k.cy, k.fy) + el
        };
        Sighting {
            point_enu: p.to_array(),
            azimuth_deg: az,
            elevation_deg: el,
            in_view_by_deg: inside_h.min(inside_v),
        }
    }
}

/// The direction an instruction line names, if it names one: "left",
/// "right", or "straight" ("go straight", "continue ..., then go
/// straight"), read before any " onto " (the street's name); `None` for
/// lines about no manoeuvre (arrival, off route, "Continue N m to ...",
/// "Turn around").
pub fn instruction_direction(text: &str) -> Option<Direction> {
    let t = text.to_lowercase();
    if t.starts_with("off route") || t.starts_with("arrived") {
        return None;
    }
    // The street's name says nothing of the manoeuvre.
    let t = t.split(" onto ").next().unwrap_or("");
    if t.contains("left") {
        Some(Direction::Left)
    } else if t.contains("right") {
        Some(Direction::Right)
    } else if t.contains("straight") {
        Some(Direction::Straight)
    } else {
        None
    }
}

/// Whether an instruction's direction agrees with a manoeuvre's: the same,
/// or within 10 degrees of the straight-on threshold and the neighbouring
/// class (a slight turn is "bear left" to one reader and "straight on" to
/// another), by its near stretches' angle or its far ones'.
pub fn directions_agree(said: Direction, m: &Manoeuvre) -> bool {
    let agrees = |a: f64| match said {
        Direction::Straight => a.abs() < STRAIGHT_DEG + 10.0,
        Direction::Left => a <= -(STRAIGHT_DEG - 10.0),
        Direction::Right => a >= STRAIGHT_DEG - 10.0,
    };
    agrees(m.angle_deg) || m.angle_far_deg.is_some_and(agrees)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn instructions_name_their_direction() {
        assert_eq!(
            instruction_direction("Turn right now onto Rautatientori"),
            Some(Direction::Right)
        );
        assert_eq!(
            instruction_direction("Continue 35 m, then turn left"),
            Some(Direction::Left)
        );
        assert_eq!(
            instruction_direction("Keep straight in 20 m"),
            Some(Direction::Straight)
        );
        assert_eq!(instruction_direction("Continue 35 m to Ateneum"), None);
        assert_eq!(
            instruction_direction("Off route: the route is 8 m to your left"),
            None
        );
        // A street's name says nothing of the manoeuvre.
        assert_eq!(
            instruction_direction("Bear right in 9 m onto Leftway"),
            Some(Direction::Right)
        );
        assert_eq!(
            instruction_direction("Go straight now onto Rightgatan"),
            Some(Direction::Straight)
        );
    }

    #[test]
    fn a_slight_turn_agrees_with_bear_and_straight() {
        let m = |a: f64| Manoeuvre {
            index: 0,
            distance_m: 0.0,
            angle_deg: a,
            angle_far_deg: None,
            direction: Direction::Straight,
        };
        assert!(directions_agree(Direction::Right, &m(90.0)));
        assert!(!directions_agree(Direction::Left, &m(90.0)));
        assert!(directions_agree(Direction::Straight, &m(25.0)));
        assert!(directions_agree(Direction::Right, &m(15.0)));
        assert!(!directions_agree(Direction::Straight, &m(60.0)));
        // A bend whose near stretches a jog straightens (-2 degrees) but
        // whose far ones turn 24 degrees right (a dual carriageway's link).
        let jog = Manoeuvre {
            angle_far_deg: Some(24.0),
            ..m(-2.0)
        };
        assert!(directions_agree(Direction::Right, &jog));
        assert!(directions_agree(Direction::Straight, &jog));
        assert!(!directions_agree(Direction::Left, &jog));
    }
}
