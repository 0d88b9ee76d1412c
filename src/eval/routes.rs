//! Routes nobody chose: origin and destination pairs sampled from an
//! extract, for evaluations on routes the project's tests and tuning never
//! looked at.
//!
//! Takes the map, how many routes and a seed; gives [`RandomRoutes`]: each
//! route with where it starts and what it goes to (a building, named or
//! not, where the extract has buildings, else a point on its streets), and
//! how many draws were resampled and why. The same map, count and seed give
//! the same routes.
//!
//! A draw: a destination (a building uniformly, else a point of a street
//! edge), then a start on a street edge whose straight-line distance to it
//! could give a route of [`MIN_ROUTE_M`] to [`MAX_ROUTE_M`] (the farthest
//! one where the extract is too small for that), routed by the router. A
//! draw with no route is resampled, and so is one whose route is outside
//! the lengths where the extract allows them.

use glam::DVec2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::map::{Map, OsmId};
use crate::route::router::{route, Target};
use crate::route::Route;

/// The shortest route a draw keeps, metres (by the router) ...
pub const MIN_ROUTE_M: f64 = 150.0;
/// ... and the longest.
pub const MAX_ROUTE_M: f64 = 700.0;
/// Draws per route before giving up.
const MAX_DRAWS: usize = 400;

/// One sampled route.
#[derive(Debug, Clone)]
pub struct RandomRoute {
    /// Its name in tables: `random N`.
    pub name: String,
    /// Where it starts (ENU metres).
    pub from_enu: DVec2,
    /// What it goes to.
    pub target: Target,
    /// The destination building's OSM id, when it goes to one.
    pub building: Option<OsmId>,
    /// The route.
    pub route: Route,
}

/// How many draws were resampled, and why.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Resampled {
    /// No route joins the draw's start and destination (a building too far
    /// from the streets, a disconnected graph).
    pub no_route: usize,
    /// The route was shorter or longer than the extract allows.
    pub length: usize,
}

impl Resampled {
    /// All resampled draws.
    pub fn total(&self) -> usize {
        self.no_route + self.length
    }
}

/// Sampled routes.
#[derive(Debug, Clone)]
pub struct RandomRoutes {
    /// The routes, in the order drawn.
    pub routes: Vec<RandomRoute>,
    /// The draws resampled.
    pub resampled: Resampled,
    /// Whether the extract was too small for routes of [`MIN_ROUTE_M`]:
    /// its routes are as long as it allows.
    pub small_extract: bool,
}

/// Why no routes could be sampled.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RandomRoutesError {
    /// The extract has no streets to start on.
    #[error("the extract has no walkable streets to sample routes on")]
    NoStreets,
    /// Every draw for one route was resampled.
    #[error("no route found in {draws} draws for random route {index} ({resampled} resampled for no route, the rest for their length)")]
    GaveUp {
        /// Which route.
        index: usize,
        /// How many draws.
        draws: usize,
        /// How many of them had no route.
        resampled: usize,
    },
}

/// A uniformly drawn point of a random street edge.
fn street_point(map: &Map, rng: &mut ChaCha8Rng) -> Option<DVec2> {
    let edges = &map.graph.edges;
    if edges.is_empty() {
        return None;
    }
    let e = &edges[rng.random_range(0..edges.len())];
    let (a, b) = (
        map.graph.nodes[e.a as usize].pos_enu,
        map.graph.nodes[e.b as usize].pos_enu,
    );
    Some(a.lerp(b, rng.random::<f64>()))
}

/// `n` routes sampled from `map` with `seed`.
///
/// ```
/// let map = wayglass::map::sample::helsinki(&Default::default()).unwrap();
/// let r = wayglass::eval::routes::random_routes(&map, 2, 7).unwrap();
/// assert_eq!(r.routes.len(), 2);
/// for x in &r.routes {
///     let len = x.route.length_m();
///     assert!((150.0..=700.0).contains(&len), "{len}");
///     assert!(x.building.is_some());
/// }
/// ```
pub fn random_routes(map: &Map, n: usize, seed: u64) -> Result<RandomRoutes, RandomRoutesError> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = RandomRoutes {
        routes: Vec::with_capacity(n.min(10_000)),
        resampled: Resampled::default(),
        small_extract: false,
    };
    if map.graph.edges.is_empty() {
        return Err(RandomRoutesError::NoStreets);
    }
    // The extract's reach: its streets' bounding box diagonal.
    let (lo, hi) = map.graph.nodes.iter().fold(
        (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY)),
        |(lo, hi), n| (lo.min(n.pos_enu), hi.max(n.pos_enu)),
    );
    let reach_m = (hi - lo).length();
    out.small_extract = reach_m < MIN_ROUTE_M;
    for index in 0..n {
        let mut no_route = 0;
        let mut found = None;
        for _ in 0..MAX_DRAWS {
            let (target, dest_enu, building) = if map.buildings.is_empty() {
                let Some(p) = street_point(map, &mut rng) else {
                    return Err(RandomRoutesError::NoStreets);
                };
                (Target::Point(p), p, None)
            } else {
                let bi = rng.random_range(0..map.buildings.len());
                let b = &map.buildings[bi];
                let at = crate::route::router::building_target(map, bi);
                (Target::Id(b.osm_id), at, Some(b.osm_id))
            };
            let Some(from_enu) = start_for(map, dest_enu, out.small_extract, &mut rng) else {
                return Err(RandomRoutesError::NoStreets);
            };
            let r = match route(map, from_enu, &target) {
                Ok(r) => r,
                Err(_) => {
                    out.resampled.no_route += 1;
                    no_route += 1;
                    continue;
                }
            };
            let len = r.length_m();
            let fits = if out.small_extract {
                len >= 0.5 * reach_m.min(MIN_ROUTE_M)
            } else {
                (MIN_ROUTE_M..=MAX_ROUTE_M).contains(&len)
            };
            if !fits {
                out.resampled.length += 1;
                continue;
            }
            found = Some(RandomRoute {
                name: format!("random {}", index + 1),
                from_enu,
                target,
                building,
                route: r,
            });
            break;
        }
        match found {
            Some(r) => out.routes.push(r),
            None => {
                return Err(RandomRoutesError::GaveUp {
                    index: index + 1,
                    draws: MAX_DRAWS,
                    resampled: no_route,
                })
            }
        }
    }
    Ok(out)
}

