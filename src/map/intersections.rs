//! Intersections: consolidated junctions with a paved-area polygon and arms.
//!
//! Takes the walkable [`Street`]s and their [`StreetGraph`], gives
//! [`Intersection`]s: each a set of OSM junction nodes consolidated into
//! one place, its centre, a polygon for the paved junction area, and its
//! [`Arm`]s, the streets leaving it with their bearing, name, width and
//! mouth (the "gap" a turn arrow sits in); and the [`RoadJunction`]s, paved
//! junctions no walker turns at.
//!
//! The rule, chosen after looking at central Helsinki, where sidewalks and
//! crossings are mapped as separate footways:
//! 1. A junction node is a graph node with three or more distinct
//!    neighbours.
//! 2. Junction nodes on roads are clustered: two nodes are linked when
//!    they are closer than the sum of their reaches (half the widest street
//!    at the node plus 4 m), nearest pairs first, and two clusters merge
//!    only while the union stays within a diameter of twice its widest
//!    street plus 25 m (25 to 50 m: a dual carriageway with its crossings).
//!    The diameter cap (complete linkage), unlike single linkage, cannot
//!    chain junctions along a street into one long "intersection".
//!    Junctions of footways only (sidewalk corners, the ends of crossings)
//!    then join the cluster of the nearest road junction within half that
//!    road's width plus 10 m; the remaining ones (paths in parks and
//!    courtyards) cluster among themselves the same way.
//! 3. A path that dead-ends within 12 m (a footway to a door) is no arm.
//!    The other paths leaving a cluster are followed for
//!    [`IntersectionOptions::arm_sample_m`] to get their direction; paths
//!    that come back into the cluster (a crossing via a kerb node, a
//!    sidewalk loop) are internal. Paths from different nodes within 25
//!    degrees of each other and side by side (a road, its sidewalks, the
//!    carriageways of a dual carriageway) are one arm; paths from one node
//!    are a fork and stay apart unless within 12 degrees of each other.
//! 4. A cluster with at least three arms is an intersection. A mid-block
//!    crossing (a road, two sidewalks and the crossing footway) has only two
//!    arms and is dropped, which removes most of the false junctions that
//!    separately mapped sidewalks create.
//!
//! The polygon is the paved junction area, made as osm2streets makes it
//! (measured against its polygons in `tests/integration/junctions.rs`): at
//! each junction node of the cluster, every way's carriageway
//! ([`Street::carriageway_m`]) with the sidewalks tagged on it
//! ([`Street::sidewalks_m`]: osm2streets paves them too, and a walker at
//! the junction stands on them) is cut back to where its edge crosses its
//! neighbours' plus [`IntersectionOptions::kerb_radius_m`], and the
//! outline runs round the cut ends through those corners
//! (`node_piece`); the cluster's polygon is the union of its nodes'
//! pieces, in several parts where they do not touch (the carriageways
//! between a dual carriageway's crossings are road, not junction).
//!
//! Which nodes give a piece follows what vehicle traffic does there
//! (`traffic_crosses`, a movement model with lanes on the side traffic
//! keeps to, [`DrivingSide`], which [`crate::map::Map::build`] reads from
//! the extract's dual carriageways, on the roads motor vehicles use
//! ([`crate::map::streets::carries_vehicles`]), less the movements the
//! node's [`TurnRestriction`]s forbid): where it crosses at some node, the
//! cluster is a road junction ([`JunctionKind::Roads`]) and only those
//! nodes give pieces; the forks, crossings and sidewalk corners about them
//! are road and sidewalk. A cluster whose roads only fork
//! ([`JunctionKind::Fork`]: a slip lane, a roundabout's ring) gets the
//! pieces of the nodes where they split or merge; one that only paths
//! meet ([`JunctionKind::Paths`]: footway junctions, a crossing with its
//! sidewalks) the pieces of its nodes on roads, or of all its nodes where
//! it has no road. Against osm2streets' own kinds, node by
//! node in its 15 cases (its one-node junctions that are junction nodes
//! of ours): at all 159 of its `Intersection`s of three or more roads we
//! find traffic crossing; where we find a fork, it says `Fork` 86 times,
//! `Connection` 11, `Intersection` never.
//! Each arm's mouth is where its ways are cut back.
//!
//! The roads a walker may not use are not in the graph, but their
//! carriageways are paved where they meet it: each node's ways include
//! them ([`super::streets::StreetGraph::closed_ways`]) for what traffic does
//! there and for the piece. A stretch tagged `junction=intersection` (the
//! carriageway between a dual carriageway's crossings, mapped as inside
//! the junction) with both ends in a cluster is its pavement too. A street
//! node where traffic crosses outside every intersection (a driveway's or
//! a private road's mouth, a junction with a road closed to walkers) is a
//! [`RoadJunction`] ([`find_road_junctions`]): paved, but no place a
//! walker turns.

use std::collections::HashMap;

use geo::{BooleanOps, Coord, LineString, MultiPolygon, Polygon};
use glam::DVec2;

use super::streets::{DrivingSide, Street, StreetGraph, TurnRestriction};
use crate::frame::bearing_deg;

/// Tuning of intersection consolidation.
#[derive(Debug, Clone, PartialEq)]
pub struct IntersectionOptions {
    /// Two junction nodes are linked when they are closer than the sum of
    /// their reaches: half the widest street at the node plus this.
    pub junction_reach_m: f64,
    /// The largest extent of one intersection is twice its widest street
    /// plus this, ...
    pub cluster_margin_m: f64,
    /// ... but at least this ...
    pub cluster_min_diameter_m: f64,
    /// ... and at most this.
    pub cluster_max_diameter_m: f64,
    /// A junction of footways only joins the intersection of the nearest
    /// road junction within half that road's width plus this.
    pub sidewalk_reach_m: f64,
    /// A path that dead-ends within this length (a footway to a door) is
    /// not an arm.
    pub min_arm_length_m: f64,
    /// How far paths are followed to find an arm's direction.
    pub arm_sample_m: f64,
    /// Paths leaving within this angle of each other ...
    pub arm_merge_angle_deg: f64,
    /// ... and at most this far apart side by side are one arm.
    pub arm_merge_offset_m: f64,
    /// How much farther each way is cut back than the corner where its
    /// kerb meets its neighbour's: the paved corner's rounding.
    pub kerb_radius_m: f64,
    /// Fewest arms an intersection has.
    pub min_arms: usize,
    /// Which side vehicles keep to, for telling a fork from a junction
    /// where traffic crosses. `None`: [`crate::map::Map::build`] reads it
    /// from the extract's dual carriageways
    /// ([`super::streets::driving_side_of`]), keeping right where it has
    /// none.
    pub driving_side: Option<DrivingSide>,
}

impl IntersectionOptions {
    /// The side traffic keeps to: as set, else right.
    fn side(&self) -> DrivingSide {
        self.driving_side.unwrap_or(DrivingSide::Right)
    }

    /// How far a node's ways are followed for their direction in its
    /// piece: the arms' sample, at most 8 m (a small roundabout's ring
    /// curves within a longer one).
    fn piece_sample_m(&self) -> f64 {
        self.arm_sample_m.min(8.0)
    }
}

/// What meets at an intersection, by the vehicle traffic through its
/// nodes (`traffic_crosses`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JunctionKind {
    /// Roads whose traffic crosses at a node: a road junction. Its polygon
    /// is the pavement of those nodes only.
    Roads,
    /// Carriageways that only split or merge (a slip lane, a dual
    /// carriageway's halves meeting): no traffic crosses.
    Fork,
    /// Walkers' paths: junctions of footways, or a crossing of one road
    /// with the sidewalks beside it.
    Paths,
}

impl JunctionKind {
    /// Its name in exports: `roads`, `fork` or `paths`.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Roads => "roads",
            Self::Fork => "fork",
            Self::Paths => "paths",
        }
    }
}

impl Default for IntersectionOptions {
    fn default() -> Self {
        Self {
            junction_reach_m: 4.0,
            cluster_margin_m: 25.0,
            cluster_min_diameter_m: 25.0,
            cluster_max_diameter_m: 50.0,
            min_arm_length_m: 12.0,
            sidewalk_reach_m: 10.0,
            arm_sample_m: 15.0,
            arm_merge_angle_deg: 25.0,
            arm_merge_offset_m: 20.0,
            kerb_radius_m: 0.5,
            min_arms: 3,
            driving_side: None,
        }
    }
}

