//! Guidance for a pose: where the wearer is on the route and what comes
//! next.
//!
//! Takes a [`Route`] and a sequence of poses (position in the map's frame,
//! heading); gives, per pose, a [`Guidance`] with IMAGO's four states plus
//! arrival ([`GuidanceState`]), the next turn with its intersection and
//! outgoing arm, the bearing to its gap relative to the heading (what the
//! alarm arrow needs), the way back to the route when off it, and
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
//!
//! A turn is *done* once the walker has made it: the progress along the
//! route is past the turn's gap ([`GuidanceOptions::gap_m`] past its
//! centre, where the judge of `eval` counts it completed too), or past
//! [`GuidanceOptions::heading_done_m`] with the head along the outgoing
//! street (within [`GuidanceOptions::heading_done_deg`] of the route's
//! bearing there) and near the route; in either case not while the walker
//! still stands inside the junction's polygon (a walker crossing a wide
//! street is still turning), and then at the latest once past the
//! junction's exit on the outgoing street plus
//! [`GuidanceOptions::turn_done_m`] (the exit, [`exit_along_m`]: where the
//! kerbs of the widest street it crosses end, half that street's width plus
//! [`GuidanceOptions::kerb_radius_m`], else the outgoing arm's mouth).
//! Guidance then moves to the next turn or the way ahead, whatever the head
//! does, and a done turn comes back only if the wearer walks back 10 m
//! before its junction. A wearer who walks into an arm of a junction the
//! route passes that is neither the way in nor the way out (more than
//! [`GuidanceOptions::wrong_arm_m`] past that arm's exit, and at least
//! [`GuidanceOptions::wrong_arm_offset_m`] off the route, three poses in a
//! row) is off route, led back, until back at that arm's exit or within
//! half a metre less of the route.
//!
//! The *gap* of a turn is where the wearer must look to take it: the
//! route's point [`GuidanceOptions::gap_m`] past the turn, in the outgoing
//! street, or [`GuidanceOptions::gap_lead_m`] ahead of the wearer's
//! progress once nearer ([`NextTurn::gap_enu`]). It follows the route, not
//! the arm's axis: a consolidated junction's centre and arms can lie many
//! metres from where the route crosses it. The turn arrow ends there and
//! the alarm points to it.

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
    /// A turn is done this far past its junction's exit on the outgoing
    /// street at the latest, even with the walker inside its polygon.
    pub turn_done_m: f64,
    /// A turn is done this far past its centre when the head looks along
    /// the outgoing street (and the walker is outside the junction's
    /// polygon, within [`GuidanceOptions::heading_done_offset_m`] of the
    /// route), metres ...
    pub heading_done_m: f64,
    /// ... within this of the route's bearing, degrees ...
    pub heading_done_deg: f64,
    /// ... and this near the route, metres.
    pub heading_done_offset_m: f64,
    /// A junction's exit along an arm is at most half the widest street
    /// it crosses plus this (the kerbs' corner radius), metres ...
    pub kerb_radius_m: f64,
    /// ... and at most this far from the centre, however wide the street
    /// crossed: a walker keeps to the pavement, at its kerb, not to the
    /// middle of a 60 m boulevard.
    pub max_exit_m: f64,
    /// Off route in a wrong arm this far past its exit ...
    pub wrong_arm_m: f64,
    /// ... and at least this far from the route (back on at its exit, or
    /// half a metre nearer the route).
    pub wrong_arm_offset_m: f64,
    /// The gap is this far past the turn along the route ...
    pub gap_m: f64,
    /// ... or this far ahead of the wearer's progress, whichever is
    /// farther, metres.
    pub gap_lead_m: f64,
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
            turn_done_m: 1.0,
            heading_done_m: 4.0,
            heading_done_deg: 30.0,
            heading_done_offset_m: 3.0,
            kerb_radius_m: 3.0,
            max_exit_m: 15.0,
            wrong_arm_m: 2.0,
            wrong_arm_offset_m: 4.0,
            gap_m: 8.0,
            gap_lead_m: 10.0,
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
    /// right).
    pub mouth_relative_deg: f64,
    /// The gap: where the wearer must look to take the turn, the route's
    /// point [`GuidanceOptions::gap_m`] past it or
    /// [`GuidanceOptions::gap_lead_m`] ahead of the wearer's progress (ENU
    /// metres). The arrow ends here; the alarm points to it.
    pub gap_enu: [f64; 2],
    /// The gap's distance along the route, metres.
    pub gap_along_m: f64,
    /// Bearing from the pose to the gap relative to the heading, in
    /// (-180, 180] (positive right).
    pub gap_relative_deg: f64,
    /// Distance along the route past the turn's centre at which it is done
    /// outside the junction's polygon (the gap, or the junction's exit
    /// when nearer), metres; inside the polygon it lasts to the exit.
    pub done_at_m: f64,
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