/// A start for a route to `dest_enu`: a point of a street edge whose
/// straight-line distance from it lies within the routes' lengths (a
/// route is at least as long), tried a few times; in a small extract, or
/// when none lands there, the farthest of the points tried.
fn start_for(map: &Map, dest_enu: DVec2, small: bool, rng: &mut ChaCha8Rng) -> Option<DVec2> {
    let mut farthest: Option<(f64, DVec2)> = None;
    for _ in 0..64 {
        let p = street_point(map, rng)?;
        let d = (p - dest_enu).length();
        // A walk is longer than the crow flies: aim a little short of the
        // longest.
        if !small && (0.8 * MIN_ROUTE_M..=0.8 * MAX_ROUTE_M).contains(&d) {
            return Some(p);
        }
        if farthest.is_none_or(|(fd, _)| d > fd) {
            farthest = Some((d, p));
        }
    }
    farthest.map(|(_, p)| p)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_same_seed_gives_the_same_routes_and_another_others() {
        let map = crate::map::sample::helsinki(&Default::default()).unwrap();
        let a = random_routes(&map, 3, 11).unwrap();
        let b = random_routes(&map, 3, 11).unwrap();
        let c = random_routes(&map, 3, 12).unwrap();
        let starts = |r: &RandomRoutes| r.routes.iter().map(|x| x.from_enu).collect::<Vec<_>>();
        assert_eq!(starts(&a), starts(&b));
        assert_ne!(starts(&a), starts(&c));
        assert!(!a.small_extract);
        for r in &a.routes {
            let len = r.route.length_m();
            assert!((MIN_ROUTE_M..=MAX_ROUTE_M).contains(&len), "{len}");
            // The route ends at its building.
            let id = r.building.unwrap();
            assert!(map.buildings.iter().any(|b| b.osm_id == id));
            assert_eq!(r.route.destination.as_ref().unwrap().osm_id, Some(id));
        }
    }

    #[test]
    fn an_extract_without_streets_is_refused_by_the_sampler() {
        // A building and no street: a map (`map info` describes it), on
        // which the sampler finds nothing to route on.
        let mut b = crate::map::osm::OsmBuilder::new(crate::frame::LatLon::new(60.0, 25.0));
        b.building(0.0, 0.0, 20.0, 20.0, &[("name", "Alone")]);
        let map = Map::build(&b.finish(), &Default::default(), "no streets").unwrap();
        assert!(map.streets.is_empty());
        assert_eq!(
            random_routes(&map, 3, 1).unwrap_err(),
            RandomRoutesError::NoStreets
        );
        let to = crate::route::router::Target::Id(map.buildings[0].osm_id);
        assert_eq!(
            route(&map, glam::DVec2::ZERO, &to).unwrap_err(),
            crate::route::RouteError::NoStreets
        );
    }

    #[test]
    fn without_buildings_the_destinations_are_street_points() {
        // Two streets crossing at (0, 0), 300 m each way, no buildings.
        let mut b = crate::map::osm::OsmBuilder::new(crate::frame::LatLon::new(60.0, 25.0));
        let c = b.node(0.0, 0.0);
        for (x, y) in [(0.0, -300.0), (300.0, 0.0), (0.0, 300.0), (-300.0, 0.0)] {
            let mid = b.node(0.5 * x, 0.5 * y);
            let end = b.node(x, y);
            b.way(&[c, mid, end], &[("highway", "residential")]);
        }
        let map = Map::build(&b.finish(), &Default::default(), "crossing").unwrap();
        let r = random_routes(&map, 3, 5).unwrap();
        assert!(!r.small_extract);
        for x in &r.routes {
            assert!(x.building.is_none());
            let Target::Point(p) = x.target else {
                panic!("{:?}", x.target);
            };
            // On one of the two streets, and routed to.
            assert!(p.x.abs() < 1e-6 || p.y.abs() < 1e-6, "{p}");
            let len = x.route.length_m();
            assert!((MIN_ROUTE_M..=MAX_ROUTE_M).contains(&len), "{len}");
        }
    }
}