/// One street leaving an intersection.
#[derive(Debug, Clone)]
pub struct Arm {
    /// Direction it leaves in, degrees clockwise from north.
    pub bearing_deg: f64,
    /// The street's name (roads' names win over footways').
    pub name: Option<String>,
    /// Its width in metres, sidewalks included where they are mapped.
    pub width_m: f64,
    /// Centre of the arm's mouth: where the street leaves the intersection
    /// polygon (ENU metres).
    pub mouth_enu: DVec2,
    /// Distance from the intersection centre to the mouth along the arm.
    pub trim_m: f64,
    /// The graph edges that leave the intersection through this arm, as
    /// `(node inside, node outside)`.
    pub exits: Vec<(u32, u32)>,
    /// Indices of the streets the arm is made of.
    pub streets: Vec<u32>,
}

impl Arm {
    /// Unit direction of the arm in ENU.
    pub fn dir_enu(&self) -> DVec2 {
        crate::frame::dir_from_bearing(self.bearing_deg)
    }

    /// The two ends of the mouth, left then right as seen looking out of the
    /// intersection along the arm.
    pub fn mouth_ends_enu(&self) -> (DVec2, DVec2) {
        let d = self.dir_enu();
        let left = DVec2::new(-d.y, d.x);
        (
            self.mouth_enu + left * (0.5 * self.width_m),
            self.mouth_enu - left * (0.5 * self.width_m),
        )
    }
}

/// A consolidated intersection.
#[derive(Debug, Clone)]
pub struct Intersection {
    /// Its index in [`crate::map::Map::intersections`].
    pub id: usize,
    /// OSM ids of its junction nodes, ascending.
    pub osm_node_ids: Vec<i64>,
    /// Graph indices of its junction nodes.
    pub nodes: Vec<u32>,
    /// Its centre (ENU metres).
    pub centre_enu: DVec2,
    /// Whether roads cross here, fork, or only paths meet.
    pub kind: JunctionKind,
    /// The paved junction area (ENU metres): at each junction node the
    /// ways' carriageways cut back to where their kerbs meet, joined by
    /// the carriageways between nodes where roads meet; one part for each
    /// set of nodes whose pavement touches (a dual carriageway's two
    /// crossings far apart are two parts).
    pub polygon: MultiPolygon<f64>,
    /// Its arms, by bearing ascending.
    pub arms: Vec<Arm>,
}

impl Intersection {
    /// The arm through which the graph edge `(inside, outside)` leaves.
    pub fn arm_of_exit(&self, inside: u32, outside: u32) -> Option<usize> {
        self.arms
            .iter()
            .position(|a| a.exits.contains(&(inside, outside)))
    }

    /// The names of the streets meeting here, distinct, in arm order.
    pub fn street_names(&self) -> Vec<&str> {
        let mut v: Vec<&str> = Vec::new();
        for a in &self.arms {
            if let Some(n) = a.name.as_deref() {
                if !v.contains(&n) {
                    v.push(n);
                }
            }
        }
        v
    }
}

/// A path leaving a cluster.
struct Exit {
    inside: u32,
    outside: u32,
    street: u32,
    start: DVec2,
    dir: DVec2,
}

/// Clustering of junction points (greedy complete linkage with a per-point
/// reach and a width-dependent diameter cap).
///
/// Pairs of points closer than the sum of their `reach` are taken nearest
/// first; the clusters of a pair merge when every point of the union is
/// within `cap(max width in the union)` of every other. Unlike single
/// linkage, this cannot chain points along a street into one long cluster.
/// Deterministic for a given input order.
fn complete_linkage(
    points: &[DVec2],
    reach: &[f64],
    width: &[f64],
    cap: &dyn Fn(f64) -> f64,
) -> Vec<Vec<usize>> {
    let n = points.len();
    let cell = 2.0 * reach.iter().copied().fold(1e-3, f64::max);
    let key = |p: DVec2| ((p.x / cell).floor() as i64, (p.y / cell).floor() as i64);
    let mut grid: HashMap<(i64, i64), Vec<usize>> = HashMap::new();
    for (i, p) in points.iter().enumerate() {
        grid.entry(key(*p)).or_default().push(i);
    }
    let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
    for (i, p) in points.iter().enumerate() {
        let (cx, cy) = key(*p);
        for dx in -1..=1 {
            for dy in -1..=1 {
                for &j in grid.get(&(cx + dx, cy + dy)).into_iter().flatten() {
                    let d = (points[j] - *p).length();
                    if j > i && d <= reach[i] + reach[j] {
                        pairs.push((d, i, j));
                    }
                }
            }
        }
    }
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    let mut cluster_of: Vec<usize> = (0..n).collect();
    let mut members: Vec<Vec<usize>> = (0..n).map(|i| vec![i]).collect();
    for (_, i, j) in pairs {
        let (a, b) = (cluster_of[i], cluster_of[j]);
        if a == b {
            continue;
        }
        let w = members[a]
            .iter()
            .chain(&members[b])
            .map(|&k| width[k])
            .fold(0.0, f64::max);
        let diameter = cap(w);
        let fits = members[a].iter().all(|&p| {
            members[b]
                .iter()
                .all(|&q| (points[p] - points[q]).length() <= diameter)
        });
        if !fits {
            continue;
        }
        let (keep, gone) = (a.min(b), a.max(b));
        let moved = std::mem::take(&mut members[gone]);
        for &m in &moved {
            cluster_of[m] = keep;
        }
        members[keep].extend(moved);
    }
    members.into_iter().filter(|m| !m.is_empty()).collect()
}

/// Follows a path from `inside` through `outside` for `sample_m` metres or
/// to the next junction. Returns the end point, or `None` if it comes back
/// into the cluster or dead-ends within `min_arm_m`.
fn follow(
    graph: &StreetGraph,
    inside: u32,
    outside: u32,
    in_cluster: &dyn Fn(u32) -> bool,
    is_junction: &dyn Fn(u32) -> bool,
    sample_m: f64,
    min_arm_m: f64,
) -> Option<DVec2> {
    let start = graph.pos(inside);
    let (mut prev, mut cur) = (inside, outside);
    let mut walked = (graph.pos(cur) - start).length();
    let mut steps = 0;
    loop {
        if in_cluster(cur) {
            return None;
        }
        if walked >= sample_m || is_junction(cur) || steps > 1000 {
            return Some(graph.pos(cur));
        }
        let next = graph.neighbours(cur).into_iter().find(|&m| m != prev);
        let Some(next) = next else {
            return (walked >= min_arm_m).then(|| graph.pos(cur));
        };
        let seg = (graph.pos(next) - graph.pos(cur)).length();
        if walked + seg > sample_m && seg > 0.0 {
            // Stop inside this segment, exactly at sample_m; but a path that
            // comes back into the cluster within it is still internal.
            if in_cluster(next) {
                return None;
            }
            let t = (sample_m - walked) / seg;
            return Some(graph.pos(cur).lerp(graph.pos(next), t));
        }
        walked += seg;
        prev = cur;
        cur = next;
        steps += 1;
    }
}

/// The width of the widest street at a node.
fn widest_at(streets: &[Street], graph: &StreetGraph, n: u32) -> f64 {
    graph.adjacency[n as usize]
        .iter()
        .map(|&e| streets[graph.edges[e as usize].street as usize].width_m)
        .fold(0.0, f64::max)
}

/// The first distance `t >= 0` at which the ray `origin + t dir` crosses
/// the outline of one of the polygon's parts (0 for an origin on it).
fn ray_exit(poly: &MultiPolygon<f64>, origin: DVec2, dir: DVec2) -> Option<f64> {
    let mut best: Option<f64> = None;
    let rings = poly
        .0
        .iter()
        .flat_map(|p| std::iter::once(p.exterior()).chain(p.interiors()));
    for line in rings.flat_map(|r| r.lines()) {
        let a = DVec2::new(line.start.x, line.start.y);
        let e = DVec2::new(line.end.x, line.end.y) - a;
        let denom = dir.perp_dot(e);
        if denom.abs() < 1e-12 {
            continue;
        }
        let w = a - origin;
        let t = w.perp_dot(e) / denom;
        let u = w.perp_dot(dir) / denom;
        if (-1e-9..=1.0 + 1e-9).contains(&u) && t >= -1e-6 && best.is_none_or(|x| t < x) {
            best = Some(t.max(0.0));
        }
    }
    best
}

