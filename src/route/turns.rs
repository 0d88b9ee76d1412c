//! Passages through intersections and the turns among them.
//!
//! A passage is a run of route vertices on the graph nodes of one
//! intersection. The arm it comes in by is the arm whose exit edges hold the
//! edge it arrives along (else the arm nearest in bearing to where it comes
//! from); likewise the arm it leaves by. Going straight through is not a
//! turn unless another arm is nearly straight too (within 35 degrees of
//! straight on), where the wearer needs telling which.
//!
//! The angle is the arms' (from the way in, opposite the in arm's bearing,
//! to the out arm's bearing) where it agrees with the route's own heading
//! change through the passage (its bearing over [`HEADING_SAMPLE_M`]
//! before the passage against the same after it; before and after its
//! corner, where it turns at one) within
//! [`ARMS_AGREE_DEG`]; else the route's. A consolidated junction's merged
//! arms can lie tens of metres from the street the route takes, and then
//! the arm an edge exits through says little of the way the wearer walks.
//! A passage at the route's very start or end ([`ENDS_M`]) is never a turn.

use super::{Passage, Route, Turn, TurnClass};
use crate::frame::{bearing_deg, bearing_diff_deg};
use crate::map::{Intersection, Map};

/// Another arm this close to straight on makes going straight a turn.
const NEARLY_STRAIGHT_DEG: f64 = 35.0;
/// How far along the route its heading in and out is measured.
const HEADING_SAMPLE_M: f64 = 12.0;
/// A passage's vertex where the route turns by this much over
/// [`CORNER_SAMPLE_M`] either side is where its turn is.
const CORNER_DEG: f64 = 30.0;
/// See [`CORNER_DEG`].
const CORNER_SAMPLE_M: f64 = 5.0;
/// The arms' angle is kept within this of the route's own.
const ARMS_AGREE_DEG: f64 = 45.0;
/// A passage whose turn lies this near the route's start or end is not a
/// turn: at the start the walker stands in the junction with no way in to
/// turn from (a route snapped from a start on a corner would otherwise
/// open with "Turn right now" whichever way the walker faces); at the end
/// there is no way out to point along, and the destination is there.
const ENDS_M: f64 = 3.0;

fn nearest_arm(isect: &Intersection, bearing: f64) -> Option<usize> {
    (0..isect.arms.len()).min_by(|&a, &b| {
        bearing_diff_deg(bearing, isect.arms[a].bearing_deg)
            .abs()
            .total_cmp(&bearing_diff_deg(bearing, isect.arms[b].bearing_deg).abs())
    })
}

