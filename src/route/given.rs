//! Routes given as files: GeoJSON LineStrings, GPX tracks or routes, OSRM
//! route responses; and their matching onto the street graph.
//!
//! Takes a file's text and the map; gives the polyline in WGS84
//! ([`line_from_geojson`], [`line_from_gpx`], [`line_from_osrm`]) and, matched,
//! a [`Route`] whose vertices are graph nodes wherever the given line
//! follows a street ([`match_line`]), so that the intersections it passes
//! and the arms it takes are known.
//!
//! Matching: the line is sampled every 10 m; each sample snaps to the
//! nearest walkable street within 20 m (keeping to the previous sample's
//! street or its neighbours when they are nearly as near, so that a line
//! down a road does not zigzag between the road and its sidewalks);
//! consecutive samples are joined by the shortest path on the graph. Where
//! the line is farther than 20 m from every street, or the path between two
//! samples is much longer than the line (1.5 times plus 15 m: the line
//! crosses a square or a park the map has no path through), the given
//! geometry is kept as it is and the stretch is listed in
//! [`Route::off_graph`]; no turns are found there.

use glam::DVec2;

use super::{Destination, Route, RouteError};
use crate::frame::LatLon;
use crate::map::Map;

/// What is wrong with a given route.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GivenRouteError {
    /// Not GeoJSON.
    #[error("not GeoJSON: {0}")]
    GeoJson(String),
    /// No LineString in it.
    #[error("the GeoJSON holds no LineString")]
    NoLine,
    /// A coordinate is not a valid longitude/latitude.
    #[error("coordinate {index} ({value:?}) is not a valid [lon, lat]")]
    BadCoordinate {
        /// Its index.
        index: usize,
        /// What it was.
        value: Vec<f64>,
    },
    /// Fewer than two points.
    #[error("the line has {0} points; a route needs at least two")]
    TooShort(usize),
    /// More points than [`crate::limits::MAX_ROUTE_VERTICES`].
    #[error("the line has {0} points, more than the {max} a route may have (limits::MAX_ROUTE_VERTICES)", max = crate::limits::MAX_ROUTE_VERTICES)]
    TooManyPoints(usize),
    /// A point far outside the map.
    #[error("point {index} ({point}) is {distance_m:.0} m outside the map's box (at most {max_m:.0} m, limits::MAX_ROUTE_OUTSIDE_MAP_M): a route for another map?")]
    OutsideMap {
        /// Its index.
        index: usize,
        /// Where it is.
        point: LatLon,
        /// How far outside the box of the map's streets (infinite when the
        /// map's plane does not reach it).
        distance_m: f64,
        /// The limit.
        max_m: f64,
    },
    /// The line is longer than [`crate::limits::MAX_ROUTE_LENGTH_M`].
    #[error("the line is {length_m:.0} m long, more than the {max_m:.0} m a route may be (limits::MAX_ROUTE_LENGTH_M)")]
    TooLong {
        /// Its length, metres.
        length_m: f64,
        /// The limit.
        max_m: f64,
    },
    /// Not GPX.
    #[error("not GPX: {0}")]
    Gpx(String),
    /// A GPX file without track or route points.
    #[error("the GPX file has no track or route points")]
    EmptyGpx,
    /// Not an OSRM response.
    #[error("not an OSRM route response: {0}")]
    Osrm(String),
}

fn line_of(geom: &geojson::Geometry) -> Option<Vec<Vec<f64>>> {
    match &geom.value {
        geojson::GeometryValue::LineString { coordinates } => {
            Some(coordinates.iter().map(|p| p.as_slice().to_vec()).collect())
        }
        geojson::GeometryValue::MultiLineString { coordinates } => Some(
            coordinates
                .iter()
                .flatten()
                .map(|p| p.as_slice().to_vec())
                .collect(),
        ),
        _ => None,
    }
}

fn check_coords(coords: Vec<Vec<f64>>) -> Result<Vec<LatLon>, GivenRouteError> {
    if coords.len() > crate::limits::MAX_ROUTE_VERTICES {
        return Err(GivenRouteError::TooManyPoints(coords.len()));
    }
    let mut out = Vec::with_capacity(coords.len());
    // An error quotes at most the first three numbers of a coordinate.
    let bad = |index: usize, c: &[f64]| GivenRouteError::BadCoordinate {
        index,
        value: c.iter().take(3).copied().collect(),
    };
    for (index, c) in coords.into_iter().enumerate() {
        let ll = match c.as_slice() {
            [lon, lat, ..] => LatLon::new(*lat, *lon),
            _ => return Err(bad(index, &c)),
        };
        if !ll.is_valid() {
            return Err(bad(index, &c));
        }
        out.push(ll);
    }
    if out.len() < 2 {
        return Err(GivenRouteError::TooShort(out.len()));
    }
    Ok(out)
}