/// The point of the polygon's outlines nearest `p`.
fn nearest_on_outline(poly: &MultiPolygon<f64>, p: DVec2) -> Option<DVec2> {
    use geo::{Closest, ClosestPoint};
    let outlines: geo::MultiLineString<f64> = poly
        .0
        .iter()
        .flat_map(|part| std::iter::once(part.exterior()).chain(part.interiors()))
        .cloned()
        .collect();
    match outlines.closest_point(&geo::Point::new(p.x, p.y)) {
        Closest::Intersection(q) | Closest::SinglePoint(q) => Some(DVec2::new(q.x(), q.y())),
        Closest::Indeterminate => None,
    }
}

/// A way leaving a junction node: the neighbour it goes to (none for a
/// road closed to walkers), its direction (to where it is `sample_m`
/// along, or its next junction) and half its width.
struct Spoke {
    to: Option<u32>,
    /// The OSM way it is on (for turn restrictions).
    way: i64,
    dir: DVec2,
    /// From its centre line to its pavement's edge on its left and on its
    /// right, looking out from the node along `dir`, metres: half its
    /// carriageway plus the sidewalk tagged on that side.
    left_m: f64,
    right_m: f64,
    /// A road's that motor vehicles drive on
    /// ([`crate::map::streets::carries_vehicles`]), not a path's.
    road: bool,
    /// Vehicles' way along it: 1 leaving the node, -1 coming to it, 0
    /// both.
    flow: i8,
}

/// Whether vehicle traffic crosses at a node with the roads among
/// `spokes` (counter-clockwise), keeping to `side`, making no movement
/// the node's turn `restrictions` forbid.
///
/// Each road meets the node's boundary where its lanes end: a two-way road
/// with its inbound lane on the side traffic keeps to and its outbound
/// lane beside it, a one-way road with one of them. A movement is a chord
/// from a road's inbound end to another road's outbound end (no U-turns);
/// two movements cross when their four ends interleave round the
/// boundary. Movements sharing an end diverge or merge: a fork. So two
/// roads never cross (a road passing a crossing or a footway), three
/// two-way roads always do (a T: the turn across the oncoming lane), and a
/// carriageway splitting into two one-way halves does not. A turn
/// restriction takes its movements away: a dual carriageway's end where
/// the U-turn between its halves is signed off is a fork.
fn traffic_crosses(spokes: &[Spoke], side: DrivingSide, restrictions: &[TurnRestriction]) -> bool {
    // Lane ends round the boundary: (angle, is inbound, road index).
    let keep = match side {
        DrivingSide::Right => 1.0,
        DrivingSide::Left => -1.0,
    };
    let mut ends: Vec<(f64, bool, usize)> = Vec::new();
    let roads: Vec<&Spoke> = spokes.iter().filter(|s| s.road).collect();
    for (r, s) in roads.iter().enumerate() {
        let angle = s.dir.y.atan2(s.dir.x);
        // Traffic coming in keeps to its side: to the counter-clockwise
        // side of the road's outward direction when keeping right.
        if s.flow <= 0 {
            ends.push((angle + keep * 1e-3, true, r));
        }
        if s.flow >= 0 {
            ends.push((angle - keep * 1e-3, false, r));
        }
    }
    ends.sort_by(|a, b| a.0.total_cmp(&b.0));
    let pos = |inbound: bool, r: usize| ends.iter().position(|e| e.1 == inbound && e.2 == r);
    let mut chords: Vec<(usize, usize)> = Vec::new();
    for a in 0..roads.len() {
        for b in 0..roads.len() {
            if a == b
                || restrictions
                    .iter()
                    .any(|r| r.forbids(roads[a].way, roads[b].way))
            {
                continue;
            }
            if let (Some(i), Some(o)) = (pos(true, a), pos(false, b)) {
                chords.push((i.min(o), i.max(o)));
            }
        }
    }
    let inside = |x: usize, c: (usize, usize)| c.0 < x && x < c.1;
    chords.iter().enumerate().any(|(k, &a)| {
        chords[k + 1..].iter().any(|&b| {
            let shared = a.0 == b.0 || a.0 == b.1 || a.1 == b.0 || a.1 == b.1;
            !shared && (inside(b.0, a) != inside(b.1, a))
        })
    })
}

/// What vehicle traffic does at a junction node.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Traffic {
    /// Movements cross ([`traffic_crosses`]).
    Crosses,
    /// Three or more roads that only split or merge.
    Forks,
    /// Two roads or fewer: a road passing a crossing or a footway, or
    /// paths only.
    Passes,
}

/// What vehicle traffic does at node `n`, by its ways' first metres (a
/// small roundabout's ring curves within a longer sample), the roads
/// closed to walkers that meet there among them.
fn traffic_at(streets: &[Street], graph: &StreetGraph, n: u32, side: DrivingSide) -> Traffic {
    let first = spokes_at(streets, graph, n, 2.0);
    let restrictions = graph.restrictions.get(&n).map(Vec::as_slice).unwrap_or(&[]);
    if traffic_crosses(&first, side, restrictions) {
        Traffic::Crosses
    } else if first.iter().filter(|s| s.road).count() >= 3 {
        Traffic::Forks
    } else {
        Traffic::Passes
    }
}

/// The ways leaving node `n`, one per neighbour (the widest),
/// counter-clockwise from east.
fn spokes_at(streets: &[Street], graph: &StreetGraph, n: u32, sample_m: f64) -> Vec<Spoke> {
    let origin = graph.pos(n);
    let mut out: Vec<Spoke> = Vec::new();
    for &e in &graph.adjacency[n as usize] {
        let edge = graph.edges[e as usize];
        let street = &streets[edge.street as usize];
        let v = edge.other(n);
        if v == n {
            continue;
        }
        // Along the way through nodes of degree two, for the direction.
        let (mut prev, mut cur) = (n, v);
        let mut end = graph.pos(v);
        let mut walked = (end - origin).length();
        for _ in 0..50 {
            if walked >= sample_m || graph.neighbours(cur).len() != 2 {
                break;
            }
            let Some(next) = graph.neighbours(cur).into_iter().find(|&m| m != prev) else {
                break;
            };
            let seg = (graph.pos(next) - graph.pos(cur)).length();
            if walked + seg > sample_m && seg > 0.0 {
                end = graph
                    .pos(cur)
                    .lerp(graph.pos(next), (sample_m - walked) / seg);
                break;
            }
            walked += seg;
            end = graph.pos(next);
            (prev, cur) = (cur, next);
        }
        let Some(dir) = (end - origin).try_normalize() else {
            continue;
        };
        let along = if edge.a == n { 1 } else { -1 };
        let (left_m, right_m) = sides_m(street.carriageway_m, street.sidewalks_m, along > 0);
        match out.iter_mut().find(|s| s.to == Some(v)) {
            Some(s) if s.left_m + s.right_m < left_m + right_m => {
                (s.left_m, s.right_m) = (left_m, right_m);
                s.way = street.osm_id;
            }
            Some(_) => {}
            None => out.push(Spoke {
                to: Some(v),
                way: street.osm_id,
                dir,
                left_m,
                right_m,
                road: street.carries_vehicles,
                flow: street.oneway * along,
            }),
        }
    }
    // The roads closed to walkers that meet here, each way along them.
    for &(w, k) in graph.closed_at.get(&n).map(Vec::as_slice).unwrap_or(&[]) {
        let way = &graph.closed_ways[w as usize];
        for forward in [true, false] {
            let Some(dir) = along(&way.points_enu, k as usize, forward, sample_m)
                .and_then(|end| (end - origin).try_normalize())
            else {
                continue;
            };
            let (left_m, right_m) = sides_m(way.carriageway_m, way.sidewalks_m, forward);
            out.push(Spoke {
                to: None,
                way: way.osm_id,
                dir,
                left_m,
                right_m,
                road: way.carries_vehicles,
                flow: way.oneway * if forward { 1 } else { -1 },
            });
        }
    }
    out.sort_by(|a, b| a.dir.y.atan2(a.dir.x).total_cmp(&b.dir.y.atan2(b.dir.x)));
    out
}

