//! The map model: buildings, walkable streets and intersections from OSM.
//!
//! Takes an OpenStreetMap extract (a `.osm.pbf`, `.osm`, `.osm.gz` or
//! `.osm.bz2` file, read by [`osm_file`] through [`pbf`] and [`xml`]; the
//! embedded [`sample`]; or [`osm::OsmData`] built by hand) and gives a [`Map`] in a local ENU frame:
//! [`Building`]s with footprints, names and heights; the walkable
//! [`StreetGraph`]; consolidated [`Intersection`]s with their polygons and
//! arms; and lookups by name, id and position.

pub mod buildings;
pub mod export;
pub mod grid;
pub mod ground;
pub mod intersections;
pub mod lookup;
pub mod osm;
pub mod osm_file;
pub mod pbf;
pub mod sample;
pub mod streets;
pub mod xml;

use std::path::Path;

pub use buildings::{Building, BuildingOptions, BuildingStats, HeightSource};
pub use intersections::{Arm, Intersection, IntersectionOptions, JunctionKind, RoadJunction};
pub use lookup::{LookupError, MapIndex};
pub use osm::{OsmData, OsmId};
pub use streets::{DrivingSide, GraphEdge, GraphNode, Street, StreetGraph};

use crate::frame::{LatLon, LocalFrame};

/// Options for building a map.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MapOptions {
    /// The origin of the local frame; default: the extract's centre.
    pub origin: Option<LatLon>,
    /// Building assembly.
    pub buildings: BuildingOptions,
    /// Intersection consolidation.
    pub intersections: IntersectionOptions,
}

/// What [`Map::missing`] says of a map without walkable streets, and the
/// router's refusal.
pub const NO_STREETS: &str =
    "no walkable streets (highway=* ways a pedestrian may use): wayglass needs them to route";

/// What is wrong with a map source.
#[derive(Debug, thiserror::Error)]
pub enum MapError {
    /// The OSM file could not be read or decoded.
    #[error(transparent)]
    File(#[from] osm_file::OsmFileError),
    /// The extract holds no nodes at all.
    #[error("{source_name} holds no nodes")]
    Empty {
        /// The file or source.
        source_name: String,
    },
    /// The requested origin is not a valid coordinate.
    #[error("the origin {0} is not a valid latitude/longitude")]
    BadOrigin(LatLon),
}

/// Counts describing a loaded map.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct MapStats {
    /// Building assembly counts.
    pub buildings: BuildingStats,
    /// Walkable ways.
    pub walkable_ways: usize,
    /// Junction nodes (three or more walkable neighbours) before
    /// consolidation.
    pub junction_nodes: usize,
    /// Nodes dropped for lying outside the square of
    /// [`crate::limits::MAX_MAP_EXTENT_M`] around the origin (buildings
    /// with one are skipped as incomplete; streets keep their runs inside).
    pub nodes_outside: usize,
}

/// The map model in a local ENU frame.
#[derive(Debug, Clone)]
pub struct Map {
    /// The local frame.
    pub frame: LocalFrame,
    /// Buildings.
    pub buildings: Vec<Building>,
    /// Walkable streets.
    pub streets: Vec<Street>,
    /// The walkable street graph.
    pub graph: StreetGraph,
    /// Consolidated intersections.
    pub intersections: Vec<Intersection>,
    /// The paved road junctions that are no walker's intersection (a
    /// driveway's mouth, a junction with a road closed to walkers).
    pub road_junctions: Vec<RoadJunction>,
    /// Counts.
    pub stats: MapStats,
    /// Lookups.
    pub index: MapIndex,
    /// Graph node index -> intersection id, for nodes that belong to one.
    node_intersection: std::collections::HashMap<u32, usize>,
    /// Ground classes over the whole map, built on first use.
    ground: std::sync::OnceLock<ground::GroundIndex>,
}

impl Map {
    /// Reads an OSM file (PBF, XML, gzip- or bzip2-compressed XML, told
    /// by its content) and builds its map.
    pub fn load(path: &Path, options: &MapOptions) -> Result<Map, MapError> {
        let (data, _) = osm_file::read_osm(path)?;
        Map::build(&data, options, &path.display().to_string())
    }

