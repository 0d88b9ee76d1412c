//! Cameras: a pose plus the intrinsics of the display the wearer looks
//! through.
//!
//! Takes a [`Pose`] and a [`DisplayProfile`] (or custom intrinsics), gives a
//! [`Camera`] that projects world points to display pixels as the thesis's
//! eq. 3.9 does: `s (u, v, 1) = K [R | t] (X, Y, Z, 1)` with `[R | t]`
//! world-to-camera, camera frame x right, y down, z forward, pixel (0, 0)
//! the top-left corner of the top-left pixel. Stereo cameras are the same
//! pose moved half the interpupillary distance left and right.

use glam::{DMat3, DMat4, DQuat, DVec3, DVec4};

use crate::pose::Pose;

/// Pinhole intrinsics in pixels.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Intrinsics {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
}

impl Intrinsics {
    /// Centred intrinsics with square pixels for a diagonal field of view.
    pub fn from_diagonal_fov(width: u32, height: u32, diagonal_deg: f64) -> Self {
        let diag = (width as f64).hypot(height as f64);
        let f = 0.5 * diag / (0.5 * diagonal_deg.to_radians()).tan();
        Self::centred(width, height, f)
    }

    /// Centred intrinsics with square pixels for a horizontal field of view.
    pub fn from_horizontal_fov(width: u32, height: u32, horizontal_deg: f64) -> Self {
        let f = 0.5 * width as f64 / (0.5 * horizontal_deg.to_radians()).tan();
        Self::centred(width, height, f)
    }

    fn centred(width: u32, height: u32, f: f64) -> Self {
        Self {
            width,
            height,
            fx: f,
            fy: f,
            cx: 0.5 * width as f64,
            cy: 0.5 * height as f64,
        }
    }

    /// The same field of view `width` pixels across (the height scaled
    /// alike and rounded, at least 1).
    pub fn scaled_to_width(&self, width: u32) -> Self {
        let scale = width as f64 / self.width as f64;
        Self {
            width,
            height: ((self.height as f64 * scale).round() as u32).max(1),
            fx: self.fx * scale,
            fy: self.fy * scale,
            cx: self.cx * scale,
            cy: self.cy * scale,
        }
    }

    /// The matrix K.
    pub fn k(&self) -> DMat3 {
        DMat3::from_cols(
            DVec3::new(self.fx, 0.0, 0.0),
            DVec3::new(0.0, self.fy, 0.0),
            DVec3::new(self.cx, self.cy, 1.0),
        )
    }

    /// Horizontal field of view, degrees.
    pub fn horizontal_fov_deg(&self) -> f64 {
        let l = (self.cx / self.fx).atan();
        let r = ((self.width as f64 - self.cx) / self.fx).atan();
        (l + r).to_degrees()
    }

    /// Vertical field of view, degrees.
    pub fn vertical_fov_deg(&self) -> f64 {
        let t = (self.cy / self.fy).atan();
        let b = ((self.height as f64 - self.cy) / self.fy).atan();
        (t + b).to_degrees()
    }
}

/// The displays wayglass renders for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DisplayProfile {
    /// Epson Moverio BT-300 (the thesis's glasses): 1280 x 720, about 23
    /// degrees diagonal.
    MoverioBt300,
    /// Vuzix M100 (NaviGlass's): 428 x 240, about 15 degrees diagonal.
    VuzixM100,
    /// A phone held up: 1920 x 1080, 65 degrees horizontal.
    Phone,
    /// Given intrinsics.
    Custom(Intrinsics),
}

/// What is wrong with a display name.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DisplayError {
    /// Not a known profile.
    #[error("unknown display profile {0:?}: use moverio-bt300, vuzix-m100, phone or custom:W,H,FX,FY,CX,CY")]
    Unknown(String),
    /// A bad custom profile.
    #[error("bad custom display {0:?}: {1}")]
    BadCustom(String, String),
}

