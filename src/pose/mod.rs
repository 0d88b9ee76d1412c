//! Poses from any localiser.
//!
//! Takes a localiser's output (JSON Lines here; the adapters for other
//! formats sit beside it) and the map's frame, gives [`Pose`]s: a time, the
//! camera centre in the map's ENU frame (z = height above the ground) and
//! the camera-to-world rotation, with the accuracy the localiser claims
//! and, where the glasses give it, their own tracking ([`Odometry`]).
//! [`smooth`] filters the stream; [`fuse`] combines fixes with tracking;
//! [`crate::register`] measures the heading from the glasses' camera frame
//! against a panorama, a [`registration::Registration`] which the filters
//! then take in ([`smooth::PoseSmoother::absorb`], [`fuse::Fusion::absorb`]).
//!
//! # The convention, written once
//!
//! The camera frame is OpenCV's: x right, y down, z forward. With heading
//! `h` (degrees clockwise from north), pitch `p` (positive looking up) and
//! roll `r` (positive when the right side goes down),
//! `world_from_camera = Rz_world(-h) * R0 * Rx(p) * Rz(r)`, where `R0` maps
//! the camera's x, y, z to east, down (-up) and north: at zero angles the
//! camera looks north with its right pointing east.
//!
//! # JSON Lines
//!
//! One object per line: `t` (seconds); the position as `lat`, `lon`
//! (degrees) or `e`, `n` (metres in the map's frame); `height` (metres
//! above the ground, default 1.6: eye height); the orientation as
//! `heading`, `pitch`, `roll` (degrees; pitch and roll default 0) or as a
//! quaternion `q_world_from_camera: [w, x, y, z]`; optional `accuracy_m`
//! and `heading_accuracy_deg`; optional `odometry: {x, y, heading}`, the
//! glasses' own motion tracking at the same instant (see [`Odometry`]).

pub mod adapters;
pub mod fuse;
pub mod registration;
pub mod smooth;

use glam::{DMat3, DQuat, DVec2, DVec3};

use crate::frame::{bearing_deg, LatLon, LocalFrame};

/// Eye height above the ground when a pose gives none, metres.
pub const DEFAULT_EYE_HEIGHT_M: f64 = 1.6;

/// A camera pose in the map's frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Time, seconds.
    pub t: f64,
    /// Camera centre (ENU metres; z is the height above the ground).
    pub pos_enu: DVec3,
    /// Rotation from the camera frame (x right, y down, z forward) to ENU.
    pub world_from_camera: DQuat,
    /// Claimed position accuracy (one sigma), metres.
    pub accuracy_m: Option<f64>,
    /// Claimed heading accuracy (one sigma), degrees.
    pub heading_accuracy_deg: Option<f64>,
    /// The wearer's own motion tracking at the same instant, when the
    /// glasses give it.
    pub odometry: Option<Odometry>,
}

/// Where the glasses' own motion tracker (visual-inertial odometry, or a
/// gyro with step counting) puts the camera, in the tracker's frame.
///
/// The tracker's frame is level (gravity-aligned) with an origin and a
/// yaw of its own, unknown to us and drifting slowly: smooth and precise
/// from one frame to the next, wrong by an offset that grows with time and
/// distance. Its axes have ENU's handedness: heading `h` (degrees
/// clockwise from the tracker's `y`) points along `(sin h, cos h)`.
/// [`fuse`] combines it with the localiser's absolute but noisy fixes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Odometry {
    /// Horizontal position in the tracker's frame, metres.
    pub pos_m: DVec2,
    /// Heading of the viewing direction in the tracker's frame, degrees
    /// clockwise.
    pub heading_deg: f64,
}

/// What is wrong with a pose.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PoseError {
    /// Not JSON, or not an object.
    #[error("not a JSON pose object: {0}")]
    Json(String),
    /// A required field is missing.
    #[error("the pose has no {0}")]
    Missing(&'static str),
    /// A field is not a finite number or out of range.
    #[error("the pose's {field} is {value}: {why}")]
    Bad {
        /// The field.
        field: &'static str,
        /// Its value as written.
        value: String,
        /// Why it is wrong.
        why: &'static str,
    },
}

