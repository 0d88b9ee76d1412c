//! Panoramas prepared as the walk reaches them, off the frame loop.
//!
//! Takes where each panorama stands and a way to load it (a
//! [`PanoramaSource`]), the map, the route and the style; gives a
//! [`PanoramaFeed`]: a worker thread that keeps the few panoramas nearest
//! the walker and along the route ahead of them prepared (read, its cloud
//! built and segmented, its pose corrected by the buildings it and the
//! panoramas held with it saw, its [`PanoLayer`] made), drops the others,
//! and assembles the [`OverlayScene`] of those it holds whenever they
//! change ([`OverlayScene::assemble`], which keeps the building tiles that
//! did not change). A [`Session`](super::Session) fed by it
//! ([`Session::with_feed`](super::Session::with_feed)) swaps each new scene
//! in between two frames: a frame never waits for a panorama. Until the
//! one at the pose is ready, frames draw from the others near it, or from
//! the map alone; memory holds [`FeedOptions::resident`] panoramas however
//! long the route.

use std::collections::{BTreeMap, HashSet};
use std::sync::mpsc;
use std::sync::Arc;
use std::time::{Duration, Instant};

use glam::DVec2;

use super::{prepare_panorama, refine_poses_of, PreparedPano};
use crate::cloud::CloudOptions;
use crate::limits::error_chain as chain;
use crate::map::Map;
use crate::overlay::{alone_buildings, OverlayScene, PanoLayer, Style};
use crate::panorama::{Panorama, PanoramaPose};
use crate::route::Route;
use crate::segment::{SegmentOptions, Segmenter};

/// Where panoramas stand and how to read them: a folder of panorama
/// folders, or panoramas made on demand.
pub trait PanoramaSource: Send + Sync {
    /// How many there are.
    fn len(&self) -> usize;
    /// Whether there are none.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Where the `i`-th stands on the ground (ENU metres of the map).
    fn site_enu(&self, i: usize) -> DVec2;
    /// Reads the `i`-th; the message says what went wrong, and where.
    fn load(&self, i: usize) -> Result<Panorama, String>;
    /// The `i`-th already prepared (a scene cache's, refined with its
    /// tile), where the source has it so: the feed then neither reads nor
    /// prepares the panorama, and only makes its layer. `None` (the
    /// default): the feed reads it with [`PanoramaSource::load`] and
    /// prepares it.
    fn load_prepared(&self, i: usize) -> Option<Result<PreparedPano, String>> {
        let _ = i;
        None
    }
}

/// How many panoramas a [`PanoramaFeed`] holds, and which.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FeedOptions {
    /// Most panoramas held prepared at once (the rest are dropped).
    pub resident: usize,
    /// How far along the route ahead of the walker panoramas are prepared
    /// before they are needed, metres.
    pub ahead_m: f64,
    /// A panorama within this of the walker (or of the route ahead) is
    /// wanted, metres: the session's `pano_radius_m`.
    pub radius_m: f64,
    /// Whether the layers carry the virtual view's points (see
    /// [`PanoLayer::build`]): a stream drawing see-through frames leaves
    /// them out.
    pub virtual_view: bool,
    /// Once its first scene is sent, the worker drops to the least
    /// priority the system gives without privileges (Linux: nice 19, its
    /// own threads only), so that a frame loop wanting both cores gets them
    /// and the feed works in what the frames leave. Until then (the
    /// start, where a session waits for its first panoramas and draws
    /// nothing) it keeps the priority it started with. Off, it keeps that
    /// throughout: for a feed beside other work of equal standing (a test
    /// suite filling the cores), which at the least priority would starve
    /// it. On by default.
    pub yield_to_frames: bool,
}

impl Default for FeedOptions {
    fn default() -> Self {
        Self {
            resident: 4,
            ahead_m: 40.0,
            radius_m: 25.0,
            virtual_view: true,
            yield_to_frames: true,
        }
    }
}

/// A scene the feed assembled, with what it holds.
pub struct FeedScene {
    /// The scene.
    pub scene: OverlayScene,
    /// The source's index of each of its panoramas (in the scene's order).
    pub sites: Vec<usize>,
    /// The poses their clouds were built from.
    pub poses: Vec<PanoramaPose>,
}

