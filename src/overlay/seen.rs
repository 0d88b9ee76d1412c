//! What a panorama saw along each direction: the nearest range of its
//! cloud per angular cell around its centre.
//!
//! Takes a cloud (ENU) and its camera centre; gives, for any point in the
//! world, whether the panorama saw it ([`Sight::Surface`]), saw past it
//! (free space: [`Sight::Through`]), saw something in front of it
//! ([`Sight::Hidden`]) or nothing near that direction ([`Sight::Nothing`]).
//! The highlight uses it to patch only the walls a panorama could not have
//! seen, not the places where it saw that there is no wall.

use glam::DVec3;

/// How a panorama's cloud relates to a point.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sight {
    /// The nearest surface that way is within the margin of the point.
    Surface,
    /// The nearest surface that way is beyond the point: it is free space.
    Through,
    /// Something nearer than the point stands in front of it.
    Hidden,
    /// No point of the cloud near that direction (sky, or out of range).
    Nothing,
}

/// The nearest range of a cloud per angular cell (azimuth x elevation,
/// both at the cloud's sampling step).
#[derive(Debug, Clone)]
pub struct RangeGrid {
    centre: DVec3,
    step_rad: f64,
    cols: usize,
    rows: usize,
    /// Nearest range per cell, metres (infinite: none).
    range_m: Vec<f32>,
}

impl RangeGrid {
    /// The grid of the finite `points` seen from `centre`, at
    /// `samples_per_turn` cells around.
    pub fn new(points: &[[f32; 3]], centre: DVec3, samples_per_turn: f64) -> Self {
        let cols = (samples_per_turn.round() as usize).clamp(8, 16_384);
        let step_rad = std::f64::consts::TAU / cols as f64;
        let rows = (std::f64::consts::PI / step_rad).ceil() as usize + 1;
        let mut g = Self {
            centre,
            step_rad,
            cols,
            rows,
            range_m: vec![f32::INFINITY; cols * rows],
        };
        for p in points {
            if !p.iter().all(|v| v.is_finite()) {
                continue;
            }
            let d = DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64) - centre;
            if let Some(i) = g.cell(d) {
                let r = d.length() as f32;
                if r < g.range_m[i] {
                    g.range_m[i] = r;
                }
            }
        }
        g
    }

    /// The angle a cell spans, both ways, radians.
    pub fn step_rad(&self) -> f64 {
        self.step_rad
    }

    fn col_row(&self, d: DVec3) -> Option<(usize, usize)> {
        let r = d.length();
        if !(r.is_finite() && r > 1e-6) {
            return None;
        }
        let az = d.x.atan2(d.y).rem_euclid(std::f64::consts::TAU);
        let el = (d.z / r).clamp(-1.0, 1.0).asin() + std::f64::consts::FRAC_PI_2;
        let c = ((az / self.step_rad) as usize).min(self.cols - 1);
        let row = ((el / self.step_rad) as usize).min(self.rows - 1);
        Some((c, row))
    }

    fn cell(&self, d: DVec3) -> Option<usize> {
        self.col_row(d).map(|(c, r)| r * self.cols + c)
    }

    /// What the panorama saw along the way to `p_enu`: the nearest range in
    /// the cell of its direction and the 8 around it, against the point's
    /// own range with `margin_m` either side.
    pub fn sight(&self, p_enu: DVec3, margin_m: f64) -> Sight {
        let d = p_enu - self.centre;
        let Some((c, r)) = self.col_row(d) else {
            return Sight::Surface;
        };
        let mut nearest = f32::INFINITY;
        for dr in -1i64..=1 {
            let rr = r as i64 + dr;
            if rr < 0 || rr >= self.rows as i64 {
                continue;
            }
            for dc in -1i64..=1 {
                let cc = (c as i64 + dc).rem_euclid(self.cols as i64) as usize;
                nearest = nearest.min(self.range_m[rr as usize * self.cols + cc]);
            }
        }
        let range = d.length();
        if nearest.is_infinite() {
            Sight::Nothing
        } else if (nearest as f64) > range + margin_m {
            Sight::Through
        } else if (nearest as f64) < range - margin_m {
            Sight::Hidden
        } else {
            Sight::Surface
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_wall_ten_metres_north() {
        // A wall at y = 10 m from x = -5 to 5 m, z = 0 to 6 m, sampled
        // every 0.1 m; the camera at the origin, 1 m up; 360 cells around.
        let mut pts = Vec::new();
        for i in -50..=50 {
            for k in 0..=60 {
                pts.push([i as f32 * 0.1, 10.0, k as f32 * 0.1]);
            }
        }
        let g = RangeGrid::new(&pts, DVec3::new(0.0, 0.0, 1.0), 360.0);
        // On the wall, 9 m range: seen.
        assert_eq!(g.sight(DVec3::new(0.0, 10.0, 2.0), 1.0), Sight::Surface);
        // 5 m in front of the wall: the camera saw past it.
        assert_eq!(g.sight(DVec3::new(0.0, 5.0, 2.0), 1.0), Sight::Through);
        // 5 m behind it: hidden by the wall.
        assert_eq!(g.sight(DVec3::new(0.0, 15.0, 2.0), 1.0), Sight::Hidden);
        // South, where there is nothing.
        assert_eq!(g.sight(DVec3::new(0.0, -10.0, 2.0), 1.0), Sight::Nothing);
        // Above the wall's top (atan(5 / 10) = 26.6 degrees up; 45 degrees
        // here): nothing.
        assert_eq!(g.sight(DVec3::new(0.0, 10.0, 11.0), 1.0), Sight::Nothing);
    }
}
