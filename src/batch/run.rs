//! One shard of a plan, carried out.
//!
//! Takes a [`Plan`], a [`Store`] and a [`Shard`] (`I/N`: the tasks whose
//! place in the plan is I modulo N); gives each task's outputs in the
//! store, create-only, then its `done` record (see [`super`]). A task
//! already done is skipped; an output already there is checked to be the
//! same bytes (another worker made it) and left. A plan whose task no
//! longer matches its key, or whose inputs changed since planning, is
//! refused before any work. A task that fails is recorded and the shard
//! goes on; the shard's error is the worst of its tasks' (bad input before
//! what may pass on retry).

use std::collections::BTreeMap;
use std::time::Instant;

use serde_json::json;

use super::{
    done_key, failed_key, log_key, out_key, task_key, BatchError, Done, Input, Kind, Output, Plan,
    Task, PLAN_FORMAT,
};
use super::{noise_preset, render_walk, sensors_of};
use crate::eval::matrix::{NoisePreset, Sensors, WorldCells};
use crate::frame::LatLon;
use crate::map::Map;
use crate::render::{AdapterPreference, Renderer};
use crate::session::setup;
use crate::store::{Put, Store};

/// A shard: this worker's `index` of `count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// From 0.
    pub index: usize,
    /// One or more.
    pub count: usize,
}

impl std::str::FromStr for Shard {
    type Err = String;

    /// `"I/N"`, `0 <= I < N`.
    fn from_str(s: &str) -> Result<Self, String> {
        let bad = || format!("shard {s:?}: give I/N with 0 <= I < N, e.g. 0/4");
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count): (usize, usize) = (
            i.trim().parse().map_err(|_| bad())?,
            n.trim().parse().map_err(|_| bad())?,
        );
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }
}

impl Shard {
    /// The shard a cluster's job array gives through the environment
    /// (`get` reads a variable): Kubernetes' `JOB_COMPLETION_INDEX` with
    /// `shards` (its completions), or Slurm's `SLURM_ARRAY_TASK_ID` with
    /// `SLURM_ARRAY_TASK_COUNT` (or `shards`), counted from
    /// `SLURM_ARRAY_TASK_MIN` (0 if unset).
    pub fn from_env(
        shards: Option<usize>,
        get: impl Fn(&str) -> Option<String>,
    ) -> Result<Self, String> {
        let num = |name: &str| -> Result<Option<usize>, String> {
            get(name)
                .map(|v| {
                    v.trim()
                        .parse::<usize>()
                        .map_err(|_| format!("{name}={v:?} is not a number"))
                })
                .transpose()
        };
        if let Some(i) = num("JOB_COMPLETION_INDEX")? {
            let n = shards
                .ok_or("JOB_COMPLETION_INDEX is set: give --shards N (the Job's completions)")?;
            return format!("{i}/{n}").parse();
        }
        if let Some(id) = num("SLURM_ARRAY_TASK_ID")? {
            let n = match shards {
                Some(n) => n,
                None => num("SLURM_ARRAY_TASK_COUNT")?.ok_or(
                    "SLURM_ARRAY_TASK_ID is set but not SLURM_ARRAY_TASK_COUNT: give --shards N",
                )?,
            };
            let min = num("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
            let i = id
                .checked_sub(min)
                .ok_or("SLURM_ARRAY_TASK_ID is below SLURM_ARRAY_TASK_MIN")?;
            return format!("{i}/{n}").parse();
        }
        Err("give --shard I/N, or run under a Kubernetes Indexed Job (JOB_COMPLETION_INDEX, with --shards N) or a Slurm array (SLURM_ARRAY_TASK_ID)".into())
    }

    /// Whether the plan's `i`-th task is this shard's.
    pub fn has(self, i: usize) -> bool {
        i % self.count == self.index
    }
}

/// What a shard did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ShardReport {
    /// Tasks done now.
    pub done: usize,
    /// Tasks found done already (skipped).
    pub skipped: usize,
    /// Tasks that failed, with why.
    pub failed: Vec<(String, String)>,
    /// Outputs written, and found there already.
    pub written: usize,
    /// See `written`.
    pub already_there: usize,
}

