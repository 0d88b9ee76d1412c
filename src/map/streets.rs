//! Walkable streets and the street graph.
//!
//! Takes [`OsmData`] and the local frame, gives the [`Street`]s a pedestrian
//! may use and a [`StreetGraph`] over their nodes: one graph node per OSM
//! node used by a walkable way, one edge per consecutive node pair, with its
//! length in metres.

use std::collections::HashMap;

use glam::DVec2;

use super::buildings::parse_length_m;
use super::osm::{MemberKind, OsmData, OsmRelation, Tags};
use crate::frame::LocalFrame;

/// A walkable way.
#[derive(Debug, Clone)]
pub struct Street {
    /// The OSM way id.
    pub osm_id: i64,
    /// The `name` tag.
    pub name: Option<String>,
    /// The `highway` tag's value.
    pub highway: String,
    /// Estimated width in metres: `width`, else `lanes` x 3 m, else by class
    /// ([`default_width_m`]).
    pub width_m: f64,
    /// Estimated width of its carriageway (the paved part a junction's
    /// polygon is made of, with [`Street::sidewalks_m`]), metres: `width`,
    /// else `lanes` x 3 m, else a lane each way (one if `oneway`) at the
    /// class's [`lane_width_m`] ([`carriageway_width_m`]); a footway's own
    /// width.
    pub carriageway_m: f64,
    /// The sidewalks tagged on it (not mapped as ways of their own), left
    /// and right looking along its nodes, metres; 0 where it has none
    /// ([`tagged_sidewalks_m`]). A junction's pavement takes them in
    /// beside the carriageway.
    pub sidewalks_m: [f64; 2],
    /// Whether this is a footway, path, steps or similar (not a road).
    pub is_footway: bool,
    /// Whether motor vehicles drive on it ([`carries_vehicles`]): a road
    /// not closed to them.
    pub carries_vehicles: bool,
    /// The direction vehicles may travel ([`oneway_of`]): 1 along the way's
    /// nodes, -1 against them, 0 both ways.
    pub oneway: i8,
    /// Tagged `junction=intersection`: a stretch inside a junction (between
    /// a dual carriageway's crossings), paved as the junction.
    pub in_junction: bool,

    /// The graph node indices along the way.
    pub nodes: Vec<u32>,
}

/// A node of the street graph.
#[derive(Debug, Clone, Copy)]
pub struct GraphNode {
    /// The OSM node id.
    pub osm_id: i64,
    /// Position in the map's ENU frame, metres.
    pub pos_enu: DVec2,
}

/// An edge of the street graph: one segment of a walkable way.
#[derive(Debug, Clone, Copy)]
pub struct GraphEdge {
    /// One end (graph node index).
    pub a: u32,
    /// The other end.
    pub b: u32,
    /// Index of the street it belongs to.
    pub street: u32,
    /// Its length in metres.
    pub length_m: f64,
}

impl GraphEdge {
    /// The end that is not `n` (`n` must be an end).
    pub fn other(&self, n: u32) -> u32 {
        if self.a == n {
            self.b
        } else {
            self.a
        }
    }
}

/// The undirected walkable street graph (pedestrians may walk one-way streets
/// both ways).
#[derive(Debug, Clone, Default)]
pub struct StreetGraph {
    /// Nodes.
    pub nodes: Vec<GraphNode>,
    /// Edges.
    pub edges: Vec<GraphEdge>,
    /// Edge indices incident to each node.
    pub adjacency: Vec<Vec<u32>>,
    /// The roads a walker may not use that meet the graph (see
    /// [`StreetGraph::closed_roads`]): their carriageways are part of the
    /// paved junctions where they meet the streets.
    pub closed_ways: Vec<ClosedWay>,
    /// Per graph node on closed ways: (index into `closed_ways`, index of
    /// the node along that way's points).
    pub closed_at: HashMap<u32, Vec<(u32, u32)>>,
    /// The turn restrictions whose `via` is a graph node, by that node
    /// ([`turn_restriction_of`]).
    pub restrictions: HashMap<u32, Vec<TurnRestriction>>,
    index_of: HashMap<i64, u32>,
}

/// A turn restriction at a node (an OSM `type=restriction` relation with a
/// `from` way, a `via` node and a `to` way): which movements vehicles may
/// not make there.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TurnRestriction {
    /// The OSM way traffic comes from.
    pub from_way: i64,
    /// The OSM way it turns into.
    pub to_way: i64,
    /// `only_*`: from `from_way` the one movement allowed is into
    /// `to_way`. Otherwise (`no_*`) that movement is the one forbidden.
    pub only: bool,
}

impl TurnRestriction {
    /// Whether this restriction forbids traffic from way `from` to way
    /// `to`.
    pub fn forbids(&self, from: i64, to: i64) -> bool {
        from == self.from_way && (to == self.to_way) != self.only
    }
}

