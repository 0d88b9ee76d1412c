//! Routes given as files: GeoJSON LineStrings.
//!
//! Takes the text of a GeoJSON file (a LineString geometry, a Feature with
//! one, or a FeatureCollection whose first LineString is the route), gives
//! its coordinates in WGS84.

use crate::frame::LatLon;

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

/// The coordinates of the first LineString in a GeoJSON text.
pub fn line_from_geojson(text: &str) -> Result<Vec<LatLon>, GivenRouteError> {
    let gj: geojson::GeoJson = text
        .parse()
        .map_err(|e: geojson::Error| GivenRouteError::GeoJson(e.to_string()))?;
    let coords = match &gj {
        geojson::GeoJson::Geometry(g) => line_of(g),
        geojson::GeoJson::Feature(f) => f.geometry.as_ref().and_then(line_of),
        geojson::GeoJson::FeatureCollection(fc) => fc
            .features
            .iter()
            .find_map(|f| f.geometry.as_ref().and_then(line_of)),
    }
    .ok_or(GivenRouteError::NoLine)?;
    let mut out = Vec::with_capacity(coords.len());
    for (index, c) in coords.into_iter().enumerate() {
        let ll = match c.as_slice() {
            [lon, lat, ..] => LatLon::new(*lat, *lon),
            _ => return Err(GivenRouteError::BadCoordinate { index, value: c }),
        };
        if !ll.is_valid() {
            return Err(GivenRouteError::BadCoordinate { index, value: c });
        }
        out.push(ll);
    }
    if out.len() < 2 {
        return Err(GivenRouteError::TooShort(out.len()));
    }
    Ok(out)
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
}