    /// What this map lacks for some of the overlays, in words (empty when
    /// it lacks nothing): a map with no buildings routes, guides and draws
    /// arrows, contours and the alarm, but highlights no destination and
    /// hides nothing behind buildings.
    pub fn missing(&self) -> Vec<&'static str> {
        let mut v = Vec::new();
        if self.streets.is_empty() {
            v.push(NO_STREETS);
        }
        if self.buildings.is_empty() {
            v.push(
                "no buildings (closed ways or multipolygons tagged building=*): \
                 no destination highlight, nothing hidden behind buildings, \
                 no building points in a segmented cloud",
            );
        }
        v
    }

    /// Builds the map of some OSM data; `source_name` names it in errors.
    pub fn build(data: &OsmData, options: &MapOptions, source_name: &str) -> Result<Map, MapError> {
        let half_side_m = 0.5 * crate::limits::MAX_MAP_EXTENT_M;
        // The origin, and whether every node is already known to be inside
        // its square.
        let (origin, all_near) = match options.origin {
            Some(o) if !o.is_valid() => return Err(MapError::BadOrigin(o)),
            Some(o) => (o, false),
            None => {
                let centre = data.centre().ok_or_else(|| MapError::Empty {
                    source_name: source_name.to_owned(),
                })?;
                // A box wider than the limit (a stray node far away) says
                // little about where the extract is: its median node does.
                let f = LocalFrame::new(centre);
                let near = |p: LatLon| f.is_near(p, half_side_m);
                let wide = data.bbox.is_some_and(|(sw, ne)| !(near(sw) && near(ne)));
                if wide || !data.nodes.values().all(|&p| near(p)) {
                    (data.median_node().unwrap_or(centre), false)
                } else {
                    (centre, true)
                }
            }
        };
        let frame = LocalFrame::new(origin);
        // Nodes outside the square are dropped: the plane holds there and
        // every grid sized from the map stays bounded.
        let nodes_outside = if all_near {
            0
        } else {
            data.nodes
                .values()
                .filter(|&&p| !frame.is_near(p, half_side_m))
                .count()
        };
        let clipped;
        let data = if nodes_outside > 0 {
            clipped = data.without_nodes(|p| frame.is_near(p, half_side_m));
            &clipped
        } else {
            data
        };
        let (buildings, building_stats) =
            buildings::assemble_buildings(data, &frame, &options.buildings);
        // An extract without walkable streets (every way `foot=no`, as some
        // routing engines' test extracts are) is still a map: `map info`
        // describes it and warns ([`Map::missing`]); routing refuses it.
        let (streets, graph) = streets::build_streets(data, &frame);
        let junction_nodes = (0..graph.nodes.len() as u32)
            .filter(|&n| graph.neighbours(n).len() >= 3)
            .count();
        let mut junction_options = options.intersections.clone();
        if junction_options.driving_side.is_none() {
            junction_options.driving_side = streets::driving_side_of(data, &frame);
        }
        let intersections = intersections::find_intersections(&streets, &graph, &junction_options);
        let road_junctions =
            intersections::find_road_junctions(&streets, &graph, &intersections, &junction_options);
        let index = MapIndex::new(&buildings, &intersections, &graph);
        let node_intersection = intersections
            .iter()
            .flat_map(|i| i.nodes.iter().map(move |&n| (n, i.id)))
            .collect();
        Ok(Map {
            frame,
            stats: MapStats {
                buildings: building_stats,
                walkable_ways: streets.len(),
                junction_nodes,
                nodes_outside,
            },
            buildings,
            streets,
            graph,
            intersections,
            road_junctions,
            index,
            node_intersection,
            ground: std::sync::OnceLock::new(),
        })
    }

    /// The ground classes (intersection, street, plain) of the whole map,
    /// built on first use (about 40 ms for central Helsinki) and shared.
    pub fn ground_index(&self) -> &ground::GroundIndex {
        self.ground
            .get_or_init(|| ground::GroundIndex::for_map(self))
    }

    /// The box `(south-west, north-east)` of the street graph's nodes, ENU
    /// metres (the origin alone for a map without nodes).
    pub fn extent_enu(&self) -> (glam::DVec2, glam::DVec2) {
        let mut lo = glam::DVec2::splat(f64::INFINITY);
        let mut hi = glam::DVec2::splat(f64::NEG_INFINITY);
        for n in &self.graph.nodes {
            lo = lo.min(n.pos_enu);
            hi = hi.max(n.pos_enu);
        }
        if lo.is_finite() {
            (lo, hi)
        } else {
            (glam::DVec2::ZERO, glam::DVec2::ZERO)
        }
    }

    /// The intersection a graph node belongs to.
    pub fn intersection_of_node(&self, node: u32) -> Option<usize> {
        self.node_intersection.get(&node).copied()
    }

    /// The building with an OSM id.
    pub fn building_by_id(&self, id: OsmId) -> Result<usize, LookupError> {
        self.buildings
            .iter()
            .position(|b| b.osm_id == id)
            .ok_or(LookupError::UnknownId(id))
    }

    /// The building a name refers to; see [`MapIndex::building_by_name`].
    pub fn building_by_name(&self, name: &str) -> Result<usize, LookupError> {
        self.index.building_by_name(&self.buildings, name)
    }

    /// Number of buildings with a name.
    pub fn named_buildings(&self) -> usize {
        self.buildings
            .iter()
            .filter(|b| b.display_name().is_some())
            .count()
    }

    /// Total footprint area of all buildings, in square metres.
    pub fn footprint_area_m2(&self) -> f64 {
        use geo::Area;
        self.buildings
            .iter()
            .map(|b| b.footprint.unsigned_area())
            .sum()
    }
}
