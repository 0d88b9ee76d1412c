//! Routes: the polyline the wearer walks, the intersections it passes and
//! the turns it makes there.
//!
//! Takes the map and either a start and a destination ([`router`]: the
//! shortest walking path on the street graph) or a given polyline
//! ([`given`]: GeoJSON, GPX, OSRM, matched onto the graph); gives a
//! [`Route`]: its polyline in the map's ENU frame with the graph node of
//! each vertex where it is on the graph, its [`Passage`]s through
//! intersections (in from which arm, out through which) and the [`Turn`]s
//! among them, each with its angle, class and distance along the route.
//! [`io`] reads and writes route files.

pub mod given;
pub mod io;
pub mod router;
mod turns;

use glam::DVec2;

use crate::map::{Map, OsmId};

/// Where a route ends.
#[derive(Debug, Clone, PartialEq)]
pub struct Destination {
    /// The building, when the destination is one (index in the map).
    pub building: Option<usize>,
    /// Its OSM id.
    pub osm_id: Option<OsmId>,
    /// Its name.
    pub name: Option<String>,
    /// The route's end point (ENU metres): on the street network, nearest
    /// the building's entrance or footprint.
    pub point_enu: DVec2,
}

/// The class of a turn, from its signed angle (positive to the right).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TurnClass {
    /// Less than 20 degrees either way.
    Straight,
    /// 20 to 45 degrees left.
    SlightLeft,
    /// 45 to 120 degrees left.
    Left,
    /// 120 to 165 degrees left.
    SharpLeft,
    /// 20 to 45 degrees right.
    SlightRight,
    /// 45 to 120 degrees right.
    Right,
    /// 120 to 165 degrees right.
    SharpRight,
    /// 165 degrees or more.
    UTurn,
}

impl TurnClass {
    /// The class of a signed turn angle in degrees (positive right).
    ///
    /// ```
    /// use wayglass::route::TurnClass;
    /// assert_eq!(TurnClass::of_angle(-90.0), TurnClass::Left);
    /// assert_eq!(TurnClass::of_angle(30.0), TurnClass::SlightRight);
    /// assert_eq!(TurnClass::of_angle(175.0), TurnClass::UTurn);
    /// ```
    pub fn of_angle(angle_deg: f64) -> Self {
        let a = angle_deg.abs();
        let right = angle_deg > 0.0;
        match a {
            a if a < 20.0 => Self::Straight,
            a if a < 45.0 => {
                if right {
                    Self::SlightRight
                } else {
                    Self::SlightLeft
                }
            }
            a if a < 120.0 => {
                if right {
                    Self::Right
                } else {
                    Self::Left
                }
            }
            a if a < 165.0 => {
                if right {
                    Self::SharpRight
                } else {
                    Self::SharpLeft
                }
            }
            _ => Self::UTurn,
        }
    }

    /// Words for an instruction: "turn left", "keep straight", ...
    pub fn words(self) -> &'static str {
        match self {
            Self::Straight => "Go straight",
            Self::SlightLeft => "Bear left",
            Self::Left => "Turn left",
            Self::SharpLeft => "Turn sharp left",
            Self::SlightRight => "Bear right",
            Self::Right => "Turn right",
            Self::SharpRight => "Turn sharp right",
            Self::UTurn => "Turn around",
        }
    }

    /// The snake-case name used in files.
    pub fn name(self) -> &'static str {
        match self {
            Self::Straight => "straight",
            Self::SlightLeft => "slight_left",
            Self::Left => "left",
            Self::SharpLeft => "sharp_left",
            Self::SlightRight => "slight_right",
            Self::Right => "right",
            Self::SharpRight => "sharp_right",
            Self::UTurn => "u_turn",
        }
    }
}

/// The route's way through one intersection.
#[derive(Debug, Clone, PartialEq)]
pub struct Passage {
    /// The intersection's id.
    pub intersection: usize,
    /// The arm the route comes in by (`None` when it starts inside).
    pub in_arm: Option<usize>,
    /// The arm it leaves by (`None` when it ends inside).
    pub out_arm: Option<usize>,
    /// Distance along the route to the point nearest the intersection's
    /// centre, metres.
    pub distance_m: f64,
    /// Signed turn angle, degrees (positive right): from the heading in
    /// (opposite the in arm's bearing) to the out arm's bearing.
    pub angle_deg: f64,
    /// Whether this passage is a turn to announce.
    pub is_turn: bool,
}

