//! A plan's outputs summed up, and where its tasks stand.
//!
//! Takes a [`Plan`] and the [`Store`] its shards wrote to; gives per `eval`
//! job the matrix's rows (`reduce/<job>/matrix.json`) and table
//! (`reduce/<job>/matrix.txt`, [`crate::eval::matrix::matrix_table`]), per
//! `render` job its frames' records in walk order
//! (`reduce/<job>/frames.jsonl`), and for the `prepare` jobs the scene
//! index `--scenes` loads (`scenes/index.json`); and [`status`]: done,
//! pending and failed per kind.

use std::collections::BTreeMap;

use super::{done_key, failed_key, out_key, BatchError, Done, Kind, Plan, Task};
use crate::eval::matrix::{matrix_table, MatrixRow};
use crate::store::Store;

/// Largest record or summary read back, bytes.
const MAX_RECORD_BYTES: u64 = 256 * 1024 * 1024;

/// Where the tasks of one kind stand.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct KindStatus {
    /// Done (their `done` record is in the store).
    pub done: usize,
    /// Not done, and not failed on their last try.
    pub pending: usize,
    /// Not done, and failed on their last try.
    pub failed: usize,
}

/// Where a plan's tasks stand, per kind, with the failed tasks' errors.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct Status {
    /// Per kind (by name).
    pub kinds: BTreeMap<&'static str, KindStatus>,
    /// Each failed task's key and error.
    pub failed: Vec<(String, String)>,
}

impl Status {
    /// Whether every task is done.
    pub fn all_done(&self) -> bool {
        self.kinds.values().all(|k| k.pending == 0 && k.failed == 0)
    }
}

/// Where `plan`'s tasks stand in `store`.
pub fn status(plan: &Plan, store: &Store) -> Result<Status, BatchError> {
    let done: std::collections::BTreeSet<String> = store.list("done")?.into_iter().collect();
    let failed: std::collections::BTreeSet<String> = store.list("failed")?.into_iter().collect();
    let mut s = Status::default();
    for k in Kind::ALL {
        if plan.tasks.iter().any(|t| t.kind == k) {
            s.kinds.insert(k.name(), KindStatus::default());
        }
    }
    for t in &plan.tasks {
        let entry = s.kinds.entry(t.kind.name()).or_default();
        if done.contains(&done_key(&t.key)) {
            entry.done += 1;
        } else if failed.contains(&failed_key(&t.key)) {
            entry.failed += 1;
            let why = store
                .get(&failed_key(&t.key), MAX_RECORD_BYTES)?
                .and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok())
                .and_then(|v| v["error"].as_str().map(str::to_owned))
                .unwrap_or_default();
            s.failed.push((t.key.clone(), why));
        } else {
            entry.pending += 1;
        }
    }
    Ok(s)
}

/// The `done` record of each of `tasks`; refused where one is not done.
fn done_records(tasks: &[&Task], store: &Store) -> Result<Vec<Done>, BatchError> {
    let mut out = Vec::with_capacity(tasks.len());
    let mut missing = Vec::new();
    for t in tasks {
        match store.get(&done_key(&t.key), MAX_RECORD_BYTES)? {
            Some(b) => out.push(serde_json::from_slice(&b).map_err(|e| {
                BatchError::Input(format!("{}: {e}", store.location(&done_key(&t.key))))
            })?),
            None => missing.push(t.key.clone()),
        }
    }
    if !missing.is_empty() {
        return Err(BatchError::Transient(format!(
            "{} tasks are not done (the first: {}): run their shards, then reduce",
            missing.len(),
            missing[0]
        )));
    }
    Ok(out)
}

fn get(store: &Store, key: &str) -> Result<Vec<u8>, BatchError> {
    store.get(key, MAX_RECORD_BYTES)?.ok_or_else(|| {
        BatchError::Transient(format!(
            "{}: a done task's output is missing",
            store.location(key)
        ))
    })
}

/// What [`reduce`] wrote.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Reduced {
    /// Keys written.
    pub written: Vec<String>,
    /// Each eval job's table.
    pub tables: Vec<(String, String)>,
}

/// Sums `plan`'s outputs up in `store` (see the module's doc). Every task
/// must be done.
pub fn reduce(plan: &Plan, store: &Store) -> Result<Reduced, BatchError> {
    super::run::verify_plan(plan)?;
    let mut jobs: Vec<(&str, Kind)> = Vec::new();
    for t in &plan.tasks {
        if !jobs.iter().any(|(j, _)| *j == t.job) {
            jobs.push((&t.job, t.kind));
        }
    }
    let mut out = Reduced::default();
    let mut scene_entries = Vec::new();
    let mut scene_map: Option<String> = None;
    for (job, kind) in jobs {
        let tasks: Vec<&Task> = plan.tasks.iter().filter(|t| t.job == job).collect();
        done_records(&tasks, store)?;
        match kind {
            Kind::Eval => {
                let mut rows: Vec<MatrixRow> = Vec::new();
                for t in &tasks {
                    let key = out_key(&t.key, "rows.json");
                    let part: Vec<MatrixRow> = serde_json::from_slice(&get(store, &key)?)
                        .map_err(|e| BatchError::Input(format!("{}: {e}", store.location(&key))))?;
                    rows.extend(part);
                }
                let table = matrix_table(&rows);
                let (jk, tk) = (
                    format!("reduce/{job}/matrix.json"),
                    format!("reduce/{job}/matrix.txt"),
                );
                let mut json = serde_json::to_vec_pretty(&rows).unwrap_or_default();
                json.push(b'\n');
                store.put(&jk, json)?;
                store.put(&tk, table.clone().into_bytes())?;
                out.written.extend([jk, tk]);
                out.tables.push((job.to_owned(), table));
            }
            Kind::Render => {
                let mut lines = Vec::new();
                for t in &tasks {
                    lines.extend(get(store, &out_key(&t.key, "frames.jsonl"))?);
                }
                let k = format!("reduce/{job}/frames.jsonl");
                store.put(&k, lines)?;
                out.written.push(k);
            }
            Kind::Prepare => {
                for t in &tasks {
                    let sha = t
                        .inputs
                        .first()
                        .map(|i| i.sha256.clone())
                        .unwrap_or_default();
                    match &scene_map {
                        Some(m) if *m != sha => {
                            return Err(BatchError::Input(
                                "prepare jobs for two maps write one scene index: give them stores of their own".into(),
                            ))
                        }
                        _ => scene_map = Some(sha),
                    }
                    let key = out_key(&t.key, "scenes.json");
                    let part: Vec<crate::scenes::IndexEntry> =
                        serde_json::from_slice(&get(store, &key)?).map_err(|e| {
                            BatchError::Input(format!("{}: {e}", store.location(&key)))
                        })?;
                    scene_entries.extend(part);
                }
            }
        }
    }
    if let Some(sha) = scene_map {
        let index = crate::scenes::io::index_of(&sha, scene_entries);
        crate::scenes::io::write_index(store, &index)?;
        out.written.push(crate::scenes::INDEX_KEY.to_owned());
    }
    Ok(out)
}
