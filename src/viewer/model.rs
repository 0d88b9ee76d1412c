//! What the designer has chosen, without any UI: the start, the destination
//! and its route, the place on the timeline, the head's turn, the pose
//! noise and the display. The app draws it and edits it; tests drive it
//! directly.

use std::sync::Arc;

use glam::DVec2;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::camera::DisplayProfile;
use crate::frame::{bearing_deg, LatLon};
use crate::map::lookup::fold_name;
use crate::map::Map;
use crate::pose::Pose;
use crate::route::router::{route, Target};
use crate::route::Route;

/// Walking speed of the timeline at 1x, metres per second.
pub const WALK_SPEED_MPS: f64 = 1.4;
/// Eye height of the previewed wearer, metres.
pub const EYE_HEIGHT_M: f64 = 1.6;
/// Most names the completion offers.
pub const MAX_COMPLETIONS: usize = 8;

/// The background of the preview.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PreviewBackground {
    /// See-through: the overlays alone, shown over a neutral backdrop.
    SeeThrough,
    /// The panorama's cloud (and the extruded buildings) behind them.
    Virtual,
}

/// Localiser noise added to the previewed pose: Gaussian, one sigma.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseNoise {
    /// Position sigma per axis, metres.
    pub sigma_m: f64,
    /// Heading sigma, degrees.
    pub sigma_deg: f64,
    /// Seed; with the tick, it fixes the draw.
    pub seed: u64,
    /// The glasses track their own motion: the previewed poses carry
    /// odometry (exact, in a frame of its own), which playback fuses with
    /// the noisy fixes ([`crate::pose::fuse`]).
    pub tracking: bool,
}

/// The yaw of the preview's tracker frame from the map's, degrees: any
/// value; the fusion does not know it.
const TRACKER_YAW_DEG: f64 = 37.0;

impl Default for PoseNoise {
    fn default() -> Self {
        Self {
            sigma_m: 0.0,
            sigma_deg: 0.0,
            seed: 1,
            tracking: false,
        }
    }
}

/// The designer's choices.
pub struct Model {
    /// The map.
    pub map: Arc<Map>,
    /// Where the route starts (ENU metres).
    pub start_enu: DVec2,
    /// The destination building (index in the map).
    pub destination: Option<usize>,
    /// The route, when there is one.
    pub route: Option<Arc<Route>>,
    /// Why there is no route, when routing failed.
    pub route_error: Option<String>,
    /// Bumped whenever the route changes.
    pub route_revision: u64,
    /// Place on the timeline: metres along the route.
    pub timeline_m: f64,
    /// Whether the timeline plays.
    pub playing: bool,
    /// Playback speed, times walking speed.
    pub speed: f64,
    /// Head turn relative to the route's direction, degrees (positive right).
    pub head_yaw_deg: f64,
    /// Head pitch, degrees (positive up).
    pub head_pitch_deg: f64,
    /// Pose noise.
    pub noise: PoseNoise,
    /// Bumped for a new noise draw (each step while playing, or on demand).
    pub noise_tick: u64,
    /// The display profile.
    pub display: DisplayProfile,
    /// The preview's background.
    pub background: PreviewBackground,
    /// Seconds of pose time (advances with every change, for the smoother).
    pub clock_s: f64,
}

impl Model {
    /// A model on a map, starting at `start_enu` with no destination.
    pub fn new(map: Arc<Map>, start_enu: DVec2) -> Self {
        Self {
            map,
            start_enu,
            destination: None,
            route: None,
            route_error: None,
            route_revision: 0,
            timeline_m: 0.0,
            playing: false,
            speed: 1.0,
            head_yaw_deg: 0.0,
            head_pitch_deg: -4.0,
            noise: PoseNoise::default(),
            noise_tick: 0,
            display: DisplayProfile::MoverioBt300,
            background: PreviewBackground::Virtual,
            clock_s: 0.0,
        }
    }

    /// Sets the start and routes again.
    pub fn set_start(&mut self, start_enu: DVec2) {
        self.start_enu = start_enu;
        self.reroute();
    }

    /// Sets the destination building and routes again.
    pub fn set_destination(&mut self, building: usize) {
        if building < self.map.buildings.len() {
            self.destination = Some(building);
            self.reroute();
        }
    }

    /// Sets a route made elsewhere (a file); its destination becomes ours.
    pub fn set_route(&mut self, r: Route) {
        self.destination = r.destination.as_ref().and_then(|d| d.building);
        if let Some(p) = r.points_enu.first() {
            self.start_enu = *p;
        }
        self.route = Some(Arc::new(r));
        self.route_error = None;
        self.after_route_change();
    }

    /// Sets the destination by name (as `wayglass route --to` takes it).
    pub fn set_destination_by_name(&mut self, name: &str) -> Result<usize, String> {
        let b = self.map.building_by_name(name).map_err(|e| e.to_string())?;
        self.set_destination(b);
        Ok(b)
    }