/// A way's pavement on its left and right, looking out from a node along
/// it (`forward`: the way's own direction), metres: half the carriageway
/// plus the sidewalk tagged on that side (`sidewalks_m`: the way's left and
/// right).
fn sides_m(carriageway_m: f64, sidewalks_m: [f64; 2], forward: bool) -> (f64, f64) {
    let half = 0.5 * carriageway_m;
    let [left, right] = sidewalks_m;
    if forward {
        (half + left, half + right)
    } else {
        (half + right, half + left)
    }
}

/// The point `sample_m` along a polyline from its point `k`, forward or
/// backward (its end if nearer); `None` at that end already.
fn along(points: &[DVec2], k: usize, forward: bool, sample_m: f64) -> Option<DVec2> {
    let next = |i: usize| {
        if forward {
            i.checked_add(1).filter(|&j| j < points.len())
        } else {
            i.checked_sub(1)
        }
    };
    let (mut cur, mut walked) = (k, 0.0);
    let mut end = None;
    while let Some(j) = next(cur) {
        let (a, b) = (points[cur], points[j]);
        let seg = (b - a).length();
        if walked + seg >= sample_m && seg > 0.0 {
            return Some(a.lerp(b, (sample_m - walked) / seg));
        }
        walked += seg;
        end = Some(b);
        cur = j;
    }
    end
}

/// The paved area at one junction node (at `pos`) of the ways in `spokes`
/// (counter-clockwise), and how far each way is cut back from the node.
///
/// Between each way and the next counter-clockwise, the first's left edge
/// (its kerb, or its tagged sidewalk's outer edge) meets the second's right
/// edge at a corner; each way is cut back to the farther of its two
/// corners (measured along it) plus the kerb radius, at least 1 m and at
/// most 2.5 times the widths of those two sides together (ways nearly
/// parallel meet far out). Ways more than 170 degrees apart have no corner
/// between them: the kerb runs straight on, and round the node where they
/// are more than 180 degrees apart.
/// The outline runs round the cut ends through the corners.
fn node_piece(
    pos: DVec2,
    spokes: &[Spoke],
    options: &IntersectionOptions,
) -> Option<(MultiPolygon<f64>, Vec<f64>)> {
    let k = spokes.len();
    if k < 2 {
        return None;
    }
    let cross = |a: DVec2, b: DVec2| a.perp_dot(b);
    let mut trims = vec![0.0f64; k];
    let mut corners: Vec<Option<DVec2>> = vec![None; k];
    let mut reflex = vec![false; k];
    for i in 0..k {
        let j = (i + 1) % k;
        let (a, b) = (&spokes[i], &spokes[j]);
        let gap =
            (b.dir.y.atan2(b.dir.x) - a.dir.y.atan2(a.dir.x)).rem_euclid(std::f64::consts::TAU);
        let gap = if k == 1 || gap == 0.0 {
            std::f64::consts::TAU
        } else {
            gap
        };
        if gap > 170f64.to_radians() {
            // No corner: the kerbs run on past the node, round it where
            // the gap is wider than a straight line.
            reflex[i] = gap > std::f64::consts::PI;
            continue;
        }
        let (la, lb) = (a.dir.perp(), b.dir.perp());
        // a.dir t + la wa = b.dir s - lb wb.
        let r = -lb * b.right_m - la * a.left_m;
        let det = cross(a.dir, -b.dir);
        if det.abs() < 1e-9 {
            continue;
        }
        let t = cross(r, -b.dir) / det;
        let s = cross(a.dir, r) / det;
        let cap = 2.5 * (a.left_m + b.right_m);
        trims[i] = trims[i].max(t.clamp(0.0, cap));
        trims[j] = trims[j].max(s.clamp(0.0, cap));
        if (0.0..=cap).contains(&t) && (0.0..=cap).contains(&s) {
            corners[i] = Some(pos + a.dir * t + la * a.left_m);
        }
    }
    let trims: Vec<f64> = trims
        .into_iter()
        .map(|t| (t + options.kerb_radius_m).max(1.0))
        .collect();
    let mut ring: Vec<Coord<f64>> = Vec::with_capacity(3 * k + 1);
    let mut push = |p: DVec2| ring.push(Coord { x: p.x, y: p.y });
    for i in 0..k {
        let s = &spokes[i];
        let end = pos + s.dir * trims[i];
        push(end - s.dir.perp() * s.right_m);
        push(end + s.dir.perp() * s.left_m);
        if let Some(c) = corners[i] {
            push(c);
        }
        if reflex[i] {
            let next = &spokes[(i + 1) % k];
            push(pos + s.dir.perp() * s.left_m);
            push(pos - next.dir.perp() * next.right_m);
        }
    }
    ring.push(ring[0]);
    // The union resolves an outline that crosses itself (a way whose end
    // reaches over its neighbour's).
    let piece = MultiPolygon::new(vec![]).union(&Polygon::new(LineString::new(ring), vec![]));
    Some((piece, trims))
}

/// Whether a road (not only footways) meets at node `n`.
fn on_road(streets: &[Street], graph: &StreetGraph, n: u32) -> bool {
    graph.adjacency[n as usize]
        .iter()
        .any(|&e| !streets[graph.edges[e as usize].street as usize].is_footway)
}

/// Finds the intersections of a street graph.
pub fn find_intersections(
    streets: &[Street],
    graph: &StreetGraph,
    options: &IntersectionOptions,
) -> Vec<Intersection> {
    let degree: Vec<usize> = (0..graph.nodes.len() as u32)
        .map(|n| graph.neighbours(n).len())
        .collect();
    let junctions: Vec<u32> = (0..graph.nodes.len() as u32)
        .filter(|&n| degree[n as usize] >= 3)
        .collect();
    // Stage 1: junctions on roads cluster among themselves.
    let on_road = |n: u32| on_road(streets, graph, n);
    let (road, foot): (Vec<u32>, Vec<u32>) = junctions.iter().partition(|&&n| on_road(n));
    let cap = |w: f64| {
        (2.0 * w + options.cluster_margin_m).clamp(
            options.cluster_min_diameter_m,
            options.cluster_max_diameter_m,
        )
    };
    let cluster_nodes = |nodes: &[u32]| -> Vec<Vec<u32>> {
        let pts: Vec<DVec2> = nodes.iter().map(|&n| graph.pos(n)).collect();
        let widths: Vec<f64> = nodes
            .iter()
            .map(|&n| widest_at(streets, graph, n))
            .collect();
        let reach: Vec<f64> = widths
            .iter()
            .map(|w| 0.5 * w + options.junction_reach_m)
            .collect();
        complete_linkage(&pts, &reach, &widths, &cap)
            .into_iter()
            .map(|c| c.into_iter().map(|i| nodes[i]).collect())
            .collect()
    };
    let mut clusters = cluster_nodes(&road);
    // Stage 2: footway junctions (sidewalk corners, crossing ends) join the
    // road cluster of the nearest road junction within its reach.
    let mut cluster_of_road: HashMap<u32, usize> = HashMap::new();
    for (ci, c) in clusters.iter().enumerate() {
        for &n in c {
            cluster_of_road.insert(n, ci);
        }
    }
    let mut loose = Vec::new();
    for &f in &foot {
        let p = graph.pos(f);
        let nearest = road
            .iter()
            .map(|&r| (r, (graph.pos(r) - p).length()))
            .filter(|&(r, d)| d <= 0.5 * widest_at(streets, graph, r) + options.sidewalk_reach_m)
            .min_by(|a, b| a.1.total_cmp(&b.1));
        match nearest {
            Some((r, _)) => clusters[cluster_of_road[&r]].push(f),
            None => loose.push(f),
        }
    }
    // Stage 3: the other footway junctions cluster among themselves.
    clusters.extend(cluster_nodes(&loose));
    for c in clusters.iter_mut() {
        c.sort_by_key(|&n| graph.nodes[n as usize].osm_id);
    }
    clusters.sort_by_key(|c| graph.nodes[c[0] as usize].osm_id);

    let is_junction = |n: u32| degree[n as usize] >= 3;
    let side = options.side();
    let mut out = Vec::new();
    for cluster in clusters {
        if let Some(mut isect) = build_one(streets, graph, &cluster, &is_junction, side, options) {
            isect.id = out.len();
            out.push(isect);
        }
    }
    out
}