/// The turn restriction a relation gives and its `via` node's OSM id:
/// `type=restriction` with `restriction` (or `restriction:motorcar`)
/// `no_*` or `only_*`, exactly one `from` way, one `via` node and one `to`
/// way. `None` for anything else: restrictions through a `via` way, only
/// for some vehicles or some hours (`restriction:conditional`), or broken.
pub fn turn_restriction_of(rel: &OsmRelation) -> Option<(i64, TurnRestriction)> {
    if !rel.tags.is("type", "restriction") {
        return None;
    }
    let value = rel
        .tags
        .get("restriction")
        .or_else(|| rel.tags.get("restriction:motorcar"))?;
    let only = if value.starts_with("only_") {
        true
    } else if value.starts_with("no_") {
        false
    } else {
        return None;
    };
    let one = |role: &str, kind: MemberKind| {
        let mut it = rel.members.iter().filter(|m| m.role == role);
        match (it.next(), it.next()) {
            (Some(m), None) if m.kind == kind => Some(m.id),
            _ => None,
        }
    };
    let from_way = one("from", MemberKind::Way)?;
    let via = one("via", MemberKind::Node)?;
    let to_way = one("to", MemberKind::Way)?;
    Some((
        via,
        TurnRestriction {
            from_way,
            to_way,
            only,
        },
    ))
}

/// A road a walker may not use, kept for the paved junctions where it
/// meets the walkable streets.
#[derive(Debug, Clone)]
pub struct ClosedWay {
    /// The OSM way id.
    pub osm_id: i64,
    /// Its points in the map's ENU frame (the runs the extract holds,
    /// joined), metres.
    pub points_enu: Vec<DVec2>,
    /// Its carriageway's width, metres (as [`Street::carriageway_m`]).
    pub carriageway_m: f64,
    /// Its tagged sidewalks, left and right (as [`Street::sidewalks_m`]).
    pub sidewalks_m: [f64; 2],
    /// Whether motor vehicles drive on it ([`carries_vehicles`]).
    pub carries_vehicles: bool,
    /// The direction vehicles may travel ([`oneway_of`]).
    pub oneway: i8,
}

impl StreetGraph {
    /// The graph node of an OSM node id.
    pub fn node_of(&self, osm_id: i64) -> Option<u32> {
        self.index_of.get(&osm_id).copied()
    }

    /// Distinct neighbour nodes of `n`.
    pub fn neighbours(&self, n: u32) -> Vec<u32> {
        let mut v: Vec<u32> = self.adjacency[n as usize]
            .iter()
            .map(|&e| self.edges[e as usize].other(n))
            .filter(|&m| m != n)
            .collect();
        v.sort_unstable();
        v.dedup();
        v
    }

    /// Ways out of node `n` along roads a walker may not use (a motorway,
    /// a `foot=no` trunk road, a private service road, a cycleway without
    /// foot access): paved, and meeting the streets here, but not in the
    /// graph. Two for such a road passing through, one for one ending.
    pub fn closed_roads(&self, n: u32) -> usize {
        self.closed_at.get(&n).map_or(0, |at| {
            at.iter()
                .map(|&(w, k)| {
                    let last = self.closed_ways[w as usize]
                        .points_enu
                        .len()
                        .saturating_sub(1);
                    if k == 0 || k as usize == last {
                        1
                    } else {
                        2
                    }
                })
                .sum()
        })
    }

    /// Position of a node.
    pub fn pos(&self, n: u32) -> DVec2 {
        self.nodes[n as usize].pos_enu
    }

    /// The edge between two nodes, if any (the shortest, if several).
    pub fn edge_between(&self, a: u32, b: u32) -> Option<u32> {
        self.adjacency[a as usize]
            .iter()
            .copied()
            .filter(|&e| self.edges[e as usize].other(a) == b)
            .min_by(|&x, &y| {
                self.edges[x as usize]
                    .length_m
                    .total_cmp(&self.edges[y as usize].length_m)
            })
    }
}

/// Highway classes a pedestrian may use.
const WALKABLE: &[&str] = &[
    "footway",
    "pedestrian",
    "path",
    "steps",
    "living_street",
    "residential",
    "service",
    "unclassified",
    "tertiary",
    "tertiary_link",
    "secondary",
    "secondary_link",
    "primary",
    "primary_link",
    "trunk",
    "trunk_link",
    "crossing",
    "corridor",
    "track",
];

