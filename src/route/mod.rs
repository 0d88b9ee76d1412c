//! Routes: polylines the wearer walks, computed on the street graph or
//! given as files.
//!
//! Takes a route file (GeoJSON for now) or a list of coordinates, gives the
//! route's polyline in WGS84 and in the map's ENU frame.

pub mod given;

use glam::DVec2;

/// Points every `every_m` metres along a polyline (ENU), each with the
/// polyline's bearing there (degrees clockwise from north): where a Street
/// View car would have taken its panoramas. The first point is the
/// polyline's start; the last is within `every_m` of its end.
pub fn stations_along(points_enu: &[DVec2], every_m: f64) -> Vec<(DVec2, f64)> {
    let mut out = Vec::new();
    if points_enu.len() < 2 || every_m.is_nan() || every_m <= 0.0 {
        return out;
    }
    let mut next = 0.0;
    let mut walked = 0.0;
    for seg in points_enu.windows(2) {
        let (a, b) = (seg[0], seg[1]);
        let len = (b - a).length();
        if len < 1e-9 {
            continue;
        }
        let bearing = crate::frame::bearing_deg(b - a);
        while next <= walked + len {
            let t = (next - walked) / len;
            out.push((a.lerp(b, t), bearing));
            next += every_m;
        }
        walked += len;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stations_every_n_metres_with_bearings() {
        let pts = [DVec2::ZERO, DVec2::new(0.0, 30.0), DVec2::new(30.0, 30.0)];
        let s = stations_along(&pts, 12.0);
        assert_eq!(s.len(), 6);
        assert!((s[1].0 - DVec2::new(0.0, 12.0)).length() < 1e-9);
        assert_eq!(s[1].1, 0.0);
        assert!((s[3].0 - DVec2::new(6.0, 30.0)).length() < 1e-9);
        assert!((s[3].1 - 90.0).abs() < 1e-9);
        assert!(stations_along(&pts[..1], 12.0).is_empty());
        assert!(stations_along(&pts, 0.0).is_empty());
    }
}
