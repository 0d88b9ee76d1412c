//! The local frame: WGS84 latitude/longitude <-> East-North-Up metres.
//!
//! Takes geodetic coordinates (degrees, WGS84) and gives positions in a local
//! East-North-Up (ENU) tangent frame around a map origin, in metres. Every
//! stage after the map reader works in this frame; files that hold local
//! coordinates also store the origin.
//!
//! The mapping is the *orthographic projection onto the tangent plane*: a
//! point on the ellipsoid is converted to ECEF, then to ENU, and its up
//! component is dropped. The inverse intersects the ray along the origin's
//! up axis through `(e, n)` with the ellipsoid, which is a quadratic with a
//! closed-form root, so a round trip is exact to floating-point precision
//! (well below a millimetre) at any city-scale distance.
//!
//! Bearings in this frame (`atan2(e, n)`) are "grid" bearings; they differ
//! from true bearings by the meridian convergence, about 0.016 degrees per
//! kilometre east or west of the origin at Helsinki's latitude, which is far
//! below any localiser's heading error.

use glam::DVec2;

/// WGS84 semi-major axis in metres.
const WGS84_A: f64 = 6_378_137.0;
/// WGS84 flattening.
const WGS84_F: f64 = 1.0 / 298.257_223_563;

/// A WGS84 coordinate in degrees.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LatLon {
    /// Latitude in degrees, positive north.
    pub lat: f64,
    /// Longitude in degrees, positive east.
    pub lon: f64,
}

impl LatLon {
    /// A coordinate from latitude and longitude in degrees.
    pub const fn new(lat: f64, lon: f64) -> Self {
        Self { lat, lon }
    }

    /// Whether both values are finite and within their ranges.
    pub fn is_valid(&self) -> bool {
        self.lat.is_finite()
            && self.lon.is_finite()
            && (-90.0..=90.0).contains(&self.lat)
            && (-180.0..=180.0).contains(&self.lon)
    }
}

impl std::fmt::Display for LatLon {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:.7},{:.7}", self.lat, self.lon)
    }
}

impl std::str::FromStr for LatLon {
    type Err = String;

    /// Parses `"LAT,LON"` in degrees, as the command line takes it.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (a, b) = s
            .split_once(',')
            .ok_or_else(|| format!("expected LAT,LON, got {s:?}"))?;
        let lat: f64 = a
            .trim()
            .parse()
            .map_err(|_| format!("latitude {a:?} is not a number"))?;
        let lon: f64 = b
            .trim()
            .parse()
            .map_err(|_| format!("longitude {b:?} is not a number"))?;
        let ll = LatLon::new(lat, lon);
        if !ll.is_valid() {
            return Err(format!("{s:?} is not a valid latitude,longitude"));
        }
        Ok(ll)
    }
}

/// A local East-North-Up tangent frame around an origin on the WGS84
/// ellipsoid.
///
/// ```
/// use wayglass::frame::{LatLon, LocalFrame};
/// let frame = LocalFrame::new(LatLon::new(60.17, 24.94));
/// // 0.001 degrees of latitude north of the origin is about 111.4 m north.
/// let pos_enu = frame.to_enu(LatLon::new(60.171, 24.94));
/// assert!(pos_enu.x.abs() < 1e-6);
/// assert!((pos_enu.y - 111.4).abs() < 0.2);
/// let back = frame.to_latlon(pos_enu);
/// assert!((back.lat - 60.171).abs() < 1e-10);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalFrame {
    origin: LatLon,
    origin_ecef: [f64; 3],
    /// Rows: east, north and up unit vectors in ECEF.
    east: [f64; 3],
    north: [f64; 3],
    up: [f64; 3],
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn ecef_from_geodetic(ll: LatLon) -> [f64; 3] {
    let e2 = WGS84_F * (2.0 - WGS84_F);
    let (slat, clat) = ll.lat.to_radians().sin_cos();
    let (slon, clon) = ll.lon.to_radians().sin_cos();
    let n = WGS84_A / (1.0 - e2 * slat * slat).sqrt();
    [n * clat * clon, n * clat * slon, n * (1.0 - e2) * slat]
}

impl LocalFrame {
    /// A frame tangent to the ellipsoid at `origin`.
    pub fn new(origin: LatLon) -> Self {
        let (slat, clat) = origin.lat.to_radians().sin_cos();
        let (slon, clon) = origin.lon.to_radians().sin_cos();
        Self {
            origin,
            origin_ecef: ecef_from_geodetic(origin),
            east: [-slon, clon, 0.0],
            north: [-slat * clon, -slat * slon, clat],
            up: [clat * clon, clat * slon, slat],
        }
    }

    /// The frame's origin.
    pub fn origin(&self) -> LatLon {
        self.origin
    }

