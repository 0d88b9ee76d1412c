//! Buildings: footprints from closed ways and multipolygon relations, names
//! and heights.
//!
//! Takes [`OsmData`] and the local frame, gives [`Building`]s with their
//! footprints as `geo` multipolygons in ENU metres, plus counts of what was
//! skipped and why.

use std::collections::{BTreeMap, HashMap};

use geo::{Contains, LineString, MultiPolygon, Point, Polygon};
use glam::DVec2;

use super::osm::{MemberKind, OsmData, OsmId, OsmWay, Tags};
use crate::frame::LocalFrame;

/// Metres per storey, for heights from `building:levels`.
pub const METRES_PER_LEVEL: f64 = 3.0;

/// Where a building's height came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum HeightSource {
    /// The `height` tag.
    Height,
    /// `building:levels` (x 3 m, plus the roof).
    Levels,
    /// Neither was tagged: [`BuildingOptions::default_height_m`].
    Default,
}

/// Options for building assembly.
#[derive(Debug, Clone, PartialEq)]
pub struct BuildingOptions {
    /// Height of a building with neither `height` nor `building:levels`.
    /// Default 12 m: four storeys, a low estimate for a city centre, so that
    /// an untagged building is rarely drawn taller than it is.
    pub default_height_m: f64,
}

impl Default for BuildingOptions {
    fn default() -> Self {
        Self {
            default_height_m: 12.0,
        }
    }
}

/// A building from OSM.
#[derive(Debug, Clone)]
pub struct Building {
    /// The way or relation it came from.
    pub osm_id: OsmId,
    /// The `name` tag.
    pub name: Option<String>,
    /// The `name:xx` variants by language code (`fi`, `sv`, `ja`, ...).
    pub names: BTreeMap<String, String>,
    /// The `building` tag's value (`yes`, `commercial`, ...).
    pub kind: String,
    /// Height of the top above ground, in metres.
    pub height_m: f64,
    /// Where `height_m` came from.
    pub height_source: HeightSource,
    /// Height of the bottom above ground (`min_height`, `building:min_level`),
    /// in metres; 0 for most buildings.
    pub min_height_m: f64,
    /// The footprint in the map's ENU frame (metres); outer rings
    /// counter-clockwise, holes clockwise.
    pub footprint: MultiPolygon<f64>,
    /// Positions of its `entrance=*` nodes (ENU metres), main entrances first.
    pub entrances_enu: Vec<DVec2>,
}

impl Building {
    /// Every name it is known by: `name` first, then the `name:xx` variants.
    pub fn all_names(&self) -> impl Iterator<Item = &str> {
        self.name
            .as_deref()
            .into_iter()
            .chain(self.names.values().map(String::as_str))
    }

    /// The name to show: `name`, else the first variant.
    pub fn display_name(&self) -> Option<&str> {
        self.all_names().next()
    }
}

/// Counts from building assembly.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct BuildingStats {
    /// Buildings from closed ways.
    pub from_ways: usize,
    /// Buildings from multipolygon relations.
    pub from_relations: usize,
    /// Building relations skipped because members are missing from the
    /// extract (cut at its edge).
    pub skipped_incomplete: usize,
    /// Building ways or relations skipped because their rings do not close or
    /// are degenerate.
    pub skipped_invalid: usize,
}

