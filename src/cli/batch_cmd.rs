//! `wayglass batch plan|run|reduce|status`.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::Subcommand;
use wayglass::batch::run::Shard;
use wayglass::batch::{BatchError, Plan};
use wayglass::store::Store;

use super::Internal;

#[derive(Subcommand)]
pub enum BatchCommand {
    /// Plan a manifest (TOML) of prepare, eval and render jobs into tasks (JSON).
    Plan {
        /// The manifest.
        manifest: PathBuf,
        /// The store the plan's shards will write to (a folder, file:///ABS/PATH or s3://BUCKET/PREFIX): opened now, so that an unreachable one fails here.
        #[arg(long)]
        store: String,
        /// The plan to write; it records the store.
        #[arg(long)]
        out: PathBuf,
    },
    /// Run one shard of a plan: its tasks not yet done in the store.
    Run {
        /// The plan.
        plan: PathBuf,
        /// This worker's shard, I/N (from 0). Without it: JOB_COMPLETION_INDEX with --shards N, or SLURM_ARRAY_TASK_ID with SLURM_ARRAY_TASK_COUNT.
        #[arg(long)]
        shard: Option<String>,
        /// The number of shards, with JOB_COMPLETION_INDEX (or SLURM_ARRAY_TASK_ID).
        #[arg(long, conflicts_with = "shard")]
        shards: Option<usize>,
        /// The store, in place of the plan's.
        #[arg(long)]
        store: Option<String>,
    },
    /// Sum a finished plan up: each eval job's matrix (reduce/JOB/matrix.json and .txt), each render job's records, and the scene index of its prepare jobs (scenes/index.json).
    Reduce {
        /// The plan.
        plan: PathBuf,
        /// The store, in place of the plan's.
        #[arg(long)]
        store: Option<String>,
    },
    /// Say how many tasks are done, pending and failed, per kind.
    Status {
        /// The plan.
        plan: PathBuf,
        /// The store, in place of the plan's.
        #[arg(long)]
        store: Option<String>,
        /// One JSON object instead of text.
        #[arg(long)]
        json: bool,
    },
}

/// A batch error as the command's: exit 2 for bad input, 1 for what may
/// pass on retry.
fn batch_error(e: BatchError) -> anyhow::Error {
    match e {
        BatchError::Input(m) => anyhow::anyhow!(m),
        BatchError::Transient(m) => Internal(m).into(),
    }
}

fn read_plan(path: &Path) -> Result<Plan> {
    let text = wayglass::limits::read_text(path, 1024 * 1024 * 1024, "a plan")?;
    serde_json::from_str(&text).with_context(|| {
        format!(
            "{}: not a wayglass batch plan (write one with wayglass batch plan)",
            path.display()
        )
    })
}

fn open_store(url: &str) -> Result<Store> {
    Store::open(url).map_err(|e| batch_error(e.into()))
}

pub fn run(c: &BatchCommand) -> Result<()> {
    match c {
        BatchCommand::Plan {
            manifest,
            store,
            out,
        } => {
            let t0 = std::time::Instant::now();
            let bytes = wayglass::limits::read_file(manifest, 64 * 1024 * 1024, "a manifest")?;
            let text = String::from_utf8(bytes.clone())
                .map_err(|_| anyhow::anyhow!("{}: not UTF-8", manifest.display()))?;
            let base = manifest.parent().unwrap_or(Path::new("."));
            let m = wayglass::batch::manifest::parse(&text, base, &manifest.display().to_string())
                .map_err(anyhow::Error::msg)?;
            let s = open_store(store)?;
            let plan = wayglass::batch::plan::plan(&m, manifest, &bytes, s.url(), |msg| {
                eprintln!("wayglass batch plan: {msg}")
            })
            .map_err(batch_error)?;
            let n = plan.tasks.len();
            let mut json = serde_json::to_vec(&plan)?;
            json.push(b'\n');
            super::write_output(out, &json)?;
            eprintln!(
                "wayglass batch plan: {n} tasks, {} bytes, to {} ({:.2} s)",
                json.len(),
                out.display(),
                t0.elapsed().as_secs_f64()
            );
            Ok(())
        }
        BatchCommand::Run {
            plan,
            shard,
            shards,
            store,
        } => {
            let shard: Shard = match shard {
                Some(s) => s.parse().map_err(anyhow::Error::msg)?,
                None => Shard::from_env(*shards, |k| std::env::var(k).ok())
                    .map_err(anyhow::Error::msg)?,
            };
            let f = read_plan(plan)?;
            let s = open_store(store.as_deref().unwrap_or(&f.store))?;
            let t0 = std::time::Instant::now();
            let r = wayglass::batch::run::run_shard(&f, &s, shard, |msg| {
                eprintln!("wayglass batch run {}/{}: {msg}", shard.index, shard.count)
            })
            .map_err(batch_error)?;
            eprintln!(
                "wayglass batch run {}/{}: {} done, {} done already, {} outputs written, {} there already ({:.1} s)",
                shard.index,
                shard.count,
                r.done,
                r.skipped,
                r.written,
                r.already_there,
                t0.elapsed().as_secs_f64()
            );
            Ok(())
        }
        BatchCommand::Reduce { plan, store } => {
            let f = read_plan(plan)?;
            let s = open_store(store.as_deref().unwrap_or(&f.store))?;
            let r = wayglass::batch::reduce::reduce(&f, &s).map_err(batch_error)?;
            for (job, table) in &r.tables {
                outln!("{job}:\n{table}");
            }
            for k in &r.written {
                eprintln!("wayglass batch reduce: wrote {}", s.location(k));
            }
            Ok(())
        }
        BatchCommand::Status { plan, store, json } => {
            let f = read_plan(plan)?;
            let s = open_store(store.as_deref().unwrap_or(&f.store))?;
            let st = wayglass::batch::reduce::status(&f, &s).map_err(batch_error)?;
            if *json {
                outln!("{}", serde_json::to_string(&st)?);
            } else {
                outln!(
                    "{:<8} {:>6} {:>8} {:>7}",
                    "kind",
                    "done",
                    "pending",
                    "failed"
                );
                for (k, v) in &st.kinds {
                    outln!("{k:<8} {:>6} {:>8} {:>7}", v.done, v.pending, v.failed);
                }
                for (key, why) in &st.failed {
                    outln!("failed {key}: {why}");
                }
            }
            Ok(())
        }
    }
}