impl std::str::FromStr for DisplayProfile {
    type Err = DisplayError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "moverio-bt300" => Ok(Self::MoverioBt300),
            "vuzix-m100" => Ok(Self::VuzixM100),
            "phone" => Ok(Self::Phone),
            _ => {
                let Some(rest) = s.strip_prefix("custom:") else {
                    return Err(DisplayError::Unknown(crate::limits::echo(s)));
                };
                let v: Vec<f64> = rest
                    .split(',')
                    .map(|x| x.trim().parse::<f64>())
                    .collect::<Result<_, _>>()
                    .map_err(|_| {
                        DisplayError::BadCustom(
                            crate::limits::echo(s),
                            "expected six numbers W,H,FX,FY,CX,CY".into(),
                        )
                    })?;
                let [w, h, fx, fy, cx, cy] = v[..] else {
                    return Err(DisplayError::BadCustom(
                        crate::limits::echo(s),
                        format!("{} numbers, not six", v.len()),
                    ));
                };
                let side = crate::limits::MAX_FRAME_SIDE as f64;
                if !(w >= 1.0
                    && h >= 1.0
                    && w <= side
                    && h <= side
                    && w.fract() == 0.0
                    && h.fract() == 0.0)
                {
                    return Err(DisplayError::BadCustom(
                        crate::limits::echo(s),
                        format!("width and height must be whole numbers 1..={side} (limits::MAX_FRAME_SIDE)"),
                    ));
                }
                let max_px = crate::limits::MAX_FRAME_PIXELS;
                if w * h > max_px as f64 {
                    return Err(DisplayError::BadCustom(
                        crate::limits::echo(s),
                        format!(
                            "{w} x {h} is more than {max_px} pixels (limits::MAX_FRAME_PIXELS)"
                        ),
                    ));
                }
                if !(fx.is_finite()
                    && fy.is_finite()
                    && fx > 0.0
                    && fy > 0.0
                    && cx.is_finite()
                    && cy.is_finite())
                {
                    return Err(DisplayError::BadCustom(
                        crate::limits::echo(s),
                        "focal lengths must be positive, all finite".into(),
                    ));
                }
                Ok(Self::Custom(Intrinsics {
                    width: w as u32,
                    height: h as u32,
                    fx,
                    fy,
                    cx,
                    cy,
                }))
            }
        }
    }
}

impl DisplayProfile {
    /// The profile's intrinsics.
    pub fn intrinsics(&self) -> Intrinsics {
        match self {
            Self::MoverioBt300 => Intrinsics::from_diagonal_fov(1280, 720, 23.0),
            Self::VuzixM100 => Intrinsics::from_diagonal_fov(428, 240, 15.0),
            Self::Phone => Intrinsics::from_horizontal_fov(1920, 1080, 65.0),
            Self::Custom(k) => *k,
        }
    }

    /// The name the command line takes.
    pub fn name(&self) -> String {
        match self {
            Self::MoverioBt300 => "moverio-bt300".into(),
            Self::VuzixM100 => "vuzix-m100".into(),
            Self::Phone => "phone".into(),
            Self::Custom(k) => format!(
                "custom:{},{},{},{},{},{}",
                k.width, k.height, k.fx, k.fy, k.cx, k.cy
            ),
        }
    }
}

/// Which eye a camera is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Eye {
    /// One camera at the pose.
    Mono,
    /// Half the interpupillary distance to the left.
    Left,
    /// Half the interpupillary distance to the right.
    Right,
}

impl Eye {
    /// What a file of this eye's frame adds to its name: nothing for one
    /// camera, `_left` and `_right` for a stereo pair.
    pub fn file_suffix(self) -> &'static str {
        match self {
            Eye::Mono => "",
            Eye::Left => "_left",
            Eye::Right => "_right",
        }
    }

    /// The eye's offset from the head's centre along the camera's x axis
    /// (right), metres, for an interpupillary distance `ipd_m`.
    pub fn offset_m(self, ipd_m: f64) -> f64 {
        match self {
            Eye::Mono => 0.0,
            Eye::Left => -0.5 * ipd_m,
            Eye::Right => 0.5 * ipd_m,
        }
    }
}

/// Default interpupillary distance, metres.
pub const DEFAULT_IPD_M: f64 = 0.063;

/// Where a world point lands.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Projection {
    /// In front of the camera: pixel `(u, v)` and depth `z` along the
    /// optical axis (metres). `u, v` may be outside the image.
    InFront {
        /// Column, pixels.
        u: f64,
        /// Row, pixels.
        v: f64,
        /// Depth, metres.
        z: f64,
    },
    /// On or behind the camera's plane: no pixel.
    Behind,
}

