//! Issue 24: panoramas prepared as the walk reaches them
//! (`session::feed`): which are wanted, at most how many are held, frames
//! that go on while they are prepared, a panorama that cannot be read, and
//! the renderer's buffers of panoramas left behind dropped.

use std::sync::Arc;
use std::time::Duration;

use glam::DVec2;
use wayglass::camera::{DisplayProfile, Intrinsics};
use wayglass::overlay::{Background, Layers};
use wayglass::panorama::Panorama;
use wayglass::render::AdapterPreference;
use wayglass::session::feed::{wanted_sites, FeedOptions, PanoramaFeed, PanoramaSource};
use wayglass::session::{Session, SessionConfig};

use crate::common::{along, world};

/// Panoramas in memory, standing where their poses say; `bad` cannot be
/// read.
struct Memory<'a> {
    panos: &'a [Arc<Panorama>],
    sites: Vec<DVec2>,
    bad: Option<usize>,
}

impl<'a> Memory<'a> {
    fn new(panos: &'a [Arc<Panorama>], bad: Option<usize>) -> Self {
        let w = world();
        let sites = panos
            .iter()
            .map(|p| w.map.frame.to_enu(p.pose.pos))
            .collect();
        Self { panos, sites, bad }
    }
}

impl PanoramaSource for Memory<'_> {
    fn len(&self) -> usize {
        self.panos.len()
    }

    fn site_enu(&self, i: usize) -> DVec2 {
        self.sites[i]
    }

    fn load(&self, i: usize) -> Result<Panorama, String> {
        if Some(i) == self.bad {
            return Err(format!("pano_{i:03}: cannot read"));
        }
        Ok((*self.panos[i]).clone())
    }
}

/// Sites at given distances along the route (and one far off it).
struct Sites(Vec<DVec2>);

impl PanoramaSource for Sites {
    fn len(&self) -> usize {
        self.0.len()
    }

    fn site_enu(&self, i: usize) -> DVec2 {
        self.0[i]
    }

    fn load(&self, _: usize) -> Result<Panorama, String> {
        Err("not read here".into())
    }
}

#[test]
fn wanted_are_those_near_then_those_ahead_in_walking_order() {
    let w = world();
    let r = &w.route;
    // On the route at 10, 30, 55, 80 and 200 m, and 300 m east of its
    // start (on no street the walk takes).
    let at = [10.0, 30.0, 55.0, 80.0, 200.0];
    let mut sites: Vec<DVec2> = at.iter().map(|&s| r.point_at(s)).collect();
    sites.push(r.point_at(0.0) + DVec2::new(300.0, 0.0));
    let source = Sites(sites.clone());
    let options = FeedOptions {
        resident: 4,
        ahead_m: 75.0,
        radius_m: 25.0,
        ..FeedOptions::default()
    };
    let walker = r.point_at(12.0);
    let wanted = wanted_sites(&source, r, walker, &options);
    // Near (within 25 m, straight-line): 10 m (2 m off) first; then
    // those ahead within 75 m along the route, in the order the walk
    // reaches them: 30 m (if not already near), 55 m, 80 m. Never 200 m
    // (too far ahead) or the one off the route.
    let near: Vec<usize> = (0..sites.len())
        .filter(|&i| (sites[i] - walker).length() <= 25.0)
        .collect();
    assert_eq!(wanted[0], 0, "{wanted:?}");
    assert!(
        near.iter().all(|i| wanted.contains(i)),
        "{wanted:?} {near:?}"
    );
    assert!(!wanted.contains(&4) && !wanted.contains(&5), "{wanted:?}");
    let ahead: Vec<usize> = wanted
        .iter()
        .copied()
        .filter(|i| !near.contains(i))
        .collect();
    let mut sorted = ahead.clone();
    sorted.sort();
    assert_eq!(ahead, sorted, "ahead in walking order: {wanted:?}");
    assert!(wanted.contains(&2) && wanted.contains(&3), "{wanted:?}");
    // At most `resident`.
    let two = wanted_sites(
        &source,
        r,
        walker,
        &FeedOptions {
            resident: 2,
            ..options
        },
    );
    assert_eq!(two, wanted[..2].to_vec());
    // Far from everything: none.
    let lost = wanted_sites(&source, r, walker + DVec2::new(0.0, 5000.0), &options);
    assert!(lost.is_empty(), "{lost:?}");
}

fn config() -> SessionConfig {
    SessionConfig {
        display: DisplayProfile::Custom(Intrinsics::from_horizontal_fov(320, 180, 40.0)),
        background: Background::Transparent,
        layers: Layers::ALL,
        adapter: AdapterPreference::Cpu,
        ..SessionConfig::default()
    }
}