/// Refuses a plan this wayglass cannot run as planned: another format or
/// version, or a task whose key no longer matches it (edited by hand).
pub fn verify_plan(plan: &Plan) -> Result<(), BatchError> {
    if plan.format != PLAN_FORMAT {
        return Err(BatchError::Input(format!(
            "plan format {}, this wayglass runs {PLAN_FORMAT}: plan again",
            plan.format
        )));
    }
    if plan.wayglass_version != crate::VERSION {
        return Err(BatchError::Input(format!(
            "planned by wayglass {}, this is {}: plan again",
            plan.wayglass_version,
            crate::VERSION
        )));
    }
    for (i, t) in plan.tasks.iter().enumerate() {
        let key = task_key(t.kind, &t.job, &t.inputs, &t.params);
        if key != t.key {
            return Err(BatchError::Input(format!(
                "task {i} ({}) does not match its key (it hashes to {key}): the plan was edited; plan again",
                t.key
            )));
        }
    }
    Ok(())
}

/// Refuses a task whose input files are not what was planned.
fn verify_inputs(t: &Task, hashed: &mut BTreeMap<String, String>) -> Result<(), BatchError> {
    for input in &t.inputs {
        let now = match hashed.get(&input.path) {
            Some(h) => h.clone(),
            None => {
                let h = hash_input(&input.path)?;
                hashed.insert(input.path.clone(), h.clone());
                h
            }
        };
        if now != input.sha256 {
            return Err(BatchError::Input(format!(
                "{}: changed since planning (SHA-256 {} planned, {} now): plan again",
                input.path,
                &input.sha256[..12.min(input.sha256.len())],
                &now[..12]
            )));
        }
    }
    Ok(())
}

fn hash_input(path: &str) -> Result<String, BatchError> {
    if path == super::SAMPLE_INPUT {
        return setup::map_sha256(None).map_err(|e| BatchError::Input(e.to_string()));
    }
    let bytes = crate::limits::read_file(
        std::path::Path::new(path),
        crate::limits::MAX_OSM_BYTES,
        "a task's input",
    )
    .map_err(|e| BatchError::Input(e.to_string()))?;
    Ok(setup::sha256_hex(&bytes))
}

/// What a shard keeps between its tasks: maps, renderers, hashes.
struct Worker {
    maps: BTreeMap<String, (Map, String)>,
    renderers: BTreeMap<&'static str, Renderer>,
    hashed: BTreeMap<String, String>,
}

/// A task's outputs: store keys (relative to the store) and bytes.
type Outputs = Vec<(String, Vec<u8>)>;

impl Worker {
    fn map(&mut self, osm: &Input) -> Result<(&Map, String), BatchError> {
        if !self.maps.contains_key(&osm.path) {
            let path =
                (osm.path != super::SAMPLE_INPUT).then(|| std::path::PathBuf::from(&osm.path));
            let (map, _) =
                setup::load_map(path.as_deref()).map_err(|e| BatchError::Input(e.to_string()))?;
            self.maps
                .insert(osm.path.clone(), (map, osm.sha256.clone()));
        }
        let (m, sha) = &self.maps[&osm.path];
        Ok((m, sha.clone()))
    }

    fn renderer(&mut self, adapter: &str) -> Result<Renderer, BatchError> {
        let (name, pref) = match adapter {
            "gpu" => ("gpu", AdapterPreference::Gpu),
            _ => ("cpu", AdapterPreference::Cpu),
        };
        match self.renderers.remove(name) {
            Some(r) => Ok(r),
            None => Renderer::new(pref, crate::render::text::Fonts::shipped())
                .map_err(|e| BatchError::Transient(format!("no renderer: {e}"))),
        }
    }

