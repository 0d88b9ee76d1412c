//! `wayglass map info` and `wayglass map export`.

use std::path::Path;
use std::time::Instant;

use anyhow::Result;
use wayglass::map::{export, Map, MapOptions};

use super::write_output;

/// Loads a map, returning it with its load time in milliseconds.
pub fn load_map(osm: &Path) -> Result<(Map, f64)> {
    let t0 = Instant::now();
    let map = Map::load(osm, &MapOptions::default())?;
    Ok((map, t0.elapsed().as_secs_f64() * 1e3))
}

pub fn info(osm: &Path, json: bool) -> Result<()> {
    let (map, load_ms) = load_map(osm)?;
    let s = map.stats;
    let skipped = s.buildings.skipped_incomplete + s.buildings.skipped_invalid;
    let origin = map.frame.origin();
    if json {
        let v = serde_json::json!({
            "file": osm.display().to_string(),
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
            "origin": [origin.lat, origin.lon],
            "load_ms": (load_ms * 10.0).round() / 10.0,
        });
        outln!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        outln!("{}", osm.display());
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
        outln!("  footprint area: {:.0} m2", map.footprint_area_m2());
        outln!(
            "  walkable ways:  {} ({} graph nodes, {} edges)",
            s.walkable_ways,
            map.graph.nodes.len(),
            map.graph.edges.len()
        );
        outln!(
            "  intersections:  {} (from {} junction nodes)",
            map.intersections.len(),
            s.junction_nodes
        );
        if s.nodes_outside > 0 {
            outln!(
                "  dropped:        {} nodes outside the {:.0} km square around the origin (limits::MAX_MAP_EXTENT_M)",
                s.nodes_outside,
                wayglass::limits::MAX_MAP_EXTENT_M / 1000.0
            );
        }
        outln!("  origin:         {origin}");
        outln!("  load time:      {load_ms:.1} ms");
    }
    Ok(())
}

pub fn export(osm: &Path, out: &Path) -> Result<()> {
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
