//! Walks: the true poses of a wearer following a route, looking about,
//! pausing, taking a wrong turn and coming back.
//!
//! Takes the map and a route; gives true poses at 10 Hz and which of them
//! are measured.

use geo::Centroid;
use glam::DVec2;

use crate::frame::{bearing_deg, bearing_diff_deg};
use crate::map::Map;
use crate::pose::Pose;
use crate::route::{Route, Turn};

/// True poses for a walk at 10 Hz, as a localiser streams them: at the
/// start, a second standing facing away from the route's first leg and a
/// half turn to it (at 90 degrees a second); along the route at 1.4 m/s
/// looking along it, and at every turn
/// - a look-around 15 m before it (the head turning at 60 degrees per
///   second to 60 degrees either side and back),
/// - a pause of two seconds at its centre,
/// - a wrong turn: 22 m into the arm of its intersection nearest straight
///   on that the route does not take (where it has one), a half turn, and
///   back,
/// - a look-around 10 m after it;
///
/// on every stretch of 30 m or more between turns (and the start and the
/// end), a glance back at its middle (the head to 170 degrees, one side
/// then the other from stretch to stretch, and back); and over the last
/// 60 m, a look at the destination held for two seconds every 15 m.
/// Returns the poses and which of them are measured (one every 2 m walked,
/// every metre of a wrong turn, every 10 degrees turned, every half second
/// paused, every held look).
pub fn walk_poses(
    map: &Map,
    route: &Route,
    destination_centre: Option<DVec2>,
) -> Vec<(Pose, bool)> {
    walk_poses_with(map, route, destination_centre, &WalkOptions::eval())
}

/// How a walk goes: its pace, its rate, and which of its detours it makes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WalkOptions {
    /// Walking speed, metres a second (1.4: a walker's pace).
    pub speed_mps: f64,
    /// Poses a second (10). The head turns at the same speed in degrees a
    /// second whatever the rate.
    pub rate_hz: f64,
    /// The look-arounds before and after each turn, the glances back and
    /// the looks at the destination.
    pub look_arounds: bool,
    /// The pause at each turn and the wrong turn into another arm.
    pub wrong_turns: bool,
}

impl Default for WalkOptions {
    /// A walk as a person walks it: along the route at 1.4 m/s looking
    /// ahead, 10 poses a second, no detours.
    fn default() -> Self {
        Self {
            speed_mps: 1.4,
            rate_hz: 10.0,
            look_arounds: false,
            wrong_turns: false,
        }
    }
}

/// The walking speeds a walk takes, metres a second.
pub const SPEED_RANGE_MPS: (f64, f64) = (0.1, 50.0);
/// The rates a walk takes, poses a second.
pub const RATE_RANGE_HZ: (f64, f64) = (0.5, 240.0);

impl WalkOptions {
    /// Eval's walk ([`walk_poses`]): the default pace and rate with every
    /// detour, the look-arounds and the wrong turns.
    pub fn eval() -> Self {
        Self {
            look_arounds: true,
            wrong_turns: true,
            ..Self::default()
        }
    }

    /// Checks the pace and rate: finite and within [`SPEED_RANGE_MPS`]
    /// and [`RATE_RANGE_HZ`].
    pub fn validate(&self) -> Result<(), String> {
        let ((s0, s1), (r0, r1)) = (SPEED_RANGE_MPS, RATE_RANGE_HZ);
        if !(self.speed_mps.is_finite() && (s0..=s1).contains(&self.speed_mps)) {
            return Err(format!(
                "walking speed {} m/s is out of range {s0}..={s1}",
                self.speed_mps
            ));
        }
        if !(self.rate_hz.is_finite() && (r0..=r1).contains(&self.rate_hz)) {
            return Err(format!(
                "walk rate {} Hz is out of range {r0}..={r1}",
                self.rate_hz
            ));
        }
        Ok(())
    }
}

