//! Fusing the localiser's fixes with the glasses' own motion tracking.
//!
//! Takes poses that carry [`Odometry`] (the glasses' visual-inertial or
//! inertial tracking, in a frame of its own) beside the localiser's fix,
//! gives poses in the map's frame: the tracker's motion, turned and placed
//! by the offset between its frame and the map, which the fixes estimate.
//!
//! A localiser's fixes are absolute but noisy from one to the next (IMAGO:
//! 0.5 m, 2 degrees); a tracker is smooth and precise from one frame to the
//! next but drifts (visual-inertial odometry: about 1% of the distance
//! walked, a fraction of a degree a minute). So the offset is what is
//! filtered, not the pose: an extended Kalman filter on the yaw offset
//! (world heading minus tracker heading; a random walk of
//! `heading_drift_deg_per_sqrt_s`) and the world position, moved by the
//! tracker's steps turned into the map's frame (a random walk of
//! `position_drift_m_per_sqrt_m` per metre walked). Its covariance couples
//! the two: a yaw error turns every step, so a walk's position fixes
//! correct the yaw as well. Head turns and steps then show at once, with
//! no smoothing lag, while the fixes' noise averages out. This gain rests
//! on the fixes' errors being independent from one to the next: errors
//! that last average out less (`wayglass eval --noise-correlation-s`).
//!
//! The filter gives the accuracy it has reached as the pose's
//! `accuracy_m` and `heading_accuracy_deg`. A fix more than `gate_sigma`
//! per axis from the prediction (chi-square over the three) is set aside;
//! after `max_rejected` in a row the
//! filter starts again from the fix (the tracker or the localiser jumped).
//! A fix that claims no accuracy counts with `unclaimed_accuracy_m` and
//! `unclaimed_heading_accuracy_deg`; one that claims zero is taken as it
//! is; a frame between fixes sends the last fix claiming [`NO_FIX_SIGMA`]
//! (it brings nothing, the tracker carries the frame). Time running
//! backwards, or a tracker step faster than `max_speed_m_per_s`, restarts
//! the filter.

use glam::{DMat3, DQuat, DVec3};
use serde::{Deserialize, Serialize};

use super::registration::Registration;
use super::{Odometry, Pose};
use crate::frame::{bearing_diff_deg, rotate_cw_deg as rotate_cw};

/// The accuracy (metres and degrees) a pose claims when it brings no fix,
/// only the tracker's odometry: the last fix, repeated, weighs nothing.
pub const NO_FIX_SIGMA: f64 = 1e9;

/// Registrations beyond the gate in a row after which the filter takes
/// the next one, its variance grown by the innovation's
/// ([`Fusion::absorb`]).
pub const MAX_REGISTRATIONS_REJECTED: u32 = 3;

/// The fusion's parameters (in the style file, `[smoothing.fusion]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FusionOptions {
    /// How fast the tracker's yaw drifts: the sigma of a random walk,
    /// degrees per square root of a second.
    pub heading_drift_deg_per_sqrt_s: f64,
    /// How fast the tracker's position drifts: the sigma of a random walk,
    /// metres per square root of a metre walked.
    pub position_drift_m_per_sqrt_m: f64,
    /// A fix's position accuracy when it claims none, metres.
    pub unclaimed_accuracy_m: f64,
    /// A fix's heading accuracy when it claims none, degrees.
    pub unclaimed_heading_accuracy_deg: f64,
    /// A fix further than this many sigmas from the prediction is set
    /// aside.
    pub gate_sigma: f64,
    /// After this many fixes set aside in a row, start again.
    pub max_rejected: u32,
    /// A tracker step faster than this restarts the filter, m/s.
    pub max_speed_m_per_s: f64,
}