/// A turn: a passage where the wearer must choose.
#[derive(Debug, Clone, PartialEq)]
pub struct Turn {
    /// Index of its passage in [`Route::passages`].
    pub passage: usize,
    /// The intersection's id.
    pub intersection: usize,
    /// Where: the intersection's centre (ENU metres).
    pub at_enu: DVec2,
    /// Distance along the route, metres.
    pub distance_m: f64,
    /// The arm the route comes in by.
    pub in_arm: Option<usize>,
    /// The arm the route leaves by.
    pub out_arm: usize,
    /// Signed angle, degrees (positive right).
    pub angle_deg: f64,
    /// Its class.
    pub class: TurnClass,
    /// The out arm's bearing, degrees clockwise from north.
    pub out_arm_bearing_deg: f64,
}

/// A route on a map.
#[derive(Debug, Clone, PartialEq)]
pub struct Route {
    /// The polyline (ENU metres).
    pub points_enu: Vec<DVec2>,
    /// The graph node at each vertex, where the vertex is one.
    pub nodes: Vec<Option<u32>>,
    /// Distance along the route to each vertex, metres.
    pub cum_m: Vec<f64>,
    /// Where it ends.
    pub destination: Option<Destination>,
    /// Intersections passed, in order.
    pub passages: Vec<Passage>,
    /// The turns among them, in order.
    pub turns: Vec<Turn>,
    /// Stretches `[from_m, to_m]` where a given route leaves the street
    /// graph (kept as given; no turns are found there).
    pub off_graph: Vec<[f64; 2]>,
}