    fn give_back(&mut self, adapter: &str, r: Renderer) {
        self.renderers
            .insert(if adapter == "gpu" { "gpu" } else { "cpu" }, r);
    }

    fn run_task(&mut self, t: &Task) -> Result<Outputs, BatchError> {
        let osm = t
            .inputs
            .first()
            .cloned()
            .ok_or_else(|| BatchError::Input(format!("{}: no OSM input", t.key)))?;
        match t.kind {
            Kind::Prepare => self.prepare(t, &osm),
            Kind::Eval => self.eval(t, &osm),
            Kind::Render => self.render(t, &osm),
        }
    }

    fn prepare(&mut self, t: &Task, osm: &Input) -> Result<Outputs, BatchError> {
        let bad = |e: String| BatchError::Input(format!("{}: {e}", t.key));
        let p = &t.params;
        let inputs: Vec<crate::scenes::TileInput> = match p["source"].as_str() {
            Some("folders") => {
                let folders: Vec<String> =
                    serde_json::from_value(p["folders"].clone()).map_err(|e| bad(e.to_string()))?;
                let mut v = Vec::new();
                for f in folders {
                    let dir = std::path::Path::new(&f);
                    let loaded = crate::panorama::folder::read_pano_folder(
                        dir,
                        crate::panorama::folder::DepthChoice::Auto,
                    )
                    .map_err(|e| bad(e.to_string()))?;
                    // Its files' hashes as planned, checked just before
                    // ([`verify_inputs`]): not read and hashed again.
                    let inputs = t
                        .inputs
                        .iter()
                        .filter_map(|i| {
                            let path = std::path::Path::new(&i.path);
                            (path.parent() == Some(dir)).then(|| {
                                let name = path.file_name()?.to_string_lossy().into_owned();
                                Some((name, i.sha256.clone()))
                            })?
                        })
                        .collect();
                    v.push(crate::scenes::TileInput {
                        name: crate::scenes::io::folder_name(dir),
                        panorama: loaded.panorama,
                        inputs,
                    });
                }
                v
            }
            Some("synthetic") => {
                let sites: Vec<[f64; 3]> =
                    serde_json::from_value(p["sites"].clone()).map_err(|e| bad(e.to_string()))?;
                let size: [u32; 2] =
                    serde_json::from_value(p["size"].clone()).map_err(|e| bad(e.to_string()))?;
                let tile: [i64; 2] =
                    serde_json::from_value(p["tile"].clone()).map_err(|e| bad(e.to_string()))?;
                let (map, _) = self.map(osm)?;
                let scene = crate::sim::synth::SynthScene::from_map(map);
                let options = crate::sim::synth::SynthOptions {
                    size: (size[0], size[1]),
                    ..crate::sim::synth::SynthOptions::default()
                };
                sites
                    .iter()
                    .enumerate()
                    .map(|(i, [lat, lon, heading])| {
                        let pos = map.frame.to_enu(LatLon::new(*lat, *lon));
                        let synth = scene.render(&map.frame, pos, *heading, &options);
                        crate::scenes::TileInput {
                            name: format!("{}-{}_{}-{i:04}", t.job, tile[0], tile[1]),
                            panorama: synth.panorama,
                            inputs: BTreeMap::new(),
                        }
                    })
                    .collect()
            }
            other => return Err(bad(format!("unknown source {other:?}"))),
        };
        let (map, sha) = self.map(osm)?;
        let scenes = crate::scenes::prepare_tile(map, &sha, &inputs)
            .map_err(|e| bad(crate::limits::clip_message(&crate::limits::error_chain(&e))))?;
        let entries: Vec<crate::scenes::IndexEntry> = scenes
            .iter()
            .map(|s| crate::scenes::IndexEntry {
                key: s.key.clone(),
                name: s.name.clone(),
                site: s.site,
            })
            .collect();
        let mut out: Outputs = scenes.into_iter().map(|s| (s.key, s.bytes)).collect();
        out.push((out_key(&t.key, "scenes.json"), json_bytes(&entries)));
        Ok(out)
    }

