//! Intersections: consolidated junctions with a paved-area polygon and arms.
//!
//! Takes the walkable [`Street`]s and their [`StreetGraph`], gives
//! [`Intersection`]s: each a set of OSM junction nodes consolidated into one
//! place, its centre, a polygon for the paved junction area, and its
//! [`Arm`]s, the streets leaving it with their bearing, name, width and
//! mouth (the "gap" a turn arrow sits in).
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
//! The polygon is the union of one strip per arm (its width, from the centre
//! out to where the strip stops overlapping its neighbours plus a kerb
//! radius) and the convex hull of the cluster's nodes: its outline follows
//! the kerb lines rather than being a circle.

use std::collections::HashMap;

use geo::{BooleanOps, ConvexHull, Coord, LineString, MultiPoint, MultiPolygon, Polygon};
use glam::DVec2;

use super::streets::{Street, StreetGraph};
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
    /// Extra length of an arm strip beyond where it stops overlapping its
    /// neighbours (the radius of a kerb corner).
    pub kerb_radius_m: f64,
    /// Longest arm strip.
    pub max_trim_m: f64,
    /// Fewest arms an intersection has.
    pub min_arms: usize,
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
            kerb_radius_m: 3.0,
            max_trim_m: 30.0,
            min_arms: 3,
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
    /// The paved junction area (ENU metres).
    pub polygon: Polygon<f64>,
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

fn rect(centre: DVec2, dir: DVec2, from: f64, to: f64, half_width: f64) -> Polygon<f64> {
    let left = DVec2::new(-dir.y, dir.x);
    let pts = [
        centre + dir * from - left * half_width,
        centre + dir * to - left * half_width,
        centre + dir * to + left * half_width,
        centre + dir * from + left * half_width,
    ];
    let mut coords: Vec<Coord<f64>> = pts.iter().map(|p| Coord { x: p.x, y: p.y }).collect();
    coords.push(coords[0]);
    Polygon::new(LineString::new(coords), vec![])
}

/// The width of the widest street at a node.
fn widest_at(streets: &[Street], graph: &StreetGraph, n: u32) -> f64 {
    graph.adjacency[n as usize]
        .iter()
        .map(|&e| streets[graph.edges[e as usize].street as usize].width_m)
        .fold(0.0, f64::max)
}

/// The first distance `t >= t_min` at which the ray `origin + t dir` crosses
/// the polygon's outline.
fn ray_exit(poly: &Polygon<f64>, origin: DVec2, dir: DVec2, t_min: f64) -> Option<f64> {
    let mut best: Option<f64> = None;
    for line in poly.exterior().lines() {
        let a = DVec2::new(line.start.x, line.start.y);
        let b = DVec2::new(line.end.x, line.end.y);
        let e = b - a;
        let denom = dir.perp_dot(e);
        if denom.abs() < 1e-12 {
            continue;
        }
        let w = a - origin;
        let t = w.perp_dot(e) / denom;
        let u = w.perp_dot(dir) / denom;
        if (-1e-9..=1.0 + 1e-9).contains(&u) && t >= t_min - 1e-6 && best.is_none_or(|x| t < x) {
            best = Some(t);
        }
    }
    best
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
    let on_road = |n: u32| {
        graph.adjacency[n as usize]
            .iter()
            .any(|&e| !streets[graph.edges[e as usize].street as usize].is_footway)
    };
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
    let mut out = Vec::new();
    for cluster in clusters {
        if let Some(mut isect) = build_one(streets, graph, &cluster, &is_junction, options) {
            isect.id = out.len();
            out.push(isect);
        }
    }
    out
}

