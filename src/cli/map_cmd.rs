//! `wayglass map info` and `wayglass map export`.

use std::path::Path;
use std::time::Instant;

use anyhow::Result;
use wayglass::map::osm_file::OsmFormat;
use wayglass::map::{export, Map};

use super::write_output;

/// Loads a map (the embedded Helsinki sample when `osm` is `None`),
/// returning it with its load time in milliseconds; says on stderr what
/// the map lacks.
pub fn load_map(osm: Option<&Path>) -> Result<(Map, f64)> {
    let (map, _, ms) = load_map_with_format(osm)?;
    Ok((map, ms))
}

/// [`load_map`], with the format the file was in.
pub fn load_map_with_format(osm: Option<&Path>) -> Result<(Map, OsmFormat, f64)> {
    let t0 = Instant::now();
    let (map, format) = wayglass::session::setup::load_map(osm)?;
    let name = osm_name(osm);
    for m in map.missing() {
        eprintln!("warning: {name} holds {m}");
    }
    Ok((map, format, t0.elapsed().as_secs_f64() * 1e3))
}

/// How a map source is named in messages and records.
pub fn osm_name(osm: Option<&Path>) -> String {
    wayglass::session::setup::osm_name(osm)
}

pub fn info(osm: Option<&Path>, json: bool) -> Result<()> {
    let (map, format, load_ms) = load_map_with_format(osm)?;
    let file = osm_name(osm);
    let missing = map.missing();
    let s = map.stats;
    let skipped = s.buildings.skipped_incomplete + s.buildings.skipped_invalid;
    let origin = map.frame.origin();
    if json {
        let v = serde_json::json!({
            "file": file,
            "format": format,
            "missing": missing,
            "buildings": map.buildings.len(),
            "buildings_from_ways": s.buildings.from_ways,
            "buildings_from_relations": s.buildings.from_relations,
            "buildings_skipped": skipped,
            "buildings_skipped_incomplete": s.buildings.skipped_incomplete,
            "buildings_skipped_invalid": s.buildings.skipped_invalid,
            "named_buildings": map.named_buildings(),
            "footprint_area_m2": (map.footprint_area_m2() * 10.0).round() / 10.0,
            "walkable_ways": s.walkable_ways,
            "street_graph_nodes": map.graph.nodes.len(),
            "street_graph_edges": map.graph.edges.len(),
            "junction_nodes": s.junction_nodes,
            "nodes_outside": s.nodes_outside,
            "intersections": map.intersections.len(),
            "road_junctions": map.road_junctions.len(),
            "origin": [origin.lat, origin.lon],
            "load_ms": (load_ms * 10.0).round() / 10.0,
        });
        outln!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        outln!("{file} ({format})");
        outln!(
            "  buildings:      {} ({} from ways, {} from relations, {} skipped: {} incomplete, {} invalid)",
            map.buildings.len(),
            s.buildings.from_ways,
            s.buildings.from_relations,
            skipped,
            s.buildings.skipped_incomplete,
            s.buildings.skipped_invalid
        );
        outln!("  named:          {}", map.named_buildings());
        outln!("  footprint area: {:.0} m2", map.footprint_area_m2() + 0.0);
        outln!(
            "  walkable ways:  {} ({} graph nodes, {} edges)",
            s.walkable_ways,
            map.graph.nodes.len(),
            map.graph.edges.len()
        );
        outln!(
            "  intersections:  {} (from {} junction nodes), and {} road junctions no walker turns at",
            map.intersections.len(),
            s.junction_nodes,
            map.road_junctions.len()
        );
        if s.nodes_outside > 0 {
            outln!(
                "  dropped:        {} nodes outside the {:.0} km square around the origin (limits::MAX_MAP_EXTENT_M)",
                s.nodes_outside,
                wayglass::limits::MAX_MAP_EXTENT_M / 1000.0
            );
        }
        for m in &missing {
            outln!("  missing:        {m}");
        }
        outln!("  origin:         {origin}");
        outln!("  load time:      {load_ms:.1} ms");
    }
    Ok(())
}

pub fn export(osm: Option<&Path>, out: &Path) -> Result<()> {
    let (map, _) = load_map(osm)?;
    let fc = export::map_to_geojson(&map);
    let text = serde_json::to_string(&fc)?;
    write_output(out, text.as_bytes())?;
    eprintln!(
        "wrote {} features ({} buildings, {} streets, {} intersections) to {}",
        fc.features.len(),
        map.buildings.len(),
        map.streets.len(),
        map.intersections.len(),
        out.display()
    );
    Ok(())
}
