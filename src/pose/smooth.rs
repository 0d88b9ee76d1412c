//! Smoothing a localiser's pose stream: a One Euro filter (Casiez et al.,
//! CHI 2012) on position and heading.
//!
//! Takes poses in time order, gives poses with the jitter of standing still
//! filtered out and little lag when walking: the filter's cut-off frequency
//! rises with speed (`min_cutoff_hz + beta * speed`). Heading is filtered
//! on the unit circle, so that 359 -> 1 degrees is a 2 degree step, not a
//! 358 degree one. Pitch and roll pass through: a wearer's head nods faster
//! than a localiser drifts.
//!
//! Where the localiser reports its accuracy (`accuracy_m`,
//! `heading_accuracy_deg`), the cut-off at rest is the one that brings
//! noise of that size down to the jitter the style allows
//! (`position_jitter_m`, `heading_jitter_deg`), never below the style's
//! `*_min_cutoff_hz`: a precise localiser's poses pass through without lag,
//! a rough one's are smoothed as far as the style allows. Without a
//! reported accuracy the style's cut-offs apply as they are.
//!
//! Poses that carry the glasses' own tracking ([`super::Odometry`]) are
//! fused with it instead ([`super::fuse`]): the tracker carries the motion
//! without lag and the fixes only correct its drift.

use glam::DVec2;
use serde::{Deserialize, Serialize};

use super::fuse::{Fusion, FusionOptions};
use super::registration::Registration;
use super::Pose;

/// The filter's parameters (in the style file, `[smoothing]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SmoothingOptions {
    /// Whether to smooth at all.
    pub enabled: bool,
    /// Position: cut-off at rest, Hz.
    pub position_min_cutoff_hz: f64,
    /// Position: how much the cut-off rises per m/s.
    pub position_beta: f64,
    /// Heading: cut-off at rest, Hz.
    pub heading_min_cutoff_hz: f64,
    /// Heading: how much the cut-off rises per degree per second.
    pub heading_beta: f64,
    /// Cut-off of the speed estimate, Hz.
    pub derivative_cutoff_hz: f64,
    /// Position jitter at rest the smoothing aims for, metres (used when
    /// poses report `accuracy_m`).
    pub position_jitter_m: f64,
    /// Heading jitter at rest the smoothing aims for, degrees (used when
    /// poses report `heading_accuracy_deg`).
    pub heading_jitter_deg: f64,
    /// Fusion with the glasses' tracking, for poses that carry odometry.
    pub fusion: FusionOptions,
}

impl Default for SmoothingOptions {
    fn default() -> Self {
        Self {
            enabled: true,
            position_min_cutoff_hz: 0.3,
            position_beta: 0.1,
            heading_min_cutoff_hz: 0.5,
            heading_beta: 0.1,
            derivative_cutoff_hz: 0.5,
            position_jitter_m: 0.1,
            heading_jitter_deg: 0.5,
            fusion: FusionOptions::default(),
        }
    }
}

fn alpha(cutoff_hz: f64, dt: f64) -> f64 {
    let tau = 1.0 / (std::f64::consts::TAU * cutoff_hz.max(1e-6));
    1.0 / (1.0 + tau / dt)
}

/// The cut-off at rest that brings white noise of `sigma` down to
/// `target` (an exponential filter's output variance is
/// `sigma^2 * a / (2 - a)`), never below `floor_hz`; infinite (no
/// smoothing) when the noise is already within the target, `floor_hz`
/// when the noise is unknown.
fn rest_cutoff_hz(floor_hz: f64, sigma: Option<f64>, target: f64, dt: f64) -> f64 {
    let Some(sigma) = sigma.filter(|s| s.is_finite() && *s >= 0.0) else {
        return floor_hz;
    };
    if sigma <= target || dt <= 0.0 {
        return f64::INFINITY;
    }
    let r = (target / sigma).powi(2);
    let a = 2.0 * r / (1.0 + r);
    let tau = dt * (1.0 / a - 1.0);
    (1.0 / (std::f64::consts::TAU * tau)).max(floor_hz)
}

/// A One Euro filter of a vector.
#[derive(Debug, Clone, Copy)]
struct OneEuro {
    min_cutoff: f64,
    beta: f64,
    d_cutoff: f64,
    x: Option<DVec2>,
    dx: DVec2,
}

