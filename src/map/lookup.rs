//! Map lookups: buildings by name or OSM id, and polygons near a point.
//!
//! Takes the assembled buildings, streets and intersections, gives a
//! [`MapIndex`]: normalised names (case- and accent-insensitive) and R-trees
//! over building and intersection bounding boxes and street segments.

use geo::BoundingRect;
use glam::DVec2;
use rstar::primitives::{GeomWithData, Line, Rectangle};
use rstar::{RTree, AABB};
use unicode_normalization::UnicodeNormalization;

use super::buildings::Building;
use super::intersections::Intersection;
use super::osm::OsmId;
use super::streets::StreetGraph;

/// Folds a name for matching: compatibility decomposition, combining marks
/// dropped, lower case, runs of non-alphanumerics turned into one space.
///
/// ```
/// use wayglass::map::lookup::fold_name;
/// assert_eq!(fold_name("Helsingin  Päärautatieasema"), "helsingin paarautatieasema");
/// assert_eq!(fold_name("Café-Ekberg"), "cafe ekberg");
/// ```
pub fn fold_name(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    let mut space = false;
    for c in s.nfkd() {
        if unicode_normalization::char::is_combining_mark(c) {
            continue;
        }
        if c.is_alphanumeric() {
            if space && !out.is_empty() {
                out.push(' ');
            }
            space = false;
            out.extend(c.to_lowercase());
        } else {
            space = true;
        }
    }
    out
}

/// Why a building lookup found no single building.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LookupError {
    /// No building has that name.
    #[error("no building is named {query:?}{}", candidates_text(.candidates))]
    UnknownName {
        /// What was asked for.
        query: String,
        /// The closest names, best first, with their ids.
        candidates: Vec<(OsmId, String)>,
    },
    /// Several buildings have that name.
    #[error("{query:?} names {} buildings{}; choose one by id", .candidates.len(), candidates_text(.candidates))]
    Ambiguous {
        /// What was asked for.
        query: String,
        /// The buildings it names, with their ids.
        candidates: Vec<(OsmId, String)>,
    },
    /// No building has that OSM id.
    #[error("no building has the OSM id {0}")]
    UnknownId(OsmId),
}

fn candidates_text(c: &[(OsmId, String)]) -> String {
    if c.is_empty() {
        return String::new();
    }
    let list: Vec<String> = c.iter().map(|(id, n)| format!("{n} ({id})")).collect();
    format!(": {}", list.join(", "))
}

type BoxEntry = GeomWithData<Rectangle<[f64; 2]>, usize>;
type SegEntry = GeomWithData<Line<[f64; 2]>, u32>;

/// Indexes over a map's content.
#[derive(Debug, Clone)]
pub struct MapIndex {
    folded_names: Vec<(String, usize)>,
    buildings: RTree<BoxEntry>,
    intersections: RTree<BoxEntry>,
    segments: RTree<SegEntry>,
}

fn boxes(polys: impl Iterator<Item = Option<geo::Rect<f64>>>) -> RTree<BoxEntry> {
    RTree::bulk_load(
        polys
            .enumerate()
            .filter_map(|(i, r)| {
                let r = r?;
                Some(GeomWithData::new(
                    Rectangle::from_corners([r.min().x, r.min().y], [r.max().x, r.max().y]),
                    i,
                ))
            })
            .collect(),
    )
}

impl MapIndex {
    /// Builds the indexes.
    pub fn new(
        buildings: &[Building],
        intersections: &[Intersection],
        graph: &StreetGraph,
    ) -> Self {
        let mut folded_names = Vec::new();
        for (i, b) in buildings.iter().enumerate() {
            for n in b.all_names() {
                folded_names.push((fold_name(n), i));
            }
        }
        folded_names.sort();
        folded_names.dedup();
        let segments = RTree::bulk_load(
            graph
                .edges
                .iter()
                .enumerate()
                .map(|(i, e)| {
                    let (a, b) = (graph.pos(e.a), graph.pos(e.b));
                    GeomWithData::new(Line::new([a.x, a.y], [b.x, b.y]), i as u32)
                })
                .collect(),
        );
        Self {
            folded_names,
            buildings: boxes(buildings.iter().map(|b| b.footprint.bounding_rect())),
            intersections: boxes(intersections.iter().map(|i| i.polygon.bounding_rect())),
            segments,
        }
    }

