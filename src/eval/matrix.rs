//! The evaluation matrix: routes x worlds x world seeds x noise x sensors.
//!
//! Takes the map and a [`Matrix`] (by default the four Helsinki routes,
//! the ideal and the realistic world, world seeds 1 and 2, two noise
//! presets, three sets of sensors); gives one [`MatrixRow`] per
//! evaluation, and a table of them with the means over routes and seeds.
//! Each route's world is prepared once per world and seed and evaluated
//! under every noise and sensor set.

use serde::Serialize;

use super::{evaluate, prepare, register_options_for, EvalError, EvalOptions, Summary};
use crate::frame::LatLon;
use crate::map::Map;
use crate::render::Renderer;
use crate::route::router::{route, Target};
use crate::route::RouteError;
use crate::session::PrepareError;
use crate::sim::localiser::{Faults, Motion, Noise};
use crate::sim::realistic::Realism;
use crate::sim::walk::{destination_centre, walk_poses};

/// A route of the matrix: from a position to a building or a point.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MatrixRoute {
    /// Its name in the table.
    pub name: String,
    /// Where it starts.
    pub from: LatLon,
    /// The destination: a building's name, its OSM id, or a point's
    /// latitude and longitude.
    pub to: String,
    /// What the router routes to.
    #[serde(skip)]
    pub target: Target,
}

impl MatrixRoute {
    /// From `lat`, `lon` to the building named `to`.
    pub fn named(name: &str, lat: f64, lon: f64, to: &str) -> Self {
        Self {
            name: name.into(),
            from: LatLon::new(lat, lon),
            to: to.into(),
            target: Target::Name(to.into()),
        }
    }

    /// The routes sampled by [`super::routes::random_routes`].
    pub fn sampled(map: &Map, routes: &super::routes::RandomRoutes) -> Vec<Self> {
        routes
            .routes
            .iter()
            .map(|r| Self {
                name: r.name.clone(),
                from: map.frame.to_latlon(r.from_enu),
                to: match (&r.target, r.building) {
                    (_, Some(id)) => id.to_string(),
                    (Target::Point(p), None) => {
                        let ll = map.frame.to_latlon(*p);
                        format!("{:.6},{:.6}", ll.lat, ll.lon)
                    }
                    (t, None) => format!("{t:?}"),
                },
                target: r.target.clone(),
            })
            .collect()
    }
}

/// A localiser's noise preset.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum NoisePreset {
    /// IMAGO's sigmas (0.5 m, 2 degrees), Gaussian, a fix every frame;
    /// the tracker (when on) drifts as the filter assumes.
    Imago,
    /// IMAGO's sigmas under the realistic noise model ([`Faults::realistic`]:
    /// Student-t tails, a drifting heading bias, optimistic claimed
    /// accuracies, missing fixes, attitude noise), one fix a second, and a
    /// tracker drifting twice as fast as the filter assumes.
    ImagoRealistic,
}

impl NoisePreset {
    /// Its name in the table.
    pub fn name(self) -> &'static str {
        match self {
            NoisePreset::Imago => "imago",
            NoisePreset::ImagoRealistic => "imago-realistic",
        }
    }
}

/// Which of the glasses' sensors the pipeline gets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Sensors {
    /// The localiser's fixes alone.
    Fixes,
    /// The fixes and the glasses' tracking.
    Tracking,
    /// The fixes, the tracking and the camera registered against the
    /// panoramas.
    Camera,
}

impl Sensors {
    /// Its name in the table.
    pub fn name(self) -> &'static str {
        match self {
            Sensors::Fixes => "fixes",
            Sensors::Tracking => "+tracking",
            Sensors::Camera => "+camera",
        }
    }
}

/// The matrix to run.
#[derive(Debug, Clone)]
pub struct Matrix {
    /// Routes.
    pub routes: Vec<MatrixRoute>,
    /// Worlds: `None` the ideal one, else the realistic one with these
    /// knobs.
    pub worlds: Vec<Option<Realism>>,
    /// World seeds (the noise is seeded the same).
    pub seeds: Vec<u64>,
    /// Noise presets.
    pub noise: Vec<NoisePreset>,
    /// Sensor sets.
    pub sensors: Vec<Sensors>,
}

