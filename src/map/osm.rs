//! Raw OpenStreetMap elements: nodes, ways and relations with their tags.
//!
//! This is what a reader ([`crate::map::pbf`]) gives and what the map model
//! ([`crate::map::Map::build`]) takes. Tests build small maps from these
//! types by hand.

use std::collections::HashMap;

use crate::frame::LatLon;

/// The tags of an OSM element, sorted by key.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Tags(Vec<(String, String)>);

impl Tags {
    /// Tags from key/value pairs (later duplicates of a key win).
    pub fn from_pairs<K: Into<String>, V: Into<String>>(
        pairs: impl IntoIterator<Item = (K, V)>,
    ) -> Self {
        let mut v: Vec<(String, String)> = pairs
            .into_iter()
            .map(|(k, v)| (k.into(), v.into()))
            .collect();
        v.reverse();
        v.sort_by(|a, b| a.0.cmp(&b.0));
        v.dedup_by(|a, b| a.0 == b.0);
        Tags(v)
    }

    /// The value of `key`, if tagged.
    pub fn get(&self, key: &str) -> Option<&str> {
        self.0
            .binary_search_by(|(k, _)| k.as_str().cmp(key))
            .ok()
            .map(|i| self.0[i].1.as_str())
    }

    /// Whether `key` is tagged with `value`.
    pub fn is(&self, key: &str, value: &str) -> bool {
        self.get(key) == Some(value)
    }

    /// All tags as `(key, value)`.
    pub fn iter(&self) -> impl Iterator<Item = (&str, &str)> {
        self.0.iter().map(|(k, v)| (k.as_str(), v.as_str()))
    }

    /// Whether there are no tags.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
}

/// The kind of a relation member.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MemberKind {
    /// A node member.
    Node,
    /// A way member.
    Way,
    /// A relation member.
    Relation,
}

/// One member of a relation.
#[derive(Debug, Clone, PartialEq)]
pub struct Member {
    /// The member's element kind.
    pub kind: MemberKind,
    /// The member's OSM id.
    pub id: i64,
    /// The member's role (`outer`, `inner`, ...).
    pub role: String,
}

/// An OSM way: an ordered list of node ids.
#[derive(Debug, Clone, PartialEq)]
pub struct OsmWay {
    /// The way's OSM id.
    pub id: i64,
    /// Its node ids in order.
    pub node_ids: Vec<i64>,
    /// Its tags.
    pub tags: Tags,
}

/// An OSM relation.
#[derive(Debug, Clone, PartialEq)]
pub struct OsmRelation {
    /// The relation's OSM id.
    pub id: i64,
    /// Its members in order.
    pub members: Vec<Member>,
    /// Its tags.
    pub tags: Tags,
}

/// The elements of an extract.
#[derive(Debug, Clone, Default)]
pub struct OsmData {
    /// Every node's position by id.
    pub nodes: HashMap<i64, LatLon>,
    /// The tags of nodes that have any.
    pub node_tags: HashMap<i64, Tags>,
    /// All ways.
    pub ways: Vec<OsmWay>,
    /// All relations.
    pub relations: Vec<OsmRelation>,
    /// The bounding box the file's header declares: (south-west, north-east).
    pub bbox: Option<(LatLon, LatLon)>,
}

impl OsmData {
    /// The median latitude and longitude of the nodes: a centre that a few
    /// stray far nodes do not move. `None` when there are no nodes.
    pub fn median_node(&self) -> Option<LatLon> {
        if self.nodes.is_empty() {
            return None;
        }
        let mut lats: Vec<f64> = self.nodes.values().map(|p| p.lat).collect();
        let mut lons: Vec<f64> = self.nodes.values().map(|p| p.lon).collect();
        let mid = lats.len() / 2;
        let (_, lat, _) = lats.select_nth_unstable_by(mid, f64::total_cmp);
        let (_, lon, _) = lons.select_nth_unstable_by(mid, f64::total_cmp);
        Some(LatLon::new(*lat, *lon))
    }

    /// The data without the nodes `keep` refuses (and their tags); ways and
    /// relations keep their lists, so readers see those nodes as missing.
    pub fn without_nodes(&self, keep: impl Fn(LatLon) -> bool) -> OsmData {
        let nodes: HashMap<i64, LatLon> = self
            .nodes
            .iter()
            .filter(|(_, &p)| keep(p))
            .map(|(&id, &p)| (id, p))
            .collect();
        let node_tags = self
            .node_tags
            .iter()
            .filter(|(id, _)| nodes.contains_key(id))
            .map(|(&id, t)| (id, t.clone()))
            .collect();
        OsmData {
            nodes,
            node_tags,
            ways: self.ways.clone(),
            relations: self.relations.clone(),
            bbox: self.bbox,
        }
    }

    /// The centre of the extract: the header's bounding box if it has one,
    /// else the bounding box of the nodes. `None` when there are no nodes and
    /// no header box.
    pub fn centre(&self) -> Option<LatLon> {
        let (sw, ne) = match self.bbox {
            Some(b) => b,
            None => {
                let mut it = self.nodes.values();
                let first = *it.next()?;
                let (mut sw, mut ne) = (first, first);
                for p in it {
                    sw.lat = sw.lat.min(p.lat);
                    sw.lon = sw.lon.min(p.lon);
                    ne.lat = ne.lat.max(p.lat);
                    ne.lon = ne.lon.max(p.lon);
                }
                (sw, ne)
            }
        };
        Some(LatLon::new(
            0.5 * (sw.lat + ne.lat),
            0.5 * (sw.lon + ne.lon),
        ))
    }
}