/// What the feed has done so far.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FeedReport {
    /// Panoramas prepared (a panorama dropped and wanted again counts
    /// again), with the milliseconds each took: read, cloud, segmentation,
    /// pose correction and layer.
    pub prepared_ms: Vec<(usize, f64)>,
    /// Scenes assembled, with the milliseconds each took.
    pub scenes_ms: Vec<f64>,
    /// Panoramas that could not be used: the source's index and why. They
    /// are not tried again.
    pub failed: Vec<(usize, String)>,
}

enum Msg {
    At(DVec2),
    Style(Box<Style>),
}

/// The worker preparing panoramas along the walk (see the module's doc).
/// Dropping it stops the worker (the thread ends with its scope).
pub struct PanoramaFeed {
    to_worker: mpsc::Sender<Msg>,
    scenes: mpsc::Receiver<FeedScene>,
    report: Arc<std::sync::Mutex<FeedReport>>,
    /// Whether a scene has been taken from it yet.
    given: std::cell::Cell<bool>,
}

impl PanoramaFeed {
    /// Starts the worker in `scope`, preparing first the panoramas at the
    /// start of the route.
    pub fn start<'scope, 'env>(
        scope: &'scope std::thread::Scope<'scope, 'env>,
        map: &'env Map,
        route: &'env Route,
        source: &'env dyn PanoramaSource,
        style: Style,
        options: FeedOptions,
    ) -> Self {
        let (to_worker, from_session) = mpsc::channel();
        let (to_session, scenes) = mpsc::channel();
        let report = Arc::new(std::sync::Mutex::new(FeedReport::default()));
        let worker = Worker {
            map,
            route,
            source,
            options,
            style,
            report: report.clone(),
        };
        scope.spawn(move || {
            // One core of its own at most (its priority: see
            // `FeedOptions::yield_to_frames`, set on this one thread).
            match rayon::ThreadPoolBuilder::new().num_threads(1).build() {
                Ok(pool) => pool.install(|| worker.run(from_session, to_session)),
                Err(_) => worker.run(from_session, to_session),
            }
        });
        Self {
            to_worker,
            scenes,
            report,
            given: std::cell::Cell::new(false),
        }
    }

    /// Tells the worker where the walker is now (ENU ground metres).
    pub fn tell(&self, at_enu: DVec2) {
        // A worker that stopped (it failed) is reported by `report`.
        let _ = self.to_worker.send(Msg::At(at_enu));
    }

    /// Gives the worker a new style (its layers are recoloured and a new
    /// scene made).
    pub fn set_style(&self, style: Style) {
        let _ = self.to_worker.send(Msg::Style(Box::new(style)));
    }

    /// The newest scene the worker made since the last call, if any.
    pub fn try_scene(&self) -> Option<FeedScene> {
        let scene = self.scenes.try_iter().last();
        self.given.set(self.given.get() || scene.is_some());
        scene
    }

    /// Whether a scene has been taken from it ([`Self::try_scene`],
    /// [`Self::wait_scene`]): the first came.
    pub fn has_given_a_scene(&self) -> bool {
        self.given.get()
    }

    /// Waits up to `timeout` for a scene (then the newest), for a caller
    /// that would rather start with panoramas than without.
    pub fn wait_scene(&self, timeout: Duration) -> Option<FeedScene> {
        let first = self.scenes.recv_timeout(timeout).ok()?;
        self.given.set(true);
        Some(self.try_scene().unwrap_or(first))
    }

    /// What the worker has done so far.
    pub fn report(&self) -> FeedReport {
        self.report.lock().map(|r| r.clone()).unwrap_or_default()
    }
}

struct Worker<'env> {
    map: &'env Map,
    route: &'env Route,
    source: &'env dyn PanoramaSource,
    options: FeedOptions,
    style: Style,
    report: Arc<std::sync::Mutex<FeedReport>>,
}

/// A panorama held: prepared, and its layer.
struct Held {
    prepared: PreparedPano,
    layer: PanoLayer,
}

