//! Shared set-up for the frame tests: the Helsinki sample, the demo route
//! (the railway station to Ateneum) and synthetic panoramas along it.

#![allow(dead_code)]

pub mod backends;
pub mod snapshot;

use std::sync::{Arc, OnceLock};

use glam::DVec2;
use wayglass::cloud::CloudOptions;
use wayglass::frame::LatLon;
use wayglass::map::{Map, MapOptions};
use wayglass::panorama::Panorama;
use wayglass::pose::Pose;
use wayglass::route::router::{route, Target};
use wayglass::route::Route;
use wayglass::session::PreparedPano;
use wayglass::sim::synth::{prepare_synthetic, synth_along_route};
use wayglass::sim::synth::{SynthOptions, SynthScene};

pub struct World {
    pub map: Map,
    pub route: Route,
    pub panos: Vec<PreparedPano>,
    /// The synthetic panoramas `panos` were prepared from, in their order.
    pub panoramas: Vec<Arc<Panorama>>,
}

/// The embedded Helsinki sample (`osm_samples/helsinki-center.osm.pbf`).
pub fn helsinki_path() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("osm_samples/helsinki-center.osm.pbf")
}

/// The Helsinki sample, loaded with the default options.
pub fn helsinki() -> Map {
    Map::load(&helsinki_path(), &MapOptions::default()).unwrap()
}

/// Built once per test binary.
pub fn world() -> &'static World {
    static W: OnceLock<World> = OnceLock::new();
    W.get_or_init(|| {
        let map = helsinki();
        let route = route(
            &map,
            map.frame.to_enu(LatLon::new(60.17100, 24.94210)),
            &Target::Name("Ateneum".into()),
        )
        .unwrap();
        let scene = SynthScene::from_map(&map);
        let synth = synth_along_route(
            &map,
            &scene,
            &route,
            12.0,
            &SynthOptions {
                size: (1024, 512),
                ..SynthOptions::default()
            },
        );
        let panos = prepare_synthetic(&map, &synth, &CloudOptions::default()).unwrap();
        let panoramas = synth.into_iter().map(|s| Arc::new(s.panorama)).collect();
        World {
            map,
            route,
            panos,
            panoramas,
        }
    })
}

/// A pose at distance `s` along the route, looking along it turned by
/// `turn_deg`, pitched `pitch_deg`.
pub fn along(route: &Route, s: f64, turn_deg: f64, pitch_deg: f64, t: f64) -> Pose {
    let p: DVec2 = route.point_at(s);
    Pose::from_angles(t, p, 1.6, route.bearing_at(s) + turn_deg, pitch_deg, 0.0)
}

/// A second city, generated: a piece of Barcelona's Eixample (Cerdà's
/// grid, origin 41.3935 N, 2.1620 E). Streets every 113.3 m (the grid's
/// pitch), 20 m wide between facades (`width=20`), tagged as the real ones
/// are (residential, with Passeig de Gràcia a primary of 60 m); each block
/// one building of 93.3 m with its corners cut by 15 m chamfers (the
/// Eixample's "xamfrans", which make every junction an octagonal plaza), 7
/// levels; one block named "Casa Milà". Junctions here differ from
/// Helsinki's: four-way, wide, chamfered. Made with the crate's
/// `OsmBuilder`, not taken from OSM: no licence applies.
pub fn eixample() -> Map {
    use wayglass::map::osm::OsmBuilder;
    let pitch = 113.3;
    let half = 0.5 * (pitch - 20.0);
    let chamfer = 15.0 / std::f64::consts::SQRT_2;
    let mut b = OsmBuilder::new(LatLon::new(41.3935, 2.1620));
    let names_ew = [
        "Carrer de Provença",
        "Carrer de Mallorca",
        "Carrer de València",
        "Carrer d'Aragó",
        "Carrer del Consell de Cent",
    ];
    let names_ns = [
        "Carrer de Pau Claris",
        "Passeig de Gràcia",
        "Rambla de Catalunya",
        "Carrer d'Enric Granados",
        "Carrer d'Aribau",
    ];
    // Street nodes shared at every crossing.
    let mut grid = vec![vec![0i64; 5]; 5];
    for (i, row) in grid.iter_mut().enumerate() {
        for (j, id) in row.iter_mut().enumerate() {
            *id = b.node(
                j as f64 * pitch - 2.0 * pitch,
                2.0 * pitch - i as f64 * pitch,
            );
        }
    }
    for (i, name) in names_ew.iter().enumerate() {
        let row: Vec<i64> = (0..5).map(|j| grid[i][j]).collect();
        b.way(
            &row,
            &[("highway", "residential"), ("name", name), ("width", "20")],
        );
    }
    for (j, name) in names_ns.iter().enumerate() {
        let col: Vec<i64> = (0..5).map(|i| grid[i][j]).collect();
        let tags: Vec<(&str, &str)> = if j == 1 {
            vec![("highway", "primary"), ("name", name), ("width", "60")]
        } else {
            vec![("highway", "residential"), ("name", name), ("width", "20")]
        };
        b.way(&col, &tags);
    }
    for i in 0..4 {
        for j in 0..4 {
            let (ce, cn) = (
                (j as f64 + 0.5) * pitch - 2.0 * pitch,
                2.0 * pitch - (i as f64 + 0.5) * pitch,
            );
            // Passeig de Gràcia's blocks are set back by its width.
            let (w, e) = (
                if j == 1 { half - 20.0 } else { half },
                if j == 0 { half - 20.0 } else { half },
            );
            let corners = [
                (ce - w, cn - half),
                (ce + e, cn - half),
                (ce + e, cn + half),
                (ce - w, cn + half),
            ];
            let mut ring = Vec::new();
            for (k, &(x, y)) in corners.iter().enumerate() {
                let (px, py) = corners[(k + 3) % 4];
                let (nx, ny) = corners[(k + 1) % 4];
                let to = |ax: f64, ay: f64| {
                    let (dx, dy) = (ax - x, ay - y);
                    let l = dx.hypot(dy);
                    (x + dx / l * chamfer, y + dy / l * chamfer)
                };
                ring.push(to(px, py));
                ring.push(to(nx, ny));
            }
            let mut ids: Vec<i64> = ring.iter().map(|&(x, y)| b.node(x, y)).collect();
            ids.push(ids[0]);
            let mut tags = vec![("building", "apartments"), ("building:levels", "7")];
            if (i, j) == (0, 1) {
                tags.push(("name", "Casa Milà"));
            }
            b.way(&ids, &tags);
        }
    }
    Map::build(&b.finish(), &MapOptions::default(), "eixample (generated)").unwrap()
}

/// Runs the binary under test: its exit status, stdout and stderr.
pub fn wayglass(args: &[&str]) -> (i32, String, String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_wayglass"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}
