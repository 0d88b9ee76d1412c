//! The localiser and the glasses' tracker, simulated: the poses a
//! localiser would report for a walk's true poses.
//!
//! Takes true poses and a [`Localiser`] (its noise, how long its errors
//! last, how often it fixes, the tracker's drift); gives the reported
//! poses, with the simulated tracker's odometry when asked.

use glam::DVec2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::Serialize;

use crate::frame::rotate_cw_deg;
use crate::pose::{Odometry, Pose};

/// A simulated localiser (and the glasses' tracker beside it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Localiser {
    /// Its noise.
    pub noise: Noise,
    /// How long its errors last, seconds: 0, independent from fix to fix;
    /// else a first-order Gauss-Markov process with this time constant
    /// (same sigma).
    pub noise_correlation_s: f64,
    /// Seconds between its fixes: 0, one every frame; else frames in
    /// between get none.
    pub fix_interval_s: f64,
    /// The glasses' own tracking; `None`: none.
    pub motion: Option<Motion>,
    /// Seed of the noise.
    pub seed: u64,
    /// How the errors depart from the Gaussian the filter assumes; `None`:
    /// they do not.
    pub faults: Option<Faults>,
}

/// A localiser's errors as the filter does not model them: heavy tails, a
/// slowly varying heading bias, a wrong claimed accuracy, missing fixes,
/// and the glasses' attitude noisy. Drawn from a stream of their own, so
/// that without them the reported poses are those of the Gaussian model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Faults {
    /// Degrees of freedom of a Student-t for each error component (scaled
    /// so that its standard deviation is the noise's sigma); `None`:
    /// Gaussian.
    pub student_t_dof: Option<f64>,
    /// Sigma of a heading bias that varies slowly (a first-order
    /// Gauss-Markov process), degrees: a magnetometer's hard-iron and
    /// nearby-steel error.
    pub heading_bias_deg: f64,
    /// The bias's time constant, seconds.
    pub heading_bias_s: f64,
    /// The accuracy a fix claims, as a factor of its true sigma (below 1:
    /// over-confident).
    pub claimed_factor: f64,
    /// The chance that a fix due is missing (the frame gets none, as
    /// between fixes).
    pub dropout: f64,
    /// Sigma of the glasses' pitch and roll error, degrees (every frame).
    pub attitude_deg: f64,
}

impl Faults {
    /// The `realistic` preset, each value with where it comes from:
    /// - Student-t with 3 degrees of freedom: GNSS and visual localisers'
    ///   errors have outliers far beyond a Gaussian's (multipath, wrong
    ///   place recognition); 3 is the heaviest tail with a finite variance
    ///   that stays well behaved.
    /// - a heading bias of 4 degrees sigma over 60 s: the issue's "a
    ///   magnetometer's several degrees", drifting as the wearer passes
    ///   steel and traffic.
    /// - claiming half the true sigma: localisers' stated accuracies are
    ///   commonly optimistic by about that much.
    /// - 5% of fixes missing.
    /// - 1 degree of pitch and roll noise: a phone-grade IMU's attitude.
    pub fn realistic() -> Self {
        Self {
            student_t_dof: Some(3.0),
            heading_bias_deg: 4.0,
            heading_bias_s: 60.0,
            claimed_factor: 0.5,
            dropout: 0.05,
            attitude_deg: 1.0,
        }
    }
}

/// `gaussian` (no faults) or `realistic` ([`Faults::realistic`]).
pub fn parse_faults(s: &str) -> Result<Option<Faults>, String> {
    match s {
        "gaussian" => Ok(None),
        "realistic" => Ok(Some(Faults::realistic())),
        _ => Err(format!(
            "unknown noise model {s:?}: use gaussian or realistic"
        )),
    }
}

/// Localiser noise: Gaussian, per axis, metres and degrees.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Noise {
    /// Position sigma, metres.
    pub sigma_m: f64,
    /// Heading sigma, degrees.
    pub sigma_deg: f64,
}

/// `A,B` as two numbers, for the presets' custom values: an unknown
/// `kind` (with its `usage`) without a comma, a bad `what` where a part is
/// not a number.
fn number_pair(s: &str, kind: &str, usage: &str, what: &str) -> Result<(f64, f64), String> {
    let (a, b) = s
        .split_once(',')
        .ok_or_else(|| format!("unknown {kind} {s:?}: use {usage}"))?;
    let number = |x: &str| {
        x.trim()
            .parse::<f64>()
            .map_err(|_| format!("bad {what} {x:?}"))
    };
    Ok((number(a)?, number(b)?))
}

impl std::str::FromStr for Noise {
    type Err = String;

    /// `none`, `imago` (0.5 m, 2 deg), `thesis` (3 m, 5 deg), `gps` (10 m,
    /// 20 deg) or `SIGMA_M,SIGMA_DEG`.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (m, d) = match s {
            "none" => (0.0, 0.0),
            "imago" => (0.5, 2.0),
            "thesis" => (3.0, 5.0),
            "gps" => (10.0, 20.0),
            _ => number_pair(
                s,
                "noise",
                "none, imago, thesis, gps or SIGMA_M,SIGMA_DEG",
                "sigma",
            )?,
        };
        if !(m.is_finite()
            && d.is_finite()
            && (0.0..=100.0).contains(&m)
            && (0.0..=180.0).contains(&d))
        {
            return Err(format!("noise {m} m, {d} deg is out of range"));
        }
        Ok(Noise {
            sigma_m: m,
            sigma_deg: d,
        })
    }
}