/// A camera: centre, rotation and intrinsics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// Camera centre, ENU metres.
    pub centre_enu: DVec3,
    /// Rotation from camera (x right, y down, z forward) to ENU.
    pub world_from_camera: DQuat,
    /// The display's intrinsics.
    pub intrinsics: Intrinsics,
}

impl Camera {
    /// The camera of a pose for one eye.
    pub fn new(pose: &Pose, intrinsics: Intrinsics, eye: Eye, ipd_m: f64) -> Self {
        let offset = eye.offset_m(ipd_m);
        Self {
            centre_enu: pose.pos_enu + pose.world_from_camera * DVec3::new(offset, 0.0, 0.0),
            world_from_camera: pose.world_from_camera,
            intrinsics,
        }
    }

    /// A world point in the camera frame.
    pub fn to_camera(&self, world: DVec3) -> DVec3 {
        self.world_from_camera.inverse() * (world - self.centre_enu)
    }

    /// Projects a world point: eq. 3.9.
    pub fn project(&self, world: DVec3) -> Projection {
        let c = self.to_camera(world);
        if c.z <= 1e-9 {
            return Projection::Behind;
        }
        let p = self.intrinsics.k() * c;
        Projection::InFront {
            u: p.x / p.z,
            v: p.y / p.z,
            z: c.z,
        }
    }

