//! Command-line parsing and dispatch. Each subcommand lives in its own file
//! and only glues library calls together.

use std::path::PathBuf;

use clap::{Parser, Subcommand};

mod map_cmd;

/// Exit status for bad input (missing or malformed files, bad arguments).
pub const EXIT_BAD_INPUT: i32 = 2;
/// Exit status for failures that are not the input's fault (an output that
/// cannot be written).
pub const EXIT_FAILURE: i32 = 1;

/// An error that is not the input's fault: exits with [`EXIT_FAILURE`].
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct Internal(pub String);

#[derive(Parser)]
#[command(
    name = "wayglass",
    version,
    about = "AR navigation overlays for smart glasses from OpenStreetMap"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Inspect or export the map model of an OSM extract.
    #[command(subcommand)]
    Map(MapCommand),
}

#[derive(Subcommand)]
enum MapCommand {
    /// Counts of buildings, walkable ways and intersections.
    Info {
        /// The OSM extract (.osm.pbf).
        #[arg(long)]
        osm: PathBuf,
        /// Print one JSON object instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Write buildings, streets and intersections as GeoJSON (WGS84).
    Export {
        /// The OSM extract (.osm.pbf).
        #[arg(long)]
        osm: PathBuf,
        /// The GeoJSON file to write.
        #[arg(long)]
        out: PathBuf,
    },
}

/// Parses the arguments, runs the command, prints errors; returns the exit
/// status.
pub fn run() -> i32 {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() { EXIT_BAD_INPUT } else { 0 };
        }
    };
    let result = match cli.command {
        Command::Map(MapCommand::Info { osm, json }) => map_cmd::info(&osm, json),
        Command::Map(MapCommand::Export { osm, out }) => map_cmd::export(&osm, &out),
    };
    match result {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("wayglass: error: {e:#}");
            if e.downcast_ref::<Internal>().is_some() {
                EXIT_FAILURE
            } else {
                EXIT_BAD_INPUT
            }
        }
    }
}

/// Writes `bytes` to `path`, as an [`Internal`] error if that fails.
pub fn write_output(path: &std::path::Path, bytes: &[u8]) -> anyhow::Result<()> {
    std::fs::write(path, bytes)
        .map_err(|e| Internal(format!("cannot write {}: {e}", path.display())).into())
}