/// The glasses' own motion tracking, simulated beside the localiser: its
/// drift, as random walks (the pipeline fuses it with the fixes,
/// [`crate::pose::fuse`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Motion {
    /// Yaw drift, degrees per square root of a second.
    pub heading_drift_deg_per_sqrt_s: f64,
    /// Position drift, metres per square root of a metre walked.
    pub position_drift_m_per_sqrt_m: f64,
}

impl Motion {
    /// Visual-inertial odometry of a phone or glasses (ARCore, ARKit):
    /// about 1% of the distance walked (0.1 m per square root of a metre:
    /// 1 m after 100 m) and 0.05 degrees per square root of a second (0.4
    /// degrees after a minute).
    pub const VIO: Motion = Motion {
        heading_drift_deg_per_sqrt_s: 0.05,
        position_drift_m_per_sqrt_m: 0.1,
    };
}

impl std::str::FromStr for Motion {
    type Err = String;

    /// `vio` or `DEG_PER_SQRT_S,M_PER_SQRT_M` (`none` is no tracking:
    /// parse it as `Option<Motion>` with [`parse_motion`]).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (d, m) = match s {
            "vio" => (
                Motion::VIO.heading_drift_deg_per_sqrt_s,
                Motion::VIO.position_drift_m_per_sqrt_m,
            ),
            _ => number_pair(
                s,
                "motion",
                "none, vio or DEG_PER_SQRT_S,M_PER_SQRT_M",
                "drift",
            )?,
        };
        if !(d.is_finite()
            && m.is_finite()
            && (0.0..=10.0).contains(&d)
            && (0.0..=10.0).contains(&m))
        {
            return Err(format!(
                "motion drift {d} deg/sqrt(s), {m} m/sqrt(m) is out of range 0..=10"
            ));
        }
        Ok(Motion {
            heading_drift_deg_per_sqrt_s: d,
            position_drift_m_per_sqrt_m: m,
        })
    }
}

/// `none` (no tracking) or a [`Motion`].
pub fn parse_motion(s: &str) -> Result<Option<Motion>, String> {
    if s == "none" {
        Ok(None)
    } else {
        s.parse().map(Some)
    }
}