/// The coordinates of the first LineString in a GeoJSON text.
pub fn line_from_geojson(text: &str) -> Result<Vec<LatLon>, GivenRouteError> {
    let gj: geojson::GeoJson = text.parse().map_err(|e: geojson::Error| {
        GivenRouteError::GeoJson(crate::limits::clip_message(&e.to_string()))
    })?;
    let coords = match &gj {
        geojson::GeoJson::Geometry(g) => line_of(g),
        geojson::GeoJson::Feature(f) => f.geometry.as_ref().and_then(line_of),
        geojson::GeoJson::FeatureCollection(fc) => fc
            .features
            .iter()
            .find_map(|f| f.geometry.as_ref().and_then(line_of)),
    }
    .ok_or(GivenRouteError::NoLine)?;
    check_coords(coords)
}

/// The points of a GPX file: its tracks' segments in order, else its
/// routes.
pub fn line_from_gpx(text: &str) -> Result<Vec<LatLon>, GivenRouteError> {
    let g = gpx::read(text.as_bytes())
        .map_err(|e| GivenRouteError::Gpx(crate::limits::clip_message(&e.to_string())))?;
    let mut coords: Vec<Vec<f64>> = g
        .tracks
        .iter()
        .flat_map(|t| t.segments.iter())
        .flat_map(|s| s.points.iter())
        .map(|w| vec![w.point().x(), w.point().y()])
        .collect();
    if coords.is_empty() {
        coords = g
            .routes
            .iter()
            .flat_map(|r| r.points.iter())
            .map(|w| vec![w.point().x(), w.point().y()])
            .collect();
    }
    if coords.is_empty() {
        return Err(GivenRouteError::EmptyGpx);
    }
    check_coords(coords)
}

/// The first route of an OSRM `route` service response: its geometry as
/// GeoJSON (`geometries=geojson`) or as an encoded polyline (precision 5,
/// the default; precision 6 when that is what the numbers say).
pub fn line_from_osrm(text: &str) -> Result<Vec<LatLon>, GivenRouteError> {
    let v: serde_json::Value = serde_json::from_str(text)
        .map_err(|e| GivenRouteError::Osrm(crate::limits::clip_message(&e.to_string())))?;
    let code = v.get("code").and_then(|c| c.as_str()).unwrap_or("");
    if code != "Ok" {
        let msg = v.get("message").and_then(|m| m.as_str()).unwrap_or("");
        return Err(GivenRouteError::Osrm(crate::limits::clip_message(
            format!("code {code:?} {msg}").trim(),
        )));
    }
    let geometry = v
        .get("routes")
        .and_then(|r| r.get(0))
        .and_then(|r| r.get("geometry"))
        .ok_or_else(|| GivenRouteError::Osrm("no routes[0].geometry".into()))?;
    let coords: Vec<Vec<f64>> = match geometry {
        serde_json::Value::String(s) => {
            let decode = |precision| -> Option<Vec<Vec<f64>>> {
                let ls = polyline::decode_polyline(s, precision).ok()?;
                let c: Vec<Vec<f64>> = ls.0.iter().map(|c| vec![c.x, c.y]).collect();
                c.iter()
                    .all(|c| c[0].abs() <= 180.0 && c[1].abs() <= 90.0)
                    .then_some(c)
            };
            decode(5).or_else(|| decode(6)).ok_or_else(|| {
                GivenRouteError::Osrm("the geometry is not an encoded polyline".into())
            })?
        }
        serde_json::Value::Object(_) => {
            let g: geojson::Geometry = serde_json::from_value(geometry.clone())
                .map_err(|e| GivenRouteError::Osrm(format!("bad GeoJSON geometry: {e}")))?;
            line_of(&g).ok_or(GivenRouteError::NoLine)?
        }
        _ => {
            return Err(GivenRouteError::Osrm(
                "routes[0].geometry is neither a polyline nor GeoJSON".into(),
            ))
        }
    };
    check_coords(coords)
}

/// Farthest a sample snaps to a street.
const MATCH_M: f64 = 20.0;
/// Sampling step along the given line.
const SAMPLE_M: f64 = 10.0;