    /// The unit ENU direction of the ray through image position `(u, v)`
    /// (pixel centres at half-integers).
    pub fn ray_enu(&self, u: f64, v: f64) -> DVec3 {
        let k = &self.intrinsics;
        (self.world_from_camera * DVec3::new((u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0)).normalize()
    }

    /// Whether a pixel position lies on the image.
    pub fn in_image(&self, u: f64, v: f64) -> bool {
        u >= 0.0
            && v >= 0.0
            && u < self.intrinsics.width as f64
            && v < self.intrinsics.height as f64
    }

    /// The clip-from-world matrix for the GPU: reverse-Z with an infinite
    /// far plane (depth `near / z`, 1 at `near`, 0 at infinity).
    pub fn clip_from_world(&self, near_m: f64) -> DMat4 {
        let k = &self.intrinsics;
        let (w, h) = (k.width as f64, k.height as f64);
        // Camera (x right, y down, z forward) to clip.
        let clip_from_camera = DMat4::from_cols(
            DVec4::new(2.0 * k.fx / w, 0.0, 0.0, 0.0),
            DVec4::new(0.0, -2.0 * k.fy / h, 0.0, 0.0),
            DVec4::new(2.0 * k.cx / w - 1.0, 1.0 - 2.0 * k.cy / h, 0.0, 1.0),
            DVec4::new(0.0, 0.0, near_m, 0.0),
        );
        let r = DMat4::from_quat(self.world_from_camera.inverse());
        let t = DMat4::from_translation(-self.centre_enu);
        clip_from_camera * r * t
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec2;

    fn cam(heading: f64, pitch: f64) -> Camera {
        let pose = Pose::from_angles(0.0, DVec2::ZERO, 1.6, heading, pitch, 0.0);
        let k = Intrinsics {
            width: 1000,
            height: 500,
            fx: 800.0,
            fy: 800.0,
            cx: 500.0,
            cy: 250.0,
        };
        Camera::new(&pose, k, Eye::Mono, DEFAULT_IPD_M)
    }

    fn uvz(p: Projection) -> (f64, f64, f64) {
        match p {
            Projection::InFront { u, v, z } => (u, v, z),
            Projection::Behind => panic!("behind"),
        }
    }

    #[test]
    fn projects_hand_computed_points() {
        let c = cam(0.0, 0.0);
        // 10 m north at eye height: the principal point.
        let (u, v, z) = uvz(c.project(DVec3::new(0.0, 10.0, 1.6)));
        assert!((u - 500.0).abs() < 1e-9 && (v - 250.0).abs() < 1e-9 && (z - 10.0).abs() < 1e-9);
        // 10 m north, 2 m east, on the ground (1.6 m below the eye):
        // u = 500 + 800 * 2 / 10 = 660, v = 250 + 800 * 1.6 / 10 = 378.
        let (u, v, _) = uvz(c.project(DVec3::new(2.0, 10.0, 0.0)));
        assert!(
            (u - 660.0).abs() < 1e-9 && (v - 378.0).abs() < 1e-9,
            "{u} {v}"
        );
        // Heading east: a point 5 m east and 1 m north is left of centre:
        // u = 500 - 800 * 1 / 5 = 340.
        let c = cam(90.0, 0.0);
        let (u, v, _) = uvz(c.project(DVec3::new(5.0, 1.0, 1.6)));
        assert!(
            (u - 340.0).abs() < 1e-9 && (v - 250.0).abs() < 1e-9,
            "{u} {v}"
        );
        // Behind the camera, and on its plane.
        assert_eq!(c.project(DVec3::new(-5.0, 0.0, 1.6)), Projection::Behind);
        assert_eq!(c.project(DVec3::new(0.0, 3.0, 1.6)), Projection::Behind);
        // Pitched up 45 degrees: a point 10 m ahead, 10 m up is centred.
        let c = cam(0.0, 45.0);
        let (u, v, z) = uvz(c.project(DVec3::new(0.0, 10.0, 11.6)));
        assert!((u - 500.0).abs() < 1e-9 && (v - 250.0).abs() < 1e-9);
        assert!((z - 200f64.sqrt()).abs() < 1e-9);
    }

    #[test]
    fn gpu_matrix_agrees_with_the_projection() {
        let c = cam(37.0, -8.0);
        let m = c.clip_from_world(0.1);
        for p in [
            DVec3::new(3.0, 10.0, 0.0),
            DVec3::new(-4.0, 25.0, 6.0),
            DVec3::new(8.0, 6.0, 1.0),
        ] {
            let (u, v, z) = uvz(c.project(p));
            let clip = m * p.extend(1.0);
            let ndc = clip.truncate() / clip.w;
            let u2 = (ndc.x + 1.0) * 0.5 * 1000.0;
            let v2 = (1.0 - ndc.y) * 0.5 * 500.0;
            assert!(
                (u - u2).abs() < 1e-6 && (v - v2).abs() < 1e-6,
                "{u},{v} vs {u2},{v2}"
            );
            assert!((ndc.z - 0.1 / z).abs() < 1e-9);
        }
    }

    #[test]
    fn profiles() {
        let k = DisplayProfile::MoverioBt300.intrinsics();
        assert_eq!((k.width, k.height), (1280, 720));
        let diag = 2.0
            * ((k.width as f64 / 2.0).hypot(k.height as f64 / 2.0) / k.fx)
                .atan()
                .to_degrees();
        assert!((diag - 23.0).abs() < 1e-9);
        assert!((DisplayProfile::Phone.intrinsics().horizontal_fov_deg() - 65.0).abs() < 1e-9);
        let v = DisplayProfile::VuzixM100.intrinsics();
        assert_eq!((v.width, v.height), (428, 240));
        let c: DisplayProfile = "custom:640,480,500,500,320,240".parse().unwrap();
        assert_eq!(c.intrinsics().fx, 500.0);
        assert!("custom:640,480".parse::<DisplayProfile>().is_err());
        assert!("custom:0,480,1,1,1,1".parse::<DisplayProfile>().is_err());
        assert!("custom:640,480,-5,1,1,1".parse::<DisplayProfile>().is_err());
        assert!("hololens"
            .parse::<DisplayProfile>()
            .unwrap_err()
            .to_string()
            .contains("unknown display"));
    }

    #[test]
    fn stereo_eyes_are_ipd_apart_along_the_right_axis() {
        let pose = Pose::from_angles(0.0, DVec2::ZERO, 1.6, 90.0, 0.0, 0.0);
        let k = DisplayProfile::MoverioBt300.intrinsics();
        let l = Camera::new(&pose, k, Eye::Left, 0.063);
        let r = Camera::new(&pose, k, Eye::Right, 0.063);
        // Facing east, right is south.
        assert!((r.centre_enu - l.centre_enu - DVec3::new(0.0, -0.063, 0.0)).length() < 1e-12);
    }
}