    fn eval(&mut self, t: &Task, osm: &Input) -> Result<Outputs, BatchError> {
        let bad = |e: String| BatchError::Input(format!("{}: {e}", t.key));
        let p = &t.params;
        let field = |k: &str| {
            p["route"][k]
                .as_str()
                .map(str::to_owned)
                .ok_or_else(|| bad(format!("params.route.{k} is not a string")))
        };
        let (name, from, to) = (field("name")?, field("from")?, field("to")?);
        let world = match p["world"].as_str() {
            Some("ideal") => None,
            Some("realistic") => Some(crate::sim::realistic::Realism::default()),
            w => return Err(bad(format!("world {w:?}"))),
        };
        let seed = p["seed"]
            .as_u64()
            .ok_or_else(|| bad("params.seed".into()))?;
        let cells: Vec<[String; 2]> =
            serde_json::from_value(p["cells"].clone()).map_err(|e| bad(e.to_string()))?;
        let cells: Vec<(NoisePreset, Sensors)> = cells
            .iter()
            .map(|[n, s]| Ok((noise_preset(n)?, sensors_of(s)?)))
            .collect::<Result<_, String>>()
            .map_err(bad)?;
        if cells.is_empty() {
            return Err(bad("no cells".into()));
        }
        let adapter = p["adapter"].as_str().unwrap_or("cpu").to_owned();
        let mut renderer = self.renderer(&adapter)?;
        let result = (|| {
            let (map, _) = self.map(osm)?;
            let route = super::find_route(map, &from, &to).map_err(bad)?;
            let poses = crate::sim::walk::walk_poses(
                map,
                &route,
                crate::sim::walk::destination_centre(map, &route),
            );
            let rows = WorldCells {
                name: &name,
                route: &route,
                poses: &poses,
                world,
                seed,
                cells: &cells,
            }
            .evaluate(map, &mut renderer)
            .map_err(|e| bad(crate::limits::clip_message(&crate::limits::error_chain(&e))))?;
            Ok(vec![(out_key(&t.key, "rows.json"), json_bytes(&rows))])
        })();
        self.give_back(&adapter, renderer);
        result
    }

    fn render(&mut self, t: &Task, osm: &Input) -> Result<Outputs, BatchError> {
        let bad = |e: String| BatchError::Input(format!("{}: {e}", t.key));
        let p = &t.params;
        let s = |k: &str| {
            p[k].as_str()
                .map(str::to_owned)
                .ok_or_else(|| bad(format!("params.{k} is not a string")))
        };
        let (from, to, display, adapter) = (s("from")?, s("to")?, s("display")?, s("adapter")?);
        let hz = p["walk_hz"]
            .as_f64()
            .ok_or_else(|| bad("params.walk_hz".into()))?;
        let [start, end]: [usize; 2] =
            serde_json::from_value(p["frames"].clone()).map_err(|e| bad(e.to_string()))?;
        let spec = setup::FrameSpec {
            display,
            adapter: adapter.clone(),
            ..setup::FrameSpec::default()
        };
        let config = spec.config().map_err(|e| bad(e.to_string()))?;
        let renderer = self.renderer(&adapter)?;
        let (map, _) = self.map(osm)?;
        let map: &Map = map;
        let route = super::find_route(map, &from, &to).map_err(bad)?;
        let walk = render_walk(map, &route, hz).map_err(bad)?;
        if start > end || end > walk.len() {
            return Err(bad(format!(
                "frames {start}..{end} of a walk of {}",
                walk.len()
            )));
        }
        let mut session =
            crate::session::Session::with_renderer(map, &route, &[], config, renderer);
        let mut out: Outputs = Vec::new();
        let mut lines = String::new();
        // The session's smoothing warmed on the poses before the first.
        let warm = start.saturating_sub(RENDER_WARM_UP);
        let mut failed = None;
        for (i, pose) in walk.iter().enumerate().take(end).skip(warm) {
            let f = match session.frame(pose) {
                Ok(f) => f,
                Err(e) => {
                    failed = Some(BatchError::Transient(format!("{}: frame {i}: {e}", t.key)));
                    break;
                }
            };
            if i < start {
                continue;
            }
            let mut names = Vec::new();
            for (eye, img) in &f.images {
                let name = crate::session::frame_file_name(i, *eye);
                let mut png = Vec::new();
                if let Err(e) = image::DynamicImage::ImageRgba8(img.clone())
                    .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
                {
                    failed = Some(BatchError::Transient(format!("{name}: {e}")));
                }
                out.push((out_key(&t.key, &name), png));
                names.push(name);
            }
            let mut row = crate::session::frame_row(i, pose, &f, &map.frame);
            row["files"] = json!(names);
            lines.push_str(&format!("{row}\n"));
        }
        if let Some(r) = session.into_renderer() {
            self.give_back(&adapter, r);
        }
        if let Some(e) = failed {
            return Err(e);
        }
        out.push((out_key(&t.key, "frames.jsonl"), lines.into_bytes()));
        Ok(out)
    }
}