/// Parses an OSM length such as `12`, `12.5 m`, `12,5`, `40'`, `40 ft` or
/// `10'6"` into metres. Takes the first value of a `;` list.
///
/// ```
/// use wayglass::map::buildings::parse_length_m;
/// assert_eq!(parse_length_m("12 m"), Some(12.0));
/// assert!((parse_length_m("40'").unwrap() - 12.192).abs() < 1e-9);
/// assert_eq!(parse_length_m("tall"), None);
/// ```
pub fn parse_length_m(s: &str) -> Option<f64> {
    let s = s.split(';').next()?.trim();
    if s.is_empty() {
        return None;
    }
    // Feet and inches: 10'6" or 10' 6" or 40'.
    if let Some((feet, rest)) = s.split_once('\'') {
        let feet: f64 = feet.trim().parse().ok()?;
        let rest = rest.trim().trim_end_matches('"').trim();
        let inches: f64 = if rest.is_empty() {
            0.0
        } else {
            rest.parse().ok()?
        };
        let m = feet * 0.3048 + inches * 0.0254;
        return (m.is_finite() && m >= 0.0).then_some(m);
    }
    let num_end = s
        .find(|c: char| !(c.is_ascii_digit() || c == '.' || c == ',' || c == '-' || c == '+'))
        .unwrap_or(s.len());
    let (num, unit) = s.split_at(num_end);
    let value: f64 = num.replace(',', ".").parse().ok()?;
    let factor = match unit.trim() {
        "" | "m" | "meter" | "meters" | "metre" | "metres" => 1.0,
        "ft" | "feet" | "foot" => 0.3048,
        "cm" => 0.01,
        "km" => 1000.0,
        "mi" => 1609.344,
        _ => return None,
    };
    let m = value * factor;
    (m.is_finite() && m >= 0.0).then_some(m)
}

fn parse_levels(s: &str) -> Option<f64> {
    let v: f64 = s.split(';').next()?.trim().replace(',', ".").parse().ok()?;
    (v.is_finite() && (0.0..=500.0).contains(&v)).then_some(v)
}

/// Height, its source and the bottom height from a building's tags.
pub fn heights_from_tags(tags: &Tags, options: &BuildingOptions) -> (f64, HeightSource, f64) {
    let roof_m = tags
        .get("roof:height")
        .and_then(parse_length_m)
        .or_else(|| {
            tags.get("roof:levels")
                .and_then(parse_levels)
                .map(|l| l * METRES_PER_LEVEL)
        })
        .unwrap_or(0.0);
    let (height, source) = if let Some(h) = tags.get("height").and_then(parse_length_m) {
        (h, HeightSource::Height)
    } else if let Some(l) = tags.get("building:levels").and_then(parse_levels) {
        (l * METRES_PER_LEVEL + roof_m, HeightSource::Levels)
    } else {
        (options.default_height_m, HeightSource::Default)
    };
    let min = tags
        .get("min_height")
        .and_then(parse_length_m)
        .or_else(|| {
            tags.get("building:min_level")
                .and_then(parse_levels)
                .map(|l| l * METRES_PER_LEVEL)
        })
        .unwrap_or(0.0);
    // A bottom above the top is a tagging error: keep the top, clamp the
    // bottom, so the building still has a volume.
    let height = height.max(0.5);
    let min = min.min(height - 0.5).max(0.0);
    (height, source, min)
}

fn is_building(tags: &Tags) -> bool {
    matches!(tags.get("building"), Some(v) if v != "no")
}

fn names_from_tags(tags: &Tags) -> (Option<String>, BTreeMap<String, String>) {
    let name = tags.get("name").map(str::to_owned);
    let names = tags
        .iter()
        .filter_map(|(k, v)| {
            k.strip_prefix("name:")
                .filter(|lang| !lang.is_empty() && !lang.contains(':'))
                .map(|lang| (lang.to_owned(), v.to_owned()))
        })
        .collect();
    (name, names)
}

/// A ring of node ids, closed (first == last), or `None` if a node is
/// missing.
fn ring_coords(node_ids: &[i64], data: &OsmData, frame: &LocalFrame) -> Option<LineString<f64>> {
    let mut coords = Vec::with_capacity(node_ids.len());
    for id in node_ids {
        let ll = data.nodes.get(id)?;
        let p = frame.to_enu(*ll);
        coords.push(geo::coord! { x: p.x, y: p.y });
    }
    Some(LineString::new(coords))
}