impl OneEuro {
    fn new(min_cutoff: f64, beta: f64, d_cutoff: f64) -> Self {
        Self {
            min_cutoff,
            beta,
            d_cutoff,
            x: None,
            dx: DVec2::ZERO,
        }
    }

    fn filter(&mut self, v: DVec2, dt: f64, speed_scale: f64, min_cutoff: f64) -> DVec2 {
        let Some(prev) = self.x else {
            self.x = Some(v);
            return v;
        };
        if dt <= 0.0 {
            return prev;
        }
        let raw_dx = (v - prev) / dt;
        let a_d = alpha(self.d_cutoff, dt);
        self.dx = self.dx + (raw_dx - self.dx) * a_d;
        let cutoff = min_cutoff + self.beta * self.dx.length() * speed_scale;
        let a = alpha(cutoff, dt);
        let x = prev + (v - prev) * a;
        self.x = Some(x);
        x
    }
}

/// Smooths a pose stream.
#[derive(Debug, Clone)]
pub struct PoseSmoother {
    options: SmoothingOptions,
    position: OneEuro,
    heading: OneEuro,
    last_t: Option<f64>,
    fusion: Fusion,
}

impl PoseSmoother {
    /// A smoother with these parameters.
    pub fn new(options: SmoothingOptions) -> Self {
        let (position, heading) = Self::one_euro_filters(&options);
        Self {
            options,
            position,
            heading,
            last_t: None,
            fusion: Fusion::new(options.fusion),
        }
    }

    /// Its parameters.
    pub fn options(&self) -> SmoothingOptions {
        self.options
    }

    /// Fresh One Euro filters of position and heading.
    fn one_euro_filters(o: &SmoothingOptions) -> (OneEuro, OneEuro) {
        (
            OneEuro::new(
                o.position_min_cutoff_hz,
                o.position_beta,
                o.derivative_cutoff_hz,
            ),
            OneEuro::new(
                o.heading_min_cutoff_hz,
                o.heading_beta,
                o.derivative_cutoff_hz,
            ),
        )
    }

    /// Forgets the One Euro filters' history, keeping the fusion's.
    fn restart_one_euro(&mut self) {
        (self.position, self.heading) = Self::one_euro_filters(&self.options);
        self.last_t = None;
    }

    /// Forgets the history (a new stream).
    pub fn reset(&mut self) {
        *self = Self::new(self.options);
    }

    /// The smoothed pose of the next pose of the stream.
    pub fn smooth(&mut self, pose: &Pose) -> Pose {
        if !self.options.enabled {
            return *pose;
        }
        if let Some(odometry) = pose.odometry {
            // The tracker carries the motion; the One Euro filters start
            // afresh if the odometry stops.
            self.restart_one_euro();
            return self.fusion.fuse(pose, odometry);
        }
        self.fusion.reset();
        let dt = self.last_t.map_or(0.0, |t| pose.t - t);
        self.last_t = Some(pose.t);
        let o = &self.options;
        let pos_cutoff = rest_cutoff_hz(
            self.position.min_cutoff,
            pose.accuracy_m,
            o.position_jitter_m,
            dt,
        );
        let p = self.position.filter(pose.pos_enu(), dt, 1.0, pos_cutoff);
        // Heading as a unit vector; its speed in degrees per second.
        let head_cutoff = rest_cutoff_hz(
            self.heading.min_cutoff,
            pose.heading_accuracy_deg,
            o.heading_jitter_deg,
            dt,
        );
        let h = crate::frame::dir_from_bearing(pose.heading_deg());
        let hs = self
            .heading
            .filter(h, dt, 180.0 / std::f64::consts::PI, head_cutoff);
        let heading = crate::frame::bearing_deg(hs);
        let delta = crate::frame::bearing_diff_deg(pose.heading_deg(), heading);
        let turn = glam::DQuat::from_rotation_z(-delta.to_radians());
        let mut out = *pose;
        out.pos_enu.x = p.x;
        out.pos_enu.y = p.y;
        out.world_from_camera = (turn * pose.world_from_camera).normalize();
        out
    }

