//! The Helsinki sample, embedded in the library (and so in every binary):
//! central Helsinki from OpenStreetMap (`osm_samples/helsinki-center.osm.pbf`,
//! © OpenStreetMap contributors, ODbL 1.0; see `osm_samples/README.md`).
//!
//! Gives its bytes and its map, so that `wayglass demo` and any command
//! whose `--osm` is left out run from an installed binary with no files
//! beside it.

use super::{osm_file, Map, MapError, MapOptions};

/// The name the sample goes by in messages and records.
pub const SAMPLE_NAME: &str = "helsinki-center.osm.pbf (embedded sample)";

/// The sample's bytes (OSM PBF).
pub const HELSINKI_PBF: &[u8] = include_bytes!("../../osm_samples/helsinki-center.osm.pbf");

/// The sample's map.
///
/// ```
/// let map = wayglass::map::sample::helsinki(&Default::default()).unwrap();
/// assert!(map.building_by_name("Ateneum").is_ok());
/// ```
pub fn helsinki(options: &MapOptions) -> Result<Map, MapError> {
    let (data, _) = osm_file::parse_osm(HELSINKI_PBF)?;
    Map::build(&data, options, SAMPLE_NAME)
}
