//! Scenes in a store: written with their index, read back near a route,
//! and a [`PanoramaSource`] that hands the feed prepared panoramas.
//!
//! Takes a [`Store`] holding an index at [`super::INDEX_KEY`] (written by
//! `wayglass prepare` or `wayglass batch reduce`) and the map loading it;
//! gives [`PreparedPano`]s, each checked against the map
//! ([`super::SceneFile::check`]). This is an edge: it reads and writes
//! the store, and hashes panorama folders' files.

use glam::DVec2;

use std::collections::BTreeMap;
use std::path::Path;

use super::{
    decode, Expected, IndexEntry, SceneFileError, SceneIndex, TileScene, FORMAT_VERSION, INDEX_KEY,
    MAX_SCENE_BYTES,
};
use crate::map::Map;
use crate::session::feed::PanoramaSource;
use crate::session::PreparedPano;
use crate::store::{Put, Store, StoreError};

/// Largest index read, bytes.
pub const MAX_INDEX_BYTES: u64 = 256 * 1024 * 1024;

/// Why a store's scenes cannot be loaded.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    /// The store could not be read.
    #[error(transparent)]
    Store(#[from] StoreError),
    /// The store has no index.
    #[error("{0}: no scene index; write one with wayglass prepare or wayglass batch reduce")]
    NoIndex(String),
    /// The index is not an index.
    #[error("{key}: not a scene index: {why}")]
    Index {
        /// The index's URL.
        key: String,
        /// Why.
        why: String,
    },
    /// A scene the index names is not there.
    #[error("{0}: named by the scene index but not in the store")]
    Missing(String),
    /// A scene file cannot be used.
    #[error(transparent)]
    Scene(#[from] SceneFileError),
}

/// The index of `store`.
pub fn read_index(store: &Store) -> Result<SceneIndex, LoadError> {
    let bytes = store
        .get(INDEX_KEY, MAX_INDEX_BYTES)?
        .ok_or_else(|| LoadError::NoIndex(store.location(INDEX_KEY)))?;
    serde_json::from_slice(&bytes).map_err(|e| LoadError::Index {
        key: store.location(INDEX_KEY),
        why: crate::limits::clip_message(&e.to_string()),
    })
}

/// What a map expects of the scenes it loads: this wayglass, and the map's
/// bytes' SHA-256.
pub fn expected_for(map_sha256: &str) -> Expected {
    Expected {
        wayglass_version: crate::VERSION.to_owned(),
        map_sha256: map_sha256.to_owned(),
    }
}

/// Reads and checks the scene at `key`.
pub fn load_scene(
    store: &Store,
    key: &str,
    map: &Map,
    expected: &Expected,
) -> Result<PreparedPano, LoadError> {
    let location = store.location(key);
    let bytes = store
        .get(key, MAX_SCENE_BYTES)?
        .ok_or_else(|| LoadError::Missing(location.clone()))?;
    let scene = decode(&bytes, &location)?;
    scene.check(
        expected,
        map.buildings.len(),
        map.intersections.len(),
        &location,
    )?;
    Ok(scene.prepared)
}

/// The scenes of `store` prepared for `map` standing within `radius_m` of
/// the polyline `near_enu` (a route's points; empty: every scene), in the
/// index's order.
pub fn load_near(
    store: &Store,
    map: &Map,
    map_sha256: &str,
    near_enu: &[DVec2],
    radius_m: f64,
) -> Result<Vec<PreparedPano>, LoadError> {
    let index = read_index(store)?;
    check_index(&index, store, map_sha256)?;
    let expected = expected_for(map_sha256);
    let mut out = Vec::new();
    for e in &index.scenes {
        let site = map.frame.to_enu(e.site);
        if !near_enu.is_empty() && distance_to_polyline(site, near_enu) > radius_m {
            continue;
        }
        out.push(load_scene(store, &e.key, map, &expected)?);
    }
    Ok(out)
}

fn check_index(index: &SceneIndex, store: &Store, map_sha256: &str) -> Result<(), LoadError> {
    let stale = |why: String| {
        LoadError::Scene(SceneFileError::Stale {
            file: store.location(INDEX_KEY),
            why,
        })
    };
    if index.format_version != super::FORMAT_VERSION {
        return Err(stale(format!(
            "scenes of format version {}, this wayglass reads {}",
            index.format_version,
            super::FORMAT_VERSION
        )));
    }
    if index.wayglass_version != crate::VERSION {
        return Err(stale(format!(
            "made by wayglass {}, this is {}",
            index.wayglass_version,
            crate::VERSION
        )));
    }
    if index.map_sha256 != map_sha256 {
        return Err(stale("made for another map".into()));
    }
    Ok(())
}

/// Distance from `p` to the polyline `line` (a point, or more), metres.
fn distance_to_polyline(p: DVec2, line: &[DVec2]) -> f64 {
    use geo::{Distance, Euclidean};
    let point = geo::Point::new(p.x, p.y);
    match line {
        [only] => p.distance(*only),
        _ => Euclidean.distance(
            &point,
            &geo::LineString::from(line.iter().map(|q| (q.x, q.y)).collect::<Vec<_>>()),
        ),
    }
}

/// A store's scenes as the feed's source: where each stands is read from
/// the index at the start, each scene when the feed wants it
/// ([`PanoramaSource::load_prepared`]), already refined in its tile.
pub struct StoreSource<'m> {
    store: Store,
    map: &'m Map,
    expected: Expected,
    keys: Vec<String>,
    sites: Vec<DVec2>,
}