impl Default for Matrix {
    fn default() -> Self {
        let r = MatrixRoute::named;
        Self {
            routes: vec![
                r("station -> Ateneum", 60.17100, 24.94210, "Ateneum"),
                r("-> Stockmann", 60.16866, 24.94550, "Stockmann"),
                r("-> Tuomiokirkko", 60.16866, 24.94550, "Tuomiokirkko"),
                r("-> Kiasma", 60.16990, 24.94430, "Kiasma"),
            ],
            worlds: vec![None, Some(Realism::default())],
            seeds: vec![1, 2],
            noise: vec![NoisePreset::Imago, NoisePreset::ImagoRealistic],
            sensors: vec![Sensors::Fixes, Sensors::Tracking, Sensors::Camera],
        }
    }
}

/// One evaluation of the matrix.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct MatrixRow {
    /// The route's name.
    pub route: String,
    /// `ideal` or `realistic`.
    pub world: String,
    /// The world's (and the noise's) seed.
    pub seed: u64,
    /// The noise preset's name.
    pub noise: String,
    /// The sensors' name.
    pub sensors: String,
    /// The evaluation's summary.
    pub summary: Summary,
}

/// Why the matrix stopped.
#[derive(Debug, thiserror::Error)]
pub enum MatrixError {
    /// A route could not be found.
    #[error("route {name:?}: {source}")]
    Route {
        /// The route's name.
        name: String,
        /// Why.
        source: RouteError,
    },
    /// A world's panoramas could not be prepared.
    #[error("route {name:?}: {source}")]
    Prepare {
        /// The route's name.
        name: String,
        /// Why.
        source: PrepareError,
    },
    /// An evaluation failed.
    #[error("route {name:?}: {source}")]
    Eval {
        /// The route's name.
        name: String,
        /// Why.
        source: EvalError,
    },
}

impl Matrix {
    /// The options of one cell.
    pub fn options(
        world: Option<Realism>,
        seed: u64,
        noise: NoisePreset,
        sensors: Sensors,
    ) -> EvalOptions {
        let vio = Motion::VIO;
        let motion = match (sensors, noise) {
            (Sensors::Fixes, _) => None,
            (_, NoisePreset::Imago) => Some(vio),
            (_, NoisePreset::ImagoRealistic) => Some(Motion {
                heading_drift_deg_per_sqrt_s: 2.0 * vio.heading_drift_deg_per_sqrt_s,
                position_drift_m_per_sqrt_m: 2.0 * vio.position_drift_m_per_sqrt_m,
            }),
        };
        let realistic = noise == NoisePreset::ImagoRealistic;
        EvalOptions {
            noise: Noise {
                sigma_m: 0.5,
                sigma_deg: 2.0,
            },
            fix_interval_s: if realistic { 1.0 } else { 0.0 },
            faults: realistic.then(Faults::realistic),
            motion,
            register: (sensors == Sensors::Camera).then(|| register_options_for(world.as_ref())),
            seed,
            realism: world,
            ..EvalOptions::default()
        }
    }