/// The way ahead: the route's point [`GuidanceOptions::gap_lead_m`] ahead
/// of the wearer's progress, what the alarm points to while no turn is
/// near and that point is out of view.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WayAhead {
    /// The point (ENU metres).
    pub point_enu: [f64; 2],
    /// Its distance along the route, metres.
    pub along_m: f64,
    /// Bearing from the pose to it relative to the heading, in
    /// (-180, 180] (positive right).
    pub relative_deg: f64,
    /// The name of the street the route follows there, when the map has
    /// one.
    pub street: Option<String>,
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
    /// When on the route: the way ahead.
    pub way_ahead: Option<WayAhead>,
    /// Distance along the route to its end, metres.
    pub remaining_m: f64,
    /// Straight-line distance to the destination point, metres.
    pub destination_distance_m: f64,
    /// Bearing to the destination point relative to the heading.
    pub destination_relative_deg: f64,
    /// Off route because the wearer walked into an arm of a junction that
    /// the route does not take (the intersection's id).
    pub wrong_arm_at: Option<usize>,
}

/// A turn reached stays reached (and one done stays done) unless the
/// wearer walks this far back before it, metres.
const WALKED_BACK_M: f64 = 10.0;
/// A wrong arm counts after this many poses in a row in it.
const WRONG_ARM_POSES: u32 = 3;

/// How far from an intersection's centre its exit lies along arm `arm`:
/// half the widest street it crosses (an arm 45 to 135 degrees from it,
/// its sidewalks included) plus the kerb radius, else (nothing crosses it)
/// the arm's mouth; at most [`GuidanceOptions::max_exit_m`]. The junction's
/// polygon is its carriageway, cut back at the kerb corners; a walker has
/// crossed the junction at the crossing street's outer kerb.
pub fn exit_along_m(isect: &crate::map::Intersection, arm: usize, o: &GuidanceOptions) -> f64 {
    let own = isect.arms[arm].bearing_deg;
    let widest = isect
        .arms
        .iter()
        .filter(|a| (45.0..=135.0).contains(&bearing_diff_deg(own, a.bearing_deg).abs()))
        .map(|a| 0.5 * a.width_m)
        .fold(0.0, f64::max);
    let exit = if widest > 0.0 {
        widest + o.kerb_radius_m
    } else {
        isect.arms[arm].trim_m
    };
    exit.min(o.max_exit_m)
}

/// What a [`Guide`] remembers between poses: its progress and the
/// hysteresis of its states. Plain data, so a caller that cannot keep the
/// guide (which borrows the map and route) can keep this and
/// [`Guide::resume`] it.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct GuideMemory {
    progress_m: Option<f64>,
    state: Option<GuidanceState>,
    /// The turn the last state was about.
    turn: Option<usize>,
    /// Turns left behind (they stay behind unless the wearer walks back
    /// past them by 10 m: no flicker at a turn's exit).
    passed: usize,
    /// In a wrong arm: (passage index, arm).
    wrong_arm: Option<(usize, usize)>,
    /// Poses in a row found in a wrong arm.
    wrong_arm_poses: u32,
}

/// Keeps a pose sequence's progress along a route.
#[derive(Debug, Clone)]
pub struct Guide<'a> {
    map: &'a Map,
    route: &'a Route,
    options: GuidanceOptions,
    memory: GuideMemory,
}

impl<'a> Guide<'a> {
    /// A guide at the start of `route`.
    pub fn new(map: &'a Map, route: &'a Route, options: GuidanceOptions) -> Self {
        Self::resume(map, route, options, GuideMemory::default())
    }

    /// A guide that goes on from `memory` (another guide's
    /// [`Guide::memory`] on the same route).
    pub fn resume(
        map: &'a Map,
        route: &'a Route,
        options: GuidanceOptions,
        memory: GuideMemory,
    ) -> Self {
        Self {
            map,
            route,
            options,
            memory,
        }
    }

    /// What the guide remembers, to [`Guide::resume`] it later.
    pub fn memory(&self) -> GuideMemory {
        self.memory
    }

    /// Takes new options, keeping the progress.
    pub fn set_options(&mut self, options: GuidanceOptions) {
        self.options = options;
    }

