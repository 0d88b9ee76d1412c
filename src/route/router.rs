//! Computed routes: the shortest walking path on the street graph.
//!
//! Takes the map, a start position and a destination (a building by name or
//! OSM id, or a position); gives a [`Route`]. Start and end are snapped to
//! the nearest point of the nearest walkable street and joined by A*
//! (`pathfinding`) over the graph, in whole millimetres, with the straight
//! line as the heuristic. A building destination ends at the walkable point
//! nearest its `entrance=*` node if it has one, else nearest its footprint.

use glam::DVec2;

use super::given::path_between;
use super::{Destination, Route, RouteError};
use crate::map::{Map, OsmId};

/// Largest distance from a start or end point to the street network.
pub const MAX_SNAP_M: f64 = 300.0;

/// What to route to.
#[derive(Debug, Clone, PartialEq)]
pub enum Target {
    /// A building by name (case- and accent-insensitive).
    Name(String),
    /// A building by OSM id.
    Id(OsmId),
    /// A position (ENU metres).
    Point(DVec2),
}

/// A point snapped onto the graph: the edge and the point.
#[derive(Debug, Clone, Copy)]
struct Snap {
    edge: u32,
    point: DVec2,
}

fn snap(map: &Map, p: DVec2, what: &str) -> Result<Snap, RouteError> {
    let (edge, point) = map.index.nearest_edge(p).ok_or(RouteError::Unreachable)?;
    let d = (point - p).length();
    if d > MAX_SNAP_M {
        return Err(RouteError::FarFromStreets {
            what: what.to_owned(),
            distance_m: d,
            max_m: MAX_SNAP_M,
        });
    }
    Ok(Snap { edge, point })
}

/// Whether `p` reads as a latitude and longitude given the wrong way
/// round: farther than [`MAX_SNAP_M`] from every walkable street, while
/// the pair swapped lies within it. Gives the swapped pair.
///
/// ```
/// use wayglass::frame::LatLon;
/// use wayglass::route::router::swapped_lat_lon;
/// let map = wayglass::map::sample::helsinki(&Default::default()).unwrap();
/// let swapped = swapped_lat_lon(&map, LatLon::new(24.9414, 60.1710)).unwrap();
/// assert_eq!((swapped.lat, swapped.lon), (60.1710, 24.9414));
/// assert!(swapped_lat_lon(&map, LatLon::new(60.1710, 24.9414)).is_none());
/// ```
pub fn swapped_lat_lon(map: &Map, p: crate::frame::LatLon) -> Option<crate::frame::LatLon> {
    // The router's own rule for a point it can start or end at.
    let snaps = |q: crate::frame::LatLon| snap(map, map.frame.to_enu(q), "").is_ok();
    let swapped = crate::frame::LatLon::new(p.lon, p.lat);
    (p.is_valid() && swapped.is_valid() && !snaps(p) && snaps(swapped)).then_some(swapped)
}

/// The walkable point a building's route should end at.
pub fn building_target(map: &Map, building: usize) -> DVec2 {
    let b = &map.buildings[building];
    if let Some(&e) = b.entrances_enu.first() {
        return e;
    }
    // The footprint's outline point nearest the street network, sampled
    // every 2 m.
    let mut best = (f64::INFINITY, DVec2::ZERO);
    for poly in &b.footprint.0 {
        for line in poly.exterior().lines() {
            let (a, c) = (
                DVec2::new(line.start.x, line.start.y),
                DVec2::new(line.end.x, line.end.y),
            );
            let steps = ((c - a).length() / 2.0).ceil().max(1.0) as usize;
            for k in 0..=steps {
                let p = a.lerp(c, k as f64 / steps as f64);
                if let Some((_, q)) = map.index.nearest_edge(p) {
                    let d = (q - p).length();
                    if d < best.0 {
                        best = (d, p);
                    }
                }
            }
        }
    }
    best.1
}

/// The destination a target names.
pub fn resolve(map: &Map, target: &Target) -> Result<Destination, RouteError> {
    let building = match target {
        Target::Name(n) => Some(map.building_by_name(n)?),
        Target::Id(id) => Some(map.building_by_id(*id)?),
        Target::Point(_) => None,
    };
    Ok(match building {
        Some(b) => Destination {
            building: Some(b),
            osm_id: Some(map.buildings[b].osm_id),
            name: map.buildings[b].display_name().map(str::to_owned),
            point_enu: building_target(map, b),
        },
        None => {
            let Target::Point(p) = target else {
                unreachable!()
            };
            Destination {
                building: None,
                osm_id: None,
                name: None,
                point_enu: *p,
            }
        }
    })
}

/// The shortest walking route from `start_enu` to `target`.
pub fn route(map: &Map, start_enu: DVec2, target: &Target) -> Result<Route, RouteError> {
    if map.streets.is_empty() {
        return Err(RouteError::NoStreets);
    }
    let mut destination = resolve(map, target)?;
    let s = snap(map, start_enu, "the start")?;
    let g = snap(map, destination.point_enu, "the destination")?;
    let (points, nodes, _) =
        path_between(map, (s.edge, s.point), (g.edge, g.point)).ok_or(RouteError::Unreachable)?;
    // A snap point that coincides with a node is that node.
    let mut pts: Vec<DVec2> = Vec::with_capacity(points.len());
    let mut ns: Vec<Option<u32>> = Vec::with_capacity(points.len());
    for (p, n) in points.into_iter().zip(nodes) {
        if let Some(last) = pts.last() {
            if (*last - p).length() < 1e-6 {
                if n.is_some() {
                    if let Some(l) = ns.last_mut() {
                        *l = n;
                    }
                }
                continue;
            }
        }
        pts.push(p);
        ns.push(n);
    }
    destination.point_enu = g.point;
    Route::new(map, pts, ns, Some(destination), Vec::new())
}