    fn reroute(&mut self) {
        let Some(b) = self.destination else {
            return;
        };
        let osm_id = self.map.buildings[b].osm_id;
        match route(&self.map, self.start_enu, &Target::Id(osm_id)) {
            Ok(r) => {
                self.route = Some(Arc::new(r));
                self.route_error = None;
            }
            Err(e) => {
                self.route = None;
                self.route_error = Some(e.to_string());
            }
        }
        self.after_route_change();
    }

    fn after_route_change(&mut self) {
        self.route_revision += 1;
        self.timeline_m = 0.0;
        self.playing = false;
    }

    /// Length of the timeline, metres (0 without a route).
    pub fn timeline_len_m(&self) -> f64 {
        self.route.as_ref().map_or(0.0, |r| r.length_m())
    }

    /// Moves along the timeline to `s` metres (clamped).
    pub fn scrub_to(&mut self, s_m: f64) {
        let len = self.timeline_len_m();
        if s_m.is_finite() {
            self.timeline_m = s_m.clamp(0.0, len);
        }
    }

    /// Advances playback by `dt_s` seconds; stops at the end. Returns
    /// whether it moved.
    pub fn advance(&mut self, dt_s: f64) -> bool {
        if !self.playing || !dt_s.is_finite() || dt_s <= 0.0 {
            return false;
        }
        let len = self.timeline_len_m();
        self.timeline_m = (self.timeline_m + dt_s * WALK_SPEED_MPS * self.speed).min(len);
        self.clock_s += dt_s;
        self.noise_tick += 1;
        if self.timeline_m >= len {
            self.playing = false;
        }
        true
    }

    /// The true pose: on the route at the timeline's place, looking along
    /// it turned by the head; at the start, looking north turned by the
    /// head, without a route.
    pub fn true_pose(&self) -> Pose {
        let (p, h) = match &self.route {
            Some(r) => (r.point_at(self.timeline_m), r.bearing_at(self.timeline_m)),
            None => (self.start_enu, 0.0),
        };
        Pose::from_angles(
            self.clock_s,
            p,
            EYE_HEIGHT_M,
            (h + self.head_yaw_deg).rem_euclid(360.0),
            self.head_pitch_deg,
            0.0,
        )
    }

    /// The pose as a localiser with [`Self::noise`] would report it: the
    /// true pose plus a seeded draw (fixed for one noise tick).
    pub fn reported_pose(&self) -> Pose {
        let truth = self.true_pose();
        let n = self.noise;
        if n.sigma_m <= 0.0 && n.sigma_deg <= 0.0 {
            // A perfect localiser, and it says so (no smoothing lag).
            let mut p = truth;
            p.accuracy_m = Some(0.0);
            p.heading_accuracy_deg = Some(0.0);
            return p;
        }
        let mut rng = ChaCha8Rng::seed_from_u64(
            n.seed
                .wrapping_mul(0x9E37_79B9_7F4A_7C15)
                .wrapping_add(self.noise_tick),
        );
        let pos = Normal::new(0.0, n.sigma_m.max(1e-12)).map_or(0.0, |d| d.sample(&mut rng));
        let pos2 = Normal::new(0.0, n.sigma_m.max(1e-12)).map_or(0.0, |d| d.sample(&mut rng));
        let head = Normal::new(0.0, n.sigma_deg.max(1e-12)).map_or(0.0, |d| d.sample(&mut rng));
        let ground = truth.pos_enu() + DVec2::new(pos, pos2);
        let mut p = Pose::from_angles(
            truth.t,
            ground,
            truth.pos_enu.z,
            truth.heading_deg() + head,
            truth.pitch_deg(),
            0.0,
        );
        p.accuracy_m = Some(n.sigma_m);
        p.heading_accuracy_deg = Some(n.sigma_deg);
        if n.tracking {
            p.odometry = Some(crate::pose::Odometry {
                pos_m: crate::frame::rotate_cw_deg(truth.pos_enu(), -TRACKER_YAW_DEG),
                heading_deg: truth.heading_deg() - TRACKER_YAW_DEG,
            });
        }
        p
    }

    /// The building whose footprint contains a point (ENU metres).
    pub fn building_at(&self, p_enu: DVec2) -> Option<usize> {
        building_at(&self.map, p_enu)
    }

    /// Named buildings whose names (any language) contain the typed text,
    /// case- and accent-insensitive; names that start with it first.
    pub fn completions(&self, typed: &str) -> Vec<(usize, String)> {
        let q = fold_name(typed);
        if q.is_empty() {
            return Vec::new();
        }
        let mut hits: Vec<(bool, String, usize)> = Vec::new();
        for (i, b) in self.map.buildings.iter().enumerate() {
            let Some(name) = b.display_name() else {
                continue;
            };
            let best = b
                .all_names()
                .map(fold_name)
                .filter(|n| n.contains(&q))
                .map(|n| n.starts_with(&q))
                .max();
            if let Some(prefix) = best {
                hits.push((!prefix, name.to_owned(), i));
            }
        }
        hits.sort();
        hits.dedup_by(|a, b| a.1 == b.1);
        hits.into_iter()
            .take(MAX_COMPLETIONS)
            .map(|(_, n, i)| (i, n))
            .collect()
    }