/// Poses a render task draws before its first frame, unsaved, so that the
/// session's smoothing has settled.
pub const RENDER_WARM_UP: usize = 10;

fn json_bytes<T: serde::Serialize>(v: &T) -> Vec<u8> {
    let mut b = serde_json::to_vec_pretty(v).unwrap_or_default();
    b.push(b'\n');
    b
}

/// The peak resident memory of this process so far, MiB (Linux; `None`
/// elsewhere).
pub fn peak_rss_mib() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

/// Runs `shard` of `plan` into `store`, telling `progress` each task as it
/// ends.
pub fn run_shard(
    plan: &Plan,
    store: &Store,
    shard: Shard,
    mut progress: impl FnMut(&str),
) -> Result<ShardReport, BatchError> {
    verify_plan(plan)?;
    let mine: Vec<(usize, &Task)> = plan
        .tasks
        .iter()
        .enumerate()
        .filter(|(i, _)| shard.has(*i))
        .collect();
    let mut worker = Worker {
        maps: BTreeMap::new(),
        renderers: BTreeMap::new(),
        hashed: BTreeMap::new(),
    };
    let mut report = ShardReport::default();
    let mut worst: Option<BatchError> = None;
    for (n, (i, t)) in mine.iter().enumerate() {
        if store.exists(&done_key(&t.key))? {
            report.skipped += 1;
            progress(&format!(
                "[{}/{}] task {i} {}: done already",
                n + 1,
                mine.len(),
                t.key
            ));
            continue;
        }
        let started = Instant::now();
        let result = verify_inputs(t, &mut worker.hashed).and_then(|_| {
            let outputs = worker.run_task(t)?;
            write_outputs(store, t, outputs, &mut report)
        });
        let wall_s = started.elapsed().as_secs_f64();
        let log = json!({
            "key": t.key,
            "task": i,
            "shard": format!("{}/{}", shard.index, shard.count),
            "wall_s": wall_s,
            "peak_rss_mib": peak_rss_mib(),
            "ok": result.is_ok(),
            "error": result.as_ref().err().map(|e| e.to_string()),
            "tasks_in_plan": plan.tasks.len(),
        });
        // The log is best effort: a store that refuses it refuses the
        // outputs too, and that is reported.
        let _ = store.put(&log_key(&t.key), json_bytes(&log));
        match result {
            Ok(()) => {
                report.done += 1;
                progress(&format!(
                    "[{}/{}] task {i} {}: done ({wall_s:.1} s)",
                    n + 1,
                    mine.len(),
                    t.key
                ));
            }
            Err(e) => {
                let _ = store.put(
                    &failed_key(&t.key),
                    json_bytes(
                        &json!({"key": t.key, "error": e.to_string(), "exit": e.exit_status()}),
                    ),
                );
                progress(&format!(
                    "[{}/{}] task {i} {}: failed: {e}",
                    n + 1,
                    mine.len(),
                    t.key
                ));
                report.failed.push((t.key.clone(), e.to_string()));
                worst = match (worst, e) {
                    (Some(BatchError::Input(w)), _) => Some(BatchError::Input(w)),
                    (_, e) => Some(e),
                };
            }
        }
    }
    match worst {
        Some(BatchError::Input(e)) => Err(BatchError::Input(format!(
            "{} of {} tasks failed; the first bad input: {e}",
            report.failed.len(),
            mine.len()
        ))),
        Some(BatchError::Transient(e)) => Err(BatchError::Transient(format!(
            "{} of {} tasks failed (may pass on retry): {e}",
            report.failed.len(),
            mine.len()
        ))),
        None => Ok(report),
    }
}