/// The rotation of heading, pitch and roll (degrees).
pub fn world_from_camera(heading_deg: f64, pitch_deg: f64, roll_deg: f64) -> DQuat {
    let r0 = DQuat::from_mat3(&DMat3::from_cols(DVec3::X, -DVec3::Z, DVec3::Y));
    DQuat::from_rotation_z(-heading_deg.to_radians())
        * r0
        * DQuat::from_rotation_x(pitch_deg.to_radians())
        * DQuat::from_rotation_z(roll_deg.to_radians())
}

impl Pose {
    /// A pose from a ground position, height and angles.
    pub fn from_angles(
        t: f64,
        ground_enu: DVec2,
        height_m: f64,
        heading_deg: f64,
        pitch_deg: f64,
        roll_deg: f64,
    ) -> Self {
        Self {
            t,
            pos_enu: DVec3::new(ground_enu.x, ground_enu.y, height_m),
            world_from_camera: world_from_camera(heading_deg, pitch_deg, roll_deg),
            accuracy_m: None,
            heading_accuracy_deg: None,
            odometry: None,
        }
    }

    /// The ground position (ENU metres).
    pub fn pos_enu(&self) -> DVec2 {
        DVec2::new(self.pos_enu.x, self.pos_enu.y)
    }

    /// The viewing direction (camera z) in ENU.
    pub fn forward_enu(&self) -> DVec3 {
        self.world_from_camera * DVec3::Z
    }

    /// The heading of the viewing direction, degrees clockwise from north
    /// (of camera z projected on the ground; when looking straight down or
    /// up, of the image's vertical axis).
    pub fn heading_deg(&self) -> f64 {
        let f = self.forward_enu();
        if f.x.hypot(f.y) > 1e-6 {
            bearing_deg(DVec2::new(f.x, f.y))
        } else {
            // Looking straight down, the image's top (-y) points along the
            // heading; looking straight up, its bottom (+y) does.
            let v = self.world_from_camera * if f.z > 0.0 { DVec3::Y } else { -DVec3::Y };
            bearing_deg(DVec2::new(v.x, v.y))
        }
    }

    /// The pitch of the viewing direction, degrees (positive up).
    pub fn pitch_deg(&self) -> f64 {
        let f = self.forward_enu();
        f.z.atan2(f.x.hypot(f.y)).to_degrees()
    }
}

fn num(v: &serde_json::Value, field: &'static str) -> Result<Option<f64>, PoseError> {
    match v.get(field) {
        None | Some(serde_json::Value::Null) => Ok(None),
        Some(x) => {
            let f = x.as_f64().ok_or_else(|| PoseError::Bad {
                field,
                value: x.to_string(),
                why: "not a number",
            })?;
            if f.is_finite() {
                Ok(Some(f))
            } else {
                Err(PoseError::Bad {
                    field,
                    value: x.to_string(),
                    why: "not finite",
                })
            }
        }
    }
}

fn bad(field: &'static str, v: f64, why: &'static str) -> PoseError {
    PoseError::Bad {
        field,
        value: v.to_string(),
        why,
    }
}