/// Whether a way's tags make it walkable.
///
/// Walkable: the classes in the list above (footway to primary and their
/// links, crossings), cycleways only with `foot=yes|designated|permissive`.
/// Trunk roads too, unless `motorroad=yes`. Not walkable: motorways,
/// `foot=no`, `access=private|no` unless
/// `foot` allows it, areas that are not pedestrian.
pub fn is_walkable(tags: &Tags) -> bool {
    let Some(hw) = tags.get("highway") else {
        return false;
    };
    let foot = tags.get("foot");
    let foot_allowed = matches!(foot, Some("yes" | "designated" | "permissive"));
    if foot == Some("no") || foot == Some("private") {
        return false;
    }
    if matches!(tags.get("access"), Some("private" | "no")) && !foot_allowed {
        return false;
    }
    if hw == "cycleway" || hw == "bridleway" {
        return foot_allowed;
    }
    // A trunk road is walkable by OSM's default access in most countries
    // (its sidewalks mapped on it or beside it), not where it is signed
    // as a motor road.
    if hw.starts_with("trunk") && tags.is("motorroad", "yes") && !foot_allowed {
        return false;
    }
    WALKABLE.contains(&hw)
}

/// Whether motor vehicles drive on a way of class `highway`: a road unless
/// `access`, `vehicle` or `motor_vehicle` is `no` with no `motor_vehicle`,
/// `motorcar`, `psv` or `bus` allowed; a pedestrian street only where
/// one of those is allowed (deliveries, buses); never a path of
/// [`is_footway_class`]. Private and destination roads carry their
/// traffic; a road closed to all (a stretch taken out of a junction, a
/// street turned over to walkers) carries none.
pub fn carries_vehicles(tags: &Tags, highway: &str) -> bool {
    if is_footway_class(highway) {
        return false;
    }
    let allowed = ["motor_vehicle", "motorcar", "psv", "bus"]
        .iter()
        .any(|k| tags.get(k).is_some_and(|v| v != "no"));
    let closed = highway == "pedestrian"
        || ["access", "vehicle", "motor_vehicle"]
            .iter()
            .any(|k| tags.is(k, "no"));
    allowed || !closed
}

/// Width by class when neither `width` nor `lanes` is tagged, in metres.
pub fn default_width_m(highway: &str) -> f64 {
    match highway {
        "trunk" | "trunk_link" => 14.0,
        "primary" | "primary_link" => 12.0,
        "secondary" | "secondary_link" => 10.0,
        "tertiary" | "tertiary_link" => 8.0,
        "residential" | "unclassified" => 6.0,
        "living_street" | "pedestrian" => 5.0,
        "service" => 4.0,
        "track" => 3.0,
        "steps" | "footway" | "crossing" | "corridor" | "cycleway" => 2.0,
        _ => 1.5,
    }
}

/// Whether a class is for people on foot rather than a road.
pub fn is_footway_class(highway: &str) -> bool {
    matches!(
        highway,
        "footway" | "path" | "steps" | "crossing" | "corridor" | "cycleway" | "bridleway" | "track"
    )
}

/// A traffic lane's width by class where `lanes` is not tagged, metres:
/// 3.5 m on motorways, trunk, primary and secondary roads (and their
/// links), 3 m on tertiary, residential and unclassified roads; `None` for
/// the classes not counted in lanes (service roads, paths, pedestrian and
/// living streets).
pub fn lane_width_m(highway: &str) -> Option<f64> {
    match highway {
        "motorway" | "motorway_link" | "trunk" | "trunk_link" | "primary" | "primary_link"
        | "secondary" | "secondary_link" => Some(3.5),
        "tertiary" | "tertiary_link" | "residential" | "unclassified" => Some(3.0),
        _ => None,
    }
}

/// The carriageway's width of a road with neither `width` nor `lanes`:
/// a lane each way, one on a `oneway` road, at its class's
/// [`lane_width_m`]; 4 m for a two-way service road (a single wide lane);
/// another class's own width ([`default_width_m`]).
/// [`default_width_m`] is a street's width from building line to
/// building line, which is too wide for the junction's pavement, and wider
/// still for each carriageway of a dual carriageway.
pub fn carriageway_width_m(highway: &str, oneway: bool) -> f64 {
    let lanes = if oneway { 1.0 } else { 2.0 };
    match highway {
        "service" if oneway => 3.0,
        "service" => 4.0,
        h => lane_width_m(h).map_or_else(|| default_width_m(h), |lane_m| lane_m * lanes),
    }
}

/// A tagged lane's width, metres, whatever the class: 3 m, as tagged lanes
/// always counted. At the class's [`lane_width_m`] they cover more of
/// osm2streets' junctions (a median 0.962 against 0.921) but score a lower
/// IoU and precision (0.635 and 0.635 against 0.662 and 0.732).
const TAGGED_LANE_M: f64 = 3.0;

/// The width the tags give: `width` (0.3 to 100 m), else `lanes` (1 to
/// 20, the first of a `;` list) at `lane_m` each.
fn tagged_width_m(tags: &Tags, lane_m: f64) -> Option<f64> {
    if let Some(w) = tags.get("width").and_then(parse_length_m) {
        if (0.3..=100.0).contains(&w) {
            return Some(w);
        }
    }
    tags.get("lanes")
        .and_then(|s| s.split(';').next())
        .and_then(|s| s.trim().parse::<f64>().ok())
        .filter(|l| (1.0..=20.0).contains(l))
        .map(|l| l * lane_m)
}

