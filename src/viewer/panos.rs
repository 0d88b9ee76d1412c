//! Panoramas for the preview, made off the UI thread: synthetic street view
//! generated along the route, or panorama folders read from disk, each
//! built into a labelled cloud ([`PreparedPano`]) and handed over one by
//! one, so the UI shows progress and never waits.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{channel, Receiver};
use std::sync::Arc;

use crate::cloud::CloudOptions;
use crate::map::Map;
use crate::panorama::folder::{read_pano_folder, DepthChoice};
use crate::route::{stations_along, Route};
use crate::segment::{SegmentOptions, Segmenter};
use crate::session::{prepare_panorama, PreparedPano};
use crate::sim::synth::{SynthOptions, SynthScene};

/// Spacing of the synthetic panoramas along the route (as the demo's).
pub const SYNTH_EVERY_M: f64 = 12.0;

/// What a job sends back.
enum Message {
    /// One more panorama.
    Ready(PreparedPano),
    /// One could not be made.
    Failed(String),
}

/// Where the panoramas come from.
#[derive(Debug, Clone)]
pub enum PanoSource {
    /// Synthetic, every [`SYNTH_EVERY_M`] along the route.
    Synthetic,
    /// Panorama folders (each with `pano.json`, or folders of them).
    Folders(Vec<PathBuf>),
    /// A scene store's prepared panoramas (`--scenes`), by its URL.
    Scenes(String),
}

/// A background job making panoramas.
pub struct PanoJob {
    rx: Receiver<Message>,
    cancel: Arc<AtomicBool>,
    /// How many it will make.
    pub total: usize,
    /// How many have arrived (made or failed).
    pub done: usize,
    /// The panoramas made so far.
    pub panos: Vec<PreparedPano>,
    /// What went wrong, per failed panorama.
    pub errors: Vec<String>,
    /// Where they come from.
    pub source: PanoSource,
}

impl PanoJob {
    /// Starts making synthetic panoramas along `route`. `repaint` is called
    /// whenever one is ready.
    pub fn synthetic(
        map: Arc<Map>,
        route: Arc<Route>,
        repaint: impl Fn() + Send + 'static,
    ) -> Self {
        let stations = stations_along(&route.points_enu, SYNTH_EVERY_M);
        let total = stations.len();
        let (tx, rx) = channel();
        let cancel = Arc::new(AtomicBool::new(false));
        let stop = cancel.clone();
        std::thread::spawn(move || {
            let scene = SynthScene::from_map(&map);
            let segmenter = match Segmenter::new(&map, &map.buildings, &SegmentOptions::default()) {
                Ok(s) => s,
                Err(e) => {
                    let _ = tx.send(Message::Failed(e.to_string()));
                    return;
                }
            };
            for (p, heading) in stations {
                if stop.load(Ordering::Relaxed) {
                    return;
                }
                let synth = scene.render(&map.frame, p, heading, &SynthOptions::default());
                let msg = match prepare_panorama(
                    &synth.panorama,
                    &map,
                    &segmenter,
                    &CloudOptions::default(),
                ) {
                    Ok(p) => Message::Ready(p),
                    Err(e) => Message::Failed(e.to_string()),
                };
                if tx.send(msg).is_err() {
                    return;
                }
                repaint();
            }
        });
        Self::new(rx, cancel, total, PanoSource::Synthetic)
    }

    /// Starts reading panorama folders: each a folder with `pano.json`, or
    /// a folder of such folders.
    pub fn folders(map: Arc<Map>, dirs: Vec<PathBuf>, repaint: impl Fn() + Send + 'static) -> Self {
        let mut list = Vec::new();
        let mut bad = Vec::new();
        for d in &dirs {
            if d.join("pano.json").is_file() {
                list.push(d.clone());
            } else {
                match std::fs::read_dir(d) {
                    Ok(entries) => {
                        let mut sub: Vec<PathBuf> = entries
                            .filter_map(|e| e.ok().map(|e| e.path()))
                            .filter(|p| p.join("pano.json").is_file())
                            .collect();
                        sub.sort();
                        if sub.is_empty() {
                            bad.push(format!("{}: no pano.json in it or below", d.display()));
                        }
                        list.extend(sub);
                    }
                    Err(e) => bad.push(format!("{}: {e}", d.display())),
                }
            }
        }
        let total = list.len() + bad.len();
        let (tx, rx) = channel();
        let cancel = Arc::new(AtomicBool::new(false));
        let stop = cancel.clone();
        std::thread::spawn(move || {
            for b in bad {
                let _ = tx.send(Message::Failed(b));
            }
            let segmenter = match Segmenter::new(&map, &map.buildings, &SegmentOptions::default()) {
                Ok(s) => s,
                Err(e) => {
                    let _ = tx.send(Message::Failed(e.to_string()));
                    return;
                }
            };
            for d in list {
                if stop.load(Ordering::Relaxed) {
                    return;
                }
                let msg = match read_pano_folder(&d, DepthChoice::Auto) {
                    Ok(loaded) => match prepare_panorama(
                        &loaded.panorama,
                        &map,
                        &segmenter,
                        &CloudOptions::default(),
                    ) {
                        Ok(p) => Message::Ready(p),
                        Err(e) => Message::Failed(format!("{}: {e}", d.display())),
                    },
                    Err(e) => Message::Failed(format!("{}: {e}", d.display())),
                };
                if tx.send(msg).is_err() {
                    return;
                }
                repaint();
            }
        });
        Self::new(rx, cancel, total, PanoSource::Folders(dirs))
    }

    /// A job already done: panoramas prepared before the viewer opened
    /// (read from a scene store).
    pub fn ready(panos: Vec<PreparedPano>, source: PanoSource) -> Self {
        let (_, rx) = channel();
        let total = panos.len();
        let mut job = Self::new(rx, Arc::new(AtomicBool::new(false)), total, source);
        job.done = total;
        job.panos = panos;
        job
    }

    fn new(
        rx: Receiver<Message>,
        cancel: Arc<AtomicBool>,
        total: usize,
        source: PanoSource,
    ) -> Self {
        Self {
            rx,
            cancel,
            total,
            done: 0,
            panos: Vec::new(),
            errors: Vec::new(),
            source,
        }
    }

    /// Takes what has arrived; returns whether anything new did.
    pub fn poll(&mut self) -> bool {
        let mut any = false;
        while let Ok(m) = self.rx.try_recv() {
            any = true;
            self.done += 1;
            match m {
                Message::Ready(p) => self.panos.push(p),
                Message::Failed(e) => self.errors.push(e),
            }
        }
        any
    }

    /// Whether every panorama has arrived.
    pub fn finished(&self) -> bool {
        self.done >= self.total
    }

    /// Waits (blocking) until the job is finished; for tests and
    /// screenshots.
    pub fn wait(&mut self) {
        while !self.finished() {
            match self.rx.recv() {
                Ok(Message::Ready(p)) => {
                    self.done += 1;
                    self.panos.push(p);
                }
                Ok(Message::Failed(e)) => {
                    self.done += 1;
                    self.errors.push(e);
                }
                Err(_) => break,
            }
        }
    }

    /// The fraction done, 0..=1.
    pub fn progress(&self) -> f32 {
        if self.total == 0 {
            1.0
        } else {
            self.done as f32 / self.total as f32
        }
    }
}

impl Drop for PanoJob {
    fn drop(&mut self) {
        self.cancel.store(true, Ordering::Relaxed);
    }
}