    /// Forgets the progress (a new walk).
    pub fn reset(&mut self) {
        self.memory = GuideMemory::default();
    }

    /// Whether `pos_enu` stands in an arm of a junction the route passes
    /// that it neither comes in by nor leaves by: the passage and arm.
    fn wrong_arm(&self, pos_enu: DVec2, route_dist_m: f64, along_m: f64) -> Option<(usize, usize)> {
        let o = &self.options;
        // The arm stayed in: until back at its exit, or on the route.
        if let Some((pi, ai)) = self.memory.wrong_arm {
            let isect = &self.map.intersections[self.route.passages[pi].intersection];
            let s = (pos_enu - isect.centre_enu).dot(isect.arms[ai].dir_enu());
            if s >= exit_along_m(isect, ai, o) && route_dist_m > o.wrong_arm_offset_m - 0.5 {
                return Some((pi, ai));
            }
        }
        if route_dist_m < o.wrong_arm_offset_m {
            return None;
        }
        self.route
            .passages
            .iter()
            .enumerate()
            .filter(|(_, p)| (p.distance_m - along_m).abs() < 60.0)
            .find_map(|(pi, p)| {
                let isect = &self.map.intersections[p.intersection];
                let rel = pos_enu - isect.centre_enu;
                isect.arms.iter().enumerate().find_map(|(ai, a)| {
                    if Some(ai) == p.in_arm || Some(ai) == p.out_arm {
                        return None;
                    }
                    let d = a.dir_enu();
                    let s = rel.dot(d);
                    let lateral = (rel.x * d.y - rel.y * d.x).abs();
                    let into = s - exit_along_m(isect, ai, o);
                    (into >= o.wrong_arm_m && lateral <= 0.5 * a.width_m + 4.0).then_some((pi, ai))
                })
            })
    }

    /// The name of the street the route follows `along_m` metres along it:
    /// the arm it left its last junction by before there, else the arm it
    /// comes into the first one by.
    fn street_at(&self, along_m: f64) -> Option<String> {
        let name = |isect: usize, arm: Option<usize>| {
            arm.and_then(|a| self.map.intersections[isect].arms[a].name.clone())
        };
        let passages = &self.route.passages;
        let last = passages
            .iter()
            .rev()
            .find(|p| p.distance_m <= along_m && p.out_arm.is_some());
        match last {
            Some(p) => name(p.intersection, p.out_arm),
            None => passages
                .iter()
                .find(|p| p.distance_m > along_m)
                .and_then(|p| name(p.intersection, p.in_arm)),
        }
    }

    /// How far past turn `t`'s centre it is done outside its junction's
    /// polygon: at its gap, or at the junction's exit when that is nearer.
    fn done_outside_m(&self, t: &crate::route::Turn) -> f64 {
        self.options.gap_m.min(self.done_inside_m(t))
    }

    /// How far past turn `t`'s centre it is done at the latest, inside its
    /// junction's polygon too: the junction's exit plus `turn_done_m`.
    fn done_inside_m(&self, t: &crate::route::Turn) -> f64 {
        let isect = &self.map.intersections[t.intersection];
        exit_along_m(isect, t.out_arm, &self.options) + self.options.turn_done_m
    }

    /// Whether the walker at `pos_enu` (progress `along_m`, `route_dist_m`
    /// from the route) looking along `heading_deg` has made turn `t`.
    fn turn_made(
        &self,
        t: &crate::route::Turn,
        pos_enu: DVec2,
        heading_deg: f64,
        along_m: f64,
        route_dist_m: f64,
    ) -> bool {
        let o = &self.options;
        let past = along_m - t.distance_m;
        let inside_m = self.done_inside_m(t);
        if past >= inside_m {
            return true;
        }
        let polygon = &self.map.intersections[t.intersection].polygon;
        let inside = geo::Contains::contains(polygon, &geo::Point::new(pos_enu.x, pos_enu.y));
        if inside {
            return false;
        }
        let heading_along = past >= o.heading_done_m
            && route_dist_m <= o.heading_done_offset_m
            && bearing_diff_deg(heading_deg, self.route.bearing_at(along_m)).abs()
                <= o.heading_done_deg;
        // As `done_outside_m`, from the exit found above.
        past >= o.gap_m.min(inside_m) || heading_along
    }