/// [`walk_poses`] with its pace, rate and detours chosen. With
/// [`WalkOptions::eval`] it gives exactly what [`walk_poses`] gives;
/// with the default, the same walk without the detours; out-of-range
/// options ([`WalkOptions::validate`]) are clamped.
pub fn walk_poses_with(
    map: &Map,
    route: &Route,
    destination_centre: Option<DVec2>,
    options: &WalkOptions,
) -> Vec<(Pose, bool)> {
    let speed = options
        .speed_mps
        .clamp(SPEED_RANGE_MPS.0, SPEED_RANGE_MPS.1);
    let mut w = Walker::new(options.rate_hz);
    let mut s = 0.0;
    let len = route.length_m();
    let n = route.turns.len();
    let (mut looked_before, mut paused, mut looked_after) =
        (vec![false; n], vec![false; n], vec![false; n]);
    // The middles of the stretches between turns, start and end.
    let mut marks: Vec<f64> = std::iter::once(0.0)
        .chain(route.turns.iter().map(|t| t.distance_m))
        .chain(std::iter::once(len))
        .collect();
    marks.dedup();
    let glances: Vec<f64> = marks
        .windows(2)
        .filter(|w| w[1] - w[0] >= 30.0)
        .map(|w| 0.5 * (w[0] + w[1]))
        .collect();
    let mut glanced = vec![false; glances.len()];
    let mut next_dest_look = len - 60.0;
    let mut since = f64::INFINITY;
    if options.look_arounds && len > 0.0 {
        w.start_facing_away(route.point_at(0.0), route.bearing_at(0.0));
    }
    while s <= len {
        let p = route.point_at(s);
        let h = route.bearing_at(s);
        let measure = since >= 2.0;
        if measure {
            since = 0.0;
        }
        w.push(p, h, -3.0, measure);
        for (k, turn) in route.turns.iter().enumerate() {
            let d = turn.distance_m;
            if !looked_before[k] && s >= d - 15.0 {
                looked_before[k] = true;
                if options.look_arounds {
                    w.look_around(p, h, -60.0);
                }
            }
            if !paused[k] && s >= d {
                paused[k] = true;
                if !options.wrong_turns {
                    continue;
                }
                w.wrong_turn(map, route, turn, p, speed);
            }
            if !looked_after[k] && s >= d + 10.0 && d + 10.0 < len {
                looked_after[k] = true;
                if options.look_arounds {
                    w.look_around(p, h, 60.0);
                }
            }
        }
        for (gi, &g) in glances.iter().enumerate() {
            if !glanced[gi] && s >= g && options.look_arounds {
                glanced[gi] = true;
                w.glance_back(p, h, if gi % 2 == 0 { 170.0 } else { -170.0 });
            }
        }
        if let Some(c) = destination_centre.filter(|_| options.look_arounds) {
            if s >= next_dest_look {
                next_dest_look += 15.0;
                w.hold_last_measured(p, bearing_deg(c - p), 4.0, 2.0);
            }
        }
        s += speed * w.dt;
        since += speed * w.dt;
    }
    w.out
}

/// How far a wrong turn goes into the arm, metres.
const WRONG_TURN_M: f64 = 22.0;

/// The walk being made: its poses (with whether each is measured), the
/// clock and its step.
struct Walker {
    out: Vec<(Pose, bool)>,
    t: f64,
    dt: f64,
    /// Turning, every how many steps a pose is measured (one a fifth of a
    /// second).
    measure_every: usize,
}

impl Walker {
    fn new(rate_hz: f64) -> Self {
        let dt = 1.0 / rate_hz.clamp(RATE_RANGE_HZ.0, RATE_RANGE_HZ.1);
        let mut w = Self {
            out: Vec::new(),
            t: 0.0,
            dt,
            measure_every: 1,
        };
        w.measure_every = w.frames(0.2);
        w
    }

    /// Frames for a span of seconds (at least one).
    fn frames(&self, seconds: f64) -> usize {
        (seconds / self.dt).round().max(1.0) as usize
    }

    /// One pose at `p` (the eye 1.6 m up), heading `h` and `pitch`, and
    /// the clock on.
    fn push(&mut self, p: DVec2, h: f64, pitch: f64, measured: bool) {
        let pose = Pose::from_angles(self.t, p, 1.6, h, pitch, 0.0);
        self.out.push((pose, measured));
        self.t += self.dt;
    }