/// Joins way node lists end to end into closed rings. Returns `None` when
/// some ways cannot be closed into rings.
fn assemble_rings(mut parts: Vec<Vec<i64>>) -> Option<Vec<Vec<i64>>> {
    let mut rings = Vec::new();
    parts.retain(|p| p.len() >= 2);
    while let Some(mut ring) = parts.pop() {
        while ring.first() != ring.last() {
            let end = *ring.last()?;
            let next = parts
                .iter()
                .position(|p| p.first() == Some(&end) || p.last() == Some(&end))?;
            let mut part = parts.swap_remove(next);
            if part.first() != Some(&end) {
                part.reverse();
            }
            ring.extend_from_slice(&part[1..]);
        }
        if ring.len() < 4 {
            return None;
        }
        rings.push(ring);
    }
    Some(rings)
}

/// Builds polygons from rings: a ring inside an odd number of other rings is a
/// hole of the smallest ring that contains it.
fn polygons_from_rings(rings: Vec<LineString<f64>>) -> MultiPolygon<f64> {
    use geo::Area;
    let polys: Vec<Polygon<f64>> = rings
        .iter()
        .map(|r| Polygon::new(r.clone(), vec![]))
        .collect();
    let areas: Vec<f64> = polys.iter().map(|p| p.unsigned_area()).collect();
    let n = rings.len();
    // containers[i]: rings that contain ring i (tested with a vertex of i).
    let mut parent: Vec<Option<usize>> = vec![None; n];
    let mut depth = vec![0usize; n];
    for i in 0..n {
        let Some(c) = rings[i].0.first() else {
            continue;
        };
        let probe = Point::new(c.x, c.y);
        let mut best: Option<usize> = None;
        for j in 0..n {
            if i == j || areas[j] <= areas[i] {
                continue;
            }
            if polys[j].contains(&probe) || polys[j].exterior().0.contains(c) {
                depth[i] += 1;
                if best.is_none_or(|b| areas[j] < areas[b]) {
                    best = Some(j);
                }
            }
        }
        parent[i] = best;
    }
    let mut outers: Vec<(usize, Vec<LineString<f64>>)> = Vec::new();
    let mut outer_index = HashMap::new();
    for (i, d) in depth.iter().enumerate() {
        if d % 2 == 0 {
            outer_index.insert(i, outers.len());
            outers.push((i, Vec::new()));
        }
    }
    for i in 0..n {
        if depth[i] % 2 == 1 {
            if let Some(o) = parent[i].and_then(|p| outer_index.get(&p)) {
                outers[*o].1.push(rings[i].clone());
            }
        }
    }
    let mut mp = MultiPolygon::new(
        outers
            .into_iter()
            .map(|(i, holes)| Polygon::new(rings[i].clone(), holes))
            .collect(),
    );
    use geo::orient::{Direction, Orient};
    mp = mp.orient(Direction::Default);
    mp
}

fn entrances_on(node_ids: &[i64], data: &OsmData, frame: &LocalFrame) -> Vec<DVec2> {
    let mut found: Vec<(bool, DVec2)> = node_ids
        .iter()
        .filter_map(|id| {
            let tags = data.node_tags.get(id)?;
            let e = tags
                .get("entrance")
                .or_else(|| tags.get("door").map(|_| "yes"))?;
            if e == "no" || e == "emergency" || e == "exit" {
                return None;
            }
            let main = e == "main";
            Some((main, frame.to_enu(*data.nodes.get(id)?)))
        })
        .collect();
    found.sort_by_key(|(main, _)| !*main);
    found.dedup_by(|a, b| a.1 == b.1);
    found.into_iter().map(|(_, p)| p).collect()
}

fn make_building(
    osm_id: OsmId,
    tags: &Tags,
    footprint: MultiPolygon<f64>,
    entrances_enu: Vec<DVec2>,
    options: &BuildingOptions,
) -> Building {
    let (name, names) = names_from_tags(tags);
    let (height_m, height_source, min_height_m) = heights_from_tags(tags, options);
    Building {
        osm_id,
        name,
        names,
        kind: tags.get("building").unwrap_or("yes").to_owned(),
        height_m,
        height_source,
        min_height_m,
        footprint,
        entrances_enu,
    }
}