/// The direction vehicles may travel on a way: 1 along its nodes
/// (`oneway=yes|true|1`, or a roundabout's ring unless `oneway=no`), -1
/// against them (`oneway=-1|reverse`), 0 both ways.
pub fn oneway_of(tags: &Tags) -> i8 {
    match tags.get("oneway") {
        Some("yes" | "true" | "1") => 1,
        Some("-1" | "reverse") => -1,
        Some("no" | "false" | "0") => 0,
        _ if matches!(tags.get("junction"), Some("roundabout" | "circular")) => 1,
        _ => 0,
    }
}

/// The side of the road vehicles keep to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DrivingSide {
    /// Keep right (most of the world, Finland included).
    Right,
    /// Keep left (the UK, Australia, Japan, ...).
    Left,
}

/// The side of the road traffic keeps to, read from the extract's dual
/// carriageways: where two one-way carriageways (of any road class, open
/// to walkers or not; roundabouts aside) run side by side in opposite
/// directions, 4 to 40 m apart, the oncoming one lies to the left of
/// each when traffic keeps right. Each segment votes for the side its
/// nearest oncoming neighbour is on; `None` where no segment has one.
pub fn driving_side_of(data: &OsmData, frame: &LocalFrame) -> Option<DrivingSide> {
    use rstar::primitives::GeomWithData;
    use rstar::RTree;
    // (midpoint, unit direction of travel, way index).
    let mut segments: Vec<(DVec2, DVec2, usize)> = Vec::new();
    for (w, way) in data.ways.iter().enumerate() {
        let Some(highway) = way.tags.get("highway") else {
            continue;
        };
        let flow = oneway_of(&way.tags);
        if flow == 0
            || !is_carriageway_class(highway)
            || highway == "cycleway"
            || way.tags.get("junction").is_some()
        {
            continue;
        }
        let pts: Vec<DVec2> = way
            .node_ids
            .iter()
            .filter_map(|id| data.nodes.get(id).map(|&ll| frame.to_enu(ll)))
            .collect();
        for pair in pts.windows(2) {
            let d = pair[1] - pair[0];
            if let Some(dir) = d.try_normalize() {
                segments.push((0.5 * (pair[0] + pair[1]), dir * f64::from(flow), w));
            }
        }
    }
    let tree = RTree::bulk_load(
        segments
            .iter()
            .enumerate()
            .map(|(i, s)| GeomWithData::new([s.0.x, s.0.y], i))
            .collect(),
    );
    let mut votes = 0i64;
    for &(mid, dir, way) in &segments {
        let oncoming = tree
            .locate_within_distance([mid.x, mid.y], 40.0 * 40.0)
            .map(|g| &segments[g.data])
            .filter(|(m, d, w)| {
                let lateral = dir.perp_dot(*m - mid).abs();
                *w != way
                    && d.dot(dir) < -0.9
                    && lateral >= 4.0
                    && (*m - mid).dot(dir).abs() < lateral
            })
            .min_by(|a, b| {
                (a.0 - mid)
                    .length_squared()
                    .total_cmp(&(b.0 - mid).length_squared())
            });
        if let Some((m, _, _)) = oncoming {
            votes += if dir.perp_dot(*m - mid) > 0.0 { 1 } else { -1 };
        }
    }
    match votes {
        0 => None,
        v if v > 0 => Some(DrivingSide::Right),
        _ => Some(DrivingSide::Left),
    }
}

fn carriageway_from_tags(tags: &Tags, highway: &str) -> f64 {
    tagged_width_m(tags, TAGGED_LANE_M)
        .unwrap_or_else(|| carriageway_width_m(highway, oneway_of(tags) != 0))
}

/// A tagged sidewalk's width where no `width` says: 1.5 m, the least a
/// sidewalk is built to in most rules (the US ADA's 5 ft, Finland's 1.5 m
/// for a street's walkway), and the width osm2streets gives it.
pub const SIDEWALK_M: f64 = 1.5;