    /// The head from `from` by `by` degrees at `deg_per_s`, measured every
    /// [`Walker::measure_every`] steps.
    fn turn_head(&mut self, p: DVec2, from: f64, by: f64, deg_per_s: f64) {
        let step = deg_per_s * self.dt;
        let k = (by.abs() / step).ceil().max(1.0) as usize;
        for i in 1..=k {
            let h = from + by * i as f64 / k as f64;
            self.push(p, h, -3.0, i % self.measure_every == 0);
        }
    }

    /// Standing still for `seconds`, measured every half second.
    fn stand(&mut self, p: DVec2, h: f64, seconds: f64) {
        let half_second = self.frames(0.5);
        for i in 0..self.frames(seconds) {
            self.push(p, h, -3.0, i % half_second == half_second - 1);
        }
    }

    /// Holding a look for `seconds`, its last pose measured.
    fn hold_last_measured(&mut self, p: DVec2, h: f64, pitch: f64, seconds: f64) {
        let hold = self.frames(seconds);
        for i in 0..hold {
            self.push(p, h, pitch, i == hold - 1);
        }
    }

    /// The start: facing away from the first leg for a second, then
    /// turning to it at 90 degrees a second.
    fn start_facing_away(&mut self, p: DVec2, h: f64) {
        self.stand(p, h + 180.0, 1.0);
        self.turn_head(p, h + 180.0, -180.0, 90.0);
    }

    /// A look-around at 60 degrees a second: 0 -> `first` -> -`first` ->
    /// 0 (degrees from `h`).
    fn look_around(&mut self, p: DVec2, h: f64, first: f64) {
        self.turn_head(p, h, first, 60.0);
        self.turn_head(p, h + first, -2.0 * first, 60.0);
        self.turn_head(p, h - first, first, 60.0);
    }

    /// A glance back: the head by `by` degrees at 120 a second, held half
    /// a second, and back.
    fn glance_back(&mut self, p: DVec2, h: f64, by: f64) {
        self.turn_head(p, h, by, 120.0);
        self.hold_last_measured(p, h + by, -3.0, 0.5);
        self.turn_head(p, h + by, -by, 120.0);
    }

    /// At `turn` (standing at `p`): a pause of two seconds, then a wrong
    /// turn [`WRONG_TURN_M`] into the arm nearest straight on that the
    /// route does not take (where it has one), a half turn, and back,
    /// facing the way the route leaves.
    fn wrong_turn(&mut self, map: &Map, route: &Route, turn: &Turn, p: DVec2, speed: f64) {
        let d = turn.distance_m;
        let h_in = route.bearing_at(d - 1.0);
        self.stand(p, h_in, 2.0);
        let isect = &map.intersections[turn.intersection];
        let wrong = isect
            .arms
            .iter()
            .enumerate()
            .filter(|(ai, _)| Some(*ai) != turn.in_arm && *ai != turn.out_arm)
            .min_by(|a, b| {
                bearing_diff_deg(h_in, a.1.bearing_deg)
                    .abs()
                    .total_cmp(&bearing_diff_deg(h_in, b.1.bearing_deg).abs())
            })
            .map(|(_, a)| a.bearing_deg);
        let Some(b) = wrong else {
            return;
        };
        self.turn_head(p, h_in, bearing_diff_deg(h_in, b), 90.0);
        let dir = crate::frame::dir_from_bearing(b);
        let steps = (WRONG_TURN_M / (speed * self.dt)).ceil() as usize;
        let every = ((1.0 / (speed * self.dt)).round() as usize).max(1);
        for i in 1..=steps {
            let q = p + dir * (WRONG_TURN_M * i as f64 / steps as f64);
            self.push(q, b, -3.0, i % every == 0);
        }
        let end = p + dir * WRONG_TURN_M;
        self.turn_head(end, b, 180.0, 180.0);
        for i in 1..=steps {
            let q = end - dir * (WRONG_TURN_M * i as f64 / steps as f64);
            self.push(q, b + 180.0, -3.0, i % every == 0);
        }
        let h_out = route.bearing_at(d + 1.0);
        self.turn_head(p, b + 180.0, bearing_diff_deg(b + 180.0, h_out), 90.0);
    }
}

/// The centre of the route's destination building, if any.
pub fn destination_centre(map: &Map, route: &Route) -> Option<DVec2> {
    let b = route.destination.as_ref()?.building?;
    let c = map.buildings[b].footprint.centroid()?;
    Some(DVec2::new(c.x(), c.y()))
}