impl<'m> StoreSource<'m> {
    /// The scenes `store`'s index lists, on `map`.
    pub fn new(store: Store, map: &'m Map, map_sha256: &str) -> Result<Self, LoadError> {
        let index = read_index(&store)?;
        check_index(&index, &store, map_sha256)?;
        Ok(Self {
            keys: index.scenes.iter().map(|e| e.key.clone()).collect(),
            sites: index
                .scenes
                .iter()
                .map(|e| map.frame.to_enu(e.site))
                .collect(),
            store,
            map,
            expected: expected_for(map_sha256),
        })
    }
}

impl PanoramaSource for StoreSource<'_> {
    fn len(&self) -> usize {
        self.keys.len()
    }

    fn site_enu(&self, i: usize) -> DVec2 {
        self.sites.get(i).copied().unwrap_or(DVec2::NAN)
    }

    fn load(&self, _: usize) -> Result<crate::panorama::Panorama, String> {
        Err("a store of prepared scenes holds no panorama images".into())
    }

    fn load_prepared(&self, i: usize) -> Option<Result<PreparedPano, String>> {
        let key = self.keys.get(i)?;
        Some(load_scene(&self.store, key, self.map, &self.expected).map_err(|e| e.to_string()))
    }
}

/// Panorama folders grouped by the tile their `pano.json` puts them in
/// ([`super::tile_of`]), tiles in order, folders in the order given.
pub fn folder_tiles(
    map: &Map,
    dirs: Vec<std::path::PathBuf>,
    tile_m: f64,
) -> Result<BTreeMap<(i64, i64), Vec<std::path::PathBuf>>, crate::panorama::folder::FolderError> {
    let mut tiles: BTreeMap<(i64, i64), Vec<std::path::PathBuf>> = BTreeMap::new();
    for d in dirs {
        let meta = crate::panorama::folder::read_meta(&d)?;
        let site = map
            .frame
            .to_enu(crate::frame::LatLon::new(meta.lat, meta.lon));
        tiles
            .entry(super::tile_of(site, tile_m))
            .or_default()
            .push(d);
    }
    Ok(tiles)
}

/// A panorama folder's name, as its scene is named.
pub fn folder_name(dir: &Path) -> String {
    dir.file_name().map_or_else(
        || dir.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    )
}

/// Each file of a panorama folder (by name, sorted) with its SHA-256:
/// the inputs a scene made from it records. Subfolders are left out.
pub fn hash_folder(dir: &Path) -> Result<BTreeMap<String, String>, std::io::Error> {
    let mut out = BTreeMap::new();
    for e in std::fs::read_dir(dir)? {
        let e = e?;
        if !e.file_type()?.is_file() {
            continue;
        }
        let path = e.path();
        let bytes =
            crate::limits::read_file(&path, crate::limits::MAX_IMAGE_BYTES, "a panorama file")
                .map_err(|e| std::io::Error::other(e.to_string()))?;
        out.insert(
            e.file_name().to_string_lossy().into_owned(),
            super::sha256_hex(&bytes),
        );
    }
    Ok(out)
}

/// Writes each scene under its key, create-only: a scene already there
/// (the same content, by its content-addressed key) is left as it is.
/// Gives how many were written and how many were there.
pub fn write_scenes(store: &Store, scenes: &[TileScene]) -> Result<(usize, usize), StoreError> {
    let (mut written, mut there) = (0, 0);
    for s in scenes {
        match store.put_create(&s.key, s.bytes.clone())? {
            Put::Written => written += 1,
            Put::AlreadyThere => there += 1,
        }
    }
    Ok((written, there))
}

/// The index of `entries`, sorted by name (a folder's, as `--pano` reads
/// folders in name order) then key, one entry per key.
pub fn index_of(map_sha256: &str, mut entries: Vec<IndexEntry>) -> SceneIndex {
    entries.sort_by(|a, b| (&a.name, &a.key).cmp(&(&b.name, &b.key)));
    let mut seen = std::collections::BTreeSet::new();
    entries.retain(|e| seen.insert(e.key.clone()));
    SceneIndex {
        format_version: FORMAT_VERSION,
        wayglass_version: crate::VERSION.to_owned(),
        map_sha256: map_sha256.to_owned(),
        scenes: entries,
    }
}

/// Writes `index` at [`INDEX_KEY`], over the one there.
pub fn write_index(store: &Store, index: &SceneIndex) -> Result<(), StoreError> {
    let mut bytes = serde_json::to_vec_pretty(index).unwrap_or_default();
    bytes.push(b'\n');
    store.put(INDEX_KEY, bytes)
}
