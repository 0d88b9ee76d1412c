//! Panoramas: equirectangular street-level images with their depth.
//!
//! Takes an RGB equirectangular image, its location, camera height and
//! heading, and a depth source (a Street View depth-map string, a 16-bit
//! depth PNG, or the simulator's ray-cast ones, [`crate::sim::synth`]); gives a
//! [`Panorama`] whose rays and depths the point-cloud stage turns into
//! points.
//!
//! # The one orientation convention
//!
//! For an image `W` x `H` (2:1) whose centre column faces `heading_deg`
//! (degrees clockwise from north), the continuous image position `(u, v)` in
//! pixels (pixel centres at half-integers, `(0, 0)` the top-left corner)
//! looks along
//!
//! - azimuth `heading_deg + (u / W - 0.5) * 360` degrees clockwise from north
//!   (columns sweep clockwise: left of centre is anticlockwise), and
//! - elevation `90 - v / H * 180` degrees (row 0 straight up, the middle row
//!   the horizon, the last row straight down).
//!
//! [`dir_enu`] and [`image_pos_of_dir`] implement this, and every stage uses
//! them. A wall due north of a camera whose heading is 0 is in the centre
//! column; with heading 90 the same wall is a quarter turn left of centre.

pub mod depth;
pub mod folder;
pub mod gsv;

use glam::DVec3;
use image::RgbImage;

use crate::frame::LatLon;
pub use depth::{DepthGrid, DepthMap};
pub use gsv::PlaneDepthMap;

/// Where and how a panorama was taken.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PanoramaPose {
    /// The camera's location.
    pub pos: LatLon,
    /// Heading of the image's centre column, degrees clockwise from north.
    pub heading_deg: f64,
    /// Camera height above the ground, metres (Street View cars: ~2.5 m).
    pub camera_height_m: f64,
}

/// An equirectangular panorama with its depth.
#[derive(Debug, Clone)]
pub struct Panorama {
    /// Location, heading and camera height.
    pub pose: PanoramaPose,
    /// The RGB image, 2:1.
    pub image: RgbImage,
    /// Its depth, at the image's resolution or another.
    pub depth: DepthMap,
}

/// What is wrong with a panorama.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PanoramaError {
    /// The image is not 2:1.
    #[error("the panorama image is {width} x {height}, not 2:1 equirectangular")]
    NotEquirectangular {
        /// Width in pixels.
        width: u32,
        /// Height in pixels.
        height: u32,
    },
    /// The depth is not 2:1.
    #[error("the depth map is {width} x {height}, not 2:1 equirectangular")]
    DepthNotEquirectangular {
        /// Width in pixels.
        width: u32,
        /// Height in pixels.
        height: u32,
    },
    /// A pose value is out of range.
    #[error("bad panorama pose: {0}")]
    BadPose(String),
}

/// Checks that a size is 2:1 and not empty.
pub fn is_equirect(width: u32, height: u32) -> bool {
    height > 0 && width == 2 * height
}

impl Panorama {
    /// A panorama, checking that image and depth are 2:1 and the pose is
    /// sane.
    pub fn new(
        pose: PanoramaPose,
        image: RgbImage,
        depth: DepthMap,
    ) -> Result<Self, PanoramaError> {
        if !is_equirect(image.width(), image.height()) {
            return Err(PanoramaError::NotEquirectangular {
                width: image.width(),
                height: image.height(),
            });
        }
        let (dw, dh) = depth.size();
        if !is_equirect(dw, dh) {
            return Err(PanoramaError::DepthNotEquirectangular {
                width: dw,
                height: dh,
            });
        }
        if !pose.pos.is_valid() {
            return Err(PanoramaError::BadPose(format!("location {}", pose.pos)));
        }
        if !pose.heading_deg.is_finite() {
            return Err(PanoramaError::BadPose("heading is not finite".into()));
        }
        if !(pose.camera_height_m.is_finite() && (0.0..=100.0).contains(&pose.camera_height_m)) {
            return Err(PanoramaError::BadPose(format!(
                "camera height {} m is outside 0..=100",
                pose.camera_height_m
            )));
        }
        Ok(Self { pose, image, depth })
    }
}

