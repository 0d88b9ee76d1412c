//! Guidance for a pose: where the wearer is on the route and what comes
//! next.
//!
//! Takes a [`Route`] and a sequence of poses (position in the map's frame,
//! heading); gives, per pose, a [`Guidance`] with IMAGO's four states plus
//! arrival ([`GuidanceState`]), the next turn with its intersection and
//! outgoing arm, the bearing to that arm's mouth relative to the heading
//! (what the alarm arrow needs), the way back to the route when off it, and
//! the distance to the destination.
//!
//! A [`Guide`] keeps the progress along the route between poses: a pose is
//! matched to the route only within a window around the last progress (15 m
//! back, 60 m ahead), so that metres of localiser noise do not jump it to
//! another segment, nor to the other leg of a route that doubles back; the
//! whole route is searched again only when that finds nothing near. Every
//! state has an entry threshold and a looser exit threshold (hysteresis),
//! so a noisy pose at a threshold does not flicker between states.
//! Everything is deterministic: the same poses give the same answers.

use glam::DVec2;
use serde::Serialize;

use crate::frame::{bearing_deg, bearing_diff_deg};
use crate::map::Map;
use crate::route::{Route, TurnClass};

/// Thresholds, metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
#[serde(default)]
pub struct GuidanceOptions {
    /// Off route when farther than this from the route ...
    pub off_route_m: f64,
    /// ... and back on it when nearer than this.
    pub rejoin_m: f64,
    /// Approaching a turn within this distance along the route ...
    pub approach_m: f64,
    /// ... until farther than this.
    pub approach_exit_m: f64,
    /// At the turn within this distance before its centre (or inside its
    /// polygon) ...
    pub at_turn_m: f64,
    /// ... until this far before it.
    pub at_turn_exit_m: f64,
    /// Arrived within this distance of the destination ...
    pub arrive_m: f64,
    /// ... until farther than this.
    pub arrive_exit_m: f64,
    /// Matching window behind the last progress.
    pub window_back_m: f64,
    /// Matching window ahead of the last progress.
    pub window_ahead_m: f64,
}

impl Default for GuidanceOptions {
    fn default() -> Self {
        Self {
            off_route_m: 15.0,
            rejoin_m: 10.0,
            approach_m: 30.0,
            approach_exit_m: 35.0,
            at_turn_m: 6.0,
            at_turn_exit_m: 9.0,
            arrive_m: 10.0,
            arrive_exit_m: 15.0,
            window_back_m: 15.0,
            window_ahead_m: 60.0,
        }
    }
}

/// IMAGO's navigation states, and arrival.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GuidanceState {
    /// Farther than the threshold from the route: lead back to it.
    OffRoute,
    /// On a straight stretch.
    OnRoute,
    /// Within the approach distance of the next turn.
    ApproachingTurn,
    /// Inside the turn's intersection or within a few metres of it.
    AtTurn,
    /// At the destination.
    Arrived,
}

impl GuidanceState {
    /// The snake-case name used in files.
    pub fn name(self) -> &'static str {
        match self {
            Self::OffRoute => "off_route",
            Self::OnRoute => "on_route",
            Self::ApproachingTurn => "approaching_turn",
            Self::AtTurn => "at_turn",
            Self::Arrived => "arrived",
        }
    }
}

/// The next turn, as seen from the pose.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct NextTurn {
    /// Index in [`Route::turns`].
    pub index: usize,
    /// The intersection's id.
    pub intersection: usize,
    /// The outgoing arm's index in the intersection.
    pub out_arm: usize,
    /// The turn's class.
    pub class: TurnClass,
    /// Its signed angle, degrees (positive right).
    pub angle_deg: f64,
    /// Distance along the route from the pose to the turn (negative once
    /// past the centre), metres.
    pub distance_m: f64,
    /// The outgoing arm's mouth (ENU metres).
    pub mouth_enu: [f64; 2],
    /// Bearing from the pose to the mouth, degrees clockwise from north.
    pub mouth_bearing_deg: f64,
    /// That bearing relative to the heading, in (-180, 180] (positive
    /// right): what the alarm arrow points along.
    pub mouth_relative_deg: f64,
    /// The outgoing street's name.
    pub out_street: Option<String>,
}

/// The way back to the route when off it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BackToRoute {
    /// Bearing to the nearest route point, degrees clockwise from north.
    pub bearing_deg: f64,
    /// That bearing relative to the heading (positive right).
    pub relative_deg: f64,
    /// Distance, metres.
    pub distance_m: f64,
}

/// Guidance for one pose.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Guidance {
    /// The state.
    pub state: GuidanceState,
    /// Progress along the route, metres.
    pub progress_m: f64,
    /// Distance from the pose to the route, metres.
    pub off_route_distance_m: f64,
    /// The next turn, if any remains.
    pub next_turn: Option<NextTurn>,
    /// When off route: the way back.
    pub back_to_route: Option<BackToRoute>,
    /// Distance along the route to its end, metres.
    pub remaining_m: f64,
    /// Straight-line distance to the destination point, metres.
    pub destination_distance_m: f64,
    /// Bearing to the destination point relative to the heading.
    pub destination_relative_deg: f64,
}

/// Keeps a pose sequence's progress along a route.
#[derive(Debug, Clone)]
pub struct Guide<'a> {
    map: &'a Map,
    route: &'a Route,
    options: GuidanceOptions,
    progress_m: Option<f64>,
    state: Option<GuidanceState>,
    /// The turn the last state was about.
    turn: Option<usize>,
    /// Turns left behind (they stay behind unless the wearer walks back
    /// past them by 10 m: no flicker at a turn's exit).
    passed: usize,
}