/// Writes a task's outputs create-only, then its `done` record.
fn write_outputs(
    store: &Store,
    t: &Task,
    outputs: Outputs,
    report: &mut ShardReport,
) -> Result<(), BatchError> {
    let mut listed = Vec::with_capacity(outputs.len());
    for (key, bytes) in outputs {
        let sha256 = setup::sha256_hex(&bytes);
        let size = bytes.len() as u64;
        match store.put_create(&key, bytes)? {
            Put::Written => report.written += 1,
            Put::AlreadyThere => {
                // Another worker's (or an earlier try's): the same bytes,
                // or the outputs are not deterministic.
                let there = store
                    .get(&key, crate::scenes::MAX_SCENE_BYTES)?
                    .unwrap_or_default();
                if setup::sha256_hex(&there) != sha256 {
                    return Err(BatchError::Transient(format!(
                        "{}: already there with other bytes than this worker made",
                        store.location(&key)
                    )));
                }
                report.already_there += 1;
            }
        }
        listed.push(Output {
            key,
            sha256,
            bytes: size,
        });
    }
    let done = Done {
        key: t.key.clone(),
        outputs: listed,
    };
    store.put_create(&done_key(&t.key), json_bytes(&done))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_from_flags_and_environments() {
        assert_eq!(
            "1/3".parse::<Shard>().unwrap(),
            Shard { index: 1, count: 3 }
        );
        for bad in ["3/3", "0/0", "1", "a/b", "-1/2"] {
            assert!(bad.parse::<Shard>().is_err(), "{bad}");
        }
        let env = |pairs: &'static [(&'static str, &'static str)]| {
            move |k: &str| {
                pairs
                    .iter()
                    .find(|(n, _)| *n == k)
                    .map(|(_, v)| v.to_string())
            }
        };
        assert_eq!(
            Shard::from_env(Some(4), env(&[("JOB_COMPLETION_INDEX", "2")])).unwrap(),
            Shard { index: 2, count: 4 }
        );
        assert!(Shard::from_env(None, env(&[("JOB_COMPLETION_INDEX", "2")]))
            .unwrap_err()
            .contains("--shards"));
        assert_eq!(
            Shard::from_env(
                None,
                env(&[
                    ("SLURM_ARRAY_TASK_ID", "5"),
                    ("SLURM_ARRAY_TASK_COUNT", "4"),
                    ("SLURM_ARRAY_TASK_MIN", "2")
                ])
            )
            .unwrap(),
            Shard { index: 3, count: 4 }
        );
        assert!(Shard::from_env(None, env(&[])).is_err());
        let s = Shard { index: 1, count: 3 };
        assert_eq!((0..7).filter(|&i| s.has(i)).collect::<Vec<_>>(), [1, 4]);
    }
}