    /// Takes in a registration of the camera frame ([`crate::register`])
    /// made from `pose`, the pose [`PoseSmoother::smooth`] gave last, and
    /// returns that frame's pose corrected. The filter's state moves with
    /// it, so the frames after this one start from the registered pose
    /// rather than only this frame showing it: the fusion takes it in as a
    /// measurement ([`Fusion::absorb`]); the One Euro filters, which keep
    /// no variance, restart their heading and position from the corrected
    /// pose (weighed by [`Registration::apply`]). `None` when the fusion
    /// sets the registration aside, too far from its state.
    pub fn absorb(&mut self, pose: &Pose, registration: &Registration) -> Option<Pose> {
        if !self.options.enabled {
            return Some(registration.apply(pose));
        }
        if pose.odometry.is_some() {
            return self.fusion.absorb(pose, registration);
        }
        let out = registration.apply(pose);
        if self.heading.x.is_some() {
            self.heading.x = Some(crate::frame::dir_from_bearing(out.heading_deg()));
        }
        if self.position.x.is_some() {
            self.position.x = Some(out.pos_enu());
        }
        Some(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn still_noise_is_reduced_and_headings_wrap() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let n = Normal::new(0.0, 0.5).unwrap();
        let mut s = PoseSmoother::new(SmoothingOptions::default());
        let (mut raw, mut smoothed) = (0.0, 0.0);
        // Standing still with 0.5 m of noise at 10 Hz.
        for i in 0..400 {
            let x = n.sample(&mut rng);
            let p = Pose::from_angles(i as f64 * 0.1, DVec2::new(x, 0.0), 1.6, 0.0, 0.0, 0.0);
            let o = s.smooth(&p);
            if i > 50 {
                raw += x * x;
                smoothed += o.pos_enu.x * o.pos_enu.x;
            }
        }
        // The RMS at least halves.
        assert!(smoothed < 0.25 * raw, "{smoothed} vs {raw}");
        // 358, 2, 358, 2 ... degrees stays near north, not near 180.
        let mut s = PoseSmoother::new(SmoothingOptions::default());
        for i in 0..50 {
            let h = if i % 2 == 0 { 358.0 } else { 2.0 };
            let o = s.smooth(&Pose::from_angles(
                i as f64 * 0.1,
                DVec2::ZERO,
                1.6,
                h,
                0.0,
                0.0,
            ));
            assert!(
                crate::frame::bearing_diff_deg(0.0, o.heading_deg()).abs() < 3.0,
                "{}",
                o.heading_deg()
            );
        }
        // A precise localiser's poses pass through; a rough one's are
        // smoothed as far as the style allows.
        let mut s = PoseSmoother::new(SmoothingOptions::default());
        for i in 0..20 {
            let mut p =
                Pose::from_angles(i as f64 * 0.1, DVec2::ZERO, 1.6, 6.0 * i as f64, 0.0, 0.0);
            p.accuracy_m = Some(0.05);
            p.heading_accuracy_deg = Some(0.2);
            let d = crate::frame::bearing_diff_deg(s.smooth(&p).heading_deg(), p.heading_deg());
            assert!(d.abs() < 1e-9, "{d}");
        }
        // 2 degrees of noise, 0.5 degrees allowed: r = 1/16, a = 2/17, so
        // tau = 0.1 s * 7.5 and the cut-off 0.212 Hz, below the style's
        // 0.5 Hz floor; 1 degree: r = 1/4, a = 0.4, tau = 0.15 s, 1.06 Hz.
        assert_eq!(rest_cutoff_hz(0.5, Some(2.0), 0.5, 0.1), 0.5);
        let f = rest_cutoff_hz(0.5, Some(1.0), 0.5, 0.1);
        assert!(
            (f - 1.0 / (std::f64::consts::TAU * 0.15)).abs() < 1e-9,
            "{f}"
        );
        assert_eq!(rest_cutoff_hz(0.5, None, 0.5, 0.1), 0.5);
        assert_eq!(rest_cutoff_hz(0.5, Some(0.5), 0.5, 0.1), f64::INFINITY);
        // Off: poses pass through.
        let mut s = PoseSmoother::new(SmoothingOptions {
            enabled: false,
            ..Default::default()
        });
        let p = Pose::from_angles(0.0, DVec2::new(3.0, 4.0), 1.6, 10.0, 0.0, 0.0);
        assert_eq!(s.smooth(&p), p);
    }

    #[test]
    fn poses_with_odometry_are_fused_and_without_it_smoothed() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let n = Normal::new(0.0, 2.0).unwrap();
        // Standing, looking at 90 degrees, then a head turn to 150 at 60
        // degrees a second; fixes of 2 degrees' noise at 10 Hz.
        let heading = |i: usize| 90.0 + (6.0 * i.saturating_sub(100) as f64).min(60.0);
        let run = |with_odometry: bool, rng: &mut rand_chacha::ChaCha8Rng| {
            let mut s = PoseSmoother::new(SmoothingOptions::default());
            let mut worst_after_turn: f64 = 0.0;
            for i in 0..130 {
                let mut p = Pose::from_angles(
                    i as f64 * 0.1,
                    DVec2::ZERO,
                    1.6,
                    heading(i) + n.sample(rng),
                    0.0,
                    0.0,
                );
                p.accuracy_m = Some(0.5);
                p.heading_accuracy_deg = Some(2.0);
                if with_odometry {
                    p.odometry = Some(super::super::Odometry {
                        pos_m: DVec2::new(1.0, 2.0),
                        heading_deg: heading(i) - 40.0,
                    });
                }
                let o = s.smooth(&p);
                if i >= 110 {
                    let e = crate::frame::bearing_diff_deg(heading(i), o.heading_deg()).abs();
                    worst_after_turn = worst_after_turn.max(e);
                }
            }
            worst_after_turn
        };
        // Fused, the turn shows at once and the noise is averaged away
        // (100 fixes before it: 0.2 degrees; a worst case of 4 sigma).
        let fused = run(true, &mut rng);
        assert!(fused < 0.8, "{fused}");
        // Smoothed from the fixes alone, the One Euro filter lags the turn
        // and lets noise through: worse by far.
        let smoothed = run(false, &mut rng);
        assert!(smoothed > 3.0 * fused, "{smoothed} vs {fused}");
    }
    #[test]
    fn a_registration_carries_into_the_frames_after_it() {
        let pose = |i: usize| {
            let mut p = Pose::from_angles(i as f64 * 0.1, DVec2::ZERO, 1.6, 10.0, 0.0, 0.0);
            p.heading_accuracy_deg = Some(2.0);
            p.accuracy_m = Some(0.5);
            p
        };
        let registration = Registration {
            heading_offset_deg: 2.0,
            score: 0.9,
            overlap: 1.0,
            search_deg: 6.0,
            sigma_deg: 0.0,
            prior_sigma_deg: 2.0,
            position_offset_enu: [0.0, 0.0],
            position_sigma_m: 0.0,
            prior_accuracy_m: 0.5,
            median_range_m: 20.0,
            full: None,
        };
        let mut s = PoseSmoother::new(SmoothingOptions::default());
        let mut last = s.smooth(&pose(0));
        for i in 1..20 {
            last = s.smooth(&pose(i));
        }
        assert!((last.heading_deg() - 10.0).abs() < 1e-9);
        // A registration measuring 2 degrees more, exactly: this frame
        // shows 12.
        let out = s.absorb(&last, &registration).unwrap();
        assert!((out.heading_deg() - 12.0).abs() < 1e-9);
        // The next fix says 10 again: the filter starts from 12, and moves
        // a fraction of the way back (the heading's cut-off here is 0.5 Hz
        // at rest, raised by the step: a weight of about 0.4), where
        // without the registration it would stay at 10.
        let next = s.smooth(&pose(20));
        assert!(
            next.heading_deg() > 11.0 && next.heading_deg() < 12.0,
            "{}",
            next.heading_deg()
        );
        // Not smoothing at all, the registration is applied alone.
        let mut off = PoseSmoother::new(SmoothingOptions {
            enabled: false,
            ..SmoothingOptions::default()
        });
        let raw = off.smooth(&pose(0));
        assert!((off.absorb(&raw, &registration).unwrap().heading_deg() - 12.0).abs() < 1e-9);
    }
}