/// An OSM element reference, written as OSM tools do: `n123`, `w123`, `r123`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum OsmId {
    /// A node.
    Node(i64),
    /// A way.
    Way(i64),
    /// A relation.
    Relation(i64),
}

impl std::fmt::Display for OsmId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            OsmId::Node(id) => write!(f, "n{id}"),
            OsmId::Way(id) => write!(f, "w{id}"),
            OsmId::Relation(id) => write!(f, "r{id}"),
        }
    }
}

impl std::str::FromStr for OsmId {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let s = s.trim();
        let (kind, rest) = s.split_at(s.chars().next().map_or(0, |c| c.len_utf8()));
        let id: i64 = rest
            .parse()
            .map_err(|_| format!("{s:?} is not an OSM id like w123 or r456"))?;
        match kind {
            "n" | "N" => Ok(OsmId::Node(id)),
            "w" | "W" => Ok(OsmId::Way(id)),
            "r" | "R" => Ok(OsmId::Relation(id)),
            _ => Err(format!("{s:?} is not an OSM id like w123 or r456")),
        }
    }
}

impl serde::Serialize for OsmId {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> serde::Deserialize<'de> for OsmId {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        s.parse().map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tags_lookup_and_duplicates() {
        let t = Tags::from_pairs([("b", "1"), ("a", "2"), ("b", "3")]);
        assert_eq!(t.get("a"), Some("2"));
        assert_eq!(t.get("b"), Some("3"));
        assert_eq!(t.get("c"), None);
        assert!(t.is("a", "2"));
    }

    #[test]
    fn osm_ids_round_trip() {
        for id in [OsmId::Way(123), OsmId::Relation(456), OsmId::Node(7)] {
            assert_eq!(id.to_string().parse::<OsmId>().unwrap(), id);
        }
        assert!("x12".parse::<OsmId>().is_err());
        assert!("w".parse::<OsmId>().is_err());
        assert!("".parse::<OsmId>().is_err());
        assert!("wé".parse::<OsmId>().is_err());
    }
}

/// Builds small [`OsmData`] by hand in metres around an origin, for tests
/// and examples.
///
/// ```
/// use wayglass::map::osm::OsmBuilder;
/// use wayglass::frame::LatLon;
/// let mut b = OsmBuilder::new(LatLon::new(60.17, 24.94));
/// let a = b.node(0.0, 0.0);
/// let c = b.node(0.0, 50.0);
/// b.way(&[a, c], &[("highway", "residential")]);
/// assert_eq!(b.data().ways.len(), 1);
/// ```
#[derive(Debug, Clone)]
pub struct OsmBuilder {
    frame: crate::frame::LocalFrame,
    data: OsmData,
    next_id: i64,
}

impl OsmBuilder {
    /// An empty extract whose frame origin (and declared centre) is `origin`.
    pub fn new(origin: LatLon) -> Self {
        let d = 0.01;
        let data = OsmData {
            bbox: Some((
                LatLon::new(origin.lat - d, origin.lon - d),
                LatLon::new(origin.lat + d, origin.lon + d),
            )),
            ..OsmData::default()
        };
        Self {
            frame: crate::frame::LocalFrame::new(origin),
            data,
            next_id: 1,
        }
    }

    fn id(&mut self) -> i64 {
        self.next_id += 1;
        self.next_id - 1
    }

    /// A node at `east_m, north_m`; returns its id.
    pub fn node(&mut self, east_m: f64, north_m: f64) -> i64 {
        let id = self.id();
        let ll = self.frame.to_latlon(glam::DVec2::new(east_m, north_m));
        self.data.nodes.insert(id, ll);
        id
    }

    /// Tags an existing node.
    pub fn tag_node(&mut self, id: i64, tags: &[(&str, &str)]) {
        self.data
            .node_tags
            .insert(id, Tags::from_pairs(tags.iter().copied()));
    }

    /// A way through existing nodes; returns its id.
    pub fn way(&mut self, node_ids: &[i64], tags: &[(&str, &str)]) -> i64 {
        let id = self.id();
        self.data.ways.push(OsmWay {
            id,
            node_ids: node_ids.to_vec(),
            tags: Tags::from_pairs(tags.iter().copied()),
        });
        id
    }

    /// A way through new nodes at the given `(east_m, north_m)` points.
    pub fn way_at(&mut self, points: &[(f64, f64)], tags: &[(&str, &str)]) -> i64 {
        let ids: Vec<i64> = points.iter().map(|&(e, n)| self.node(e, n)).collect();
        self.way(&ids, tags)
    }

    /// A rectangular building way from `(e0, n0)` to `(e1, n1)`.
    pub fn building(&mut self, e0: f64, n0: f64, e1: f64, n1: f64, tags: &[(&str, &str)]) -> i64 {
        let c = [
            self.node(e0, n0),
            self.node(e1, n0),
            self.node(e1, n1),
            self.node(e0, n1),
        ];
        let mut t: Vec<(&str, &str)> = vec![("building", "yes")];
        t.extend_from_slice(tags);
        self.way(&[c[0], c[1], c[2], c[3], c[0]], &t)
    }

    /// A relation; returns its id.
    pub fn relation(&mut self, members: Vec<Member>, tags: &[(&str, &str)]) -> i64 {
        let id = self.id();
        self.data.relations.push(OsmRelation {
            id,
            members,
            tags: Tags::from_pairs(tags.iter().copied()),
        });
        id
    }

    /// The data built so far.
    pub fn data(&self) -> &OsmData {
        &self.data
    }

    /// The data, consuming the builder.
    pub fn finish(self) -> OsmData {
        self.data
    }
}