    /// East, north and up metres of a point on the ellipsoid (up is its
    /// drop below the tangent plane, negative).
    fn enu3(&self, ll: LatLon) -> [f64; 3] {
        let p = ecef_from_geodetic(ll);
        let d = [
            p[0] - self.origin_ecef[0],
            p[1] - self.origin_ecef[1],
            p[2] - self.origin_ecef[2],
        ];
        [dot(d, self.east), dot(d, self.north), dot(d, self.up)]
    }

    /// East and north metres of a point on the ellipsoid.
    pub fn to_enu(&self, ll: LatLon) -> DVec2 {
        let [e, n, _] = self.enu3(ll);
        DVec2::new(e, n)
    }

    /// Whether `ll` lies within `half_side_m` east-west and north-south of
    /// the origin on this side of the earth: the box the tangent plane is
    /// good for. Points behind the horizon, which [`LocalFrame::to_enu`]
    /// would fold back towards the origin, are outside.
    ///
    /// ```
    /// # use wayglass::frame::{LatLon, LocalFrame};
    /// let f = LocalFrame::new(LatLon::new(60.17, 24.94));
    /// assert!(f.is_near(LatLon::new(60.27, 24.94), 25_000.0));
    /// assert!(!f.is_near(LatLon::new(60.47, 24.94), 25_000.0));
    /// assert!(!f.is_near(LatLon::new(-60.17, -155.06), 25_000.0)); // the antipode
    /// ```
    pub fn is_near(&self, ll: LatLon, half_side_m: f64) -> bool {
        let [e, n, u] = self.enu3(ll);
        // On the ellipsoid within the box, the drop below the plane is under
        // (2 * half_side)^2 / (2 R): a far point is farther below.
        let max_drop_m = 4.0 * half_side_m * half_side_m / 6.3e6 + 1_000.0;
        e.abs() <= half_side_m && n.abs() <= half_side_m && u.abs() <= max_drop_m
    }

    /// The point on the ellipsoid whose east and north metres are `pos_enu`.
    pub fn to_latlon(&self, pos_enu: DVec2) -> LatLon {
        // P(u) = O + e E + n N + u U; find u with P(u) on the ellipsoid:
        // (x^2 + y^2) / a^2 + z^2 / b^2 = 1, a quadratic in u.
        let b = WGS84_A * (1.0 - WGS84_F);
        let base = [
            self.origin_ecef[0] + pos_enu.x * self.east[0] + pos_enu.y * self.north[0],
            self.origin_ecef[1] + pos_enu.x * self.east[1] + pos_enu.y * self.north[1],
            self.origin_ecef[2] + pos_enu.x * self.east[2] + pos_enu.y * self.north[2],
        ];
        let w = [
            1.0 / (WGS84_A * WGS84_A),
            1.0 / (WGS84_A * WGS84_A),
            1.0 / (b * b),
        ];
        let qa = w[0] * self.up[0] * self.up[0]
            + w[1] * self.up[1] * self.up[1]
            + w[2] * self.up[2] * self.up[2];
        let qb = 2.0
            * (w[0] * base[0] * self.up[0]
                + w[1] * base[1] * self.up[1]
                + w[2] * base[2] * self.up[2]);
        let qc =
            w[0] * base[0] * base[0] + w[1] * base[1] * base[1] + w[2] * base[2] * base[2] - 1.0;
        let disc = (qb * qb - 4.0 * qa * qc).max(0.0);
        // The root nearer zero: the surface just below (or above) the plane.
        // Written in the cancellation-free form.
        let q = -0.5 * (qb + qb.signum() * disc.sqrt());
        let u = if q.abs() > 0.0 { qc / q } else { 0.0 };
        let p = [
            base[0] + u * self.up[0],
            base[1] + u * self.up[1],
            base[2] + u * self.up[2],
        ];
        // On the ellipsoid (h = 0): tan(lat) = z / ((1 - e^2) p).
        let e2 = WGS84_F * (2.0 - WGS84_F);
        let horiz = (p[0] * p[0] + p[1] * p[1]).sqrt();
        let lat = p[2].atan2((1.0 - e2) * horiz).to_degrees();
        let lon = p[1].atan2(p[0]).to_degrees();
        LatLon::new(lat, lon)
    }
}

/// Bearing of a direction in the ENU plane, in degrees clockwise from north,
/// in `[0, 360)`.
pub fn bearing_deg(dir_enu: DVec2) -> f64 {
    let b = dir_enu.x.atan2(dir_enu.y).to_degrees();
    if b < 0.0 {
        b + 360.0
    } else if b >= 360.0 {
        b - 360.0
    } else {
        b
    }
}

/// The unit ENU direction of a bearing given in degrees clockwise from north.
pub fn dir_from_bearing(bearing_deg: f64) -> DVec2 {
    let (s, c) = bearing_deg.to_radians().sin_cos();
    DVec2::new(s, c)
}