/// Assembles every building of the extract.
pub fn assemble_buildings(
    data: &OsmData,
    frame: &LocalFrame,
    options: &BuildingOptions,
) -> (Vec<Building>, BuildingStats) {
    use geo::Area;
    let mut stats = BuildingStats::default();
    let mut out = Vec::new();
    let ways_by_id: HashMap<i64, &OsmWay> = data.ways.iter().map(|w| (w.id, w)).collect();

    for way in &data.ways {
        if !is_building(&way.tags) || way.tags.is("area", "no") {
            continue;
        }
        let closed = way.node_ids.len() >= 4 && way.node_ids.first() == way.node_ids.last();
        let Some(ring) = closed
            .then(|| ring_coords(&way.node_ids, data, frame))
            .flatten()
        else {
            // Unclosed building ways, and closed ways whose nodes the
            // extract cut, are not areas.
            if closed {
                stats.skipped_incomplete += 1;
            } else {
                stats.skipped_invalid += 1;
            }
            continue;
        };
        let footprint = polygons_from_rings(vec![ring]);
        if footprint.unsigned_area() <= 0.0 {
            stats.skipped_invalid += 1;
            continue;
        }
        let entrances = entrances_on(&way.node_ids, data, frame);
        out.push(make_building(
            OsmId::Way(way.id),
            &way.tags,
            footprint,
            entrances,
            options,
        ));
        stats.from_ways += 1;
    }

    for rel in &data.relations {
        if !is_building(&rel.tags)
            || !matches!(
                rel.tags.get("type"),
                Some("multipolygon") | Some("boundary")
            )
        {
            continue;
        }
        let mut parts = Vec::new();
        let mut complete = true;
        let mut member_nodes = Vec::new();
        for m in rel.members.iter().filter(|m| m.kind == MemberKind::Way) {
            if !matches!(m.role.as_str(), "outer" | "inner" | "") {
                continue;
            }
            match ways_by_id.get(&m.id) {
                Some(w) if w.node_ids.iter().all(|n| data.nodes.contains_key(n)) => {
                    parts.push(w.node_ids.clone());
                    member_nodes.extend_from_slice(&w.node_ids);
                }
                _ => {
                    complete = false;
                    break;
                }
            }
        }
        if !complete {
            stats.skipped_incomplete += 1;
            continue;
        }
        let Some(rings) = assemble_rings(parts) else {
            stats.skipped_invalid += 1;
            continue;
        };
        let rings: Vec<LineString<f64>> = rings
            .iter()
            .filter_map(|r| ring_coords(r, data, frame))
            .collect();
        let footprint = polygons_from_rings(rings);
        if footprint.0.is_empty() || footprint.unsigned_area() <= 0.0 {
            stats.skipped_invalid += 1;
            continue;
        }
        let entrances = entrances_on(&member_nodes, data, frame);
        out.push(make_building(
            OsmId::Relation(rel.id),
            &rel.tags,
            footprint,
            entrances,
            options,
        ));
        stats.from_relations += 1;
    }
    (out, stats)
}