/// The sidewalks a road's tags put beside its carriageway, left and right
/// looking along its nodes, metres: `sidewalk=both|yes|left|right`, then
/// `sidewalk:both|left|right=yes|no|separate|none` overriding it per side,
/// each as wide as `sidewalk:<side>:width`, `sidewalk:both:width` or
/// `sidewalk:width` say (0.3 to 10 m), else [`SIDEWALK_M`]. A sidewalk
/// mapped as a way of its own (`separate`) is not the road's: its own
/// way is paved where it meets others.
///
/// ```
/// use wayglass::map::osm::Tags;
/// use wayglass::map::streets::tagged_sidewalks_m;
/// let tags = |kv: &[(&str, &str)]| Tags::from_pairs(kv.iter().copied());
/// assert_eq!(tagged_sidewalks_m(&tags(&[("sidewalk", "both")])), [1.5, 1.5]);
/// assert_eq!(
///     tagged_sidewalks_m(&tags(&[("sidewalk", "right"), ("sidewalk:right:width", "2.5")])),
///     [0.0, 2.5]
/// );
/// assert_eq!(tagged_sidewalks_m(&tags(&[("sidewalk", "separate")])), [0.0, 0.0]);
/// ```
pub fn tagged_sidewalks_m(tags: &Tags) -> [f64; 2] {
    let (mut left, mut right) = match tags.get("sidewalk") {
        Some("both" | "yes") => (true, true),
        Some("left") => (true, false),
        Some("right") => (false, true),
        _ => (false, false),
    };
    let says = |key: &str| match tags.get(key) {
        Some("yes") => Some(true),
        Some("no" | "none" | "separate") => Some(false),
        _ => None,
    };
    if let Some(both) = says("sidewalk:both") {
        (left, right) = (both, both);
    }
    left = says("sidewalk:left").unwrap_or(left);
    right = says("sidewalk:right").unwrap_or(right);
    let width = |side: &str| {
        [
            format!("sidewalk:{side}:width"),
            "sidewalk:both:width".to_owned(),
            "sidewalk:width".to_owned(),
        ]
        .iter()
        .find_map(|k| tags.get(k).and_then(parse_length_m))
        .filter(|w| (0.3..=10.0).contains(w))
        .unwrap_or(SIDEWALK_M)
    };
    [
        if left { width("left") } else { 0.0 },
        if right { width("right") } else { 0.0 },
    ]
}

fn width_from_tags(tags: &Tags, highway: &str) -> f64 {
    tagged_width_m(tags, TAGGED_LANE_M).unwrap_or_else(|| default_width_m(highway))
}

/// Extracts the walkable streets and builds their graph. Ways with missing
/// nodes keep the runs of nodes that the extract holds.
pub fn build_streets(data: &OsmData, frame: &LocalFrame) -> (Vec<Street>, StreetGraph) {
    let mut graph = StreetGraph::default();
    let mut streets = Vec::new();
    for way in &data.ways {
        if !is_walkable(&way.tags) {
            continue;
        }
        let highway = way.tags.get("highway").unwrap_or("footway").to_owned();
        let street_idx = streets.len() as u32;
        let mut run: Vec<u32> = Vec::new();
        let mut all_nodes = Vec::new();
        let flush = |run: &mut Vec<u32>, graph: &mut StreetGraph| {
            for pair in run.windows(2) {
                let (a, b) = (pair[0], pair[1]);
                if a == b {
                    continue;
                }
                let length_m =
                    (graph.nodes[a as usize].pos_enu - graph.nodes[b as usize].pos_enu).length();
                let e = graph.edges.len() as u32;
                graph.edges.push(GraphEdge {
                    a,
                    b,
                    street: street_idx,
                    length_m,
                });
                graph.adjacency[a as usize].push(e);
                graph.adjacency[b as usize].push(e);
            }
            run.clear();
        };
        for id in &way.node_ids {
            let Some(ll) = data.nodes.get(id) else {
                flush(&mut run, &mut graph);
                continue;
            };
            let idx = *graph.index_of.entry(*id).or_insert_with(|| {
                graph.nodes.push(GraphNode {
                    osm_id: *id,
                    pos_enu: frame.to_enu(*ll),
                });
                graph.adjacency.push(Vec::new());
                (graph.nodes.len() - 1) as u32
            });
            run.push(idx);
            all_nodes.push(idx);
        }
        flush(&mut run, &mut graph);
        if all_nodes.len() < 2 {
            continue;
        }
        streets.push(Street {
            osm_id: way.id,
            name: way.tags.get("name").map(str::to_owned),
            width_m: width_from_tags(&way.tags, &highway),
            carriageway_m: carriageway_from_tags(&way.tags, &highway),
            sidewalks_m: tagged_sidewalks_m(&way.tags),
            is_footway: is_footway_class(&highway),
            carries_vehicles: carries_vehicles(&way.tags, &highway),
            oneway: oneway_of(&way.tags),
            in_junction: way.tags.is("junction", "intersection"),

            highway,
            nodes: all_nodes,
        });
    }
    // The roads a walker may not use, where they meet the walkable ones.
    for way in &data.ways {
        let Some(highway) = way.tags.get("highway") else {
            continue;
        };
        if is_walkable(&way.tags) || !is_carriageway_class(highway) {
            continue;
        }
        let mut points_enu = Vec::with_capacity(way.node_ids.len());
        let mut meets = Vec::new();
        for id in &way.node_ids {
            let Some(ll) = data.nodes.get(id) else {
                continue;
            };
            if let Some(&i) = graph.index_of.get(id) {
                meets.push((i, points_enu.len()));
            }
            points_enu.push(frame.to_enu(*ll));
        }
        if meets.is_empty() || points_enu.len() < 2 {
            continue;
        }
        let w = graph.closed_ways.len() as u32;
        for &(i, k) in &meets {
            graph.closed_at.entry(i).or_default().push((w, k as u32));
        }
        graph.closed_ways.push(ClosedWay {
            osm_id: way.id,
            points_enu,
            carriageway_m: carriageway_from_tags(&way.tags, highway),
            sidewalks_m: tagged_sidewalks_m(&way.tags),
            carries_vehicles: carries_vehicles(&way.tags, highway),
            oneway: oneway_of(&way.tags),
        });
    }
    for rel in &data.relations {
        if let Some((via, r)) = turn_restriction_of(rel) {
            if let Some(&n) = graph.index_of.get(&via) {
                graph.restrictions.entry(n).or_default().push(r);
            }
        }
    }
    (streets, graph)
}

