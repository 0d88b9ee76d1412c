//! GeoJSON export of the map model, in WGS84, for QGIS or geojson.io.
//!
//! Takes a [`Map`], gives a `geojson::FeatureCollection` with one feature per
//! building (`kind: "building"`), walkable street (`kind: "street"`),
//! intersection (`kind: "intersection"`, with its arms) and paved road
//! junction that is no intersection (`kind: "road_junction"`).

use geo::{LineString, MultiPolygon, Polygon};
use geojson::{Feature, FeatureCollection, Geometry, GeometryValue, JsonObject, Position};
use glam::DVec2;
use serde_json::json;

use super::Map;
use crate::frame::LocalFrame;

/// Rounds a degree value to 1e-7 (about 1 cm), enough for OSM data.
pub fn round7(v: f64) -> f64 {
    (v * 1e7).round() / 1e7
}

/// A `[lon, lat]` GeoJSON position of an ENU point.
pub fn position(frame: &LocalFrame, p: DVec2) -> Position {
    let ll = frame.to_latlon(p);
    Position::from([round7(ll.lon), round7(ll.lat)])
}

fn ring(frame: &LocalFrame, ls: &LineString<f64>) -> Vec<Position> {
    ls.0.iter()
        .map(|c| position(frame, DVec2::new(c.x, c.y)))
        .collect()
}

fn polygon(frame: &LocalFrame, p: &Polygon<f64>) -> Vec<Vec<Position>> {
    std::iter::once(p.exterior())
        .chain(p.interiors())
        .map(|r| ring(frame, r))
        .collect()
}

/// A GeoJSON geometry (WGS84) of an ENU multipolygon: a `Polygon` for one
/// part, else a `MultiPolygon`, positions as [`position`] rounds them.
pub fn multipolygon_geometry(frame: &LocalFrame, mp: &MultiPolygon<f64>) -> GeometryValue {
    if mp.0.len() == 1 {
        GeometryValue::Polygon {
            coordinates: polygon(frame, &mp.0[0]),
        }
    } else {
        GeometryValue::MultiPolygon {
            coordinates: mp.0.iter().map(|p| polygon(frame, p)).collect(),
        }
    }
}

fn feature(geometry: GeometryValue, properties: serde_json::Value) -> Feature {
    Feature {
        bbox: None,
        geometry: Some(Geometry::new(geometry)),
        id: None,
        properties: match properties {
            serde_json::Value::Object(o) => Some(o),
            _ => Some(JsonObject::new()),
        },
        foreign_members: None,
    }
}

/// The whole map as one FeatureCollection.
pub fn map_to_geojson(map: &Map) -> FeatureCollection {
    let frame = &map.frame;
    let mut features = Vec::new();
    for b in &map.buildings {
        features.push(feature(
            multipolygon_geometry(frame, &b.footprint),
            json!({
                "kind": "building",
                "osm_id": b.osm_id.to_string(),
                "name": b.name,
                "names": b.names,
                "building": b.kind,
                "height_m": b.height_m,
                "height_source": b.height_source,
                "min_height_m": b.min_height_m,
            }),
        ));
    }
    for s in &map.streets {
        let coords: Vec<Position> = s
            .nodes
            .iter()
            .map(|&n| position(frame, map.graph.pos(n)))
            .collect();
        features.push(feature(
            GeometryValue::LineString {
                coordinates: coords,
            },
            json!({
                "kind": "street",
                "osm_id": format!("w{}", s.osm_id),
                "name": s.name,
                "highway": s.highway,
                "width_m": s.width_m,
            }),
        ));
    }
    for i in &map.intersections {
        let arms: Vec<serde_json::Value> = i
            .arms
            .iter()
            .map(|a| {
                json!({
                    "bearing_deg": (a.bearing_deg * 10.0).round() / 10.0,
                    "name": a.name,
                    "width_m": (a.width_m * 10.0).round() / 10.0,
                    "mouth": position(frame, a.mouth_enu),
                })
            })
            .collect();
        let centre = frame.to_latlon(i.centre_enu);
        features.push(feature(
            multipolygon_geometry(frame, &i.polygon),
            json!({
                "kind": "intersection",
                "id": i.id,
                "osm_node_ids": i.osm_node_ids,
                "junction": i.kind.as_str(),
                "centre": [round7(centre.lon), round7(centre.lat)],
                "arms": arms,
            }),
        ));
    }
    for j in &map.road_junctions {
        features.push(feature(
            multipolygon_geometry(frame, &j.polygon),
            json!({
                "kind": "road_junction",
                "osm_node_id": j.osm_node_id,
                "junction": "roads",
            }),
        ));
    }
    let mut foreign = JsonObject::new();
    let o = frame.origin();
    foreign.insert("origin".into(), json!([o.lat, o.lon]));
    foreign.insert(
        "attribution".into(),
        json!("Map data © OpenStreetMap contributors, ODbL 1.0"),
    );
    FeatureCollection {
        bbox: None,
        features,
        foreign_members: Some(foreign),
    }
}
