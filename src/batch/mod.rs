//! Batch work for a cluster: a manifest of jobs planned into tasks, each
//! task run by whichever worker gets its shard, outputs kept in a store.
//!
//! Takes a manifest ([`manifest::Manifest`], TOML: `prepare`, `eval` and
//! `render` jobs); gives a [`Plan`] (JSON: its tasks, each with `kind`,
//! `inputs` with their SHA-256, `params` and a `key` that is `kind/` and
//! the hash of the rest), which [`run::run_shard`] carries out one shard at
//! a time and [`reduce`] sums up. Nothing here schedules: Ray
//! (`scripts/batch_ray.py`), a Kubernetes Indexed Job or a Slurm array
//! runs `wayglass batch run --shard I/N` as many times as it likes.
//!
//! In the store ([`crate::store::Store`]):
//!
//! - `out/<key>/...`: a task's outputs, and `scenes/<hash>.wgscene` the
//!   scenes a `prepare` task made (content-addressed, shared by any task
//!   or command that makes the same one), all written create-only;
//! - `done/<key>.json`: the task's outputs with their SHA-256, written
//!   last, create-only: a task is done when it is there;
//! - `failed/<key>.json`: why its last try failed;
//! - `logs/<key>.json`: its timings and memory (the one thing that
//!   differs from run to run, kept apart from the outputs);
//! - `reduce/<job>/...` and `scenes/index.json`: what `batch reduce`
//!   makes of them.
//!
//! Outputs depend on the plan alone: the same plan gives the same bytes
//! under any engine and any number of shards (the frames are drawn on the
//! CPU's rasteriser unless the manifest says otherwise).

pub mod manifest;
pub mod plan;
pub mod reduce;
pub mod run;

use serde::{Deserialize, Serialize};

use crate::eval::matrix::{NoisePreset, Sensors};
use crate::frame::LatLon;
use crate::map::Map;
use crate::route::router::{route, Target};

/// The plan file's format version.
pub const PLAN_FORMAT: u32 = 1;

/// What a task does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Kind {
    /// Panoramas (read or made) prepared into scenes.
    Prepare,
    /// One route, world and seed evaluated under noise and sensor sets.
    Eval,
    /// A walk's preview frames.
    Render,
}

impl Kind {
    /// Its name (as in keys and manifests).
    pub fn name(self) -> &'static str {
        match self {
            Kind::Prepare => "prepare",
            Kind::Eval => "eval",
            Kind::Render => "render",
        }
    }

    /// Every kind.
    pub const ALL: [Kind; 3] = [Kind::Prepare, Kind::Eval, Kind::Render];
}

/// A file a task reads, with its SHA-256 at planning.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Input {
    /// Its path (absolute), or `<sample>` for the embedded Helsinki
    /// extract.
    pub path: String,
    /// SHA-256 (hex) of its bytes.
    pub sha256: String,
}

/// One task of a plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Task {
    /// What it does.
    pub kind: Kind,
    /// The manifest's job it belongs to.
    pub job: String,
    /// The files it reads.
    pub inputs: Vec<Input>,
    /// What it does with them (by kind: see [`run`]).
    pub params: serde_json::Value,
    /// `kind/hash`: the hash of the rest ([`task_key`]).
    pub key: String,
}

/// A plan: the tasks of a manifest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Plan {
    /// [`PLAN_FORMAT`].
    pub format: u32,
    /// The wayglass that planned it (a worker of another version refuses
    /// it: its outputs would differ).
    pub wayglass_version: String,
    /// The manifest it was planned from, and its SHA-256.
    pub manifest: Input,
    /// The store its shards write to (a worker may be given another).
    pub store: String,
    /// The tasks, in the order planned.
    pub tasks: Vec<Task>,
}

/// The key of a task made of these parts: its kind's name, `/`, and the
/// first 32 hex digits of the SHA-256 of the canonical JSON (keys sorted,
/// no spaces) of its kind, job, inputs, parameters and wayglass's version.
pub fn task_key(kind: Kind, job: &str, inputs: &[Input], params: &serde_json::Value) -> String {
    let rest = serde_json::json!({
        "kind": kind,
        "job": job,
        "inputs": inputs,
        "params": params,
        "wayglass_version": crate::VERSION,
    });
    let bytes = serde_json::to_vec(&rest).unwrap_or_default();
    let hash = crate::session::setup::sha256_hex(&bytes);
    format!("{}/{}", kind.name(), &hash[..32])
}