/// Whether a `highway` class is paved for vehicles: roads of every class
/// and cycleways; not the paths of [`is_footway_class`], pedestrian
/// streets, or values that are no way in use.
fn is_carriageway_class(highway: &str) -> bool {
    (highway == "cycleway" || !is_footway_class(highway))
        && !matches!(
            highway,
            "pedestrian"
                | "proposed"
                | "construction"
                | "abandoned"
                | "platform"
                | "elevator"
                | "via_ferrata"
                | "raceway"
                | "bus_stop"
                | "street_lamp"
                | "traffic_signals"
        )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::LatLon;
    use crate::map::osm::OsmWay;

    #[test]
    fn turn_restrictions_are_read_at_their_via_nodes() {
        use crate::map::osm::{Member, OsmBuilder};
        let mut b = OsmBuilder::new(LatLon::new(60.17, 24.94));
        let road = [("highway", "residential")];
        let w = b.node(-50.0, 0.0);
        let c = b.node(0.0, 0.0);
        let e = b.node(50.0, 0.0);
        let s = b.node(0.0, -50.0);
        let west = b.way(&[w, c], &road);
        let east = b.way(&[c, e], &road);
        let south = b.way(&[s, c], &road);
        let m = |kind, id, role: &str| Member {
            kind,
            id,
            role: role.into(),
        };
        let (n, wy) = (MemberKind::Node, MemberKind::Way);
        fn restriction(value: &str) -> [(&str, &str); 2] {
            [("type", "restriction"), ("restriction", value)]
        }
        let members = |from, via, to| vec![m(wy, from, "from"), m(n, via, "via"), m(wy, to, "to")];
        b.relation(members(east, c, south), &restriction("no_left_turn"));
        b.relation(members(south, c, east), &restriction("only_right_turn"));
        // Not read: a via way, two `from` ways, a conditional or
        // unknown value, another relation type, a via node off the graph.
        b.relation(
            vec![m(wy, east, "from"), m(wy, west, "via"), m(wy, south, "to")],
            &restriction("no_u_turn"),
        );
        let mut two_from = members(east, c, south);
        two_from.push(m(wy, west, "from"));
        b.relation(two_from, &restriction("no_left_turn"));
        b.relation(
            members(west, c, south),
            &[
                ("type", "restriction"),
                ("restriction:conditional", "no_right_turn @ (Mo-Fr)"),
            ],
        );
        b.relation(members(west, c, south), &restriction("give_way"));
        b.relation(members(west, c, south), &[("type", "route")]);
        b.relation(members(west, 999_999, south), &restriction("no_right_turn"));
        let data = b.finish();
        let frame = LocalFrame::new(LatLon::new(60.17, 24.94));
        let (_, graph) = build_streets(&data, &frame);
        let at = graph.node_of(c).unwrap();
        assert_eq!(graph.restrictions.len(), 1);
        let read = &graph.restrictions[&at];
        assert_eq!(
            read,
            &[
                TurnRestriction {
                    from_way: east,
                    to_way: south,
                    only: false
                },
                TurnRestriction {
                    from_way: south,
                    to_way: east,
                    only: true
                }
            ]
        );
        // "No left turn" forbids that one turn; "only right" every turn
        // from its way but the one.
        assert!(read[0].forbids(east, south) && !read[0].forbids(east, west));
        assert!(read[1].forbids(south, west) && !read[1].forbids(south, east));
        assert!(!read[1].forbids(west, east));
    }

    #[test]
    fn the_driving_side_is_read_from_dual_carriageways() {
        // Two one-way carriageways 12 m apart running east-west, 200 m
        // long; a lone one-way street far off, which has no oncoming half.
        let frame = LocalFrame::new(LatLon::new(60.17, 24.94));
        let extract = |eastbound_north: bool, lone: bool| {
            let mut data = OsmData::default();
            let (north, south) = (6.0, -6.0);
            let at = |id: i64, e: f64, n: f64| (id, frame.to_latlon(DVec2::new(e, n)));
            for (id, ll) in [
                at(1, 0.0, north),
                at(2, 200.0, north),
                at(3, 0.0, south),
                at(4, 200.0, south),
                at(5, 0.0, 500.0),
                at(6, 100.0, 500.0),
            ] {
                data.nodes.insert(id, ll);
            }
            let way = |id: i64, nodes: &[i64], oneway: &str| OsmWay {
                id,
                node_ids: nodes.to_vec(),
                tags: Tags::from_pairs([("highway", "primary"), ("oneway", oneway)]),
            };
            // Node order and `oneway=-1` are both read: the northern half
            // runs 1 -> 2 (east) or is tagged against its nodes.
            let northern = if eastbound_north { "yes" } else { "-1" };
            data.ways = vec![way(10, &[1, 2], northern), way(11, &[4, 3], northern)];
            if lone {
                data.ways = vec![way(12, &[5, 6], "yes")];
            }
            data
        };
        // Eastbound traffic on the southern half keeps right.
        assert_eq!(
            driving_side_of(&extract(false, false), &frame),
            Some(DrivingSide::Right)
        );
        assert_eq!(
            driving_side_of(&extract(true, false), &frame),
            Some(DrivingSide::Left)
        );
        assert_eq!(driving_side_of(&extract(true, true), &frame), None);
    }

    /// A residential street (nodes 1-2-3) crossed at node 2 by a motorway
    /// (4-2-5), ended at node 3 by a `foot=no` trunk link (3-6) and a
    /// footway (3-7): the closed roads are counted where they meet the
    /// graph, and only there; the oneway direction is read.
    #[test]
    fn roads_closed_to_walkers_are_counted_where_they_meet_the_graph() {
        let mut data = OsmData::default();
        for i in 1..=7 {
            data.nodes.insert(
                i,
                LatLon::new(60.17 + 1e-4 * i as f64, 24.94 + 1e-4 * (i % 3) as f64),
            );
        }
        let way = |id: i64, nodes: &[i64], tags: &[(&str, &str)]| OsmWay {
            id,
            node_ids: nodes.to_vec(),
            tags: Tags::from_pairs(tags.iter().copied()),
        };
        data.ways = vec![
            way(
                10,
                &[1, 2, 3],
                &[("highway", "residential"), ("oneway", "-1")],
            ),
            way(11, &[4, 2, 5], &[("highway", "motorway")]),
            way(12, &[3, 6], &[("highway", "trunk_link"), ("foot", "no")]),
            way(13, &[3, 7], &[("highway", "footway")]),
        ];
        let (streets, graph) = build_streets(&data, &LocalFrame::new(LatLon::new(60.17, 24.94)));
        assert_eq!(streets.len(), 2);
        assert_eq!((streets[0].oneway, streets[1].oneway), (-1, 0));
        let closed = |id: i64| graph.closed_roads(graph.node_of(id).unwrap());
        assert_eq!((closed(1), closed(2), closed(3), closed(7)), (0, 2, 1, 0));
        assert!(graph.node_of(4).is_none());
        // Their centre lines are kept where they meet: the motorway through
        // node 2 (its second point), the trunk link from node 3 (its
        // first), one way each way.
        let ways: Vec<(i64, usize, i8)> = graph
            .closed_ways
            .iter()
            .map(|w| (w.osm_id, w.points_enu.len(), w.oneway))
            .collect();
        assert_eq!(ways, [(11, 3, 0), (12, 2, 0)]);
        let at = |id: i64| graph.closed_at.get(&graph.node_of(id).unwrap()).cloned();
        assert_eq!(
            (at(2), at(3), at(1)),
            (Some(vec![(0, 1)]), Some(vec![(1, 0)]), None)
        );
    }

    #[test]
    fn walkability_rules() {
        let t = |pairs: &[(&str, &str)]| Tags::from_pairs(pairs.iter().copied());
        assert!(is_walkable(&t(&[("highway", "footway")])));
        assert!(is_walkable(&t(&[("highway", "primary")])));
        assert!(is_walkable(&t(&[("highway", "secondary_link")])));
        assert!(!is_walkable(&t(&[("highway", "motorway")])));
        assert!(is_walkable(&t(&[("highway", "trunk")])));
        assert!(!is_walkable(&t(&[
            ("highway", "trunk"),
            ("motorroad", "yes")
        ])));
        assert!(!is_walkable(&t(&[
            ("highway", "trunk_link"),
            ("foot", "no")
        ])));
        assert!(!is_walkable(&t(&[("highway", "footway"), ("foot", "no")])));
        assert!(!is_walkable(&t(&[
            ("highway", "service"),
            ("access", "private")
        ])));
        assert!(is_walkable(&t(&[
            ("highway", "service"),
            ("access", "private"),
            ("foot", "yes")
        ])));
        assert!(!is_walkable(&t(&[("highway", "cycleway")])));
        assert!(is_walkable(&t(&[
            ("highway", "cycleway"),
            ("foot", "designated")
        ])));
        assert!(!is_walkable(&t(&[("building", "yes")])));
    }

    #[test]
    fn who_drives_where() {
        let t = |pairs: &[(&str, &str)]| Tags::from_pairs(pairs.iter().copied());
        let drives = |pairs: &[(&str, &str)], highway| carries_vehicles(&t(pairs), highway);
        assert!(drives(&[], "residential"));
        assert!(drives(&[("access", "private")], "service"));
        assert!(drives(&[("motor_vehicle", "destination")], "unclassified"));
        // Closed to all, or to motor vehicles: no traffic.
        assert!(!drives(&[("access", "no")], "trunk"));
        assert!(!drives(&[("motor_vehicle", "no")], "primary"));
        assert!(!drives(
            &[("vehicle", "no"), ("foot", "yes")],
            "residential"
        ));
        // ... unless buses or some motor vehicles may.
        assert!(drives(
            &[("access", "no"), ("bus", "designated")],
            "primary_link"
        ));
        assert!(drives(
            &[("motor_vehicle", "no"), ("psv", "yes")],
            "service"
        ));
        // A pedestrian street carries deliveries only where they are
        // allowed; paths never carry vehicles.
        assert!(!drives(&[], "pedestrian"));
        assert!(drives(&[("motor_vehicle", "destination")], "pedestrian"));
        assert!(!drives(&[("motor_vehicle", "yes")], "footway"));
        assert!(!drives(&[], "cycleway"));
    }

    #[test]
    fn sidewalks_tagged_on_roads() {
        let t =
            |pairs: &[(&str, &str)]| tagged_sidewalks_m(&Tags::from_pairs(pairs.iter().copied()));
        assert_eq!(t(&[]), [0.0, 0.0]);
        assert_eq!(t(&[("sidewalk", "yes")]), [1.5, 1.5]);
        assert_eq!(t(&[("sidewalk", "left")]), [1.5, 0.0]);
        for none in ["no", "none", "separate", "this", ""] {
            assert_eq!(t(&[("sidewalk", none)]), [0.0, 0.0], "{none:?}");
        }
        // Per side, the side's own key wins over `both`, and over `sidewalk`.
        assert_eq!(
            t(&[("sidewalk:both", "yes"), ("sidewalk:left", "separate")]),
            [0.0, 1.5]
        );
        assert_eq!(
            t(&[("sidewalk", "both"), ("sidewalk:both", "separate")]),
            [0.0, 0.0]
        );
        // Widths: the side's, else both sides', else the road's sidewalks'.
        assert_eq!(
            t(&[
                ("sidewalk", "both"),
                ("sidewalk:width", "2"),
                ("sidewalk:left:width", "3 m")
            ]),
            [3.0, 2.0]
        );
        assert_eq!(
            t(&[("sidewalk", "right"), ("sidewalk:both:width", "6'")]),
            [0.0, 6.0 * 0.3048]
        );
        // Broken or absurd widths fall back to the default.
        for bad in ["wide", "-2", "0", "0.1", "40", "nan", "1e400"] {
            assert_eq!(
                t(&[("sidewalk", "right"), ("sidewalk:right:width", bad)]),
                [0.0, SIDEWALK_M],
                "{bad:?}"
            );
        }
    }

    #[test]
    fn widths() {
        let t = |pairs: &[(&str, &str)]| Tags::from_pairs(pairs.iter().copied());
        assert_eq!(width_from_tags(&t(&[("width", "4.5")]), "footway"), 4.5);
        assert_eq!(width_from_tags(&t(&[("lanes", "2")]), "primary"), 6.0);
        assert_eq!(width_from_tags(&t(&[]), "primary"), 12.0);
        assert_eq!(
            width_from_tags(&t(&[("width", "nonsense")]), "footway"),
            2.0
        );
        // The carriageway: tagged widths and lanes as the street's; else a
        // lane each way by class, one on a oneway road.
        assert_eq!(
            carriageway_from_tags(&t(&[("width", "4.5")]), "primary"),
            4.5
        );
        assert_eq!(
            carriageway_from_tags(&t(&[("lanes", "4")]), "primary"),
            12.0
        );
        // A motorway (closed to walkers, paved where it meets the streets)
        // counts in lanes too.
        assert_eq!(carriageway_from_tags(&t(&[]), "motorway"), 7.0);
        assert_eq!(
            carriageway_from_tags(&t(&[("oneway", "yes")]), "motorway_link"),
            3.5
        );
        assert_eq!(carriageway_from_tags(&t(&[]), "living_street"), 5.0);
        assert_eq!(carriageway_from_tags(&t(&[]), "primary"), 7.0);
        assert_eq!(
            carriageway_from_tags(&t(&[("oneway", "yes")]), "primary"),
            3.5
        );
        assert_eq!(
            carriageway_from_tags(&t(&[("junction", "roundabout")]), "residential"),
            3.0
        );
        assert_eq!(carriageway_from_tags(&t(&[]), "service"), 4.0);
        assert_eq!(carriageway_from_tags(&t(&[]), "footway"), 2.0);
    }
}