impl Worker<'_> {
    fn note(&self, f: impl FnOnce(&mut FeedReport)) {
        if let Ok(mut r) = self.report.lock() {
            f(&mut r);
        }
    }

    fn run(mut self, from_session: mpsc::Receiver<Msg>, to_session: mpsc::Sender<FeedScene>) {
        let map = self.map;
        // Indexes over what the panoramas' clouds can reach, not the
        // whole map (the feed's memory).
        let reach = DVec2::splat(CloudOptions::default().max_range_m + 10.0);
        let (lo, hi) = (0..self.source.len())
            .map(|i| self.source.site_enu(i))
            .filter(|p| p.is_finite())
            .fold(
                (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY)),
                |(lo, hi), p| (lo.min(p), hi.max(p)),
            );
        let options = SegmentOptions::default();
        let segmenter = if lo.is_finite() {
            Segmenter::for_region(map, &map.buildings, &options, lo - reach, hi + reach)
        } else {
            Segmenter::new(map, &map.buildings, &options)
        };
        let segmenter = match segmenter {
            Ok(s) => s,
            Err(e) => {
                let all = (0..self.source.len()).map(|i| (i, e.to_string())).collect();
                self.note(|r| r.failed = all);
                return;
            }
        };
        let alone = alone_buildings(map);
        let mut at = self.route.point_at(0.0);
        let mut held: BTreeMap<usize, Held> = BTreeMap::new();
        let mut failed: HashSet<usize> = HashSet::new();
        let mut last: Option<OverlayScene> = None;
        // The first scene is sent whatever it holds (none, where no
        // panorama stands near the route's start): a session waiting for
        // it starts then.
        let mut changed = true;
        let mut yielded = false;
        loop {
            let wanted = wanted_sites(self.source, self.route, at, &self.options);
            let before = held.len();
            held.retain(|i, _| wanted.contains(i));
            changed |= held.len() != before;
            let missing = wanted
                .iter()
                .copied()
                .find(|i| !held.contains_key(i) && !failed.contains(i));
            if let Some(i) = missing {
                let started = Instant::now();
                // A panorama that trips a bug is reported as not used,
                // and the stream goes on without it.
                let prepared = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                    self.prepare(i, &held, &segmenter, &alone)
                }))
                .unwrap_or_else(|_| Err("preparing it failed (a bug: please report it)".into()));
                match prepared {
                    Ok(h) => {
                        held.insert(i, h);
                        changed = true;
                        let ms = started.elapsed().as_secs_f64() * 1e3;
                        self.note(|r| r.prepared_ms.push((i, ms)));
                    }
                    Err(e) => {
                        failed.insert(i);
                        self.note(|r| r.failed.push((i, e)));
                    }
                }
            }
            if changed {
                let started = Instant::now();
                let sites: Vec<usize> = held.keys().copied().collect();
                let layers = held.values().map(|h| h.layer.clone()).collect();
                let poses = held.values().map(|h| h.prepared.pose).collect();
                let scene = OverlayScene::assemble(
                    map,
                    self.route,
                    self.style.clone(),
                    layers,
                    last.as_ref(),
                );
                let ms = started.elapsed().as_secs_f64() * 1e3;
                self.note(|r| r.scenes_ms.push(ms));
                last = Some(scene.clone());
                if to_session
                    .send(FeedScene {
                        scene,
                        sites,
                        poses,
                    })
                    .is_err()
                {
                    return;
                }
                changed = false;
                if !yielded && self.options.yield_to_frames {
                    // Best effort: where the system refuses, the feed
                    // runs as it is.
                    let _ = thread_priority::set_current_thread_priority(
                        thread_priority::ThreadPriority::Min,
                    );
                    yielded = true;
                }
            }
            // With panoramas still to prepare, only what came meanwhile;
            // else wait for the walker to move.
            let idle = missing.is_none() && !changed;
            let mut take = |m: Msg| match m {
                Msg::At(p) => at = p,
                Msg::Style(s) => {
                    for h in held.values_mut() {
                        h.layer.restyle(&self.style, &s);
                    }
                    self.style = *s;
                    changed = true;
                }
            };
            if idle {
                match from_session.recv() {
                    Ok(m) => take(m),
                    Err(_) => return,
                }
            }
            loop {
                match from_session.try_recv() {
                    Ok(m) => take(m),
                    Err(mpsc::TryRecvError::Empty) => break,
                    Err(mpsc::TryRecvError::Disconnected) => return,
                }
            }
        }
    }

    /// Reads and prepares panorama `i`, its pose corrected together with
    /// the panoramas held (theirs kept as they are).
    fn prepare(
        &self,
        i: usize,
        held: &BTreeMap<usize, Held>,
        segmenter: &Segmenter<'_>,
        alone: &[bool],
    ) -> Result<Held, String> {
        if let Some(prepared) = self.source.load_prepared(i) {
            let prepared = prepared?;
            let layer = self.layer_of(&prepared, alone);
            return Ok(Held { prepared, layer });
        }
        let pano = self.source.load(i)?;
        let options = CloudOptions::default();
        let first =
            prepare_panorama(&pano, self.map, segmenter, &options).map_err(|e| chain(&e))?;
        let mut window: Vec<PreparedPano> = held.values().map(|h| h.prepared.clone()).collect();
        window.push(first);
        let mut raw: Vec<Option<&Panorama>> = vec![None; window.len() - 1];
        raw.push(Some(&pano));
        refine_poses_of(&mut window, &raw, self.map, segmenter, &options).map_err(|e| chain(&e))?;
        let prepared = window.pop().ok_or("no panorama prepared")?;
        let layer = self.layer_of(&prepared, alone);
        Ok(Held { prepared, layer })
    }

    /// The route's layer of a prepared panorama.
    fn layer_of(&self, prepared: &PreparedPano, alone: &[bool]) -> PanoLayer {
        PanoLayer::build(
            self.map,
            self.route,
            &self.style,
            (
                prepared.centre_enu,
                prepared.segmentation.clone(),
                prepared.samples_per_turn,
            ),
            alone,
            self.options.virtual_view,
        )
    }
}