/// Matches a line (WGS84) onto the street graph.
pub fn match_line(
    map: &Map,
    line: &[LatLon],
    destination: Option<Destination>,
) -> Result<Route, RouteError> {
    if map.streets.is_empty() {
        return Err(RouteError::NoStreets);
    }
    if line.len() > crate::limits::MAX_ROUTE_VERTICES {
        return Err(GivenRouteError::TooManyPoints(line.len()).into());
    }
    // Every point near the map, before any is projected: the tangent plane
    // folds far points back towards the origin.
    let (lo, hi) = map.extent_enu();
    let max_m = crate::limits::MAX_ROUTE_OUTSIDE_MAP_M;
    let reach_m = 0.5 * crate::limits::MAX_MAP_EXTENT_M + max_m;
    let mut pts: Vec<DVec2> = Vec::with_capacity(line.len());
    for (index, p) in line.iter().enumerate() {
        let q = map.frame.is_near(*p, reach_m).then(|| map.frame.to_enu(*p));
        let outside_m = q.map_or(f64::INFINITY, |q| {
            (lo - q).max(q - hi).max(DVec2::ZERO).length()
        });
        if outside_m > max_m {
            return Err(GivenRouteError::OutsideMap {
                index,
                point: *p,
                distance_m: outside_m,
                max_m,
            }
            .into());
        }
        pts.extend(q);
    }
    let length_m: f64 = pts.windows(2).map(|w| (w[1] - w[0]).length()).sum();
    let max_length_m = crate::limits::MAX_ROUTE_LENGTH_M;
    if length_m > max_length_m {
        return Err(GivenRouteError::TooLong {
            length_m,
            max_m: max_length_m,
        }
        .into());
    }
    // Samples every 10 m, and every vertex.
    let mut samples: Vec<DVec2> = Vec::new();
    for w in pts.windows(2) {
        let (a, b) = (w[0], w[1]);
        let len = (b - a).length();
        let steps = (len / SAMPLE_M).ceil().max(1.0) as usize;
        for k in 0..steps {
            samples.push(a.lerp(b, k as f64 / steps as f64));
        }
    }
    samples.push(*pts.last().ok_or(RouteError::TooShort)?);
    // Snap with continuity.
    let graph = &map.graph;
    let mut snaps: Vec<Option<(u32, DVec2)>> = Vec::with_capacity(samples.len());
    let mut prev_edge: Option<u32> = None;
    for &p in &samples {
        let Some((e, q)) = map.index.nearest_edge(p) else {
            snaps.push(None);
            continue;
        };
        let d = (q - p).length();
        if d > MATCH_M {
            snaps.push(None);
            prev_edge = None;
            continue;
        }
        let mut choice = (e, q);
        if let Some(pe) = prev_edge {
            let pe_edge = graph.edges[pe as usize];
            let near: Vec<u32> = std::iter::once(pe)
                .chain(graph.adjacency[pe_edge.a as usize].iter().copied())
                .chain(graph.adjacency[pe_edge.b as usize].iter().copied())
                .collect();
            let mut best = (f64::INFINITY, choice);
            for c in near {
                let ce = graph.edges[c as usize];
                let (a, b) = (graph.pos(ce.a), graph.pos(ce.b));
                let ab = b - a;
                let t = ((p - a).dot(ab) / ab.length_squared().max(1e-12)).clamp(0.0, 1.0);
                let cq = a + ab * t;
                let cd = (cq - p).length();
                if cd < best.0 {
                    best = (cd, (c, cq));
                }
            }
            if best.0 <= d + 3.0 {
                choice = best.1;
            }
        }
        prev_edge = Some(choice.0);
        snaps.push(Some(choice));
    }
    // Join.
    let mut points: Vec<DVec2> = Vec::new();
    let mut nodes: Vec<Option<u32>> = Vec::new();
    let mut off: Vec<(usize, usize)> = Vec::new(); // vertex index ranges
    let push = |points: &mut Vec<DVec2>, nodes: &mut Vec<Option<u32>>, p: DVec2, n: Option<u32>| {
        if let Some(last) = points.last() {
            if (*last - p).length() < 1e-6 {
                if n.is_some() {
                    if let Some(l) = nodes.last_mut() {
                        *l = n;
                    }
                }
                return;
            }
        }
        points.push(p);
        nodes.push(n);
    };
    for k in 0..samples.len() {
        match snaps[k] {
            Some((e, q)) => {
                let joined = k > 0
                    && match snaps[k - 1] {
                        Some((pe, pq)) => {
                            let direct = (samples[k] - samples[k - 1]).length();
                            match path_between(map, (pe, pq), (e, q)) {
                                Some((pp, pn, len)) if len <= 1.5 * direct + 15.0 => {
                                    for (p, n) in pp.into_iter().zip(pn) {
                                        push(&mut points, &mut nodes, p, n);
                                    }
                                    true
                                }
                                _ => false,
                            }
                        }
                        None => false,
                    };
                if !joined {
                    if k > 0 {
                        let start = points.len().saturating_sub(1);
                        push(&mut points, &mut nodes, samples[k], None);
                        off.push((start, points.len().saturating_sub(1)));
                    }
                    push(&mut points, &mut nodes, q, None);
                }
            }
            None => {
                let start = points.len().saturating_sub(1);
                push(&mut points, &mut nodes, samples[k], None);
                off.push((start, points.len() - 1));
            }
        }
    }
    erase_short_loops(&mut points, &mut nodes, 25.0);
    let dest = destination.unwrap_or(Destination {
        building: None,
        osm_id: None,
        name: None,
        point_enu: *points.last().ok_or(RouteError::TooShort)?,
    });
    // Off-graph stretches as distances along the final polyline.
    let mut cum = vec![0.0];
    for w in points.windows(2) {
        cum.push(cum.last().copied().unwrap_or(0.0) + (w[1] - w[0]).length());
    }
    let mut off_graph: Vec<[f64; 2]> = Vec::new();
    for (a, b) in off {
        let (a, b) = (a.min(cum.len() - 1), b.min(cum.len() - 1));
        let r = [cum[a], cum[b]];
        match off_graph.last_mut() {
            Some(last) if r[0] <= last[1] + 1e-6 => last[1] = last[1].max(r[1]),
            _ => off_graph.push(r),
        }
    }
    off_graph.retain(|r| r[1] - r[0] > 1e-3);
    Route::new(map, points, nodes, Some(dest), off_graph)
}

