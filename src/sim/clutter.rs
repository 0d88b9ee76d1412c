//! Street clutter: the trees, poles, signs, parked cars and people a map
//! does not have, as simple solids the ray-caster can meet.
//!
//! Takes nothing from the pipeline; gives [`ClutterPart`]s (a vertical
//! cylinder, an ellipsoid or an upright box, each with a kind, a colour and
//! the days it is there) and the ray tests [`crate::sim::synth`] runs
//! against them. A tree is two parts (trunk and crown), a sign two (pole
//! and plate).

use glam::{DVec2, DVec3};
use serde::Serialize;

/// What a clutter part is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
pub enum ClutterKind {
    /// A street tree (trunk and crown).
    Tree,
    /// A lamp post or a traffic-light pole.
    Pole,
    /// A sign's plate.
    Sign,
    /// A parked car.
    Car,
    /// A person standing or walking.
    Person,
}

/// A solid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// A vertical cylinder on `centre` from `z0` to `z1` (world heights).
    Cylinder {
        /// Axis, ENU metres.
        centre: DVec2,
        /// Radius, metres.
        radius_m: f64,
        /// Bottom, metres.
        z0: f64,
        /// Top, metres.
        z1: f64,
    },
    /// An ellipsoid with a vertical axis.
    Ellipsoid {
        /// Centre, ENU metres.
        centre: DVec3,
        /// Horizontal radius, metres.
        radius_m: f64,
        /// Vertical half-height, metres.
        half_height_m: f64,
    },
    /// An upright box turned about the vertical.
    Box {
        /// Centre of its footprint, ENU metres.
        centre: DVec2,
        /// Unit direction of its length.
        axis: DVec2,
        /// Half length along `axis` and half width across it, metres.
        half_m: DVec2,
        /// Bottom, metres.
        z0: f64,
        /// Top, metres.
        z1: f64,
    },
}

/// Which days a part is there, as bits: the panoramas' day and the
/// glasses' camera's day (a parked car or a person is there on one of
/// them; a tree on both).
pub mod days {
    /// The day the panoramas were taken.
    pub const PANORAMA: u8 = 1;
    /// The day the wearer walks (the glasses' camera and the truth).
    pub const WALK: u8 = 2;
    /// Both.
    pub const BOTH: u8 = PANORAMA | WALK;
}

/// One solid of the clutter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClutterPart {
    /// What it is.
    pub kind: ClutterKind,
    /// Its solid.
    pub shape: Shape,
    /// Its colour (linear 0..1 RGB, before light).
    pub colour: [f32; 3],
    /// The days it is there ([`days`]).
    pub days: u8,
}

impl Shape {
    /// Its footprint's bounding box, ENU metres.
    pub fn bounds(&self) -> (DVec2, DVec2) {
        match *self {
            Shape::Cylinder {
                centre, radius_m, ..
            } => (centre - radius_m, centre + radius_m),
            Shape::Ellipsoid {
                centre, radius_m, ..
            } => {
                let c = DVec2::new(centre.x, centre.y);
                (c - radius_m, c + radius_m)
            }
            Shape::Box {
                centre,
                axis,
                half_m,
                ..
            } => {
                let across = DVec2::new(-axis.y, axis.x);
                let e = (axis * half_m.x).abs() + (across * half_m.y).abs();
                (centre - e, centre + e)
            }
        }
    }