/// Groups of buildings whose footprints overlap (a building and its part,
/// a complex and the buildings mapped inside it): `group[i]` is the
/// smallest index of the group building `i` belongs to. Touching footprints
/// (party walls) do not overlap.
pub fn overlap_groups(buildings: &[Building]) -> Vec<usize> {
    use geo::{Area, BooleanOps, BoundingRect};
    use rstar::primitives::{GeomWithData, Rectangle};
    use rstar::RTreeObject;
    let boxes: Vec<GeomWithData<Rectangle<[f64; 2]>, usize>> = buildings
        .iter()
        .enumerate()
        .filter_map(|(i, b)| {
            let r = b.footprint.bounding_rect()?;
            Some(GeomWithData::new(
                Rectangle::from_corners([r.min().x, r.min().y], [r.max().x, r.max().y]),
                i,
            ))
        })
        .collect();
    let tree = rstar::RTree::bulk_load(boxes.clone());
    let mut parent: Vec<usize> = (0..buildings.len()).collect();
    fn find(p: &mut [usize], mut i: usize) -> usize {
        while p[i] != i {
            p[i] = p[p[i]];
            i = p[i];
        }
        i
    }
    for b in &boxes {
        let i = b.data;
        for other in tree.locate_in_envelope_intersecting(b.geom().envelope()) {
            let j = other.data;
            if j <= i {
                continue;
            }
            let shared = buildings[i]
                .footprint
                .intersection(&buildings[j].footprint)
                .unsigned_area();
            if shared > 1.0 {
                let (a, c) = (find(&mut parent, i), find(&mut parent, j));
                parent[a.max(c)] = a.min(c);
            }
        }
    }
    (0..buildings.len()).map(|i| find(&mut parent, i)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lengths_in_units() {
        assert_eq!(parse_length_m("12"), Some(12.0));
        assert_eq!(parse_length_m("12.5 m"), Some(12.5));
        assert_eq!(parse_length_m("12,5"), Some(12.5));
        assert_eq!(parse_length_m("12m"), Some(12.0));
        assert!((parse_length_m("40 ft").unwrap() - 12.192).abs() < 1e-9);
        assert!((parse_length_m("10'6\"").unwrap() - (3.048 + 0.1524)).abs() < 1e-9);
        assert_eq!(parse_length_m("15;20"), Some(15.0));
        assert_eq!(parse_length_m(""), None);
        assert_eq!(parse_length_m("-3"), None);
        assert_eq!(parse_length_m("NaN"), None);
        assert_eq!(parse_length_m("1e999"), None);
        assert_eq!(parse_length_m("12 furlongs"), None);
    }

    #[test]
    fn heights_from_levels_and_defaults() {
        let o = BuildingOptions::default();
        let t = Tags::from_pairs([("building", "yes"), ("building:levels", "5")]);
        assert_eq!(heights_from_tags(&t, &o), (15.0, HeightSource::Levels, 0.0));
        let t = Tags::from_pairs([
            ("building", "yes"),
            ("building:levels", "5"),
            ("roof:levels", "1"),
        ]);
        assert_eq!(heights_from_tags(&t, &o).0, 18.0);
        let t = Tags::from_pairs([("height", "40'"), ("building:levels", "5")]);
        assert_eq!(heights_from_tags(&t, &o).1, HeightSource::Height);
        let t = Tags::from_pairs([("building", "yes"), ("building:min_level", "2")]);
        assert_eq!(
            heights_from_tags(&t, &o),
            (12.0, HeightSource::Default, 6.0)
        );
        // A bottom above the top is clamped below it.
        let t = Tags::from_pairs([("height", "5"), ("min_height", "9")]);
        assert_eq!(heights_from_tags(&t, &o), (5.0, HeightSource::Height, 4.5));
    }

    #[test]
    fn rings_join_end_to_end_in_either_direction() {
        let rings = assemble_rings(vec![vec![1, 2, 3], vec![5, 4, 3], vec![5, 6, 1]]).unwrap();
        assert_eq!(rings.len(), 1);
        assert_eq!(rings[0].len(), 7);
        assert_eq!(rings[0].first(), rings[0].last());
        assert!(assemble_rings(vec![vec![1, 2, 3], vec![3, 4]]).is_none());
    }

    #[test]
    fn inner_rings_become_holes() {
        let sq = |x0: f64, y0: f64, s: f64| {
            LineString::from(vec![
                (x0, y0),
                (x0 + s, y0),
                (x0 + s, y0 + s),
                (x0, y0 + s),
                (x0, y0),
            ])
        };
        let mp = polygons_from_rings(vec![
            sq(2.0, 2.0, 2.0),
            sq(0.0, 0.0, 10.0),
            sq(20.0, 0.0, 5.0),
        ]);
        use geo::Area;
        assert_eq!(mp.0.len(), 2);
        assert!((mp.unsigned_area() - (100.0 - 4.0 + 25.0)).abs() < 1e-9);
    }
}
