//! `wayglass route` and `wayglass guide`.

use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use wayglass::frame::LatLon;
use wayglass::guidance::{GuidanceOptions, Guide};
use wayglass::map::{Map, OsmId};
use wayglass::pose::read_pose_line;
use wayglass::route::io::{read_route, read_route_file, route_to_geojson, RouteFormat};
use wayglass::route::router::{route, Target};
use wayglass::route::Route;

use super::map_cmd::load_map;
use super::write_output;

#[derive(clap::Args)]
pub struct RouteArgs {
    /// The OSM extract: .osm.pbf, .osm, .osm.gz or .osm.bz2 (told by its content); default: the embedded Helsinki sample.
    #[arg(long)]
    pub osm: Option<PathBuf>,
    /// Start, LAT,LON.
    #[arg(long)]
    pub from: Option<wayglass::frame::LatLon>,
    /// Destination building by name (case- and accent-insensitive).
    #[arg(long)]
    pub to: Option<String>,
    /// Destination building by OSM id (w123, r456).
    #[arg(long)]
    pub to_id: Option<String>,
    /// Destination position, LAT,LON.
    #[arg(long)]
    pub to_point: Option<wayglass::frame::LatLon>,
    /// A given route: GPX track or route.
    #[arg(long)]
    pub gpx: Option<PathBuf>,
    /// A given route: GeoJSON LineString.
    #[arg(long)]
    pub geojson: Option<PathBuf>,
    /// A given route: an OSRM route response.
    #[arg(long)]
    pub osrm: Option<PathBuf>,
    /// The route GeoJSON to write.
    #[arg(long)]
    pub out: PathBuf,
}

/// The route a command asks for: computed or given.
pub fn make_route(
    map: &Map,
    from: Option<LatLon>,
    to: Option<&str>,
    to_id: Option<&str>,
    to_point: Option<LatLon>,
) -> Result<Route> {
    let from = from.context("give the start with --from LAT,LON")?;
    for (flag, p) in [("--from", Some(from)), ("--to-point", to_point)] {
        if let Some(p) = p {
            wayglass::session::setup::check_lat_lon(map, flag, p)?;
        }
    }
    let target = match (to, to_id, to_point) {
        (Some(n), None, None) => Target::Name(n.to_owned()),
        (None, Some(id), None) => Target::Id(id.parse::<OsmId>().map_err(anyhow::Error::msg)?),
        (None, None, Some(p)) => Target::Point(map.frame.to_enu(p)),
        (None, None, None) => {
            bail!("give the destination: --to NAME, --to-id w123 or --to-point LAT,LON")
        }
        _ => bail!("give one destination: --to, --to-id or --to-point"),
    };
    Ok(route(map, map.frame.to_enu(from), &target)?)
}

pub fn run_route(a: &RouteArgs) -> Result<()> {
    let (map, _) = load_map(a.osm.as_deref())?;
    let given: Vec<(&PathBuf, RouteFormat)> = [
        a.gpx.as_ref().map(|p| (p, RouteFormat::Gpx)),
        a.geojson.as_ref().map(|p| (p, RouteFormat::GeoJson)),
        a.osrm.as_ref().map(|p| (p, RouteFormat::Osrm)),
    ]
    .into_iter()
    .flatten()
    .collect();
    let r = match given.as_slice() {
        [] => make_route(
            &map,
            a.from,
            a.to.as_deref(),
            a.to_id.as_deref(),
            a.to_point,
        )?,
        [(path, format)] => {
            if a.from.is_some() || a.to.is_some() || a.to_id.is_some() || a.to_point.is_some() {
                bail!("a given route (--gpx, --geojson, --osrm) takes no --from or --to");
            }
            let text =
                wayglass::limits::read_text(path, wayglass::limits::MAX_ROUTE_BYTES, "a route")?;
            read_route(&text, *format, &map).with_context(|| path.display().to_string())?
        }
        _ => bail!("give one route file: --gpx, --geojson or --osrm"),
    };
    let f = route_to_geojson(&r, &map);
    write_output(&a.out, serde_json::to_string_pretty(&f)?.as_bytes())?;
    eprintln!(
        "{:.0} m, {} turns, {} intersections passed{}; wrote {}",
        r.length_m(),
        r.turns.len(),
        r.passages.len(),
        r.destination
            .as_ref()
            .and_then(|d| d.name.as_ref())
            .map(|n| format!(", to {n}"))
            .unwrap_or_default(),
        a.out.display()
    );
    for t in &r.turns {
        let names = map.intersections[t.intersection].street_names().join(" / ");
        eprintln!(
            "  at {:>5.0} m: {} ({:+.0} deg) at intersection {} ({names})",
            t.distance_m,
            t.class.words(),
            t.angle_deg,
            t.intersection
        );
    }
    Ok(())
}

pub fn run_guide(osm: Option<&Path>, route_file: &Path, poses: Option<&Path>) -> Result<()> {
    let (map, _) = load_map(osm)?;
    let r = read_route_file(route_file, &map)?;
    let mut guide = Guide::new(&map, &r, GuidanceOptions::default());
    let reader: Box<dyn BufRead> = match poses {
        Some(p) if p != Path::new("-") => {
            Box::new(std::io::BufReader::new(wayglass::limits::open_file(p)?))
        }
        _ => Box::new(std::io::BufReader::new(std::io::stdin())),
    };
    let name = poses.map_or("stdin".to_owned(), |p| p.display().to_string());
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    let lines = wayglass::limits::BoundedLines::new(reader, wayglass::limits::MAX_LINE_BYTES);
    for (i, line) in lines.enumerate() {
        let line = line
            .with_context(|| format!("{name}: cannot read line {}", i + 1))?
            .into_text()
            .map_err(|why| anyhow::anyhow!("{name}:{}: {why}", i + 1))?;
        if line.trim().is_empty() {
            continue;
        }
        let pose =
            read_pose_line(&line, &map.frame).with_context(|| format!("{name}:{}", i + 1))?;
        let g = guide.update(pose.pos_enu(), pose.heading_deg());
        let mut v = serde_json::to_value(&g)?;
        if let Some(o) = v.as_object_mut() {
            o.insert("t".into(), serde_json::json!(pose.t));
            o.insert("line".into(), serde_json::json!(i + 1));
        }
        writeln!(out, "{}", serde_json::to_string(&v)?).map_err(super::stdout_error)?;
    }
    Ok(())
}