/// Parses one JSON Lines pose.
pub fn read_pose_line(line: &str, frame: &LocalFrame) -> Result<Pose, PoseError> {
    let v: serde_json::Value = serde_json::from_str(line)
        .map_err(|e| PoseError::Json(crate::limits::clip_message(&e.to_string())))?;
    if !v.is_object() {
        return Err(PoseError::Json("not an object".into()));
    }
    let t = num(&v, "t")?.ok_or(PoseError::Missing("t (seconds)"))?;
    let ground = match (
        num(&v, "lat")?,
        num(&v, "lon")?,
        num(&v, "e")?,
        num(&v, "n")?,
    ) {
        (Some(lat), Some(lon), _, _) => {
            let ll = LatLon::new(lat, lon);
            if !ll.is_valid() {
                return Err(bad("lat", lat, "not a valid latitude/longitude"));
            }
            frame.to_enu(ll)
        }
        (None, None, Some(e), Some(n)) => DVec2::new(e, n),
        _ => return Err(PoseError::Missing("position (lat and lon, or e and n)")),
    };
    let height = num(&v, "height")?.unwrap_or(DEFAULT_EYE_HEIGHT_M);
    if !(-10.0..=1000.0).contains(&height) {
        return Err(bad("height", height, "outside -10..=1000 m"));
    }
    let rotation = if let Some(q) = v.get("q_world_from_camera") {
        let a: Vec<f64> = q
            .as_array()
            .map(|a| a.iter().filter_map(|x| x.as_f64()).collect())
            .unwrap_or_default();
        if a.len() != 4 || a.iter().any(|x| !x.is_finite()) {
            return Err(PoseError::Bad {
                field: "q_world_from_camera",
                value: q.to_string(),
                why: "not four finite numbers [w, x, y, z]",
            });
        }
        let q = DQuat::from_xyzw(a[1], a[2], a[3], a[0]);
        let len = q.length();
        if !(0.5..=2.0).contains(&len) {
            return Err(bad("q_world_from_camera", len, "norm far from 1"));
        }
        q.normalize()
    } else {
        let heading = num(&v, "heading")?.ok_or(PoseError::Missing(
            "orientation (heading, or q_world_from_camera)",
        ))?;
        let pitch = num(&v, "pitch")?.unwrap_or(0.0);
        let roll = num(&v, "roll")?.unwrap_or(0.0);
        if !(-90.0..=90.0).contains(&pitch) {
            return Err(bad("pitch", pitch, "outside -90..=90 degrees"));
        }
        if !(-180.0..=180.0).contains(&roll) {
            return Err(bad("roll", roll, "outside -180..=180 degrees"));
        }
        world_from_camera(heading, pitch, roll)
    };
    let accuracy_m = num(&v, "accuracy_m")?;
    if let Some(a) = accuracy_m {
        if a < 0.0 {
            return Err(bad("accuracy_m", a, "negative"));
        }
    }
    let heading_accuracy_deg = num(&v, "heading_accuracy_deg")?;
    if let Some(a) = heading_accuracy_deg {
        if a < 0.0 {
            return Err(bad("heading_accuracy_deg", a, "negative"));
        }
    }
    let odometry = match v.get("odometry") {
        None | Some(serde_json::Value::Null) => None,
        Some(o) if o.is_object() => {
            let x = num(o, "x")?.ok_or(PoseError::Missing("odometry.x (metres)"))?;
            let y = num(o, "y")?.ok_or(PoseError::Missing("odometry.y (metres)"))?;
            let h = num(o, "heading")?.ok_or(PoseError::Missing("odometry.heading (degrees)"))?;
            for (field, value) in [("odometry.x", x), ("odometry.y", y)] {
                if value.abs() > 1e7 {
                    return Err(bad(field, value, "beyond 10000 km"));
                }
            }
            if h.abs() > 1e6 {
                return Err(bad("odometry.heading", h, "beyond a million degrees"));
            }
            Some(Odometry {
                pos_m: DVec2::new(x, y),
                heading_deg: h,
            })
        }
        Some(o) => {
            return Err(PoseError::Bad {
                field: "odometry",
                value: o.to_string(),
                why: "not an object {x, y, heading}",
            })
        }
    };
    Ok(Pose {
        t,
        pos_enu: DVec3::new(ground.x, ground.y, height),
        world_from_camera: rotation,
        accuracy_m,
        heading_accuracy_deg,
        odometry,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame() -> LocalFrame {
        LocalFrame::new(LatLon::new(60.17, 24.94))
    }

    #[test]
    fn angles_follow_the_convention() {
        // Zero: looking north, right is east, down is down.
        let q = world_from_camera(0.0, 0.0, 0.0);
        assert!((q * DVec3::Z - DVec3::Y).length() < 1e-12);
        assert!((q * DVec3::X - DVec3::X).length() < 1e-12);
        assert!((q * DVec3::Y + DVec3::Z).length() < 1e-12);
        // Heading 90: looking east, right is south.
        let q = world_from_camera(90.0, 0.0, 0.0);
        assert!((q * DVec3::Z - DVec3::X).length() < 1e-12);
        assert!((q * DVec3::X + DVec3::Y).length() < 1e-12);
        // Pitch 30 up.
        let q = world_from_camera(0.0, 30.0, 0.0);
        let f = q * DVec3::Z;
        assert!((f.z - 0.5).abs() < 1e-12 && f.y > 0.0);
        // Roll 10: the right side goes down.
        let q = world_from_camera(0.0, 0.0, 10.0);
        assert!((q * DVec3::X).z < 0.0);
        // Straight down or up keeps the heading.
        for pitch in [-90.0, 90.0] {
            let p = Pose {
                t: 0.0,
                pos_enu: DVec3::ZERO,
                world_from_camera: world_from_camera(70.0, pitch, 0.0),
                accuracy_m: None,
                heading_accuracy_deg: None,
                odometry: None,
            };
            assert!(
                (p.heading_deg() - 70.0).abs() < 1e-6,
                "{pitch}: {}",
                p.heading_deg()
            );
        }
    }

    #[test]
    fn reads_json_lines() {
        let f = frame();
        let p = read_pose_line(
            r#"{"t": 1.5, "e": 10, "n": -5, "heading": 90, "pitch": -10}"#,
            &f,
        )
        .unwrap();
        assert_eq!(p.t, 1.5);
        assert_eq!(p.pos_enu, DVec3::new(10.0, -5.0, 1.6));
        assert!((p.heading_deg() - 90.0).abs() < 1e-9);
        assert!((p.pitch_deg() + 10.0).abs() < 1e-9);
        let p = read_pose_line(
            r#"{"t": 0, "lat": 60.17, "lon": 24.94, "height": 1.7, "heading": 0, "accuracy_m": 3}"#,
            &f,
        )
        .unwrap();
        assert!(p.pos_enu().length() < 1e-6);
        assert_eq!(p.accuracy_m, Some(3.0));
        // The quaternion of heading 90.
        let q = world_from_camera(90.0, 0.0, 0.0);
        let line = format!(
            r#"{{"t": 0, "e": 0, "n": 0, "q_world_from_camera": [{}, {}, {}, {}]}}"#,
            q.w, q.x, q.y, q.z
        );
        let p = read_pose_line(&line, &f).unwrap();
        assert!((p.heading_deg() - 90.0).abs() < 1e-9);
        assert_eq!(p.odometry, None);
        // The glasses' own tracking beside the fix.
        let p = read_pose_line(
            r#"{"t": 0, "e": 1, "n": 2, "heading": 0, "odometry": {"x": -3.5, "y": 4, "heading": 271}}"#,
            &f,
        )
        .unwrap();
        assert_eq!(
            p.odometry,
            Some(Odometry {
                pos_m: DVec2::new(-3.5, 4.0),
                heading_deg: 271.0
            })
        );
    }

    #[test]
    fn bad_poses_are_errors() {
        let f = frame();
        let err = |l: &str| read_pose_line(l, &f).unwrap_err().to_string();
        assert!(err("not json").contains("not a JSON pose"));
        assert!(err("[1,2]").contains("not an object"));
        assert!(err(r#"{"e": 0, "n": 0, "heading": 0}"#).contains("no t"));
        assert!(err(r#"{"t": 0, "heading": 0}"#).contains("no position"));
        assert!(err(r#"{"t": 0, "e": 0, "n": 0}"#).contains("no orientation"));
        assert!(err(r#"{"t": 0, "lat": 123, "lon": 0, "heading": 0}"#).contains("valid latitude"));
        assert!(err(r#"{"t": "x", "e": 0, "n": 0, "heading": 0}"#).contains("not a number"));
        assert!(err(r#"{"t": 0, "e": 0, "n": 0, "heading": 0, "pitch": 120}"#).contains("pitch"));
        assert!(
            err(r#"{"t": 0, "e": 0, "n": 0, "q_world_from_camera": [1, 0]}"#)
                .contains("four finite")
        );
        assert!(
            err(r#"{"t": 0, "e": 0, "n": 0, "q_world_from_camera": [0, 0, 0, 0]}"#)
                .contains("norm")
        );
        assert!(err(r#"{"t": 1e400, "e": 0, "n": 0, "heading": 0}"#).contains("not a JSON pose"));
        // Broken odometry: not an object, a part missing, not a number,
        // absurd.
        let with = |o: &str| {
            err(&format!(
                r#"{{"t": 0, "e": 0, "n": 0, "heading": 0, "odometry": {o}}}"#
            ))
        };
        assert!(with("[1, 2, 3]").contains("odometry is [1,2,3]: not an object"));
        assert!(with(r#"{"x": 1, "y": 2}"#).contains("no odometry.heading"));
        assert!(with(r#"{"x": 1, "heading": 2}"#).contains("no odometry.y"));
        assert!(with(r#"{"x": "a", "y": 0, "heading": 2}"#).contains("x is \"a\": not a number"));
        assert!(with(r#"{"x": 1e9, "y": 0, "heading": 2}"#)
            .contains("odometry.x is 1000000000: beyond"));
        assert!(with(r#"{"x": 0, "y": 0, "heading": 1e7}"#).contains("odometry.heading"));
    }
}