fn build_one(
    streets: &[Street],
    graph: &StreetGraph,
    cluster: &[u32],
    is_junction: &dyn Fn(u32) -> bool,
    options: &IntersectionOptions,
) -> Option<Intersection> {
    let in_cluster = |n: u32| cluster.contains(&n);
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
                &in_cluster,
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
    if exits.len() < options.min_arms {
        return None;
    }
    // Group exits into arms.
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
    let mut groups: Vec<usize> = group.clone();
    groups.sort_unstable();
    groups.dedup();
    if groups.len() < options.min_arms {
        return None;
    }

    // The centre: mean of the nodes on roads (the widest class present).
    let node_width = |n: u32| widest_at(streets, graph, n);
    let max_w = cluster.iter().map(|&n| node_width(n)).fold(0.0, f64::max);
    let core: Vec<DVec2> = cluster
        .iter()
        .filter(|&&n| node_width(n) >= 0.5 * max_w)
        .map(|&n| graph.pos(n))
        .collect();
    let centre = core.iter().copied().sum::<DVec2>() / core.len().max(1) as f64;

    struct ArmDraft {
        dir: DVec2,
        offset: f64,
        half_width: f64,
        name: Option<String>,
        exits: Vec<(u32, u32)>,
        streets: Vec<u32>,
    }
    let mut drafts: Vec<ArmDraft> = Vec::new();
    for g in groups {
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
            offset: 0.5 * (lo + hi),
            half_width: 0.5 * (hi - lo),
            name,
            exits: members.iter().map(|x| (x.inside, x.outside)).collect(),
            streets: street_ids,
        });
    }
    drafts.sort_by(|a, b| bearing_deg(a.dir).total_cmp(&bearing_deg(b.dir)));

    // Trim: where each strip stops overlapping its angular neighbours.
    let k = drafts.len();
    let mut trims = vec![0.0; k];
    for i in 0..k {
        let a = &drafts[i];
        let mut t: f64 = a.half_width;
        for j in [(i + k - 1) % k, (i + 1) % k] {
            if j == i {
                continue;
            }
            let b = &drafts[j];
            let cos = a.dir.dot(b.dir).clamp(-1.0, 1.0);
            let sin = (1.0 - cos * cos).sqrt();
            // Where a's kerb line meets b's: for perpendicular arms it is
            // b's half width along a; opposite arms never meet beyond the
            // centre; nearly parallel ones meet far out (clamped below).
            let corner = if sin > 0.2 {
                (b.half_width + a.half_width * cos) / sin
            } else if cos < 0.0 {
                0.0
            } else {
                options.max_trim_m
            };
            t = t.max(corner);
        }
        let extent = cluster
            .iter()
            .map(|&n| (graph.pos(n) - centre).dot(a.dir))
            .fold(0.0, f64::max);
        trims[i] = (t + options.kerb_radius_m)
            .max(extent + 1.0)
            .min(options.max_trim_m.max(extent + 1.0));
    }

    // The polygon.
    let mut shape = MultiPolygon::new(vec![]);
    let mut hull_pts: Vec<geo::Point<f64>> = cluster
        .iter()
        .map(|&n| {
            let p = graph.pos(n);
            geo::Point::new(p.x, p.y)
        })
        .collect();
    for (a, &trim) in drafts.iter().zip(&trims) {
        let left = DVec2::new(-a.dir.y, a.dir.x);
        let axis = centre + left * a.offset;
        let r = rect(axis, a.dir, -a.half_width.min(trim), trim, a.half_width);
        for c in r.exterior().0.iter() {
            hull_pts.push(geo::Point::new(c.x, c.y));
        }
        shape = shape.union(&r);
    }
    // Fill the core between the arm strips' inner ends and the nodes.
    let inner: Vec<geo::Point<f64>> = drafts
        .iter()
        .flat_map(|a| {
            let left = DVec2::new(-a.dir.y, a.dir.x);
            let axis = centre + left * a.offset;
            [axis + left * a.half_width, axis - left * a.half_width]
        })
        .map(|p| geo::Point::new(p.x, p.y))
        .chain(cluster.iter().map(|&n| {
            let p = graph.pos(n);
            geo::Point::new(p.x, p.y)
        }))
        .collect();
    let core_hull = MultiPoint::new(inner).convex_hull();
    shape = shape.union(&core_hull);
    drop(hull_pts);
    use geo::Area;
    let polygon = shape
        .0
        .into_iter()
        .max_by(|a, b| a.unsigned_area().total_cmp(&b.unsigned_area()))?;

    let arms = drafts
        .into_iter()
        .zip(trims)
        .map(|(a, trim)| {
            let left = DVec2::new(-a.dir.y, a.dir.x);
            // Another arm's strip or the core can cover this strip's end:
            // the mouth is where the axis leaves the polygon.
            let trim = ray_exit(&polygon, centre + left * a.offset, a.dir, trim).unwrap_or(trim);
            Arm {
                bearing_deg: bearing_deg(a.dir),
                name: a.name,
                width_m: 2.0 * a.half_width,
                mouth_enu: centre + left * a.offset + a.dir * trim,
                trim_m: trim,
                exits: a.exits,
                streets: a.streets,
            }
        })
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
        polygon,
        arms,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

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