    /// The building a name refers to (case- and accent-insensitive, any of
    /// its `name` / `name:xx` tags). An exact match wins; else a unique
    /// building whose name contains the query's words; else an error with
    /// the closest candidates.
    pub fn building_by_name(
        &self,
        buildings: &[Building],
        query: &str,
    ) -> Result<usize, LookupError> {
        // No OSM name is longer than 255 characters: a longer query names
        // nothing, and is not compared (nor quoted) whole.
        if query.chars().count() > 255 {
            return Err(LookupError::UnknownName {
                query: crate::limits::echo(query),
                candidates: Vec::new(),
            });
        }
        let q = fold_name(query);
        let label = |i: usize| -> (OsmId, String) {
            (
                buildings[i].osm_id,
                buildings[i].display_name().unwrap_or("").to_owned(),
            )
        };
        let collect = |pred: &dyn Fn(&str) -> bool| -> Vec<usize> {
            let mut v: Vec<usize> = self
                .folded_names
                .iter()
                .filter(|(n, _)| pred(n))
                .map(|(_, i)| *i)
                .collect();
            v.sort_unstable();
            v.dedup();
            v
        };
        if !q.is_empty() {
            for hits in [
                collect(&|n| n == q),
                collect(&|n| format!(" {n} ").contains(&format!(" {q} "))),
            ] {
                match hits.len() {
                    0 => continue,
                    1 => return Ok(hits[0]),
                    _ => {
                        return Err(LookupError::Ambiguous {
                            query: query.to_owned(),
                            candidates: hits.into_iter().take(10).map(label).collect(),
                        })
                    }
                }
            }
        }
        let mut scored: Vec<(f64, usize)> = self
            .folded_names
            .iter()
            .map(|(n, i)| (strsim::jaro_winkler(&q, n), *i))
            .collect();
        scored.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
        let mut seen = Vec::new();
        for (_, i) in scored {
            if !seen.contains(&i) {
                seen.push(i);
            }
            if seen.len() == 5 {
                break;
            }
        }
        Err(LookupError::UnknownName {
            query: query.to_owned(),
            candidates: seen.into_iter().map(label).collect(),
        })
    }

    /// Indices of buildings whose bounding box comes within `radius_m` of
    /// `pos_enu`.
    pub fn buildings_near(&self, pos_enu: DVec2, radius_m: f64) -> Vec<usize> {
        near(&self.buildings, pos_enu, radius_m)
    }

    /// Indices of intersections whose bounding box comes within `radius_m` of
    /// `pos_enu`.
    pub fn intersections_near(&self, pos_enu: DVec2, radius_m: f64) -> Vec<usize> {
        near(&self.intersections, pos_enu, radius_m)
    }

    /// Indices of buildings whose bounding box meets the box `min..max`.
    pub fn buildings_in_box(&self, min_enu: DVec2, max_enu: DVec2) -> Vec<usize> {
        let env = AABB::from_corners([min_enu.x, min_enu.y], [max_enu.x, max_enu.y]);
        let mut v: Vec<usize> = self
            .buildings
            .locate_in_envelope_intersecting(env)
            .map(|e| e.data)
            .collect();
        v.sort_unstable();
        v
    }

    /// The street-graph edge nearest to `pos_enu` and the nearest point on
    /// it.
    pub fn nearest_edge(&self, pos_enu: DVec2) -> Option<(u32, DVec2)> {
        let e = self.segments.nearest_neighbor([pos_enu.x, pos_enu.y])?;
        let p = e.geom().nearest_point(&[pos_enu.x, pos_enu.y]);
        Some((e.data, DVec2::new(p[0], p[1])))
    }
}

fn near(tree: &RTree<BoxEntry>, p: DVec2, r: f64) -> Vec<usize> {
    let env = AABB::from_corners([p.x - r, p.y - r], [p.x + r, p.y + r]);
    let mut v: Vec<usize> = tree
        .locate_in_envelope_intersecting(env)
        .map(|e| e.data)
        .collect();
    v.sort_unstable();
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn folding_ignores_case_accents_and_punctuation() {
        assert_eq!(fold_name("ATENEUM"), "ateneum");
        assert_eq!(fold_name("  Kiasma!  "), "kiasma");
        assert_eq!(fold_name("Åbo Akademi"), "abo akademi");
        assert_eq!(
            fold_name("Stockmann, Helsingin keskusta"),
            "stockmann helsingin keskusta"
        );
        assert_eq!(fold_name("東京駅"), "東京駅");
        assert_eq!(fold_name(""), "");
    }
}