    /// Runs the cells whose names `keep` accepts (route, world, noise and
    /// sensors' names), telling `progress` each row as it is done.
    pub fn run(
        &self,
        map: &Map,
        renderer: &mut Renderer,
        keep: impl Fn(&[&str]) -> bool,
        mut progress: impl FnMut(&MatrixRow),
    ) -> Result<Vec<MatrixRow>, MatrixError> {
        let mut rows = Vec::new();
        for mr in &self.routes {
            let wanted = |world: &str, noise: &str, sensors: &str| {
                keep(&[mr.name.as_str(), mr.to.as_str(), world, noise, sensors])
            };
            let any = self.worlds.iter().any(|w| {
                self.noise.iter().any(|n| {
                    self.sensors
                        .iter()
                        .any(|s| wanted(world_name(w), n.name(), s.name()))
                })
            });
            if !any {
                continue;
            }
            let r = route(map, map.frame.to_enu(mr.from), &mr.target).map_err(|source| {
                MatrixError::Route {
                    name: mr.name.clone(),
                    source,
                }
            })?;
            let poses = walk_poses(map, &r, destination_centre(map, &r));
            for world in &self.worlds {
                for &seed in &self.seeds {
                    let cells: Vec<(NoisePreset, Sensors)> = self
                        .noise
                        .iter()
                        .flat_map(|n| self.sensors.iter().map(move |s| (*n, *s)))
                        .filter(|(n, s)| wanted(world_name(world), n.name(), s.name()))
                        .collect();
                    let cell = WorldCells {
                        name: &mr.name,
                        route: &r,
                        poses: &poses,
                        world: *world,
                        seed,
                        cells: &cells,
                    };
                    for row in cell.evaluate(map, renderer)? {
                        progress(&row);
                        rows.push(row);
                    }
                }
            }
        }
        Ok(rows)
    }
}

/// One route's world and seed, evaluated under noise and sensor sets: the
/// world is made once and shared by them (it depends on the world and its
/// seed alone).
pub struct WorldCells<'a> {
    /// The route's name in the rows.
    pub name: &'a str,
    /// The route.
    pub route: &'a crate::route::Route,
    /// Its walk ([`walk_poses`]).
    pub poses: &'a [(crate::pose::Pose, bool)],
    /// `None` the ideal world, else the realistic one with these knobs.
    pub world: Option<Realism>,
    /// The world's (and the noise's) seed.
    pub seed: u64,
    /// The noise and sensor sets.
    pub cells: &'a [(NoisePreset, Sensors)],
}

impl WorldCells<'_> {
    /// A row per cell, in their order (none without cells).
    pub fn evaluate(
        &self,
        map: &Map,
        renderer: &mut Renderer,
    ) -> Result<Vec<MatrixRow>, MatrixError> {
        let Some(&(noise0, sensors0)) = self.cells.first() else {
            return Ok(Vec::new());
        };
        let (world, seed) = (self.world, self.seed);
        let prepared = prepare(
            map,
            self.route,
            &Matrix::options(world, seed, noise0, sensors0),
        )
        .map_err(|source| MatrixError::Prepare {
            name: self.name.to_owned(),
            source,
        })?;
        let mut rows = Vec::with_capacity(self.cells.len());
        for &(noise, sensors) in self.cells {
            let options = Matrix::options(world, seed, noise, sensors);
            let rep = evaluate(map, self.route, &prepared, self.poses, &options, renderer)
                .map_err(|source| MatrixError::Eval {
                    name: self.name.to_owned(),
                    source,
                })?;
            rows.push(MatrixRow {
                route: self.name.to_owned(),
                world: world_name(&world).into(),
                seed,
                noise: noise.name().into(),
                sensors: sensors.name().into(),
                summary: rep.summary,
            });
        }
        Ok(rows)
    }
}

fn world_name(w: &Option<Realism>) -> &'static str {
    if w.is_some() {
        "realistic"
    } else {
        "ideal"
    }
}

fn pct(v: Option<f64>) -> String {
    v.map_or("-".into(), |v| format!("{:.1}%", 100.0 * v))
}