/// Removes loops that return to the same graph node within `max_m` (spikes
/// from snapping noise), keeping genuine doubling back.
fn erase_short_loops(points: &mut Vec<DVec2>, nodes: &mut Vec<Option<u32>>, max_m: f64) {
    let mut i = 0;
    while i < nodes.len() {
        if let Some(n) = nodes[i] {
            let mut walked = 0.0;
            let mut j = i + 1;
            let mut found = None;
            while j < nodes.len() && walked <= max_m {
                walked += (points[j] - points[j - 1]).length();
                if nodes[j] == Some(n) && walked <= max_m {
                    found = Some(j);
                }
                j += 1;
            }
            if let Some(j) = found {
                points.drain(i + 1..=j);
                nodes.drain(i + 1..=j);
                continue;
            }
        }
        i += 1;
    }
}

/// The shortest path on the graph between two points on edges, as
/// vertices (the end points included, without nodes) and its length.
pub(super) fn path_between(
    map: &Map,
    from: (u32, DVec2),
    to: (u32, DVec2),
) -> Option<(Vec<DVec2>, Vec<Option<u32>>, f64)> {
    use pathfinding::prelude::astar;
    #[derive(Clone, Copy, PartialEq, Eq, Hash)]
    enum V {
        S,
        N(u32),
        G,
    }
    let g = &map.graph;
    let (fe, te) = (g.edges[from.0 as usize], g.edges[to.0 as usize]);
    let mm = |m: f64| (m * 1000.0).round().max(0.0) as u64;
    let succ = |v: &V| -> Vec<(V, u64)> {
        match *v {
            V::S => {
                let mut o = vec![
                    (V::N(fe.a), mm((from.1 - g.pos(fe.a)).length())),
                    (V::N(fe.b), mm((from.1 - g.pos(fe.b)).length())),
                ];
                if from.0 == to.0 {
                    o.push((V::G, mm((from.1 - to.1).length())));
                }
                o
            }
            V::N(n) => {
                let mut o: Vec<(V, u64)> = g.adjacency[n as usize]
                    .iter()
                    .map(|&e| {
                        (
                            V::N(g.edges[e as usize].other(n)),
                            mm(g.edges[e as usize].length_m),
                        )
                    })
                    .collect();
                if n == te.a {
                    o.push((V::G, mm((to.1 - g.pos(te.a)).length())));
                }
                if n == te.b {
                    o.push((V::G, mm((to.1 - g.pos(te.b)).length())));
                }
                o
            }
            V::G => Vec::new(),
        }
    };
    let h = |v: &V| {
        let p = match *v {
            V::S => from.1,
            V::N(n) => g.pos(n),
            V::G => to.1,
        };
        ((p - to.1).length() * 1000.0).floor() as u64
    };
    let (path, cost) = astar(&V::S, succ, h, |v| *v == V::G)?;
    let mut pts = Vec::with_capacity(path.len());
    let mut ns = Vec::with_capacity(path.len());
    for v in path {
        match v {
            V::S => {
                pts.push(from.1);
                ns.push(None);
            }
            V::N(n) => {
                pts.push(g.pos(n));
                ns.push(Some(n));
            }
            V::G => {
                pts.push(to.1);
                ns.push(None);
            }
        }
    }
    Some((pts, ns, cost as f64 / 1000.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_lines_and_rejects_the_rest() {
        let f = r#"{"type":"Feature","properties":{},"geometry":{"type":"LineString","coordinates":[[24.94,60.17],[24.95,60.171]]}}"#;
        let l = line_from_geojson(f).unwrap();
        assert_eq!(
            l,
            vec![LatLon::new(60.17, 24.94), LatLon::new(60.171, 24.95)]
        );
        assert!(matches!(
            line_from_geojson("{"),
            Err(GivenRouteError::GeoJson(_))
        ));
        let pt = r#"{"type":"Point","coordinates":[24.9,60.1]}"#;
        assert_eq!(line_from_geojson(pt), Err(GivenRouteError::NoLine));
        let bad = r#"{"type":"LineString","coordinates":[[24.9,160.1],[24.9,60.1]]}"#;
        assert!(matches!(
            line_from_geojson(bad),
            Err(GivenRouteError::BadCoordinate { index: 0, .. })
        ));
        let short = r#"{"type":"LineString","coordinates":[[24.9,60.1]]}"#;
        assert_eq!(line_from_geojson(short), Err(GivenRouteError::TooShort(1)));
    }

    #[test]
    fn gpx_tracks_and_routes() {
        let trk = r#"<?xml version="1.0"?><gpx version="1.1" creator="t" xmlns="http://www.topografix.com/GPX/1/1">
            <trk><trkseg><trkpt lat="60.17" lon="24.94"/><trkpt lat="60.171" lon="24.941"/></trkseg></trk></gpx>"#;
        assert_eq!(line_from_gpx(trk).unwrap().len(), 2);
        let rte = r#"<?xml version="1.0"?><gpx version="1.1" creator="t" xmlns="http://www.topografix.com/GPX/1/1">
            <rte><rtept lat="60.17" lon="24.94"/><rtept lat="60.171" lon="24.941"/><rtept lat="60.172" lon="24.941"/></rte></gpx>"#;
        assert_eq!(line_from_gpx(rte).unwrap().len(), 3);
        let empty = r#"<?xml version="1.0"?><gpx version="1.1" creator="t" xmlns="http://www.topografix.com/GPX/1/1"></gpx>"#;
        assert_eq!(line_from_gpx(empty), Err(GivenRouteError::EmptyGpx));
        assert!(matches!(
            line_from_gpx("<gpx"),
            Err(GivenRouteError::Gpx(_))
        ));
    }

    #[test]
    fn osrm_polyline_and_geojson() {
        let pl = polyline::encode_coordinates(
            geo::LineString::from(vec![(24.94, 60.17), (24.945, 60.171)]),
            5,
        )
        .unwrap();
        let resp = serde_json::json!({"code": "Ok", "routes": [{"geometry": pl, "distance": 300.0}], "waypoints": []});
        let l = line_from_osrm(&resp.to_string()).unwrap();
        assert!((l[1].lat - 60.171).abs() < 1e-5 && (l[1].lon - 24.945).abs() < 1e-5);
        let resp = serde_json::json!({"code": "Ok", "routes": [{"geometry": {"type": "LineString", "coordinates": [[24.94, 60.17], [24.945, 60.171]]}}]});
        assert_eq!(line_from_osrm(&resp.to_string()).unwrap().len(), 2);
        let no =
            serde_json::json!({"code": "NoRoute", "message": "Impossible route between points"});
        let e = line_from_osrm(&no.to_string()).unwrap_err().to_string();
        assert!(e.contains("NoRoute"), "{e}");
        assert!(line_from_osrm("[]").is_err());
        assert!(line_from_osrm(r#"{"code":"Ok","routes":[]}"#).is_err());
        assert!(line_from_osrm(r#"{"code":"Ok","routes":[{"geometry":42}]}"#).is_err());
    }
}