/// A paved junction of roads that is no walker's [`Intersection`]: a
/// street node where vehicle traffic crosses (`traffic_crosses`) outside
/// every intersection. A driveway's or a private road's mouth on a street,
/// a junction with a road closed to walkers, a junction whose ways give
/// fewer than [`IntersectionOptions::min_arms`] arms: paved as a junction,
/// but no place a walker turns.
#[derive(Debug, Clone)]
pub struct RoadJunction {
    /// The OSM node.
    pub osm_node_id: i64,
    /// Its graph node.
    pub node: u32,
    /// Its position, ENU metres.
    pub pos_enu: DVec2,
    /// Its paved area, ENU metres (made as an intersection's node pieces
    /// are).
    pub polygon: MultiPolygon<f64>,
}

/// Finds the paved road junctions outside `intersections` (see
/// [`RoadJunction`]).
pub fn find_road_junctions(
    streets: &[Street],
    graph: &StreetGraph,
    intersections: &[Intersection],
    options: &IntersectionOptions,
) -> Vec<RoadJunction> {
    let taken: std::collections::HashSet<u32> = intersections
        .iter()
        .flat_map(|i| i.nodes.iter().copied())
        .collect();
    let (side, sample) = (options.side(), options.piece_sample_m());
    let mut out = Vec::new();
    for n in 0..graph.nodes.len() as u32 {
        // Fewer than three ways cannot cross.
        let ways = graph.adjacency[n as usize].len() + graph.closed_roads(n);
        if ways < 3 || taken.contains(&n) || traffic_at(streets, graph, n, side) != Traffic::Crosses
        {
            continue;
        }
        let spokes = spokes_at(streets, graph, n, sample);
        let Some((polygon, _)) = node_piece(graph.pos(n), &spokes, options) else {
            continue;
        };
        out.push(RoadJunction {
            osm_node_id: graph.nodes[n as usize].osm_id,
            node: n,
            pos_enu: graph.pos(n),
            polygon,
        });
    }
    out
}

fn build_one(
    streets: &[Street],
    graph: &StreetGraph,
    cluster: &[u32],
    is_junction: &dyn Fn(u32) -> bool,
    side: DrivingSide,
    options: &IntersectionOptions,
) -> Option<Intersection> {
    let in_cluster = |n: u32| cluster.contains(&n);
    let exits = cluster_exits(graph, cluster, &in_cluster, is_junction, options);
    if exits.len() < options.min_arms {
        return None;
    }
    let group = group_exits(&exits, options);
    let mut groups: Vec<usize> = group.clone();
    groups.sort_unstable();
    groups.dedup();
    if groups.len() < options.min_arms {
        return None;
    }
    let centre = cluster_centre(streets, graph, cluster);
    let drafts = arm_drafts(streets, &exits, &group, &groups, centre);
    let (kind, polygon, ends) = pavement(streets, graph, cluster, is_junction, side, options);
    if polygon.0.is_empty() {
        return None;
    }
    let arms = drafts
        .into_iter()
        .map(|a| a.into_arm(graph, &polygon, &ends, centre))
        .collect();
    let mut osm_node_ids: Vec<i64> = cluster
        .iter()
        .map(|&n| graph.nodes[n as usize].osm_id)
        .collect();
    osm_node_ids.sort_unstable();
    Some(Intersection {
        id: 0,
        osm_node_ids,
        nodes: cluster.to_vec(),
        centre_enu: centre,
        kind,
        polygon,
        arms,
    })
}

/// The ways leaving a cluster of nodes, each followed out to where it
/// gives its direction (`follow`).
fn cluster_exits(
    graph: &StreetGraph,
    cluster: &[u32],
    in_cluster: &dyn Fn(u32) -> bool,
    is_junction: &dyn Fn(u32) -> bool,
    options: &IntersectionOptions,
) -> Vec<Exit> {
    let mut exits = Vec::new();
    for &u in cluster {
        for &e in &graph.adjacency[u as usize] {
            let edge = graph.edges[e as usize];
            let v = edge.other(u);
            if in_cluster(v) || exits.iter().any(|x: &Exit| x.inside == u && x.outside == v) {
                continue;
            }
            let Some(end) = follow(
                graph,
                u,
                v,
                in_cluster,
                is_junction,
                options.arm_sample_m,
                options.min_arm_length_m,
            ) else {
                continue;
            };
            let start = graph.pos(u);
            let d = end - start;
            if d.length() < 1e-6 {
                continue;
            }
            exits.push(Exit {
                inside: u,
                outside: v,
                street: edge.street,
                start,
                dir: d.normalize(),
            });
        }
    }
    exits
}

/// The exits grouped into arms: each exit's group, the lowest index of
/// the exits it merges with (side by side, leaving within the merge
/// angle).
fn group_exits(exits: &[Exit], options: &IntersectionOptions) -> Vec<usize> {
    let n = exits.len();
    let mut group: Vec<usize> = (0..n).collect();
    let cos_max = options.arm_merge_angle_deg.to_radians().cos();
    let cos_fork = 12f64.to_radians().cos();
    for i in 0..n {
        for j in i + 1..n {
            let (a, b) = (&exits[i], &exits[j]);
            // Paths from one node are a fork unless they leave within 12
            // degrees of each other; paths from different nodes merge
            // within 25 degrees when side by side.
            let limit = if a.inside == b.inside {
                cos_fork
            } else {
                cos_max
            };
            if a.dir.dot(b.dir) < limit {
                continue;
            }
            let mean = (a.dir + b.dir).normalize();
            let offset = (b.start - a.start).perp_dot(mean).abs();
            if offset <= options.arm_merge_offset_m {
                let (gi, gj) = (group[i], group[j]);
                let (lo, hi) = (gi.min(gj), gi.max(gj));
                for g in group.iter_mut() {
                    if *g == hi {
                        *g = lo;
                    }
                }
            }
        }
    }
    group
}

/// The centre of a cluster: the mean of its nodes on roads (the widest
/// class present).
fn cluster_centre(streets: &[Street], graph: &StreetGraph, cluster: &[u32]) -> DVec2 {
    let node_width = |n: u32| widest_at(streets, graph, n);
    let max_w = cluster.iter().map(|&n| node_width(n)).fold(0.0, f64::max);
    let core: Vec<DVec2> = cluster
        .iter()
        .filter(|&&n| node_width(n) >= 0.5 * max_w)
        .map(|&n| graph.pos(n))
        .collect();
    core.iter().copied().sum::<DVec2>() / core.len().max(1) as f64
}

/// An arm before its mouth is known.
struct ArmDraft {
    dir: DVec2,
    half_width: f64,
    name: Option<String>,
    exits: Vec<(u32, u32)>,
    streets: Vec<u32>,
}

/// Each group of exits as an arm's draft: its direction (its roads'
/// where it has roads), width about the centre, name, exits and streets,
/// in bearing order.
fn arm_drafts(
    streets: &[Street],
    exits: &[Exit],
    group: &[usize],
    groups: &[usize],
    centre: DVec2,
) -> Vec<ArmDraft> {
    let n = exits.len();
    let mut drafts: Vec<ArmDraft> = Vec::new();
    for &g in groups {
        let members: Vec<&Exit> = (0..n)
            .filter(|&i| group[i] == g)
            .map(|i| &exits[i])
            .collect();
        let roads: Vec<&&Exit> = members
            .iter()
            .filter(|x| !streets[x.street as usize].is_footway)
            .collect();
        let dir_sum: DVec2 = if roads.is_empty() {
            members.iter().map(|x| x.dir).sum()
        } else {
            roads.iter().map(|x| x.dir).sum()
        };
        let dir = dir_sum.try_normalize().unwrap_or(members[0].dir);
        let left = DVec2::new(-dir.y, dir.x);
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for x in &members {
            let o = (x.start - centre).dot(left);
            let w = 0.5 * streets[x.street as usize].width_m;
            lo = lo.min(o - w);
            hi = hi.max(o + w);
        }
        let name = roads
            .iter()
            .map(|x| &**x)
            .chain(members.iter())
            .find_map(|x| streets[x.street as usize].name.clone());
        let mut street_ids: Vec<u32> = members.iter().map(|x| x.street).collect();
        street_ids.sort_unstable();
        street_ids.dedup();
        drafts.push(ArmDraft {
            dir,
            half_width: 0.5 * (hi - lo),
            name,
            exits: members.iter().map(|x| (x.inside, x.outside)).collect(),
            streets: street_ids,
        });
    }
    drafts.sort_by(|a, b| bearing_deg(a.dir).total_cmp(&bearing_deg(b.dir)));

    drafts
}