/// The poses the localiser reports, one per true pose: the true pose plus
/// `options.noise` (seeded; independent from fix to fix, or correlated over
/// `options.noise_correlation_s`), each claiming the noise's sigma as its
/// accuracy, and with the simulated tracker's odometry when
/// `options.motion` asks for it. Without noise, the true poses claiming
/// zero error. With `options.fix_interval_s`, frames between fixes get the
/// last fix at the current pitch: claiming [`crate::pose::fuse::NO_FIX_SIGMA`]
/// when tracking carries them, else as it was (the display holds it).
pub fn reported_poses(true_poses: &[(Pose, bool)], options: &Localiser) -> Vec<Pose> {
    let mut rng = ChaCha8Rng::seed_from_u64(options.seed);
    let n = options.noise;
    let noisy_on = n.sigma_m > 0.0 || n.sigma_deg > 0.0;
    let odometry = match &options.motion {
        Some(m) => simulate_odometry(true_poses, m, options.seed),
        None => Vec::new(),
    };
    let mut last_error: Option<(f64, DVec2, f64)> = None;
    // The faults' own stream, their bias, and the Student-t's scale (its
    // variance is dof / (dof - 2)).
    let mut fault_rng = ChaCha8Rng::seed_from_u64(options.seed ^ 0x0fa0_17ed_5eed);
    let mut bias: Option<(f64, f64)> = None;
    let tails = options
        .faults
        .and_then(|f| f.student_t_dof)
        .filter(|d| *d > 2.0)
        .and_then(|d| {
            rand_distr::StudentT::new(d)
                .ok()
                .map(|t| (t, ((d - 2.0) / d).sqrt()))
        });
    let attitude = |rng: &mut ChaCha8Rng, pitch: f64| -> (f64, f64) {
        match options.faults.filter(|f| f.attitude_deg > 0.0) {
            Some(f) => {
                let (a, b): (f64, f64) = (rng.sample(StandardNormal), rng.sample(StandardNormal));
                (
                    (pitch + a * f.attitude_deg).clamp(-89.0, 89.0),
                    b * f.attitude_deg,
                )
            }
            None => (pitch, 0.0),
        }
    };
    let mut last_fix: Option<Pose> = None;
    let mut out = Vec::with_capacity(true_poses.len());
    for (fi, (tp, _)) in true_poses.iter().enumerate() {
        let mut due = options.fix_interval_s <= 0.0
            || last_fix.is_none_or(|f| tp.t - f.t >= options.fix_interval_s - 1e-9);
        if let (Some(f), true) = (options.faults, due && last_fix.is_some()) {
            due = fault_rng.random::<f64>() >= f.dropout;
        }
        if let (false, Some(last)) = (due, last_fix) {
            // No fix this frame: the localiser's last one, at the wearer's
            // current pitch (the glasses' own attitude). With tracking it
            // says it brings nothing new; without, the display holds it.
            let (pitch, roll) = attitude(&mut fault_rng, tp.pitch_deg());
            let mut p = Pose::from_angles(
                tp.t,
                last.pos_enu(),
                tp.pos_enu.z,
                last.heading_deg(),
                pitch,
                roll,
            );
            p.odometry = odometry.get(fi).copied();
            (p.accuracy_m, p.heading_accuracy_deg) = match p.odometry {
                Some(_) => (
                    Some(crate::pose::fuse::NO_FIX_SIGMA),
                    Some(crate::pose::fuse::NO_FIX_SIGMA),
                ),
                None => (last.accuracy_m, last.heading_accuracy_deg),
            };
            out.push(p);
            continue;
        }
        let mut reported = if noisy_on {
            let z = |rng: &mut ChaCha8Rng| -> f64 {
                match &tails {
                    Some((t, scale)) => rng.sample(t) * scale,
                    None => rng.sample(StandardNormal),
                }
            };
            let mut d = DVec2::new(z(&mut rng), z(&mut rng)) * n.sigma_m;
            let mut h = z(&mut rng) * n.sigma_deg;
            // Correlated noise: a first-order Gauss-Markov process of the
            // same sigma (the last error decays by rho, fresh noise fills
            // the variance back up).
            if let (Some((t0, d0, h0)), true) = (last_error, options.noise_correlation_s > 0.0) {
                let rho = (-(tp.t - t0).max(0.0) / options.noise_correlation_s).exp();
                let fresh = (1.0 - rho * rho).sqrt();
                d = d0 * rho + d * fresh;
                h = h0 * rho + h * fresh;
            }
            last_error = Some((tp.t, d, h));
            // The heading bias: a Gauss-Markov process of its own.
            let mut claimed = 1.0;
            if let Some(f) = options.faults {
                claimed = f.claimed_factor;
                if f.heading_bias_deg > 0.0 {
                    let fresh: f64 = fault_rng.sample(StandardNormal);
                    let b = match bias {
                        Some((t0, b0)) if f.heading_bias_s > 0.0 => {
                            let rho = (-(tp.t - t0).max(0.0) / f.heading_bias_s).exp();
                            b0 * rho + fresh * f.heading_bias_deg * (1.0 - rho * rho).sqrt()
                        }
                        _ => fresh * f.heading_bias_deg,
                    };
                    bias = Some((tp.t, b));
                    h += b;
                }
            }
            let (pitch, roll) = attitude(&mut fault_rng, tp.pitch_deg());
            let mut p = Pose::from_angles(
                tp.t,
                tp.pos_enu() + d,
                tp.pos_enu.z,
                tp.heading_deg() + h,
                pitch,
                roll,
            );
            p.accuracy_m = Some(n.sigma_m * claimed);
            p.heading_accuracy_deg = Some(n.sigma_deg * claimed);
            p
        } else {
            // A perfect localiser, and it says so.
            let mut p = *tp;
            p.accuracy_m = Some(0.0);
            p.heading_accuracy_deg = Some(0.0);
            p
        };
        reported.odometry = odometry.get(fi).copied();
        last_fix = Some(reported);
        out.push(reported);
    }
    out
}

/// Simulates a tracker: the true poses seen from a frame of its own
/// (turned and moved by a seeded offset) that drifts as `motion` says.
fn simulate_odometry(poses: &[(Pose, bool)], motion: &Motion, seed: u64) -> Vec<Odometry> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x0d0_3e7e_5eed);
    // World heading minus tracker heading, and where the tracker's origin
    // lies: unknown to the pipeline.
    let mut yaw_deg: f64 = rng.random_range(0.0..360.0);
    let mut pos_m = DVec2::new(
        rng.random_range(-100.0..100.0),
        rng.random_range(-100.0..100.0),
    );
    let mut out = Vec::with_capacity(poses.len());
    let mut prev: Option<&Pose> = None;
    for (p, _) in poses {
        if let Some(q) = prev {
            let dt = (p.t - q.t).max(0.0);
            let step = p.pos_enu() - q.pos_enu();
            let len = step.length();
            // The step as the tracker sees it: turned by its current yaw,
            // with its own error.
            let sigma = motion.position_drift_m_per_sqrt_m * len.sqrt();
            let error = DVec2::new(rng.sample(StandardNormal), rng.sample(StandardNormal));
            pos_m += rotate_cw_deg(step, -yaw_deg) + error * sigma;
            let e: f64 = rng.sample(StandardNormal);
            yaw_deg += e * motion.heading_drift_deg_per_sqrt_s * dt.sqrt();
        } else {
            pos_m += rotate_cw_deg(p.pos_enu(), -yaw_deg);
        }
        prev = Some(p);
        out.push(Odometry {
            pos_m,
            heading_deg: p.heading_deg() - yaw_deg,
        });
    }
    out
}
