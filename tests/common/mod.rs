//! Shared set-up for the frame tests: the Helsinki sample, the demo route
//! (the railway station to Ateneum) and synthetic panoramas along it.

#![allow(dead_code)]

pub mod snapshot;

use std::sync::{Arc, OnceLock};

use glam::DVec2;
use wayglass::cloud::CloudOptions;
use wayglass::frame::LatLon;
use wayglass::map::{Map, MapOptions};
use wayglass::panorama::synth::{SynthOptions, SynthScene};
use wayglass::panorama::Panorama;
use wayglass::pose::Pose;
use wayglass::route::router::{route, Target};
use wayglass::route::Route;
use wayglass::session::{prepare_synthetic, synth_along_route, PreparedPano};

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
