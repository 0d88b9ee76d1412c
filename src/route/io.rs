//! Route files: the GeoJSON Feature `wayglass route` writes, and reading
//! any given route (GeoJSON, GPX, OSRM) onto a map.
//!
//! The Feature's geometry is the route's LineString (WGS84); its properties
//! hold `destination` (`osm_id`, `name`), `length_m`, `turns` (each
//! `intersection_id`, `at` `[lon, lat]`, `distance_m`, `angle_deg`, `class`,
//! `out_arm_bearing_deg`), `off_graph` stretches and the `map_origin`.

use std::path::Path;

use serde_json::json;

use super::given::{line_from_geojson, line_from_gpx, line_from_osrm, match_line};
use super::router::building_target;
use super::{Destination, Route, RouteError};
use crate::map::export::{position, round7};
use crate::map::{Map, OsmId};

/// The route as a GeoJSON Feature.
pub fn route_to_geojson(route: &Route, map: &Map) -> geojson::Feature {
    let frame = &map.frame;
    let coords: Vec<geojson::Position> = route
        .points_enu
        .iter()
        .map(|p| position(frame, *p))
        .collect();
    let r1 = |v: f64| (v * 10.0).round() / 10.0;
    let turns: Vec<serde_json::Value> = route
        .turns
        .iter()
        .map(|t| {
            let at = frame.to_latlon(t.at_enu);
            json!({
                "intersection_id": t.intersection,
                "at": [round7(at.lon), round7(at.lat)],
                "distance_m": r1(t.distance_m),
                "angle_deg": r1(t.angle_deg),
                "class": t.class.name(),
                "out_arm_bearing_deg": r1(t.out_arm_bearing_deg),
                "streets": map.intersections[t.intersection].street_names(),
            })
        })
        .collect();
    let destination = route.destination.as_ref().map(|d| {
        let p = frame.to_latlon(d.point_enu);
        json!({
            "osm_id": d.osm_id.map(|i| i.to_string()),
            "name": d.name,
            "point": [round7(p.lon), round7(p.lat)],
        })
    });
    let o = frame.origin();
    let props = json!({
        "kind": "route",
        "destination": destination,
        "length_m": r1(route.length_m()),
        "turns": turns,
        "intersections_passed": route.passages.len(),
        "off_graph": route.off_graph.iter().map(|r| [r1(r[0]), r1(r[1])]).collect::<Vec<_>>(),
        "map_origin": [o.lat, o.lon],
    });
    geojson::Feature {
        bbox: None,
        geometry: Some(geojson::Geometry::new(geojson::GeometryValue::LineString {
            coordinates: coords,
        })),
        id: None,
        properties: props.as_object().cloned(),
        foreign_members: None,
    }
}

/// The format of a route file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RouteFormat {
    /// GeoJSON (a LineString, or a Feature or FeatureCollection with one).
    GeoJson,
    /// GPX (tracks or routes).
    Gpx,
    /// An OSRM route service response.
    Osrm,
}

impl RouteFormat {
    /// Guesses the format from a file name and its text.
    pub fn guess(path: &Path, text: &str) -> Self {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .unwrap_or("")
            .to_ascii_lowercase();
        if ext == "gpx" || text.trim_start().starts_with('<') {
            Self::Gpx
        } else if text.contains("\"routes\"") && text.contains("\"code\"") {
            Self::Osrm
        } else {
            Self::GeoJson
        }
    }
}

/// Reads a route of any format onto the map. A `wayglass route` file's
/// `destination.osm_id` names the destination building again.
pub fn read_route(text: &str, format: RouteFormat, map: &Map) -> Result<Route, RouteError> {
    let line = match format {
        RouteFormat::GeoJson => line_from_geojson(text)?,
        RouteFormat::Gpx => line_from_gpx(text)?,
        RouteFormat::Osrm => line_from_osrm(text)?,
    };
    let mut destination = None;
    if format == RouteFormat::GeoJson {
        if let Ok(v) = serde_json::from_str::<serde_json::Value>(text) {
            if let Some(id) = v
                .pointer("/properties/destination/osm_id")
                .and_then(|i| i.as_str())
                .and_then(|s| s.parse::<OsmId>().ok())
            {
                let b = map.building_by_id(id)?;
                destination = Some(Destination {
                    building: Some(b),
                    osm_id: Some(id),
                    name: map.buildings[b].display_name().map(str::to_owned),
                    point_enu: building_target(map, b),
                });
            }
        }
    }
    let mut route = match_line(map, &line, destination)?;
    if let Some(d) = route.destination.as_mut() {
        if d.building.is_some() {
            d.point_enu = *route.points_enu.last().unwrap_or(&d.point_enu);
        }
    }
    Ok(route)
}

/// Reads a route file (format from its name and content).
pub fn read_route_file(path: &Path, map: &Map) -> Result<Route, RouteFileError> {
    let text = crate::limits::read_text(path, crate::limits::MAX_ROUTE_BYTES, "a route")
        .map_err(|e| RouteFileError::Io(std::sync::Arc::new(e)))?;
    let format = RouteFormat::guess(path, &text);
    read_route(&text, format, map).map_err(|e| RouteFileError::Route(path.display().to_string(), e))
}

/// A route file that cannot be used.
#[derive(Debug, Clone, thiserror::Error)]
pub enum RouteFileError {
    /// It cannot be read (the path, and why).
    #[error(transparent)]
    Io(std::sync::Arc<crate::limits::ReadError>),
    /// It is not a usable route.
    #[error("{0}: {1}")]
    Route(String, RouteError),
}