#[test]
fn a_fed_session_holds_few_panoramas_and_draws_while_they_come() {
    let w = world();
    let bad = 1;
    let source = Memory::new(&w.panoramas, Some(bad));
    let options = FeedOptions {
        resident: 2,
        ahead_m: 20.0,
        radius_m: 25.0,
        // This tests what the feed holds and draws, not its priority: beside
        // the rest of the suite filling both cores, a worker at the least
        // priority gets a hundredth of one (CI once waited 120 s here).
        yield_to_frames: false,
        ..FeedOptions::default()
    };
    let renderer = Session::open_renderer(&config()).unwrap();
    std::thread::scope(|scope| {
        let feed = PanoramaFeed::start(scope, &w.map, &w.route, &source, config().style, options);
        let mut session = Session::with_feed(&w.map, &w.route, feed, config(), renderer);
        // The first frame, before any panorama is ready: drawn from the
        // map alone, at once.
        let first = session
            .frame(&along(&w.route, 0.0, 0.0, -3.0, 0.0))
            .unwrap();
        assert_eq!(first.images.len(), 1);
        assert!(session.wait_for_panoramas(Duration::from_secs(120)));
        let mut seen = std::collections::BTreeSet::new();
        let length = w.route.length_m();
        let mut s = 0.0;
        let mut t = 1.0;
        while s < length.min(120.0) {
            let pose = along(&w.route, s, 0.0, -3.0, t);
            let f = session.frame(&pose).unwrap();
            assert!(
                session.scene.panos.len() <= 2,
                "{} held",
                session.scene.panos.len()
            );
            if let Some(i) = f.pano {
                // The source's index, of a panorama near the pose.
                let d = (source.sites[i] - pose.pos_enu()).length();
                assert!(d <= 25.0 + 1e-6, "panorama {i} is {d:.1} m off");
                assert_ne!(i, bad);
                seen.insert(i);
            }
            // A walker's pace between frames, for the worker to keep up.
            std::thread::sleep(Duration::from_millis(40));
            s += 3.0;
            t += 2.0;
        }
        assert!(seen.len() >= 3, "drew from {seen:?}");
        let report = session.feed_report().unwrap();
        assert!(
            report
                .failed
                .iter()
                .any(|(i, why)| *i == bad && why.contains("cannot read")),
            "{:?}",
            report.failed
        );
        assert!(report.prepared_ms.len() >= seen.len());
        assert!(report.prepared_ms.iter().all(|p| p.0 != bad));
    });
}

/// A session on the demo route fed by a feed whose only panorama is 3 km
/// off: its first scene is empty and no other comes.
fn with_a_feed_of_far_panoramas(body: impl FnOnce(&mut Session<'_>)) {
    let w = world();
    let far = Sites(vec![w.route.point_at(0.0) + DVec2::new(0.0, 3000.0)]);
    let renderer = Session::open_renderer(&config()).unwrap();
    std::thread::scope(|scope| {
        let feed = PanoramaFeed::start(
            scope,
            &w.map,
            &w.route,
            &far,
            config().style,
            FeedOptions::default(),
        );
        let mut session = Session::with_feed(&w.map, &w.route, feed, config(), renderer);
        body(&mut session);
    });
}

/// With no panorama near the route's start, the first scene (empty) comes
/// at once: a stream does not wait for panoramas that are not wanted.
#[test]
fn nothing_near_the_start_does_not_hold_the_first_frame() {
    with_a_feed_of_far_panoramas(|session| {
        let w = world();
        let started = std::time::Instant::now();
        assert!(session.wait_for_panoramas(Duration::from_secs(60)));
        assert!(started.elapsed() < Duration::from_secs(20));
        assert!(session.scene.panos.is_empty());
        let f = session
            .frame(&along(&w.route, 5.0, 0.0, -3.0, 0.0))
            .unwrap();
        assert_eq!(f.pano, None);
        assert!(session.feed_report().unwrap().prepared_ms.is_empty());
    });
}

/// A first scene that a frame took in before the session waited counts as
/// come: waiting does not wait for another that will not come (CI once
/// waited its whole timeout here when the worker was quicker than the
/// first frame).
#[test]
fn a_first_scene_a_frame_took_is_not_waited_for_again() {
    with_a_feed_of_far_panoramas(|session| {
        let w = world();
        // Until the worker has sent its (empty) first scene.
        while session.feed_report().unwrap().scenes_ms.is_empty() {
            std::thread::sleep(Duration::from_millis(10));
        }
        // (It is noted just before it is sent.)
        std::thread::sleep(Duration::from_millis(200));
        // The frame takes it in; no second comes while the walker stands.
        let pose = along(&w.route, 0.0, 0.0, -3.0, 0.0);
        session.frame(&pose).unwrap();
        assert!(session.wait_for_panoramas(Duration::from_secs(60)));
        assert_eq!(session.feed_report().unwrap().scenes_ms.len(), 1);
    });
}
