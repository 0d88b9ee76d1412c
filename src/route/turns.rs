//! Passages through intersections and the turns among them.
//!
//! A passage is a run of route vertices on the graph nodes of one
//! intersection. The arm it comes in by is the arm whose exit edges hold the
//! edge it arrives along (else the arm nearest in bearing to where it comes
//! from); likewise the arm it leaves by. Going straight through is not a
//! turn unless another arm is nearly straight too (within 35 degrees of
//! straight on), where the wearer needs telling which.

use super::{Passage, Route, Turn, TurnClass};
use crate::frame::{bearing_deg, bearing_diff_deg};
use crate::map::{Intersection, Map};

/// Another arm this close to straight on makes going straight a turn.
const NEARLY_STRAIGHT_DEG: f64 = 35.0;
/// How far along the route its heading in and out is measured.
const HEADING_SAMPLE_M: f64 = 12.0;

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
        // between them inside its polygon.
        let mut j = i;
        let mut look = i + 1;
        while look < n {
            if isect_of(look) == Some(k) {
                j = look;
                look += 1;
                continue;
            }
            let p = route.points_enu[look];
            let inside = geo::Contains::contains(&isect.polygon, &geo::Point::new(p.x, p.y));
            if inside && route.cum_m[look] - route.cum_m[j] < 40.0 {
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
        // Where along the route the centre is passed.
        let from_m = route.cum_m[i.saturating_sub(1)];
        let to_m = route.cum_m[(j + 1).min(n - 1)];
        let distance_m = route
            .project(isect.centre_enu, from_m, to_m)
            .map_or(route.cum_m[i], |p| p.0);
        let (angle_deg, is_turn) = match (in_arm, out_arm) {
            (Some(a), Some(b)) => {
                let heading_in = isect.arms[a].bearing_deg + 180.0;
                let angle = bearing_diff_deg(heading_in, isect.arms[b].bearing_deg);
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
            is_turn,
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