    /// Where a ray first enters the solid: the ray from `origin` whose
    /// horizontal direction is the unit `d2` and which rises `slope` per
    /// horizontal metre, parametrised by horizontal distance `s`. Gives
    /// `s` and the outward normal there.
    pub fn hit(&self, origin: DVec3, d2: DVec2, slope: f64) -> Option<(f64, DVec3)> {
        let o2 = DVec2::new(origin.x, origin.y);
        const EPS: f64 = 1e-6;
        match *self {
            Shape::Cylinder {
                centre,
                radius_m,
                z0,
                z1,
            } => {
                let q = o2 - centre;
                let b = d2.dot(q);
                let c = q.length_squared() - radius_m * radius_m;
                let disc = b * b - c;
                if disc < 0.0 {
                    return None;
                }
                let root = disc.sqrt();
                for s in [-b - root, -b + root] {
                    let z = origin.z + slope * s;
                    if s > EPS && (z0..=z1).contains(&z) {
                        let p = q + d2 * s;
                        let n = if p.length_squared() > 0.0 {
                            p.normalize()
                        } else {
                            -d2
                        };
                        return Some((s, DVec3::new(n.x, n.y, 0.0)));
                    }
                }
                None
            }
            Shape::Ellipsoid {
                centre,
                radius_m,
                half_height_m,
            } => {
                // Scale the vertical so that the ellipsoid is a sphere.
                let k = radius_m / half_height_m.max(1e-6);
                let q = DVec3::new(o2.x - centre.x, o2.y - centre.y, (origin.z - centre.z) * k);
                let d = DVec3::new(d2.x, d2.y, slope * k);
                let a = d.length_squared();
                let b = d.dot(q);
                let c = q.length_squared() - radius_m * radius_m;
                let disc = b * b - a * c;
                if disc < 0.0 {
                    return None;
                }
                let root = disc.sqrt();
                let s = [(-b - root) / a, (-b + root) / a]
                    .into_iter()
                    .find(|s| *s > EPS)?;
                let p = q + d * s;
                let n = DVec3::new(p.x, p.y, p.z * k).normalize_or(DVec3::Z);
                Some((s, n))
            }
            Shape::Box {
                centre,
                axis,
                half_m,
                z0,
                z1,
            } => {
                let across = DVec2::new(-axis.y, axis.x);
                let q = o2 - centre;
                let (u0, v0) = (axis.dot(q), across.dot(q));
                let (du, dv) = (axis.dot(d2), across.dot(d2));
                let zc = 0.5 * (z0 + z1);
                let hz = 0.5 * (z1 - z0);
                let slabs = [
                    (u0, du, half_m.x, DVec3::new(axis.x, axis.y, 0.0)),
                    (v0, dv, half_m.y, DVec3::new(across.x, across.y, 0.0)),
                    (origin.z - zc, slope, hz, DVec3::Z),
                ];
                let (mut enter, mut exit) = (f64::NEG_INFINITY, f64::INFINITY);
                let mut normal = DVec3::Z;
                for (p0, dp, half, n) in slabs {
                    if dp.abs() < 1e-12 {
                        if p0.abs() > half {
                            return None;
                        }
                        continue;
                    }
                    let (mut a, mut b) = ((-half - p0) / dp, (half - p0) / dp);
                    let mut na = -n;
                    if a > b {
                        std::mem::swap(&mut a, &mut b);
                        na = n;
                    }
                    if a > enter {
                        enter = a;
                        normal = na;
                    }
                    exit = exit.min(b);
                }
                if enter > exit || exit <= EPS {
                    return None;
                }
                if enter > EPS {
                    Some((enter, normal))
                } else {
                    // Inside: the far face.
                    Some((exit, -normal))
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ray_meets_a_cylinder_at_its_near_side() {
        let c = Shape::Cylinder {
            centre: DVec2::new(10.0, 0.0),
            radius_m: 0.5,
            z0: 0.0,
            z1: 3.0,
        };
        let (s, n) = c.hit(DVec3::new(0.0, 0.0, 1.0), DVec2::X, 0.0).unwrap();
        assert!((s - 9.5).abs() < 1e-9);
        assert!((n - DVec3::new(-1.0, 0.0, 0.0)).length() < 1e-9);
        // Over its top: missed.
        assert!(c.hit(DVec3::new(0.0, 0.0, 4.0), DVec2::X, 0.0).is_none());
        // Rising past its top before it: missed.
        assert!(c.hit(DVec3::new(0.0, 0.0, 1.0), DVec2::X, 0.25).is_none());
    }

    #[test]
    fn a_ray_meets_an_ellipsoid_and_a_turned_box() {
        let e = Shape::Ellipsoid {
            centre: DVec3::new(0.0, 10.0, 5.0),
            radius_m: 2.0,
            half_height_m: 3.0,
        };
        // Straight at its centre: its near surface 2 m before it.
        let (s, n) = e.hit(DVec3::new(0.0, 0.0, 5.0), DVec2::Y, 0.0).unwrap();
        assert!((s - 8.0).abs() < 1e-9);
        assert!((n - DVec3::new(0.0, -1.0, 0.0)).length() < 1e-9);
        // 2.5 m above its centre lies inside its 3 m half-height only
        // where the horizontal radius is 2 sqrt(1 - (2.5/3)^2) = 1.106 m.
        let (s, _) = e.hit(DVec3::new(0.0, 0.0, 7.5), DVec2::Y, 0.0).unwrap();
        let r = 2.0 * (1.0f64 - (2.5f64 / 3.0).powi(2)).sqrt();
        assert!((s - (10.0 - r)).abs() < 1e-9);
        // A car 4 m long, 2 m wide, its length along north-east.
        let axis = DVec2::new(1.0, 1.0).normalize();
        let b = Shape::Box {
            centre: DVec2::new(10.0, 10.0),
            axis,
            half_m: DVec2::new(2.0, 1.0),
            z0: 0.0,
            z1: 1.5,
        };
        // From the origin along the diagonal: its end face, 2 m before the
        // centre at 10 sqrt(2).
        let (s, n) = b.hit(DVec3::new(0.0, 0.0, 1.0), axis, 0.0).unwrap();
        assert!((s - (200f64.sqrt() - 2.0)).abs() < 1e-9);
        assert!((DVec2::new(n.x, n.y) + axis).length() < 1e-9);
        // Over its roof, looking down onto it: the roof.
        let (s, n) = b
            .hit(DVec3::new(10.0, 10.0 - 3.0, 4.5), DVec2::Y, -1.0)
            .unwrap();
        assert!((s - 3.0).abs() < 1e-9, "{s}");
        assert_eq!(n, DVec3::Z);
        let (lo, hi) = b.bounds();
        let e = 3.0 * std::f64::consts::FRAC_1_SQRT_2;
        assert!((lo - DVec2::splat(10.0 - e)).length() < 1e-9);
        assert!((hi - DVec2::splat(10.0 + e)).length() < 1e-9);
    }
}