/// Why batch work stopped, and whether trying again may help.
#[derive(Debug, thiserror::Error)]
pub enum BatchError {
    /// The caller's input: a manifest, plan or file that is wrong. Not
    /// retried (exit 2).
    #[error("{0}")]
    Input(String),
    /// What may pass on retry: the store, the disk, a worker's resources
    /// (exit 1).
    #[error("{0}")]
    Transient(String),
}

impl BatchError {
    /// The command's exit status for it: 2 for bad input, 1 otherwise.
    pub fn exit_status(&self) -> i32 {
        match self {
            BatchError::Input(_) => 2,
            BatchError::Transient(_) => 1,
        }
    }
}

impl From<crate::store::StoreError> for BatchError {
    fn from(e: crate::store::StoreError) -> Self {
        if e.is_transient() {
            BatchError::Transient(e.to_string())
        } else {
            BatchError::Input(e.to_string())
        }
    }
}

/// Where a task's outputs, its record and its log go.
pub fn done_key(task_key: &str) -> String {
    format!("done/{task_key}.json")
}

/// Where a task's last failure is recorded.
pub fn failed_key(task_key: &str) -> String {
    format!("failed/{task_key}.json")
}

/// Where a task's log goes.
pub fn log_key(task_key: &str) -> String {
    format!("logs/{task_key}.json")
}

/// Where a task's output `name` goes.
pub fn out_key(task_key: &str, name: &str) -> String {
    format!("out/{task_key}/{name}")
}

/// What a finished task made: written last, at [`done_key`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Done {
    /// The task's key.
    pub key: String,
    /// Each output's store key with its SHA-256 and size.
    pub outputs: Vec<Output>,
}

/// One output of a task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Output {
    /// Its key in the store.
    pub key: String,
    /// SHA-256 (hex) of its bytes.
    pub sha256: String,
    /// Its size, bytes.
    pub bytes: u64,
}

/// The embedded sample's name among a task's inputs.
pub const SAMPLE_INPUT: &str = "<sample>";

/// A destination as a manifest writes it: a building's name, `id:OSMID`,
/// or `"LAT,LON"`.
pub fn parse_target(map: &Map, s: &str) -> Result<Target, String> {
    if let Some(id) = s.strip_prefix("id:") {
        return Ok(Target::Id(id.parse()?));
    }
    if let Ok(ll) = s.parse::<LatLon>() {
        return Ok(Target::Point(map.frame.to_enu(ll)));
    }
    Ok(Target::Name(s.to_owned()))
}

/// The route from `from` (`"LAT,LON"`) to `to`, refused with why.
pub fn find_route(map: &Map, from: &str, to: &str) -> Result<crate::route::Route, String> {
    let ll: LatLon = from.parse().map_err(|e| format!("from {from:?}: {e}"))?;
    let target = parse_target(map, to)?;
    route(map, map.frame.to_enu(ll), &target).map_err(|e| format!("{from} -> {to}: {e}"))
}

/// A noise preset by its name in tables.
pub fn noise_preset(s: &str) -> Result<NoisePreset, String> {
    [NoisePreset::Imago, NoisePreset::ImagoRealistic]
        .into_iter()
        .find(|n| n.name() == s)
        .ok_or_else(|| format!("noise {s:?}: imago or imago-realistic"))
}

/// A sensor set by its name in tables.
pub fn sensors_of(s: &str) -> Result<Sensors, String> {
    [Sensors::Fixes, Sensors::Tracking, Sensors::Camera]
        .into_iter()
        .find(|n| n.name() == s)
        .ok_or_else(|| format!("sensors {s:?}: fixes, +tracking or +camera"))
}

/// A render job's walk: as a person walks the route, `hz` poses a second.
pub fn render_walk(
    map: &Map,
    route: &crate::route::Route,
    hz: f64,
) -> Result<Vec<crate::pose::Pose>, String> {
    let options = crate::sim::walk::WalkOptions {
        rate_hz: hz,
        ..crate::sim::walk::WalkOptions::default()
    };
    options.validate()?;
    let centre = crate::sim::walk::destination_centre(map, route);
    Ok(
        crate::sim::walk::walk_poses_with(map, route, centre, &options)
            .into_iter()
            .map(|(p, _)| p)
            .collect(),
    )
}