/// The panoramas wanted with the walker at `at_enu`, most wanted first, at
/// most [`FeedOptions::resident`]: those within the radius of the walker,
/// nearest first, then, while the walker is within the radius of the
/// route, those within it of the route ahead (up to
/// [`FeedOptions::ahead_m`] along it), in the order the walk reaches them.
pub fn wanted_sites(
    source: &dyn PanoramaSource,
    route: &Route,
    at_enu: DVec2,
    options: &FeedOptions,
) -> Vec<usize> {
    // Ahead only while the walker is on the route (within the radius).
    let along = route
        .project(at_enu, f64::NEG_INFINITY, f64::INFINITY)
        .filter(|p| p.1 <= options.radius_m)
        .map(|p| p.0);
    let mut ranked: Vec<((u8, f64), usize)> = (0..source.len())
        .filter_map(|i| {
            let site = source.site_enu(i);
            if !site.is_finite() {
                return None;
            }
            let near = (site - at_enu).length();
            if near <= options.radius_m {
                return Some(((0, near), i));
            }
            // Within the radius of the route at most `ahead_m` on from a
            // walker within the radius of it: no farther than this.
            if near > options.ahead_m + 2.0 * options.radius_m {
                return None;
            }
            let s0 = along?;
            let (s, off, _) = route.project(site, s0, s0 + options.ahead_m)?;
            (off <= options.radius_m && s >= s0 && s <= s0 + options.ahead_m)
                .then_some(((1, s - s0), i))
        })
        .collect();
    ranked.sort_by(|a, b| a.0 .0.cmp(&b.0 .0).then(a.0 .1.total_cmp(&b.0 .1)));
    ranked
        .into_iter()
        .take(options.resident.max(1))
        .map(|(_, i)| i)
        .collect()
}

/// Panorama folders as a [`PanoramaSource`]: where each stands is read
/// from its `pano.json` at the start, the rest when the feed wants it.
pub struct FolderSource {
    dirs: Vec<std::path::PathBuf>,
    sites: Vec<DVec2>,
}

impl FolderSource {
    /// The folders' sites on `map` (each `pano.json` read; a bad one is an
    /// error naming it). A folder made for a map with another origin is
    /// placed by its own latitude and longitude, and said so in `warnings`.
    pub fn new(
        map: &Map,
        dirs: Vec<std::path::PathBuf>,
    ) -> Result<(Self, Vec<String>), crate::panorama::folder::FolderError> {
        let mut sites = Vec::with_capacity(dirs.len());
        let mut warnings = Vec::new();
        for d in &dirs {
            let meta = crate::panorama::folder::read_meta(d)?;
            warnings.extend(meta.other_origin_warning(d, map.frame.origin()));
            sites.push(map.frame.to_enu(crate::frame::LatLon {
                lat: meta.lat,
                lon: meta.lon,
            }));
        }
        Ok((Self { dirs, sites }, warnings))
    }
}

impl PanoramaSource for FolderSource {
    fn len(&self) -> usize {
        self.dirs.len()
    }

    fn site_enu(&self, i: usize) -> DVec2 {
        self.sites.get(i).copied().unwrap_or(DVec2::NAN)
    }

    fn load(&self, i: usize) -> Result<Panorama, String> {
        let dir = self.dirs.get(i).ok_or("no such panorama")?;
        crate::panorama::folder::read_pano_folder(dir, crate::panorama::folder::DepthChoice::Auto)
            .map(|l| l.panorama)
            .map_err(|e| format!("{}: {}", dir.display(), chain(&e)))
    }
}