impl<'a> Guide<'a> {
    /// A guide at the start of `route`.
    pub fn new(map: &'a Map, route: &'a Route, options: GuidanceOptions) -> Self {
        Self {
            map,
            route,
            options,
            progress_m: None,
            state: None,
            turn: None,
            passed: 0,
        }
    }

    /// Forgets the progress (a new walk).
    pub fn reset(&mut self) {
        self.progress_m = None;
        self.state = None;
        self.turn = None;
        self.passed = 0;
    }

    /// The guidance for the next pose of the sequence.
    pub fn update(&mut self, pos_enu: DVec2, heading_deg: f64) -> Guidance {
        let o = self.options;
        let route = self.route;
        let len = route.length_m();
        // Progress: within the window, else anywhere.
        let global = route.project(pos_enu, f64::NEG_INFINITY, f64::INFINITY);
        let (along, dist, nearest) = match self.progress_m {
            Some(p) => {
                // Nearer the last progress plus a step wins ties: where the
                // route doubles back, the leg ahead.
                let windowed = route.project_near(
                    pos_enu,
                    Some(p + 1.0),
                    p - o.window_back_m,
                    p + o.window_ahead_m,
                );
                match (windowed, global) {
                    (Some(w), Some(g)) if w.1 > o.off_route_m && g.1 + 5.0 < w.1 => g,
                    (Some(w), _) => w,
                    (None, Some(g)) => g,
                    (None, None) => (p, f64::INFINITY, route.point_at(p)),
                }
            }
            None => global.unwrap_or((0.0, f64::INFINITY, route.point_at(0.0))),
        };
        self.progress_m = Some(along);
        let prev = self.state;
        let dest = route
            .destination
            .as_ref()
            .map_or(route.point_at(len), |d| d.point_enu);
        let destination_distance_m = (dest - pos_enu).length();
        let remaining_m = len - along;

        // The next turn: the first not yet left behind.
        let exit_of = |t: &crate::route::Turn| {
            let isect = &self.map.intersections[t.intersection];
            t.distance_m + isect.arms[t.out_arm].trim_m + 2.0
        };
        while self.passed < route.turns.len() && exit_of(&route.turns[self.passed]) <= along {
            self.passed += 1;
        }
        while self.passed > 0 && along < route.turns[self.passed - 1].distance_m - 10.0 {
            self.passed -= 1;
        }
        let next = route.turns.iter().enumerate().nth(self.passed);

        let was = |s: GuidanceState| prev == Some(s);
        let off = if was(GuidanceState::OffRoute) {
            dist > o.rejoin_m
        } else {
            dist > o.off_route_m
        };
        let arrived = if was(GuidanceState::Arrived) {
            destination_distance_m < o.arrive_exit_m
        } else {
            destination_distance_m < o.arrive_m || (remaining_m < o.arrive_m && !off)
        };
        let state = if arrived {
            GuidanceState::Arrived
        } else if off {
            GuidanceState::OffRoute
        } else if let Some((_, t)) = next {
            let isect = &self.map.intersections[t.intersection];
            let to_turn = t.distance_m - along;
            let inside =
                geo::Contains::contains(&isect.polygon, &geo::Point::new(pos_enu.x, pos_enu.y));
            let at_limit = if was(GuidanceState::AtTurn) {
                o.at_turn_exit_m
            } else {
                o.at_turn_m
            };
            // The looser exit threshold only for the turn already
            // approached (a new turn is entered at the entry threshold).
            let same_turn = self.turn == next.map(|n| n.0);
            let approach_limit = if was(GuidanceState::ApproachingTurn) && same_turn {
                o.approach_exit_m
            } else {
                o.approach_m
            };
            // Once at a turn, at it until it is left behind.
            let still_at = was(GuidanceState::AtTurn) && self.turn == next.map(|n| n.0);
            if still_at || inside || to_turn <= at_limit {
                GuidanceState::AtTurn
            } else if to_turn <= approach_limit {
                GuidanceState::ApproachingTurn
            } else {
                GuidanceState::OnRoute
            }
        } else {
            GuidanceState::OnRoute
        };
        self.state = Some(state);
        self.turn = next.map(|n| n.0);

        let next_turn = next.map(|(index, t)| {
            let isect = &self.map.intersections[t.intersection];
            let arm = &isect.arms[t.out_arm];
            let b = bearing_deg(arm.mouth_enu - pos_enu);
            NextTurn {
                index,
                intersection: t.intersection,
                out_arm: t.out_arm,
                class: t.class,
                angle_deg: t.angle_deg,
                distance_m: t.distance_m - along,
                mouth_enu: [arm.mouth_enu.x, arm.mouth_enu.y],
                mouth_bearing_deg: b,
                mouth_relative_deg: bearing_diff_deg(heading_deg, b),
                out_street: arm.name.clone(),
            }
        });
        let back_to_route = (state == GuidanceState::OffRoute).then(|| {
            let b = bearing_deg(nearest - pos_enu);
            BackToRoute {
                bearing_deg: b,
                relative_deg: bearing_diff_deg(heading_deg, b),
                distance_m: dist,
            }
        });
        Guidance {
            state,
            progress_m: along,
            off_route_distance_m: dist,
            next_turn,
            back_to_route,
            remaining_m,
            destination_distance_m,
            destination_relative_deg: bearing_diff_deg(heading_deg, bearing_deg(dest - pos_enu)),
        }
    }
}