pub(super) fn find(map: &Map, route: &Route) -> (Vec<Passage>, Vec<Turn>) {
    let n = route.points_enu.len();
    let isect_of = |i: usize| route.nodes[i].and_then(|node| map.intersection_of_node(node));
    let mut passages = Vec::new();
    let mut i = 0;
    while i < n {
        let Some(k) = isect_of(i) else {
            i += 1;
            continue;
        };
        let isect = &map.intersections[k];
        // The run of vertices in this intersection: its nodes, and vertices
        // between them (inside its polygon or not), within 40 m.
        let mut j = i;
        let mut look = i + 1;
        while look < n {
            if isect_of(look) == Some(k) {
                j = look;
                look += 1;
                continue;
            }
            // Inside its polygon, or on the way to another of its nodes
            // (the carriageway between a consolidated junction's parts).
            let p = route.points_enu[look];
            let inside = geo::Contains::contains(&isect.polygon, &geo::Point::new(p.x, p.y));
            let within = |m: usize| route.cum_m[m] - route.cum_m[j] < 40.0;
            let rejoins = || {
                (look + 1..n)
                    .take_while(|&m| within(m))
                    .any(|m| isect_of(m) == Some(k))
            };
            if within(look) && (inside || rejoins()) {
                look += 1;
                continue;
            }
            break;
        }
        // Arms in and out.
        let in_arm = if i > 0 {
            let by_edge = match (route.nodes[i], route.nodes[i - 1]) {
                (Some(inside), Some(outside)) => isect.arm_of_exit(inside, outside),
                _ => None,
            };
            by_edge.or_else(|| {
                let from = route.point_at(route.cum_m[i] - HEADING_SAMPLE_M);
                nearest_arm(isect, bearing_deg(from - route.points_enu[i]))
            })
        } else {
            None
        };
        let out_arm = if j + 1 < n {
            let by_edge = match (route.nodes[j], route.nodes[j + 1]) {
                (Some(inside), Some(outside)) => isect.arm_of_exit(inside, outside),
                _ => None,
            };
            by_edge.or_else(|| {
                let to = route.point_at(route.cum_m[j] + HEADING_SAMPLE_M);
                nearest_arm(isect, bearing_deg(to - route.points_enu[j]))
            })
        } else {
            None
        };
        // Where along the route the centre is passed; where the route turns
        // at one of the passage's vertices (by 30 degrees or more over 5 m
        // either side), there: a consolidated junction's centre can lie
        // tens of metres past the corner the wearer turns at.
        let from_m = route.cum_m[i.saturating_sub(1)];
        let to_m = route.cum_m[(j + 1).min(n - 1)];
        let corner = (i.max(1)..=j.min(n.saturating_sub(2)))
            .map(|k| {
                let (p, s) = (route.points_enu[k], route.cum_m[k]);
                let h_in = bearing_deg(p - route.point_at(s - CORNER_SAMPLE_M));
                let h_out = bearing_deg(route.point_at(s + CORNER_SAMPLE_M) - p);
                (s, bearing_diff_deg(h_in, h_out).abs())
            })
            .filter(|(_, a)| *a >= CORNER_DEG)
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(s, _)| s);
        let distance_m = corner.unwrap_or_else(|| {
            route
                .project(isect.centre_enu, from_m, to_m)
                .map_or(route.cum_m[i], |p| p.0)
        });
        // The route's own heading in and out of the passage; where it
        // turns at a corner, in and out of the corner: a passage through a
        // square can turn right at its corner and left again 35 m on,
        // straight on as a whole but a right turn where the walker turns.
        let walked = (i > 0 && j + 1 < n).then(|| {
            let (from, to) = match corner {
                Some(c) => (c, c),
                None => (route.cum_m[i], route.cum_m[j]),
            };
            let before = route.point_at(from - HEADING_SAMPLE_M);
            let after = route.point_at(to + HEADING_SAMPLE_M);
            let h_in = bearing_deg(route.point_at(from) - before);
            (
                h_in,
                bearing_diff_deg(h_in, bearing_deg(after - route.point_at(to))),
            )
        });
        let (angle_deg, is_turn) = match (in_arm, out_arm) {
            (Some(a), Some(b)) => {
                let mut heading_in = isect.arms[a].bearing_deg + 180.0;
                let mut angle = bearing_diff_deg(heading_in, isect.arms[b].bearing_deg);
                if let Some((h_in, walked)) = walked {
                    if bearing_diff_deg(walked, angle).abs() > ARMS_AGREE_DEG {
                        heading_in = h_in;
                        angle = walked;
                    }
                }
                let straight = TurnClass::of_angle(angle) == TurnClass::Straight;
                let rival = (0..isect.arms.len()).any(|c| {
                    c != a
                        && c != b
                        && bearing_diff_deg(heading_in, isect.arms[c].bearing_deg).abs()
                            < NEARLY_STRAIGHT_DEG
                });
                (angle, !straight || rival)
            }
            _ => (0.0, false),
        };
        passages.push(Passage {
            intersection: k,
            in_arm,
            out_arm,
            distance_m,
            angle_deg,
            is_turn: is_turn && distance_m >= ENDS_M && route.length_m() - distance_m >= ENDS_M,
        });
        i = j + 1;
    }
    let turns = passages
        .iter()
        .enumerate()
        .filter(|(_, p)| p.is_turn)
        .filter_map(|(pi, p)| {
            let isect = &map.intersections[p.intersection];
            let out = p.out_arm?;
            Some(Turn {
                passage: pi,
                intersection: p.intersection,
                at_enu: isect.centre_enu,
                distance_m: p.distance_m,
                in_arm: p.in_arm,
                out_arm: out,
                angle_deg: p.angle_deg,
                class: TurnClass::of_angle(p.angle_deg),
                out_arm_bearing_deg: isect.arms[out].bearing_deg,
            })
        })
        .collect();
    (passages, turns)
}