impl Default for FusionOptions {
    fn default() -> Self {
        Self {
            heading_drift_deg_per_sqrt_s: 0.05,
            position_drift_m_per_sqrt_m: 0.1,
            unclaimed_accuracy_m: 3.0,
            unclaimed_heading_accuracy_deg: 5.0,
            gate_sigma: 4.0,
            max_rejected: 10,
            max_speed_m_per_s: 15.0,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct State {
    t: f64,
    odometry: Odometry,
    /// The estimate: world heading minus tracker heading (degrees), and
    /// the world position (ENU metres).
    x: DVec3,
    /// Its covariance (degrees squared, metres squared).
    p: DMat3,
    /// Fixes set aside in a row.
    rejected: u32,
    /// Registrations set aside in a row.
    registrations_rejected: u32,
}

/// Fuses a stream of poses that carry odometry: an extended Kalman filter
/// on the yaw offset and the position, whose covariance couples them (a
/// yaw error turns every step the tracker reports, so a walk's fixes
/// correct the yaw too).
#[derive(Debug, Clone)]
pub struct Fusion {
    options: FusionOptions,
    state: Option<State>,
}

impl Fusion {
    /// A fusion with these parameters.
    pub fn new(options: FusionOptions) -> Self {
        Self {
            options,
            state: None,
        }
    }

    /// Forgets the history.
    pub fn reset(&mut self) {
        self.state = None;
    }

    /// The fused pose of the next fix of the stream and the tracker's
    /// odometry at the same instant. Pitch, roll and height are the fix's.
    pub fn fuse(&mut self, fix: &Pose, odometry: Odometry) -> Pose {
        let o = self.options;
        let finite = fix.t.is_finite()
            && fix.pos_enu.is_finite()
            && fix.heading_deg().is_finite()
            && odometry.pos_m.is_finite()
            && odometry.heading_deg.is_finite();
        if !finite {
            // Nothing to learn from, nothing to carry: the fix as it is,
            // the history kept.
            return *fix;
        }
        let sigma_m = fix.accuracy_m.unwrap_or(o.unclaimed_accuracy_m).max(0.0);
        let sigma_deg = fix
            .heading_accuracy_deg
            .unwrap_or(o.unclaimed_heading_accuracy_deg)
            .max(0.0);
        let (r_m, r_deg) = (sigma_m * sigma_m, sigma_deg * sigma_deg);
        let fix_yaw = bearing_diff_deg(odometry.heading_deg, fix.heading_deg());
        let fresh = State {
            t: fix.t,
            odometry,
            x: DVec3::new(fix_yaw, fix.pos_enu().x, fix.pos_enu().y),
            p: DMat3::from_diagonal(DVec3::new(r_deg, r_m, r_m)),
            rejected: 0,
            registrations_rejected: 0,
        };
        let state = match self.state {
            Some(s) => {
                let dt = fix.t - s.t;
                let step = odometry.pos_m - s.odometry.pos_m;
                let too_fast = step.length() > o.max_speed_m_per_s * dt.max(0.1);
                if dt < 0.0 || too_fast {
                    fresh
                } else {
                    match self.step(s, fix, odometry, dt, r_m, r_deg) {
                        Some(s) => s,
                        None => fresh,
                    }
                }
            }
            None => fresh,
        };
        self.state = Some(state);
        pose_of(&state, fix)
    }

    /// Takes in a registration of the camera frame ([`crate::register`])
    /// made from `pose`, the pose [`Fusion::fuse`] gave last: a measurement
    /// of the yaw offset (the registered heading less the tracker's) and,
    /// if the position was searched, of the position, each with the sigma
    /// the registration claims. The filter's state moves to it, so the
    /// frames after this one draw from it too, not only this frame.
    /// Returns this frame's pose from the updated state; when the filter
    /// holds no state (it was reset, or the pose carried no odometry),
    /// `pose` with the registration applied by itself
    /// ([`Registration::apply`]).
    ///
    /// `None`, the state unchanged, for a measurement further than
    /// `gate_sigma` from the state (chi-square over its axes) or one that
    /// is not finite. After [`MAX_REGISTRATIONS_REJECTED`] set aside in a
    /// row, the state's variance grows by the last one's innovation and it
    /// is taken: the state, not the camera, was wrong.
    pub fn absorb(&mut self, pose: &Pose, registration: &Registration) -> Option<Pose> {
        let Some(mut s) = self.state else {
            return Some(registration.apply(pose));
        };
        let (r_deg, r_m) = (
            registration.sigma_deg.powi(2),
            registration.position_sigma_m.powi(2),
        );
        let offset = registration.heading_offset_deg;
        let [dx, dy] = registration.position_offset_enu;
        let finite = offset.is_finite() && dx.is_finite() && dy.is_finite();
        if !finite || !r_deg.is_finite() || !r_m.is_finite() {
            return None;
        }
        // The registration measured from `pose`, which is the state's: its
        // offsets are the innovation.
        let searched = registration.position_sigma_m > 0.0;
        let nu = DVec3::new(offset, dx, dy);
        let gate = self.options.gate_sigma.powi(2);
        // A full pose's covariance couples heading and position; else
        // they are independent.
        let r_mat = match &registration.full {
            Some(f) if f.covariance.iter().flatten().all(|v| v.is_finite()) => {
                DMat3::from_cols_array_2d(&f.covariance).transpose()
            }
            _ => DMat3::from_diagonal(DVec3::new(r_deg, r_m, r_m)),
        };
        let beyond = if searched {
            let s_mat = s.p + r_mat;
            s_mat.determinant().abs() < 1e-300 || nu.dot(s_mat.inverse() * nu) > gate * 3.0
        } else {
            let s_yaw = s.p.x_axis.x + r_deg;
            s_yaw <= 0.0 || offset * offset / s_yaw > gate
        };
        if beyond {
            s.registrations_rejected += 1;
            if s.registrations_rejected < MAX_REGISTRATIONS_REJECTED {
                self.state = Some(s);
                return None;
            }
            // Matches that agree with each other and not with the state,
            // several in a row: the state claims more than it knows. Its
            // variance grows by the innovation's, and the match is taken.
            let grown = if searched {
                nu * nu
            } else {
                DVec3::new(offset * offset, 0.0, 0.0)
            };
            s.p += DMat3::from_diagonal(grown);
        }
        s.registrations_rejected = 0;
        let (x, p) = if searched {
            let s_mat = s.p + r_mat;
            if s_mat.determinant().abs() < 1e-300 {
                return None;
            }
            update(s.x, s.p, nu, r_mat, s_mat.inverse())
        } else {
            // The yaw alone: H = (1, 0, 0), so the gain is the state's
            // first column over the yaw's variance plus the measurement's.
            let s_yaw = s.p.x_axis.x + r_deg;
            if s_yaw <= 0.0 {
                return None;
            }
            let k = s.p.x_axis / s_yaw;
            let i_k = DMat3::IDENTITY - outer(k, DVec3::X);
            (
                s.x + k * offset,
                i_k * s.p * i_k.transpose() + outer(k, k) * r_deg,
            )
        };
        if !(x.is_finite() && p.is_finite()) {
            return None;
        }
        s.x = DVec3::new(bearing_diff_deg(0.0, x.x), x.y, x.z);
        s.p = p;
        self.state = Some(s);
        let out = pose_of(&s, pose);
        Some(match &registration.full {
            Some(f) => f.tilt(&out),
            None => out,
        })
    }

    /// Predicts `s` forward by the tracker's motion and updates it with the
    /// fix; `None` when the filter should start again from the fix.
    fn step(
        &self,
        s: State,
        fix: &Pose,
        odometry: Odometry,
        dt: f64,
        r_m: f64,
        r_deg: f64,
    ) -> Option<State> {
        let o = self.options;
        // A localiser that claims no error is taken as it is.
        if r_m <= 0.0 && r_deg <= 0.0 {
            return None;
        }
        // Predict: the yaw offset drifts with time; the position moves by
        // the tracker's step turned into the map's frame, which a yaw
        // error turns with it (d step / d yaw: the step turned a further
        // 90 degrees, per radian).
        let step = odometry.pos_m - s.odometry.pos_m;
        let step_enu = rotate_cw(step, s.x.x);
        let d_step = rotate_cw(step, s.x.x + 90.0) * 1f64.to_radians();
        let mut x = s.x + DVec3::new(0.0, step_enu.x, step_enu.y);
        let f = DMat3::from_cols(DVec3::new(1.0, d_step.x, d_step.y), DVec3::Y, DVec3::Z);
        let len = step.length();
        let q = DMat3::from_diagonal(DVec3::new(
            o.heading_drift_deg_per_sqrt_s.powi(2) * dt,
            o.position_drift_m_per_sqrt_m.powi(2) * len,
            o.position_drift_m_per_sqrt_m.powi(2) * len,
        ));
        let mut p = f * s.p * f.transpose() + q;
        // The fix: its yaw offset and position at once (their errors are
        // independent of each other), z = H x + noise with H the identity.
        let fix_yaw = bearing_diff_deg(odometry.heading_deg, fix.heading_deg());
        let nu = DVec3::new(
            bearing_diff_deg(x.x, fix_yaw),
            fix.pos_enu().x - x.y,
            fix.pos_enu().y - x.z,
        );
        let r = DMat3::from_diagonal(DVec3::new(r_deg, r_m, r_m));
        let s_mat = p + r;
        if s_mat.determinant().abs() < 1e-300 {
            return None;
        }
        let s_inv = s_mat.inverse();
        let mut rejected = s.rejected;
        let trusted = r_m <= 0.0 || r_deg <= 0.0;
        if !trusted && nu.dot(s_inv * nu) > o.gate_sigma * o.gate_sigma * 3.0 {
            rejected += 1;
            if rejected > o.max_rejected {
                return None;
            }
        } else {
            (x, p) = update(x, p, nu, r, s_inv);
            rejected = 0;
        }
        // The yaw offset kept in (-180, 180].
        x.x = bearing_diff_deg(0.0, x.x);
        let ok = x.is_finite() && p.is_finite();
        ok.then_some(State {
            t: fix.t,
            odometry,
            x,
            p,
            rejected,
            registrations_rejected: s.registrations_rejected,
        })
    }
}

/// The pose a state gives for `fix`: the tracker's heading turned by the
/// offset, at the filtered position, with the accuracy reached. Pitch,
/// roll and height are the fix's.
fn pose_of(state: &State, fix: &Pose) -> Pose {
    let heading = state.odometry.heading_deg + state.x.x;
    let delta = bearing_diff_deg(fix.heading_deg(), heading);
    let turn = DQuat::from_rotation_z(-delta.to_radians());
    let mut out = *fix;
    out.pos_enu.x = state.x.y;
    out.pos_enu.y = state.x.z;
    out.world_from_camera = (turn * fix.world_from_camera).normalize();
    out.accuracy_m = Some(
        (0.5 * (state.p.y_axis.y + state.p.z_axis.z))
            .max(0.0)
            .sqrt(),
    );
    out.heading_accuracy_deg = Some(state.p.x_axis.x.max(0.0).sqrt());
    out
}

/// The Kalman update of state `x` with covariance `p` by innovation `nu`
/// of a measurement of the whole state (H = I) with covariance `r`, given
/// the innovation covariance's inverse: the Joseph form, which stays
/// symmetric and positive.
fn update(x: DVec3, p: DMat3, nu: DVec3, r: DMat3, s_inv: DMat3) -> (DVec3, DMat3) {
    let k = p * s_inv;
    let i_k = DMat3::IDENTITY - k;
    (
        x + k * nu,
        i_k * p * i_k.transpose() + k * r * k.transpose(),
    )
}

/// The outer product `a b^T`.
fn outer(a: DVec3, b: DVec3) -> DMat3 {
    DMat3::from_cols(a * b.x, a * b.y, a * b.z)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::{bearing_deg, dir_from_bearing};
    use glam::DVec2;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    fn fix(t: f64, pos: DVec2, heading: f64, sigma_m: f64, sigma_deg: f64) -> Pose {
        let mut p = Pose::from_angles(t, pos, 1.6, heading, -3.0, 0.0);
        p.accuracy_m = Some(sigma_m);
        p.heading_accuracy_deg = Some(sigma_deg);
        p
    }

    /// The tracker's frame: turned 130 degrees from the map's and 50 m away.
    fn tracker(pos_enu: DVec2, heading_deg: f64) -> Odometry {
        Odometry {
            pos_m: rotate_cw(pos_enu - DVec2::new(50.0, -20.0), -130.0),
            heading_deg: heading_deg - 130.0,
        }
    }

    #[test]
    fn turning_clockwise_adds_to_the_bearing() {
        for b in [0.0, 37.0, 200.0] {
            for d in [-130.0, 15.0, 90.0] {
                let v = rotate_cw(dir_from_bearing(b) * 2.0, d);
                assert!((v.length() - 2.0).abs() < 1e-12);
                assert!(bearing_diff_deg(b + d, bearing_deg(v)).abs() < 1e-9);
            }
        }
    }

    #[test]
    fn fixes_average_out_while_the_tracker_carries_the_motion() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let (nm, nd) = (
            Normal::new(0.0, 0.5).unwrap(),
            Normal::new(0.0, 2.0).unwrap(),
        );
        let mut f = Fusion::new(FusionOptions {
            // A perfect tracker: the offset is constant, and after n fixes
            // it is known to sigma / sqrt(n).
            heading_drift_deg_per_sqrt_s: 0.0,
            position_drift_m_per_sqrt_m: 0.0,
            ..Default::default()
        });
        let (mut sq_m, mut sq_deg, mut n) = (0.0, 0.0, 0);
        let mut last = None;
        // Walk east at 1.4 m/s with a head turn of 90 degrees a second
        // every 10 s, at 10 Hz, for 60 s.
        for i in 0..600 {
            let t = i as f64 * 0.1;
            let pos = DVec2::new(1.4 * t, 0.0);
            let heading = 90.0 + 45.0 * (t * std::f64::consts::PI / 10.0).sin();
            let noisy = fix(
                t,
                pos + DVec2::new(nm.sample(&mut rng), nm.sample(&mut rng)),
                heading + nd.sample(&mut rng),
                0.5,
                2.0,
            );
            let out = f.fuse(&noisy, tracker(pos, heading));
            if i == 0 {
                // The first fix is taken as it is.
                assert_eq!(out.pos_enu(), noisy.pos_enu());
            }
            if i >= 100 {
                sq_m += (out.pos_enu() - pos).length_squared();
                sq_deg += bearing_diff_deg(heading, out.heading_deg()).powi(2);
                n += 1;
            }
            last = Some(out);
        }
        let (rms_m, rms_deg) = ((sq_m / n as f64).sqrt(), (sq_deg / n as f64).sqrt());
        // After 100 fixes the filter's sigma is 1/10 of a fix's: 0.05 m
        // per axis (0.07 m radial) and 0.2 degrees; over the last 500 the
        // error is below that, turns and all (one fix alone: 0.71 m, 2
        // degrees).
        assert!(rms_m < 0.07, "{rms_m} m");
        assert!(rms_deg < 0.2, "{rms_deg} deg");
        // And it says so: within a factor of two of the RMS errors above
        // (the heading's better than 600 fixes averaged, 0.08 degrees,
        // because the walk's fixes tell it too).
        let last = last.unwrap();
        let acc = last.accuracy_m.unwrap();
        assert!(acc < 0.05 && acc > 0.01, "{acc}");
        let acc = last.heading_accuracy_deg.unwrap();
        assert!(acc < 2.0 / 600f64.sqrt() && acc > 0.01, "{acc}");
        // Pitch passes through.
        assert!((last.pitch_deg() + 3.0).abs() < 1e-9);
    }

    #[test]
    fn a_drifting_tracker_is_pulled_back_by_the_fixes() {
        // A tracker whose yaw drifts 0.1 degrees a second, and an exact
        // localiser every frame: the pose is the fix, whatever the drift.
        let mut f = Fusion::new(FusionOptions::default());
        for i in 0..100 {
            let t = i as f64 * 0.1;
            let pos = DVec2::new(0.0, 1.4 * t);
            let odo = tracker(pos, 0.1 * t);
            let out = f.fuse(&fix(t, pos, 0.0, 0.0, 0.0), odo);
            assert!((out.pos_enu() - pos).length() < 1e-9);
            assert!(bearing_diff_deg(0.0, out.heading_deg()).abs() < 1e-9);
            assert_eq!(out.accuracy_m, Some(0.0));
        }
        // With fixes of 2 degrees' noise and a yaw drift of 0.6 degrees a
        // minute, the filter (steady-state sigma sqrt(sqrt(q r)) = 0.18
        // degrees for q = 0.05^2 * 0.1, r = 4; lag behind the drift 0.001
        // / gain 0.0079 = 0.13 degrees) keeps the heading's RMS error
        // within 0.35 degrees, a sixth of a fix's.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let nd = Normal::new(0.0, 2.0).unwrap();
        let mut f = Fusion::new(FusionOptions::default());
        let (mut sq, mut n) = (0.0, 0);
        for i in 0..1200 {
            let t = i as f64 * 0.1;
            let drift = 0.01 * t;
            let out = f.fuse(
                &fix(t, DVec2::ZERO, 10.0 + nd.sample(&mut rng), 0.5, 2.0),
                tracker(DVec2::ZERO, 10.0 + drift),
            );
            if i >= 300 {
                sq += bearing_diff_deg(10.0, out.heading_deg()).powi(2);
                n += 1;
            }
        }
        let rms = (sq / n as f64).sqrt();
        assert!(rms < 0.35, "{rms}");
    }

    #[test]
    fn between_fixes_the_tracker_carries_the_pose() {
        let mut f = Fusion::new(FusionOptions::default());
        let start = DVec2::new(3.0, 4.0);
        let first = f.fuse(&fix(0.0, start, 45.0, 0.5, 2.0), tracker(start, 45.0));
        // A second later, 1.4 m on and turned 30 degrees, with no fix: the
        // last fix repeated, claiming nothing, is the tracker's pose.
        let on = start + DVec2::new(1.4, 0.0);
        let out = f.fuse(
            &fix(1.0, start, 45.0, NO_FIX_SIGMA, NO_FIX_SIGMA),
            tracker(on, 75.0),
        );
        assert!((out.pos_enu() - on).length() < 1e-9, "{:?}", out.pos_enu());
        assert!(bearing_diff_deg(75.0, out.heading_deg()).abs() < 1e-9);
        // No better known than before, a little worse for the drift.
        assert!(out.accuracy_m.unwrap() >= first.accuracy_m.unwrap());
        assert!(out.heading_accuracy_deg.unwrap() >= first.heading_accuracy_deg.unwrap());
        assert!(out.heading_accuracy_deg.unwrap() < 2.01);
    }

    #[test]
    fn outliers_are_set_aside_and_a_jump_restarts() {
        let mut f = Fusion::new(FusionOptions::default());
        let pos = DVec2::new(3.0, 4.0);
        for i in 0..50 {
            f.fuse(
                &fix(i as f64 * 0.1, pos, 45.0, 0.5, 2.0),
                tracker(pos, 45.0),
            );
        }
        // A fix 20 m off is set aside: the pose stays.
        let out = f.fuse(
            &fix(5.0, pos + DVec2::new(20.0, 0.0), 45.0, 0.5, 2.0),
            tracker(pos, 45.0),
        );
        assert!((out.pos_enu() - pos).length() < 1e-6, "{:?}", out.pos_enu());
        // Eleven in a row: the localiser was right, start again from it.
        let mut out = out;
        for i in 0..11 {
            out = f.fuse(
                &fix(
                    5.1 + 0.1 * i as f64,
                    pos + DVec2::new(20.0, 0.0),
                    45.0,
                    0.5,
                    2.0,
                ),
                tracker(pos, 45.0),
            );
        }
        assert!((out.pos_enu() - pos - DVec2::new(20.0, 0.0)).length() < 1e-6);
        // A tracker step of 100 m in 0.1 s restarts from the fix too, and
        // so does time running backwards.
        let q = DVec2::new(-7.0, 2.0);
        let out = f.fuse(
            &fix(6.3, q, 45.0, 0.5, 2.0),
            tracker(pos + DVec2::new(100.0, 0.0), 45.0),
        );
        assert_eq!(out.pos_enu(), q);
        let out = f.fuse(&fix(1.0, pos, 45.0, 0.5, 2.0), tracker(pos, 45.0));
        assert_eq!(out.pos_enu(), pos);
        // A tracker that gives NaN: the fix passes through and the history
        // is kept.
        let mut bad = tracker(pos, 45.0);
        bad.heading_deg = f64::NAN;
        let out = f.fuse(&fix(1.1, q, 45.0, 0.5, 2.0), bad);
        assert_eq!(out.pos_enu(), q);
        let out = f.fuse(&fix(1.2, pos, 45.0, 0.5, 2.0), tracker(pos, 45.0));
        assert!((out.pos_enu() - pos).length() < 1e-9);
        assert!(out.accuracy_m.unwrap() < 0.5);
    }
    /// A registration measuring `offset_deg` (and, with a position sigma,
    /// the position offset) from a pose.
    fn registration(offset_deg: f64, sigma_deg: f64, pos: [f64; 2], sigma_m: f64) -> Registration {
        Registration {
            heading_offset_deg: offset_deg,
            score: 0.9,
            overlap: 1.0,
            search_deg: 6.0,
            sigma_deg,
            prior_sigma_deg: 2.0,
            position_offset_enu: pos,
            position_sigma_m: sigma_m,
            prior_accuracy_m: 0.5,
            median_range_m: 20.0,
            full: None,
        }
    }

    #[test]
    fn a_registration_moves_the_state_and_the_frames_after_it() {
        let mut f = Fusion::new(FusionOptions::default());
        let start = DVec2::new(3.0, 4.0);
        // One fix: the state's variance is the fix's, 4 deg^2 and 0.25 m^2,
        // with nothing coupling yaw and position yet.
        let first = f.fuse(&fix(0.0, start, 45.0, 0.5, 2.0), tracker(start, 45.0));
        // A heading 2 degrees further clockwise, measured to 1 degree: the
        // yaw moves by 2 * 4 / (4 + 1) = 1.6 degrees, its sigma becomes
        // sqrt(4 * 1 / 5), and the position stays.
        let out = f
            .absorb(&first, &registration(2.0, 1.0, [0.0, 0.0], 0.0))
            .unwrap();
        assert!((bearing_diff_deg(45.0, out.heading_deg()) - 1.6).abs() < 1e-9);
        assert!((out.heading_accuracy_deg.unwrap() - 0.8f64.sqrt()).abs() < 1e-9);
        assert!((out.pos_enu() - start).length() < 1e-12);
        // The next frame, with no fix, walks 1.4 m along the tracker's 45
        // degrees: the state's heading carries the correction, so the step
        // is turned 1.6 degrees clockwise too, and the heading too.
        let next = f.fuse(
            &fix(1.0, start, 45.0, NO_FIX_SIGMA, NO_FIX_SIGMA),
            tracker(start + dir_from_bearing(45.0) * 1.4, 45.0),
        );
        assert!((bearing_diff_deg(45.0, next.heading_deg()) - 1.6).abs() < 1e-6);
        let moved = next.pos_enu() - start;
        assert!((bearing_deg(moved) - 46.6).abs() < 1e-6, "{moved:?}");
        // A position found 1 m east to 0.5 m, against the state's 0.5 m:
        // it moves half of that, its variance halves, and the yaw,
        // measured at no offset, stays.
        let mut g = Fusion::new(FusionOptions::default());
        let first = g.fuse(&fix(0.0, start, 45.0, 0.5, 2.0), tracker(start, 45.0));
        let out = g
            .absorb(&first, &registration(0.0, 1.0, [1.0, 0.0], 0.5))
            .unwrap();
        assert!((out.pos_enu() - start - DVec2::new(0.5, 0.0)).length() < 1e-9);
        assert!((out.accuracy_m.unwrap() - 0.125f64.sqrt()).abs() < 1e-9);
        assert!(bearing_diff_deg(45.0, out.heading_deg()).abs() < 1e-9);
    }

    #[test]
    fn a_registration_far_from_the_state_is_set_aside() {
        let mut f = Fusion::new(FusionOptions::default());
        let pos = DVec2::new(3.0, 4.0);
        let mut last = None;
        for i in 0..50 {
            last = Some(f.fuse(
                &fix(i as f64 * 0.1, pos, 45.0, 0.5, 2.0),
                tracker(pos, 45.0),
            ));
        }
        let last = last.unwrap();
        // The state is known to about 0.3 degrees: a match 10 degrees off
        // claiming 0.1 is beyond 4 sigmas, and changes nothing.
        assert_eq!(
            f.absorb(&last, &registration(10.0, 0.1, [0.0, 0.0], 0.0)),
            None
        );
        let next = f.fuse(&fix(5.0, pos, 45.0, 0.5, 2.0), tracker(pos, 45.0));
        assert!(bearing_diff_deg(45.0, next.heading_deg()).abs() < 1e-6);
        // Nor does the next; the third in a row is taken, the state's yaw
        // variance grown by its innovation (100 deg^2), so it moves almost
        // all the way, and claims about the match's sigma.
        assert_eq!(
            f.absorb(&next, &registration(10.0, 0.1, [0.0, 0.0], 0.0)),
            None
        );
        let taken = f
            .absorb(&next, &registration(10.0, 0.1, [0.0, 0.0], 0.0))
            .unwrap();
        let moved = bearing_diff_deg(45.0, taken.heading_deg());
        assert!(moved > 9.99 && moved < 10.0, "{moved}");
        assert!((taken.heading_accuracy_deg.unwrap() - 0.1).abs() < 1e-3);
        // A non-finite one changes nothing; and with no state, the
        // registration is applied by itself.
        assert_eq!(
            f.absorb(&last, &registration(f64::NAN, 0.1, [0.0, 0.0], 0.0)),
            None
        );
        let mut empty = Fusion::new(FusionOptions::default());
        let r = registration(1.0, 2.0, [0.0, 0.0], 0.0);
        let out = empty.absorb(&last, &r).unwrap();
        assert!((bearing_diff_deg(last.heading_deg(), out.heading_deg()) - 0.5).abs() < 1e-9);
    }
}
