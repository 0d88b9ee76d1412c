//! A measurement of the pose from elsewhere (the glasses' camera matched
//! against a panorama, [`crate::register`]) in the form the filters take
//! in ([`super::smooth::PoseSmoother::absorb`], [`super::fuse::Fusion::absorb`]).
//!
//! Takes nothing; gives the [`Registration`] type and its weighing against
//! the pose's own uncertainty.

use glam::DQuat;

use super::Pose;

/// A heading correction found by matching a frame against a panorama.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Registration {
    /// Add this to the pose's heading, degrees (clockwise positive).
    pub heading_offset_deg: f64,
    /// The match's correlation, in `[-1, 1]`.
    pub score: f64,
    /// The fraction of the frame's cells compared at the match.
    pub overlap: f64,
    /// Half the span searched, degrees.
    pub search_deg: f64,
    /// The measured offset's sigma, degrees: the matching's own error and
    /// the parallax of the pose's position error.
    pub sigma_deg: f64,
    /// The pose's own heading sigma, degrees (claimed, or assumed).
    pub prior_sigma_deg: f64,
    /// With the position searched: where the match puts the eye, less
    /// where the pose does (ENU metres, x east, y north); else zero.
    pub position_offset_enu: [f64; 2],
    /// The measured position's sigma, metres (0 when not searched).
    pub position_sigma_m: f64,
    /// The pose's own position sigma, metres (claimed, or assumed).
    pub prior_accuracy_m: f64,
    /// The median range of what the frame compared with the panorama at
    /// the match, metres (infinite when all of it was sky): a metre of
    /// position error turns the match by a radian over this.
    pub median_range_m: f64,
    /// With the full pose measured ([`crate::register::register_pose`]):
    /// the rest of it, and the covariance.
    pub full: Option<FullPose>,
}

/// What a six-degree-of-freedom registration measures beyond the heading
/// and the ground position.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct FullPose {
    /// The covariance of the heading offset (degrees), east and north
    /// offsets (metres), in that order: what the fusion takes in.
    pub covariance: [[f64; 3]; 3],
    /// The camera's measured turn from the pose about its own x axis
    /// (pitch) and z axis (roll), degrees, right-handed in the camera's
    /// frame (x right, y down, z forward).
    pub tilt_offset_deg: [f64; 2],
    /// Its sigma, degrees.
    pub tilt_sigma_deg: f64,
    /// The gravity sensor's own tilt sigma it is weighed against, degrees.
    pub prior_tilt_sigma_deg: f64,
    /// The camera's measured height less the pose's, metres.
    pub height_offset_m: f64,
    /// Its sigma, metres.
    pub height_sigma_m: f64,
    /// Features matched in the frame.
    pub matches: usize,
    /// Matches that agree with the pose.
    pub inliers: usize,
    /// The inliers' reprojection error (RMS), view pixels.
    pub reprojection_px: f64,
}

impl FullPose {
    /// The tilt to apply: the measured one weighed against the gravity
    /// sensor's by their variances, degrees about camera x and z.
    pub fn fused_tilt_deg(&self) -> [f64; 2] {
        let (p, r) = (
            self.prior_tilt_sigma_deg.powi(2),
            self.tilt_sigma_deg.powi(2),
        );
        if p + r <= 0.0 || !(p + r).is_finite() {
            return [0.0, 0.0];
        }
        self.tilt_offset_deg.map(|t| t * p / (p + r))
    }

    /// `pose` tilted by [`Self::fused_tilt_deg`].
    pub fn tilt(&self, pose: &Pose) -> Pose {
        let [x, z] = self.fused_tilt_deg().map(f64::to_radians);
        let mut out = *pose;
        if x.is_finite() && z.is_finite() {
            out.world_from_camera = (pose.world_from_camera
                * DQuat::from_scaled_axis(glam::DVec3::new(x, 0.0, z)))
            .normalize();
        }
        out
    }
}

impl Registration {
    /// The correction to apply: the measured offset weighed against the
    /// pose's own heading by their variances (a Kalman update of heading
    /// alone), degrees.
    pub fn fused_offset_deg(&self) -> f64 {
        let (p, r) = (self.prior_sigma_deg.powi(2), self.sigma_deg.powi(2));
        if p + r <= 0.0 {
            return self.heading_offset_deg;
        }
        self.heading_offset_deg * p / (p + r)
    }

    /// The sigma of the fused heading, degrees.
    pub fn fused_sigma_deg(&self) -> f64 {
        let (p, r) = (self.prior_sigma_deg.powi(2), self.sigma_deg.powi(2));
        if p + r <= 0.0 {
            return 0.0;
        }
        (p * r / (p + r)).sqrt()
    }

    /// The position correction to apply, weighed as the heading's (ENU
    /// metres), and the fused position's sigma; zero and the prior's when
    /// the position was not searched.
    pub fn fused_position(&self) -> ([f64; 2], f64) {
        let (p, r) = (self.prior_accuracy_m.powi(2), self.position_sigma_m.powi(2));
        if self.position_sigma_m <= 0.0 || p + r <= 0.0 {
            return ([0.0, 0.0], self.prior_accuracy_m);
        }
        let w = p / (p + r);
        (
            [
                self.position_offset_enu[0] * w,
                self.position_offset_enu[1] * w,
            ],
            (p * r / (p + r)).sqrt(),
        )
    }

    /// `pose` turned about the vertical by [`Self::fused_offset_deg`],
    /// claiming [`Self::fused_sigma_deg`] of heading, and moved by
    /// [`Self::fused_position`] when the position was searched.
    pub fn apply(&self, pose: &Pose) -> Pose {
        let turn = DQuat::from_rotation_z(-self.fused_offset_deg().to_radians());
        let mut out = match &self.full {
            Some(f) => f.tilt(pose),
            None => *pose,
        };
        out.world_from_camera = (turn * out.world_from_camera).normalize();
        out.heading_accuracy_deg = Some(self.fused_sigma_deg());
        if self.position_sigma_m > 0.0 {
            let (d, sigma) = self.fused_position();
            out.pos_enu.x += d[0];
            out.pos_enu.y += d[1];
            out.accuracy_m = Some(sigma);
        }
        out
    }
}