/// Azimuth (degrees clockwise from north) of image column position `u`.
pub fn azimuth_deg(u: f64, width: f64, heading_deg: f64) -> f64 {
    heading_deg + (u / width - 0.5) * 360.0
}

/// Elevation (degrees, up positive) of image row position `v`.
pub fn elevation_deg(v: f64, height: f64) -> f64 {
    90.0 - v / height * 180.0
}

/// Unit ENU direction (x east, y north, z up) of azimuth and elevation.
pub fn dir_from_az_el(azimuth_deg: f64, elevation_deg: f64) -> DVec3 {
    let (sa, ca) = azimuth_deg.to_radians().sin_cos();
    let (se, ce) = elevation_deg.to_radians().sin_cos();
    DVec3::new(ce * sa, ce * ca, se)
}

/// Unit ENU direction of the ray through image position `(u, v)`.
///
/// ```
/// use wayglass::panorama::dir_enu;
/// // The centre of a panorama heading east looks east, on the horizon.
/// let d = dir_enu(1024.0, 512.0, 2048, 1024, 90.0);
/// assert!((d.x - 1.0).abs() < 1e-12 && d.y.abs() < 1e-12 && d.z.abs() < 1e-12);
/// ```
pub fn dir_enu(u: f64, v: f64, width: u32, height: u32, heading_deg: f64) -> DVec3 {
    dir_from_az_el(
        azimuth_deg(u, width as f64, heading_deg),
        elevation_deg(v, height as f64),
    )
}

/// Image position `(u, v)` of an ENU direction (need not be unit); `u` in
/// `[0, W)`.
pub fn image_pos_of_dir(dir: DVec3, width: u32, height: u32, heading_deg: f64) -> (f64, f64) {
    let az = dir.x.atan2(dir.y).to_degrees();
    let el = dir.z.atan2(dir.x.hypot(dir.y)).to_degrees();
    let mut frac = (az - heading_deg) / 360.0 + 0.5;
    frac -= frac.floor();
    let u = (frac * width as f64).min(width as f64 - 1e-9);
    let v = (90.0 - el) / 180.0 * height as f64;
    (u, v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn directions_follow_the_convention() {
        let (w, h) = (360, 180);
        // Centre column, horizon, heading 0: north.
        let d = dir_enu(180.0, 90.0, w, h, 0.0);
        assert!((d - DVec3::Y).length() < 1e-12);
        // A quarter of the width right of centre: east (clockwise).
        let d = dir_enu(270.0, 90.0, w, h, 0.0);
        assert!((d - DVec3::X).length() < 1e-12);
        // Heading 90: the centre looks east, north is a quarter turn left.
        let d = dir_enu(90.0, 90.0, w, h, 90.0);
        assert!((d - DVec3::Y).length() < 1e-12);
        // Row 0 up, last row down.
        assert!((dir_enu(10.0, 0.0, w, h, 0.0) - DVec3::Z).length() < 1e-12);
        assert!((dir_enu(10.0, 180.0, w, h, 0.0) + DVec3::Z).length() < 1e-12);
    }

    #[test]
    fn image_position_inverts_direction() {
        for heading in [0.0, 37.0, 90.0, 271.5] {
            for (u, v) in [(0.5, 10.5), (100.25, 90.0), (359.5, 170.0), (180.0, 45.0)] {
                let d = dir_enu(u, v, 360, 180, heading);
                let (u2, v2) = image_pos_of_dir(d, 360, 180, heading);
                assert!(
                    (u - u2).abs() < 1e-9 && (v - v2).abs() < 1e-9,
                    "{u},{v} -> {u2},{v2}"
                );
            }
        }
    }
}