    /// The start as latitude and longitude.
    pub fn start_latlon(&self) -> LatLon {
        self.map.frame.to_latlon(self.start_enu)
    }

    /// The heading the pose looks along, degrees.
    pub fn heading_deg(&self) -> f64 {
        self.true_pose().heading_deg()
    }

    /// Turns the head so that the pose looks at a ground point.
    pub fn look_at(&mut self, p_enu: DVec2) {
        let here = self.true_pose().pos_enu();
        let d = p_enu - here;
        if d.length() > 1e-6 {
            let base = self.true_pose().heading_deg() - self.head_yaw_deg;
            self.head_yaw_deg = crate::frame::bearing_diff_deg(base, bearing_deg(d));
        }
    }
}

/// The building of `map` whose footprint contains a point (ENU metres).
pub fn building_at(map: &Map, p_enu: DVec2) -> Option<usize> {
    use geo::Contains;
    let pt = geo::Point::new(p_enu.x, p_enu.y);
    map.index
        .buildings_near(p_enu, 1.0)
        .into_iter()
        .find(|&i| map.buildings[i].footprint.contains(&pt))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::MapOptions;

    fn helsinki() -> Arc<Map> {
        let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("osm_samples/helsinki-center.osm.pbf");
        Arc::new(Map::load(&p, &MapOptions::default()).unwrap())
    }

    #[test]
    fn destination_routes_and_the_timeline_walks_it() {
        let map = helsinki();
        let start = map.frame.to_enu(LatLon::new(60.17100, 24.94210));
        let mut m = Model::new(map, start);
        assert!(m.route.is_none());
        let b = m.set_destination_by_name("ateneum").unwrap();
        assert_eq!(m.destination, Some(b));
        let len = m.timeline_len_m();
        // The demo route: 204 m (see the route tests).
        assert!((len - 204.0).abs() < 5.0, "{len}");
        let p0 = m.true_pose().pos_enu();
        assert!((p0 - start).length() < 20.0);
        m.playing = true;
        assert!(m.advance(10.0));
        assert!((m.timeline_m - 14.0).abs() < 1e-9);
        let p1 = m.true_pose().pos_enu();
        assert!(((p1 - p0).length() - 14.0).abs() < 1.0);
        m.advance(1000.0);
        assert!(!m.playing);
        assert_eq!(m.timeline_m, len);
    }

    #[test]
    fn head_turn_noise_and_completion() {
        let map = helsinki();
        let start = map.frame.to_enu(LatLon::new(60.17100, 24.94210));
        let mut m = Model::new(map, start);
        m.set_destination_by_name("Ateneum").unwrap();
        let h0 = m.heading_deg();
        m.head_yaw_deg = 90.0;
        let d = crate::frame::bearing_diff_deg(h0, m.heading_deg());
        assert!((d - 90.0).abs() < 1e-9);
        // No noise: the reported pose is the truth.
        assert_eq!(m.reported_pose().pos_enu, m.true_pose().pos_enu);
        m.noise.sigma_m = 2.0;
        m.noise.sigma_deg = 5.0;
        let a = m.reported_pose();
        assert_eq!(a.pos_enu, m.reported_pose().pos_enu, "fixed within a tick");
        m.noise_tick += 1;
        assert_ne!(a.pos_enu, m.reported_pose().pos_enu);
        assert_eq!(a.odometry, None);
        // With the glasses' tracking: odometry of the true pose, in a frame
        // turned from the map's.
        m.noise.tracking = true;
        let o = m.reported_pose().odometry.unwrap();
        let yaw = crate::frame::bearing_diff_deg(o.heading_deg, m.true_pose().heading_deg());
        assert!((yaw - TRACKER_YAW_DEG).abs() < 1e-9);
        let back = crate::frame::rotate_cw_deg(o.pos_m, yaw);
        assert!((back - m.true_pose().pos_enu()).length() < 1e-9);
        m.noise.tracking = false;
        let c = m.completions("aten");
        assert_eq!(c.first().map(|x| x.1.as_str()), Some("Ateneum"));
        assert!(m.completions("").is_empty());
        assert!(m.completions("zzzzqq").is_empty());
        assert!(m.set_destination_by_name("zzzzqq").is_err());
        // A building under a point of its footprint.
        let b = m.destination.unwrap();
        let c = {
            use geo::InteriorPoint;
            m.map.buildings[b].footprint.interior_point().unwrap()
        };
        assert_eq!(m.building_at(DVec2::new(c.x(), c.y())), Some(b));
    }
}