/// The paved area of a cluster: at each junction node, the roads cut
/// back to where their kerbs meet their neighbours' (as osm2streets trims
/// roads), and the stretches tagged as inside the junction. Gives the
/// junction's kind, the polygon, and where each way `(node, next node)`
/// was cut (its point and direction).
#[allow(clippy::type_complexity)]
fn pavement(
    streets: &[Street],
    graph: &StreetGraph,
    cluster: &[u32],
    is_junction: &dyn Fn(u32) -> bool,
    side: DrivingSide,
    options: &IntersectionOptions,
) -> (
    JunctionKind,
    MultiPolygon<f64>,
    HashMap<(u32, u32), (DVec2, DVec2)>,
) {
    let in_cluster = |n: u32| cluster.contains(&n);
    // The paved area: at each junction node, the roads cut back to where
    // their kerbs meet their neighbours' (as osm2streets trims roads), and
    // the carriageways between the cluster's nodes. Where the cluster has
    // roads, only roads count: the sidewalks and crossings mapped beside
    // them are not the junction's pavement.
    // Each junction node's pavement, of all the ways meeting there (a
    // footway at its own width). A consolidated junction's nodes far apart
    // give separate parts: the carriageways between them are road, not
    // junction (as osm2streets, which cuts roads at each node, has it).
    let mut ends: HashMap<(u32, u32), (DVec2, DVec2)> = HashMap::new();
    let mut shape = MultiPolygon::new(vec![]);
    // Where roads meet in the cluster, the nodes of footways alone
    // (sidewalk corners, a square's paths) are no part of its pavement:
    // a patchwork of path crossings is not the junction a walker sees.
    let on_road = |n: u32| on_road(streets, graph, n);
    let has_road = cluster.iter().any(|&n| is_junction(n) && on_road(n));
    let sample = options.piece_sample_m();
    // Each junction node's ways (the roads closed to walkers that meet
    // there among them), and what vehicle traffic does there.
    let nodes: Vec<(u32, Vec<Spoke>, Traffic)> = cluster
        .iter()
        .filter(|&&n| is_junction(n))
        .map(|&n| {
            (
                n,
                spokes_at(streets, graph, n, sample),
                traffic_at(streets, graph, n, side),
            )
        })
        .collect();
    let kind = if nodes.iter().any(|n| n.2 == Traffic::Crosses) {
        JunctionKind::Roads
    } else if nodes.iter().any(|n| n.2 == Traffic::Forks) {
        JunctionKind::Fork
    } else {
        JunctionKind::Paths
    };
    for (u, spokes, traffic) in nodes {
        // A road junction's pavement is where traffic crosses: the forks,
        // crossings and footway corners about it are road and sidewalk (as
        // osm2streets has it); a fork's, where its roads split or merge
        // (a road passing a crossing beside it is road). Elsewhere, the
        // nodes on roads where there are roads; every node of a junction
        // of paths.
        let keep = match kind {
            JunctionKind::Roads => traffic == Traffic::Crosses,
            JunctionKind::Fork => traffic != Traffic::Passes,
            JunctionKind::Paths => !has_road || on_road(u),
        };
        if !keep {
            continue;
        }
        let Some((piece, trims)) = node_piece(graph.pos(u), &spokes, options) else {
            continue;
        };
        for (sp, t) in spokes.iter().zip(trims) {
            if let Some(v) = sp.to {
                ends.insert((u, v), (graph.pos(u) + sp.dir * t, sp.dir));
            }
        }
        shape = shape.union(&piece);
    }
    // The stretches tagged as inside the junction (`junction=intersection`)
    // are its pavement, at their carriageway's width.
    let mut inside: Vec<u32> = cluster
        .iter()
        .flat_map(|&u| graph.adjacency[u as usize].iter())
        .map(|&e| graph.edges[e as usize].street)
        .filter(|&s| streets[s as usize].in_junction)
        .collect();
    inside.sort_unstable();
    inside.dedup();
    for s in inside {
        let street = &streets[s as usize];
        // Only a stretch within this junction: both its ends in it.
        let within = |n: Option<&u32>| n.is_some_and(|&n| in_cluster(n));
        if !within(street.nodes.first()) || !within(street.nodes.last()) {
            continue;
        }
        for pair in street.nodes.windows(2) {
            let (a, b) = (graph.pos(pair[0]), graph.pos(pair[1]));
            let Some(dir) = (b - a).try_normalize() else {
                continue;
            };
            if graph.edge_between(pair[0], pair[1]).is_none() {
                continue;
            }
            let (left_m, right_m) = sides_m(street.carriageway_m, street.sidewalks_m, true);
            let (left, right) = (dir.perp() * left_m, dir.perp() * right_m);
            let ring: Vec<Coord<f64>> = [a - right, b - right, b + left, a + left, a - right]
                .iter()
                .map(|p| Coord { x: p.x, y: p.y })
                .collect();
            shape = shape.union(&Polygon::new(LineString::new(ring), vec![]));
        }
    }
    (kind, shape, ends)
}

