//! `wayglass prepare`: panorama folders prepared into a scene store.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use wayglass::scenes::io::{
    folder_name, folder_tiles, hash_folder, index_of, read_index, write_index, write_scenes,
};
use wayglass::scenes::{prepare_tile, IndexEntry, TileInput};
use wayglass::session::setup;
use wayglass::store::Store;

use super::Internal;

#[derive(clap::Args)]
pub struct PrepareArgs {
    /// The OSM extract: .osm.pbf, .osm, .osm.gz or .osm.bz2 (told by its content); default: the embedded Helsinki sample.
    #[arg(long)]
    pub osm: Option<PathBuf>,
    /// Panorama folders (or folders of pano_* folders).
    #[arg(long = "pano", required = true)]
    pub panos: Vec<PathBuf>,
    /// The scene store to write: a folder, file:///ABS/PATH or s3://BUCKET/PREFIX. Scenes go under scenes/ by the hash of what they were made from; scenes/index.json lists them (those already listed are kept).
    #[arg(long)]
    pub scenes: String,
    /// Panoramas within one square of this side are prepared together (their poses refined by the buildings they all saw), metres.
    #[arg(long, default_value_t = 100.0)]
    pub tile_m: f64,
}

pub fn run(a: &PrepareArgs) -> Result<()> {
    if !(a.tile_m.is_finite() && a.tile_m > 0.0) {
        bail!("--tile-m {} is not a length", a.tile_m);
    }
    let t0 = std::time::Instant::now();
    let (map, _) = setup::load_map(a.osm.as_deref())?;
    let map_sha = setup::map_sha256(a.osm.as_deref())?;
    let dirs = setup::pano_dirs(&a.panos)?;
    let store = Store::open(&a.scenes)?;
    // Tiles: the grid squares the panoramas' sites fall in.
    let tiles = folder_tiles(&map, dirs, a.tile_m)?;
    let mut entries = match read_index(&store) {
        Ok(index) if index.map_sha256 == map_sha && index.wayglass_version == wayglass::VERSION => {
            index.scenes
        }
        _ => Vec::new(),
    };
    let (mut written, mut there) = (0, 0);
    for (cell, tile_dirs) in &tiles {
        let mut inputs = Vec::with_capacity(tile_dirs.len());
        for d in tile_dirs {
            let loaded = wayglass::panorama::folder::read_pano_folder(
                d,
                wayglass::panorama::folder::DepthChoice::Auto,
            )?;
            let hashes = hash_folder(d).with_context(|| format!("cannot read {}", d.display()))?;
            inputs.push(TileInput {
                name: folder_name(d),
                panorama: loaded.panorama,
                inputs: hashes,
            });
        }
        let scenes = prepare_tile(&map, &map_sha, &inputs)
            .with_context(|| format!("tile {cell:?} ({} panoramas)", tile_dirs.len()))?;
        let (w, t) = write_scenes(&store, &scenes).map_err(store_error)?;
        written += w;
        there += t;
        entries.extend(scenes.iter().map(|s| IndexEntry {
            key: s.key.clone(),
            name: s.name.clone(),
            site: s.site,
        }));
        eprintln!(
            "wayglass prepare: tile {cell:?}: {} panoramas ({:.1} s)",
            scenes.len(),
            t0.elapsed().as_secs_f64()
        );
    }
    let index = index_of(&map_sha, entries);
    write_index(&store, &index).map_err(store_error)?;
    eprintln!(
        "wayglass prepare: {written} scenes written, {there} already there, {} in {} ({:.1} s)",
        index.scenes.len(),
        store.location(wayglass::scenes::INDEX_KEY),
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}

/// A store's error: one that may pass on retry is not the input's fault
/// (exit 1); the others are (exit 2).
pub fn store_error(e: wayglass::store::StoreError) -> anyhow::Error {
    if e.is_transient() {
        Internal(e.to_string()).into()
    } else {
        e.into()
    }
}