    /// The guidance for the next pose of the sequence.
    pub fn update(&mut self, pos_enu: DVec2, heading_deg: f64) -> Guidance {
        let o = self.options;
        let route = self.route;
        let len = route.length_m();
        // Progress: within the window, else anywhere.
        let global = route.project(pos_enu, f64::NEG_INFINITY, f64::INFINITY);
        let (along, dist, nearest) = match self.memory.progress_m {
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
        self.memory.progress_m = Some(along);
        let prev = self.memory.state;
        let dest = route
            .destination
            .as_ref()
            .map_or(route.point_at(len), |d| d.point_enu);
        let destination_distance_m = (dest - pos_enu).length();
        let remaining_m = len - along;

        // The next turn: the first not yet made.
        while self.memory.passed < route.turns.len()
            && self.turn_made(
                &route.turns[self.memory.passed],
                pos_enu,
                heading_deg,
                along,
                dist,
            )
        {
            self.memory.passed += 1;
        }
        while self.memory.passed > 0
            && along < route.turns[self.memory.passed - 1].distance_m - WALKED_BACK_M
        {
            self.memory.passed -= 1;
        }
        let next = route.turns.iter().enumerate().nth(self.memory.passed);

        let was = |s: GuidanceState| prev == Some(s);
        // A wrong arm from the third pose in a row in it (a noisy fix
        // alone does not send the wearer off), kept until back.
        let found = self.wrong_arm(pos_enu, dist, along);
        self.memory.wrong_arm_poses = if found.is_some() {
            self.memory.wrong_arm_poses.saturating_add(1)
        } else {
            0
        };
        self.memory.wrong_arm =
            if self.memory.wrong_arm.is_some() || self.memory.wrong_arm_poses >= WRONG_ARM_POSES {
                found
            } else {
                None
            };
        let off = self.memory.wrong_arm.is_some()
            || if was(GuidanceState::OffRoute) {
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
            // At the junction's entry (its exit along the way in), or the
            // entry threshold before the centre when that is farther.
            let entry = t.in_arm.map_or(0.0, |a| exit_along_m(isect, a, &o));
            let at_limit = entry.max(if was(GuidanceState::AtTurn) {
                o.at_turn_exit_m
            } else {
                o.at_turn_m
            });
            // The looser exit threshold only for the turn already
            // approached (a new turn is entered at the entry threshold).
            let same_turn = self.memory.turn == next.map(|n| n.0);
            let approach_limit = if was(GuidanceState::ApproachingTurn) && same_turn {
                o.approach_exit_m
            } else {
                o.approach_m
            };
            // Once at a turn, at it until it is done (or walked back from).
            let still_at = was(GuidanceState::AtTurn)
                && self.memory.turn == next.map(|n| n.0)
                && to_turn <= at_limit + WALKED_BACK_M;
            if still_at || to_turn <= at_limit {
                GuidanceState::AtTurn
            } else if to_turn <= approach_limit {
                GuidanceState::ApproachingTurn
            } else {
                GuidanceState::OnRoute
            }
        } else {
            GuidanceState::OnRoute
        };
        self.memory.state = Some(state);
        self.memory.turn = next.map(|n| n.0);

        let next_turn = next.map(|(index, t)| {
            let isect = &self.map.intersections[t.intersection];
            let arm = &isect.arms[t.out_arm];
            let b = bearing_deg(arm.mouth_enu - pos_enu);
            let gap_along_m = (t.distance_m + o.gap_m).max(along + o.gap_lead_m);
            let gap = route.point_at(gap_along_m);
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
                gap_enu: [gap.x, gap.y],
                gap_along_m,
                gap_relative_deg: bearing_diff_deg(heading_deg, bearing_deg(gap - pos_enu)),
                done_at_m: self.done_outside_m(t),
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
        let way_ahead = (state != GuidanceState::OffRoute).then(|| {
            let along_m = (along + o.gap_lead_m).min(len);
            let p = route.point_at(along_m);
            WayAhead {
                point_enu: [p.x, p.y],
                along_m,
                relative_deg: bearing_diff_deg(heading_deg, bearing_deg(p - pos_enu)),
                street: self.street_at(along_m),
            }
        });
        Guidance {
            state,
            progress_m: along,
            off_route_distance_m: dist,
            next_turn,
            back_to_route,
            way_ahead,
            remaining_m,
            destination_distance_m,
            destination_relative_deg: bearing_diff_deg(heading_deg, bearing_deg(dest - pos_enu)),
            wrong_arm_at: self
                .memory
                .wrong_arm
                .map(|(pi, _)| route.passages[pi].intersection),
        }
    }
}