/// One line of the table: a row's (or a mean's) figures.
fn figures(s: &[&Summary]) -> String {
    let mean = |f: fn(&Summary) -> Option<f64>| {
        let v: Vec<f64> = s.iter().filter_map(|x| f(x)).collect();
        (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
    };
    format!(
        "{:>8} {:>8} {:>6} {:>8} {:>7} {:>7} {:>7} {:>7} {:>7} {:>8}",
        pct(mean(|x| x.destination_success_rate)),
        pct(mean(|x| x.osm_only_success_rate)),
        mean(|x| x.heading_rms_error_deg).map_or("-".into(), |v| format!("{v:.1}")),
        pct(mean(|x| x.hud_direction_consistent_rate)),
        pct(mean(|x| x.stale_turn_rate)),
        pct(mean(|x| x.alarm_side_correct_rate)),
        pct(mean(|x| x.false_alarm_rate)),
        pct(mean(|x| x.missed_alarm_rate)),
        pct(mean(|x| x.off_route_detected_rate)),
        pct(mean(|x| x.registration_rate)),
    )
}

const HEAD: &str =
    "   dest.  OSM-only  hdg-rms   HUD-ok   stale  alarm-ok  false  missed  off-rt  registered";

/// The matrix's table: the means over routes and seeds per world, noise
/// and sensors, then every row. Rates are the rows' means (each row's
/// rate over its own frames).
pub fn matrix_table(rows: &[MatrixRow]) -> String {
    let mut out = String::new();
    out.push_str(&format!(
        "{:<10} {:<16} {:<10} {}\n",
        "world", "noise", "sensors", HEAD
    ));
    let mut keys: Vec<(&str, &str, &str)> = Vec::new();
    for r in rows {
        let k = (r.world.as_str(), r.noise.as_str(), r.sensors.as_str());
        if !keys.contains(&k) {
            keys.push(k);
        }
    }
    for (w, n, s) in &keys {
        let group: Vec<&Summary> = rows
            .iter()
            .filter(|r| (r.world.as_str(), r.noise.as_str(), r.sensors.as_str()) == (*w, *n, *s))
            .map(|r| &r.summary)
            .collect();
        out.push_str(&format!("{w:<10} {n:<16} {s:<10} {}\n", figures(&group)));
    }
    out.push('\n');
    out.push_str(&format!(
        "{:<20} {:<10} {:>4} {:<16} {:<10} {}\n",
        "route", "world", "seed", "noise", "sensors", HEAD
    ));
    for r in rows {
        out.push_str(&format!(
            "{:<20} {:<10} {:>4} {:<16} {:<10} {}\n",
            r.route,
            r.world,
            r.seed,
            r.noise,
            r.sensors,
            figures(&[&r.summary])
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_presets_set_what_they_say() {
        let o = Matrix::options(None, 2, NoisePreset::Imago, Sensors::Fixes);
        assert_eq!((o.noise.sigma_m, o.noise.sigma_deg), (0.5, 2.0));
        assert!(o.motion.is_none() && o.register.is_none() && o.faults.is_none());
        assert_eq!((o.seed, o.fix_interval_s), (2, 0.0));
        let o = Matrix::options(
            Some(Realism::default()),
            1,
            NoisePreset::ImagoRealistic,
            Sensors::Camera,
        );
        assert_eq!(o.fix_interval_s, 1.0);
        assert_eq!(o.faults, Some(Faults::realistic()));
        let m = o.motion.unwrap();
        assert_eq!(
            m.heading_drift_deg_per_sqrt_s,
            2.0 * Motion::VIO.heading_drift_deg_per_sqrt_s
        );
        assert!(o.register.is_some() && o.realism.is_some());
        let o = Matrix::options(None, 1, NoisePreset::Imago, Sensors::Tracking);
        assert_eq!(o.motion, Some(Motion::VIO));
    }

    #[test]
    fn the_table_gives_each_group_s_mean_then_every_row() {
        let row = |world: &str, seed, rate| MatrixRow {
            route: "r".into(),
            world: world.into(),
            seed,
            noise: "imago".into(),
            sensors: "fixes".into(),
            summary: Summary {
                destination_success_rate: Some(rate),
                ..Summary::default()
            },
        };
        let t = matrix_table(&[
            row("ideal", 1, 0.5),
            row("ideal", 2, 1.0),
            row("realistic", 1, 0.2),
        ]);
        let lines: Vec<&str> = t.lines().collect();
        // The header, two means, a blank line, the header, three rows.
        assert_eq!(lines.len(), 8, "{t}");
        assert!(
            lines[1].starts_with("ideal") && lines[1].contains("75.0%"),
            "{t}"
        );
        assert!(
            lines[2].starts_with("realistic") && lines[2].contains("20.0%"),
            "{t}"
        );
        assert!(
            lines[5].contains("50.0%") && lines[6].contains("100.0%"),
            "{t}"
        );
    }
}