/// `v` turned clockwise (seen from above) by `deg` degrees: a vector of
/// bearing `b` gets bearing `b + deg`.
///
/// ```
/// use glam::DVec2;
/// use wayglass::frame::rotate_cw_deg;
/// // North turned 90 degrees clockwise is east.
/// let v = rotate_cw_deg(DVec2::new(0.0, 2.0), 90.0);
/// assert!((v - DVec2::new(2.0, 0.0)).length() < 1e-12);
/// ```
pub fn rotate_cw_deg(v: DVec2, deg: f64) -> DVec2 {
    let (s, c) = deg.to_radians().sin_cos();
    DVec2::new(v.x * c + v.y * s, -v.x * s + v.y * c)
}

/// The signed difference `to - from` of two bearings, in `(-180, 180]`
/// degrees; positive means `to` is clockwise (to the right) of `from`.
pub fn bearing_diff_deg(from_deg: f64, to_deg: f64) -> f64 {
    let mut d = (to_deg - from_deg) % 360.0;
    if d <= -180.0 {
        d += 360.0;
    } else if d > 180.0 {
        d -= 360.0;
    }
    d
}

#[cfg(test)]
mod tests {
    use super::*;
    use geo::{Bearing, Destination, Distance, Geodesic, Point};

    fn helsinki() -> LocalFrame {
        LocalFrame::new(LatLon::new(60.171635, 24.944295))
    }

    #[test]
    fn distances_and_bearings_match_geodesic_within_0_1_percent() {
        let frame = helsinki();
        let o = Point::new(frame.origin().lon, frame.origin().lat);
        for bearing in (0..360).step_by(15) {
            for dist in [10.0, 250.0, 1000.0, 2000.0] {
                let p = Geodesic.destination(o, bearing as f64, dist);
                let enu = frame.to_enu(LatLon::new(p.y(), p.x()));
                let d_enu = enu.length();
                assert!(
                    ((d_enu - dist) / dist).abs() < 1e-3,
                    "distance {d_enu} vs {dist} at bearing {bearing}"
                );
                let b = bearing_deg(enu);
                assert!(
                    bearing_diff_deg(bearing as f64, b).abs() < 0.01,
                    "bearing {b} vs {bearing}"
                );
            }
        }
        // Between two points neither of which is the origin.
        let a = Geodesic.destination(o, 45.0, 1400.0);
        let b = Geodesic.destination(o, 225.0, 1400.0);
        let ea = frame.to_enu(LatLon::new(a.y(), a.x()));
        let eb = frame.to_enu(LatLon::new(b.y(), b.x()));
        let geod = Geodesic.distance(a, b);
        assert!((((eb - ea).length() - geod) / geod).abs() < 1e-3);
        let gb = Geodesic.bearing(a, b);
        let lb = bearing_deg(eb - ea);
        // Grid convergence at ~1 km from the origin is about 0.02 degrees.
        assert!(bearing_diff_deg(gb, lb).abs() < 0.05, "{gb} vs {lb}");
    }

    #[test]
    fn round_trip_is_exact_to_a_millimetre() {
        let frame = helsinki();
        for e in [-2500.0, -1000.0, -1.0, 0.0, 3.0, 700.0, 2500.0] {
            for n in [-2500.0, -10.0, 0.0, 1.0, 1500.0, 2500.0] {
                let p = DVec2::new(e, n);
                let ll = frame.to_latlon(p);
                let back = frame.to_enu(ll);
                assert!((back - p).length() < 1e-3, "{p} -> {back}");
            }
        }
        let ll = LatLon::new(60.17911, 24.95341);
        let back = frame.to_latlon(frame.to_enu(ll));
        assert!((back.lat - ll.lat).abs() < 1e-9 && (back.lon - ll.lon).abs() < 1e-9);
    }

    #[test]
    fn bearing_helpers() {
        assert_eq!(bearing_deg(DVec2::new(0.0, 1.0)), 0.0);
        assert!((bearing_deg(DVec2::new(1.0, 0.0)) - 90.0).abs() < 1e-12);
        assert!((bearing_deg(DVec2::new(-1.0, 0.0)) - 270.0).abs() < 1e-12);
        assert!((bearing_diff_deg(350.0, 10.0) - 20.0).abs() < 1e-12);
        assert!((bearing_diff_deg(10.0, 350.0) + 20.0).abs() < 1e-12);
        assert!((bearing_diff_deg(0.0, 180.0) - 180.0).abs() < 1e-12);
        let d = dir_from_bearing(90.0);
        assert!((d.x - 1.0).abs() < 1e-12 && d.y.abs() < 1e-12);
    }

    #[test]
    fn parses_lat_lon() {
        let ll: LatLon = "60.17, 24.94".parse().unwrap();
        assert_eq!(ll, LatLon::new(60.17, 24.94));
        assert!("60.17".parse::<LatLon>().is_err());
        assert!("x,1".parse::<LatLon>().is_err());
        assert!("91,0".parse::<LatLon>().is_err());
        assert!("NaN,0".parse::<LatLon>().is_err());
    }
}