impl ArmDraft {
    /// The arm, its mouth placed on `polygon`.
    fn into_arm(
        self,
        graph: &StreetGraph,
        polygon: &MultiPolygon<f64>,
        ends: &HashMap<(u32, u32), (DVec2, DVec2)>,
        centre: DVec2,
    ) -> Arm {
        let a = self;
        // The mouth: where the arm's ways are cut back at their nodes
        // (their mean, for an arm of several: a dual carriageway's
        // two, a road and its sidewalks), on the polygon's edge.
        let exit_ends: Vec<DVec2> = a
            .exits
            .iter()
            .filter_map(|e| ends.get(e).copied())
            // A cut end that another node's piece covers: on along
            // the way to the outline.
            .map(|(p, dir)| p + dir * ray_exit(polygon, p, dir).unwrap_or(0.0))
            .collect();
        let mouth = if exit_ends.is_empty() {
            // No cut end (its paths leave from sidewalk corners): it
            // opens where the outline comes nearest its first node.
            let node = graph.pos(a.exits[0].0);
            nearest_on_outline(polygon, node).unwrap_or(node)
        } else {
            exit_ends.iter().copied().sum::<DVec2>() / exit_ends.len() as f64
        };
        let trim = (mouth - centre).dot(a.dir).max(0.5);
        Arm {
            bearing_deg: bearing_deg(a.dir),
            name: a.name,
            width_m: 2.0 * a.half_width,
            mouth_enu: mouth,
            trim_m: trim,
            exits: a.exits,
            streets: a.streets,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spoke(bearing_from_east_deg: f64, width_m: f64) -> Spoke {
        let a = bearing_from_east_deg.to_radians();
        Spoke {
            to: None,
            way: 0,
            dir: DVec2::new(a.cos(), a.sin()),
            left_m: 0.5 * width_m,
            right_m: 0.5 * width_m,
            road: true,
            flow: 0,
        }
    }

    #[test]
    fn traffic_crosses_where_movements_interleave_not_where_they_split() {
        use DrivingSide::{Left, Right};
        let road = |bearing_from_east_deg: f64, flow: i8| Spoke {
            flow,
            ..spoke(bearing_from_east_deg, 7.0)
        };
        let both = |spokes: &[Spoke]| {
            (
                traffic_crosses(spokes, Right, &[]),
                traffic_crosses(spokes, Left, &[]),
            )
        };
        // A dual carriageway's end: the two-way part west, the halves east.
        // Keeping right, the eastbound (outbound) half is the southern one:
        // a fork. The same lanes keeping left would have to cross.
        let dual = [road(180.0, 0), road(-15.0, 1), road(15.0, -1)];
        assert_eq!(both(&dual), (false, true));
        // A one-way road splitting in two, or two merging: a fork on
        // either side.
        assert_eq!(
            both(&[road(180.0, -1), road(10.0, 1), road(-10.0, 1)]),
            (false, false)
        );
        assert_eq!(
            both(&[road(180.0, 1), road(10.0, -1), road(-10.0, -1)]),
            (false, false)
        );
        // Three two-way roads (a T: the turn across the oncoming lane) and
        // a crossroads cross on either side.
        assert_eq!(
            both(&[road(180.0, 0), road(0.0, 0), road(90.0, 0)]),
            (true, true)
        );
        let four = [road(0.0, 0), road(90.0, 0), road(180.0, 0), road(-90.0, 0)];
        assert_eq!(both(&four), (true, true));
        // Two roads never cross: a road passing a crossing or a footway.
        let path = Spoke {
            road: false,
            ..road(90.0, 0)
        };
        assert_eq!(both(&[road(0.0, 0), road(180.0, 0), path]), (false, false));
        // An eastbound one-way road with a two-way side road to the south:
        // keeping right it is turned into and out of on the right only, a
        // fork; to the north, traffic turning in and out crosses.
        let south = [road(180.0, -1), road(0.0, 1), road(-90.0, 0)];
        let north = [road(180.0, -1), road(0.0, 1), road(90.0, 0)];
        assert_eq!(both(&south), (false, true));
        assert_eq!(both(&north), (true, false));
    }

    #[test]
    fn turn_restrictions_take_their_movements_away() {
        use DrivingSide::Right;
        let on = |way: i64, bearing_from_east_deg: f64, flow: i8| Spoke {
            way,
            flow,
            ..spoke(bearing_from_east_deg, 7.0)
        };
        // A T keeping right: west (way 1) and east (2) of the through
        // road, the side road (3) south. Its crossings are the left turns:
        // from the east into the side road (across the eastbound lane) and
        // out of the side road to the west (across both).
        let t = [on(1, 180.0, 0), on(2, 0.0, 0), on(3, -90.0, 0)];
        let no = |from_way, to_way| TurnRestriction {
            from_way,
            to_way,
            only: false,
        };
        assert!(traffic_crosses(&t, Right, &[]));
        // Signing off one left turn leaves the other crossing.
        assert!(traffic_crosses(&t, Right, &[no(2, 3)]));
        // Both off (the second as "only right" out of the side road): the
        // side road is entered and left on the right only, as a slip lane.
        let only_right_out = TurnRestriction {
            from_way: 3,
            to_way: 2,
            only: true,
        };
        assert!(!traffic_crosses(&t, Right, &[no(2, 3), only_right_out]));
        assert!(!traffic_crosses(&t, Right, &[no(2, 3), no(3, 1)]));
        // A restriction on other ways (another node's) changes nothing.
        assert!(traffic_crosses(&t, Right, &[no(7, 8), no(3, 7)]));
        // "Only straight on" from the west still lets the east's traffic
        // turn left across it.
        let only_on = TurnRestriction {
            from_way: 1,
            to_way: 2,
            only: true,
        };
        assert!(traffic_crosses(&t, Right, &[only_on]));
        assert!(only_on.forbids(1, 3) && !only_on.forbids(1, 2) && !only_on.forbids(2, 3));
    }

    #[test]
    fn node_piece_cuts_ways_back_to_their_kerb_corners() {
        use geo::Area;
        let o = IntersectionOptions::default();
        // A cross of 6 m carriageways: the kerbs cross 3 m out, each way
        // is cut 3.5 m out; the outline is the 6 x 6 m centre and four
        // 6 x 0.5 m ends.
        let cross: Vec<Spoke> = (0..4).map(|k| spoke(90.0 * k as f64, 6.0)).collect();
        let (piece, trims) = node_piece(DVec2::ZERO, &cross, &o).unwrap();
        assert!(trims.iter().all(|t| (t - 3.5).abs() < 1e-9), "{trims:?}");
        assert!((piece.unsigned_area() - (36.0 + 4.0 * 3.0)).abs() < 1e-6);
        // A 10 m road crossed by a 4 m one: the narrow way is cut back to
        // the wide one's kerb (5 m) and the wide one to the narrow one's
        // (2 m), each plus 0.5 m.
        let mixed = [
            spoke(0.0, 10.0),
            spoke(90.0, 4.0),
            spoke(180.0, 10.0),
            spoke(270.0, 4.0),
        ];
        let (piece, trims) = node_piece(DVec2::ZERO, &mixed, &o).unwrap();
        for (t, want) in trims.iter().zip([2.5, 5.5, 2.5, 5.5]) {
            assert!((t - want).abs() < 1e-9, "{trims:?}");
        }
        assert!(
            (piece.unsigned_area() - (4.0 * 10.0 + 2.0 * 4.0 * 0.5 + 2.0 * 10.0 * 0.5)).abs()
                < 1e-6
        );
        // Two ways 5 degrees apart meet far out: the cut is capped at
        // 2.5 times their half widths together.
        let (_, trims) = node_piece(
            DVec2::ZERO,
            &[spoke(0.0, 6.0), spoke(5.0, 6.0), spoke(180.0, 6.0)],
            &o,
        )
        .unwrap();
        assert!((trims[0] - (15.0 + 0.5)).abs() < 1e-9, "{trims:?}");
        // Ways all on one side (a gap over 180 degrees): the outline runs
        // round the node, which the piece holds.
        use geo::Contains;
        let fan = [spoke(0.0, 6.0), spoke(45.0, 6.0), spoke(100.0, 6.0)];
        let (piece, _) = node_piece(DVec2::ZERO, &fan, &o).unwrap();
        assert!(piece.contains(&geo::Point::new(0.0, 0.0)));
        assert!(piece.contains(&geo::Point::new(0.5, -2.9)));
        // One way is no junction.
        assert!(node_piece(DVec2::ZERO, &[spoke(0.0, 6.0)], &o).is_none());
    }

    /// The origin of the hand-made maps below.
    const ORIGIN: crate::frame::LatLon = crate::frame::LatLon {
        lat: 60.17,
        lon: 24.94,
    };

    /// The map of a hand-made extract, in its builder's frame (origin
    /// [`ORIGIN`]).
    fn map_of(b: crate::map::osm::OsmBuilder, name: &str) -> crate::map::Map {
        let options = crate::map::MapOptions {
            origin: Some(ORIGIN),
            ..crate::map::MapOptions::default()
        };
        crate::map::Map::build(&b.finish(), &options, name).unwrap()
    }

    /// A residential street (two-way, 6 m of carriageway) passing a
    /// driveway (two-way service road, 4 m) at right angles, once private
    /// (closed to walkers: not in the graph) and once open but 8 m long (a
    /// dead end too short to be an arm). Neither is a walker's
    /// intersection, but traffic crosses (three two-way roads) and the
    /// mouth is a paved junction: by hand, the street cut back 2 m either
    /// side of the driveway plus the 0.5 m kerb radius (5 x 6 m), and the
    /// driveway cut back 3 m plus 0.5 m from the street's centre line
    /// (0.5 x 4 m beyond the kerb): 32 m2. And the same street passing a
    /// `foot=no` cycleway: no vehicle traffic crosses there.
    #[test]
    fn a_driveway_on_a_street_is_a_road_junction_not_an_intersection() {
        use crate::map::osm::OsmBuilder;
        use geo::Area;
        for (driveway, length_m) in [
            (&[("highway", "service"), ("access", "private")][..], 30.0),
            (&[("highway", "service")][..], 8.0),
            (&[("highway", "cycleway"), ("foot", "no")][..], 30.0),
        ] {
            let mut b = OsmBuilder::new(ORIGIN);
            let (w, mid, e) = (b.node(-50.0, 0.0), b.node(0.0, 0.0), b.node(50.0, 0.0));
            b.way(&[w, mid, e], &[("highway", "residential")]);
            let end = b.node(0.0, length_m);
            b.way(&[mid, end], driveway);
            let map = map_of(b, "driveway");
            assert!(map.intersections.is_empty(), "{driveway:?}");
            if driveway[0].1 == "cycleway" {
                assert!(map.road_junctions.is_empty());
                continue;
            }
            assert_eq!(map.road_junctions.len(), 1, "{driveway:?}");
            let j = &map.road_junctions[0];
            assert_eq!(j.osm_node_id, mid);
            assert!(j.pos_enu.length() < 1e-6);
            let area = j.polygon.unsigned_area();
            assert!((area - 32.0).abs() < 0.1, "{driveway:?}: {area} m2");
        }
    }

    /// The same street and private driveway with sidewalks tagged on the
    /// street: its pavement reaches to their outer edges. By hand: a 1.5 m
    /// sidewalk on the south side moves the outline's south edge from 3 m
    /// to 4.5 m off the centre line and adds 5 x 1.5 m (39.5 m2); one on
    /// the north side too moves the corners with the driveway 1.5 m north,
    /// so the driveway is cut back 1.5 m farther: 5 x 9 + 2 x 0.5 x 2 =
    /// 47 m2. The sides are the way's own: drawn east to west, its left is
    /// the south. A sidewalk mapped as a way of its own is not the road's.
    #[test]
    fn sidewalks_tagged_on_a_road_are_its_junctions_pavement() {
        use crate::map::osm::OsmBuilder;
        use geo::{Area, Contains};
        for (tags, eastward, want_m2, south_m) in [
            (&[("sidewalk", "separate")][..], true, 32.0, 3.0),
            (&[("sidewalk", "right")][..], true, 39.5, 4.5),
            (&[("sidewalk", "left")][..], false, 39.5, 4.5),
            (&[("sidewalk", "both")][..], true, 47.0, 4.5),
            (
                &[("sidewalk", "right"), ("sidewalk:left", "yes")][..],
                true,
                47.0,
                4.5,
            ),
            (
                &[("sidewalk", "both"), ("sidewalk:right", "separate")][..],
                false,
                39.5,
                4.5,
            ),
        ] {
            let mut b = OsmBuilder::new(ORIGIN);
            let (w, mid, e) = (b.node(-50.0, 0.0), b.node(0.0, 0.0), b.node(50.0, 0.0));
            let mut street = vec![("highway", "residential")];
            street.extend_from_slice(tags);
            let nodes = if eastward { [w, mid, e] } else { [e, mid, w] };
            b.way(&nodes, &street);
            let end = b.node(0.0, 30.0);
            b.way(
                &[mid, end],
                &[("highway", "service"), ("access", "private")],
            );
            let map = map_of(b, "sidewalks");
            assert_eq!(map.road_junctions.len(), 1, "{tags:?}");
            let polygon = &map.road_junctions[0].polygon;
            let area = polygon.unsigned_area();
            assert!((area - want_m2).abs() < 0.1, "{tags:?}: {area} m2");
            let south = |y: f64| polygon.contains(&geo::Point::new(0.0, -y));
            assert!(south(south_m - 0.1) && !south(south_m + 0.1), "{tags:?}");
        }
    }

    /// A two-way street (6 m) crossing a dual carriageway (two one-way
    /// primaries, 3.5 m each, 10 m apart): each crossing node's piece
    /// reaches 2.25 m along the street (the carriageway's half width plus
    /// the kerb radius), so the street's 5.5 m between them is road, and
    /// the polygon two parts; unless that stretch is tagged
    /// `junction=intersection`, when it is the junction's pavement too.
    #[test]
    fn a_stretch_tagged_as_inside_a_junction_is_its_pavement() {
        use crate::map::osm::OsmBuilder;
        use geo::{Area, Contains};
        for tagged in [false, true] {
            let mut b = OsmBuilder::new(ORIGIN);
            let (w, x0, x1, e) = (
                b.node(-60.0, 0.0),
                b.node(-5.0, 0.0),
                b.node(5.0, 0.0),
                b.node(60.0, 0.0),
            );
            b.way(&[w, x0], &[("highway", "residential")]);
            let mut inner = vec![("highway", "residential")];
            if tagged {
                inner.push(("junction", "intersection"));
            }
            b.way(&[x0, x1], &inner);
            b.way(&[x1, e], &[("highway", "residential")]);
            for (x, from, to) in [(-5.0, 60.0, -60.0), (5.0, -60.0, 60.0)] {
                let (a, z) = (b.node(x, from), b.node(x, to));
                let mid = if x < 0.0 { x0 } else { x1 };
                b.way(&[a, mid, z], &[("highway", "primary"), ("oneway", "yes")]);
            }
            let map = map_of(b, "dual");
            assert_eq!(map.intersections.len(), 1, "tagged {tagged}");
            let isect = &map.intersections[0];
            assert_eq!(isect.kind, JunctionKind::Roads);
            let parts = isect.polygon.0.len();
            let centre = geo::Point::new(0.0, 0.0);
            let area = isect.polygon.unsigned_area();
            if tagged {
                assert_eq!(parts, 1);
                assert!(isect.polygon.contains(&centre));
                // The strip adds 10 x 6 m less the pieces' 2 x 2.25 x 6 m
                // overlap with it.
                assert!(area > 2.0 * 4.5 * 6.0 + 5.5 * 6.0 - 0.5, "{area}");
            } else {
                assert_eq!(parts, 2);
                assert!(!isect.polygon.contains(&centre));
            }
        }
    }

    /// A two-way primary splitting into a dual carriageway's one-way
    /// halves (right-hand traffic: the northbound half on the east), a
    /// footway crossing it 6 m before the split. The split is a fork, and
    /// its pavement is there only: the crossing is road, no part of it.
    #[test]
    fn a_forks_pavement_is_where_its_roads_split() {
        use crate::map::osm::OsmBuilder;
        use geo::Contains;
        let mut b = OsmBuilder::new(ORIGIN);
        let (south, crossing, split) = (b.node(0.0, -60.0), b.node(0.0, -6.0), b.node(0.0, 0.0));
        b.way(&[south, crossing, split], &[("highway", "primary")]);
        let (ne, nw) = (b.node(8.0, 60.0), b.node(-8.0, 60.0));
        b.way(&[split, ne], &[("highway", "primary"), ("oneway", "yes")]);
        b.way(&[nw, split], &[("highway", "primary"), ("oneway", "yes")]);
        let (w, e) = (b.node(-20.0, -6.0), b.node(20.0, -6.0));
        b.way(&[w, crossing, e], &[("highway", "footway")]);
        let map = map_of(b, "fork");
        assert_eq!(map.intersections.len(), 1);
        let isect = &map.intersections[0];
        assert_eq!(isect.kind, JunctionKind::Fork);
        assert_eq!(isect.nodes.len(), 2);
        assert!(isect.polygon.contains(&geo::Point::new(0.0, 0.5)));
        assert!(!isect.polygon.contains(&geo::Point::new(0.0, -6.0)));
        assert!(map.road_junctions.is_empty());
    }

    #[test]
    fn complete_linkage_does_not_chain() {
        // Points every 10 m along a line, each reaching 12 m: single linkage
        // would make one cluster; the cap keeps clusters within 25 m.
        let pts: Vec<DVec2> = (0..10).map(|i| DVec2::new(i as f64 * 10.0, 0.0)).collect();
        let reach = vec![12.0; 10];
        let width = vec![4.0; 10];
        let clusters = complete_linkage(&pts, &reach, &width, &|_| 25.0);
        assert!(clusters.len() >= 4, "{clusters:?}");
        for c in &clusters {
            let xs: Vec<f64> = c.iter().map(|&i| pts[i].x).collect();
            let span = xs.iter().cloned().fold(f64::MIN, f64::max)
                - xs.iter().cloned().fold(f64::MAX, f64::min);
            assert!(span <= 25.0);
        }
        // Two tight groups far apart stay two.
        let pts = vec![
            DVec2::ZERO,
            DVec2::new(3.0, 0.0),
            DVec2::new(100.0, 0.0),
            DVec2::new(104.0, 2.0),
        ];
        let mut c = complete_linkage(&pts, &[5.0; 4], &[2.0; 4], &|_| 25.0);
        c.iter_mut().for_each(|c| c.sort());
        c.sort();
        assert_eq!(c, vec![vec![0, 1], vec![2, 3]]);
        // Points out of each other's reach are not linked at all.
        let c = complete_linkage(&pts, &[1.0; 4], &[2.0; 4], &|_| 25.0);
        assert_eq!(c.len(), 4);
    }
}