/// What is wrong with a route request or file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RouteError {
    /// The destination name is unknown or ambiguous, or the id unknown.
    #[error(transparent)]
    Destination(#[from] crate::map::LookupError),
    /// The map has no walkable street at all.
    #[error("the map holds {}", crate::map::NO_STREETS)]
    NoStreets,
    /// A point is too far from every walkable street.
    #[error("{what} is {distance_m:.0} m from the nearest walkable street (at most {max_m:.0} m): outside the map?")]
    FarFromStreets {
        /// Which point.
        what: String,
        /// Its distance.
        distance_m: f64,
        /// The limit.
        max_m: f64,
    },
    /// No path joins start and destination.
    #[error("no walkable path joins the start and the destination (the street graph is disconnected between them)")]
    Unreachable,
    /// A given route is malformed.
    #[error("{0}")]
    Given(#[from] given::GivenRouteError),
    /// Fewer than two points.
    #[error("a route needs at least two distinct points")]
    TooShort,
}

impl Route {
    /// Builds a route from its polyline and graph nodes: distances,
    /// passages and turns.
    pub fn new(
        map: &Map,
        points_enu: Vec<DVec2>,
        nodes: Vec<Option<u32>>,
        destination: Option<Destination>,
        off_graph: Vec<[f64; 2]>,
    ) -> Result<Route, RouteError> {
        if points_enu.len() < 2 || points_enu.len() != nodes.len() {
            return Err(RouteError::TooShort);
        }
        let mut cum_m = Vec::with_capacity(points_enu.len());
        let mut acc = 0.0;
        for (i, p) in points_enu.iter().enumerate() {
            if i > 0 {
                acc += (*p - points_enu[i - 1]).length();
            }
            cum_m.push(acc);
        }
        if acc <= 0.0 {
            return Err(RouteError::TooShort);
        }
        let mut route = Route {
            points_enu,
            nodes,
            cum_m,
            destination,
            passages: Vec::new(),
            turns: Vec::new(),
            off_graph,
        };
        let (passages, turns) = turns::find(map, &route);
        route.passages = passages;
        route.turns = turns;
        Ok(route)
    }

    /// Total length, metres.
    pub fn length_m(&self) -> f64 {
        *self.cum_m.last().unwrap_or(&0.0)
    }

    /// The point at distance `s` along the route (clamped to its ends).
    pub fn point_at(&self, s: f64) -> DVec2 {
        let s = s.clamp(0.0, self.length_m());
        let i = self
            .cum_m
            .partition_point(|&c| c <= s)
            .clamp(1, self.cum_m.len() - 1);
        let (a, b) = (self.points_enu[i - 1], self.points_enu[i]);
        let seg = self.cum_m[i] - self.cum_m[i - 1];
        if seg <= 0.0 {
            return b;
        }
        a.lerp(b, (s - self.cum_m[i - 1]) / seg)
    }

    /// The route's bearing at distance `s`, degrees clockwise from north.
    pub fn bearing_at(&self, s: f64) -> f64 {
        let a = self.point_at(s - 2.0);
        let b = self.point_at(s + 2.0);
        crate::frame::bearing_deg(b - a)
    }

    /// The nearest point of the route to `p` among segments whose start is
    /// within `[from_m, to_m]` along it: `(distance along, distance off,
    /// the point)`.
    pub fn project(&self, p: DVec2, from_m: f64, to_m: f64) -> Option<(f64, f64, DVec2)> {
        self.project_near(p, None, from_m, to_m)
    }

    /// Like [`Route::project`], but between segments nearly as near, the
    /// one nearer `around_m` along the route wins (0.1 m off the route per
    /// metre along): where a route doubles back over itself, the leg the
    /// wearer is on.
    pub fn project_near(
        &self,
        p: DVec2,
        around_m: Option<f64>,
        from_m: f64,
        to_m: f64,
    ) -> Option<(f64, f64, DVec2)> {
        let mut best: Option<(f64, (f64, f64, DVec2))> = None;
        let start = self
            .cum_m
            .partition_point(|&c| c < from_m)
            .saturating_sub(1);
        for i in start..self.points_enu.len() - 1 {
            if self.cum_m[i] > to_m {
                break;
            }
            let (a, b) = (self.points_enu[i], self.points_enu[i + 1]);
            let ab = b - a;
            let len2 = ab.length_squared();
            let t = if len2 > 0.0 {
                ((p - a).dot(ab) / len2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let q = a + ab * t;
            let d = (p - q).length();
            let along = self.cum_m[i] + t * (self.cum_m[i + 1] - self.cum_m[i]);
            let cost = d + around_m.map_or(0.0, |a| 0.1 * (along - a).abs());
            if best.is_none_or(|x| cost < x.0) {
                best = Some((cost, (along, d, q)));
            }
        }
        best.map(|b| b.1)
    }
}

/// Points every `every_m` metres along a polyline (ENU), each with the
/// polyline's bearing there (degrees clockwise from north): where a Street
/// View car would have taken its panoramas. The first point is the
/// polyline's start; the last is within `every_m` of its end.
pub fn stations_along(points_enu: &[DVec2], every_m: f64) -> Vec<(DVec2, f64)> {
    let mut out = Vec::new();
    if points_enu.len() < 2 || every_m.is_nan() || every_m <= 0.0 {
        return out;
    }
    let mut next = 0.0;
    let mut walked = 0.0;
    for seg in points_enu.windows(2) {
        let (a, b) = (seg[0], seg[1]);
        let len = (b - a).length();
        if len < 1e-9 {
            continue;
        }
        let bearing = crate::frame::bearing_deg(b - a);
        while next <= walked + len {
            let t = (next - walked) / len;
            out.push((a.lerp(b, t), bearing));
            next += every_m;
        }
        walked += len;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stations_every_n_metres_with_bearings() {
        let pts = [DVec2::ZERO, DVec2::new(0.0, 30.0), DVec2::new(30.0, 30.0)];
        let s = stations_along(&pts, 12.0);
        assert_eq!(s.len(), 6);
        assert!((s[1].0 - DVec2::new(0.0, 12.0)).length() < 1e-9);
        assert_eq!(s[1].1, 0.0);
        assert!((s[3].0 - DVec2::new(6.0, 30.0)).length() < 1e-9);
        assert!((s[3].1 - 90.0).abs() < 1e-9);
        assert!(stations_along(&pts[..1], 12.0).is_empty());
        assert!(stations_along(&pts, 0.0).is_empty());
    }

    #[test]
    fn turn_classes() {
        use TurnClass::*;
        let cases = [
            (0.0, Straight),
            (-19.9, Straight),
            (25.0, SlightRight),
            (-44.0, SlightLeft),
            (90.0, Right),
            (-100.0, Left),
            (130.0, SharpRight),
            (-150.0, SharpLeft),
            (170.0, UTurn),
            (-180.0, UTurn),
        ];
        for (a, c) in cases {
            assert_eq!(TurnClass::of_angle(a), c, "{a}");
        }
    }
}
