//! A manifest planned into tasks.
//!
//! Takes a [`Manifest`] (and the files it names); gives a [`Plan`]: a
//! `prepare` task per tile of panoramas, an `eval` task per route, world
//! and seed (its noise and sensor sets evaluated together, as they share
//! the world), a `render` task per run of frames of a walk. Every file a
//! task reads is hashed; routes are found and walks made here, so that a
//! bad manifest fails at planning, not on a worker.

use std::collections::BTreeMap;
use std::path::Path;

use glam::DVec2;
use serde_json::json;

use super::manifest::{EvalJob, Job, JobSpec, Manifest, PrepareJob, RenderJob, RoutesSpec};
use super::{find_route, task_key, BatchError, Input, Kind, Plan, Task, PLAN_FORMAT, SAMPLE_INPUT};
use crate::frame::LatLon;
use crate::map::Map;
use crate::route::router::Target;
use crate::session::setup;

fn input_err(e: impl std::fmt::Display) -> BatchError {
    BatchError::Input(e.to_string())
}

/// Plans `manifest` (read from `manifest_path`, whose bytes are
/// `manifest_bytes`).
pub fn plan(
    manifest: &Manifest,
    manifest_path: &Path,
    manifest_bytes: &[u8],
    store_url: &str,
    mut progress: impl FnMut(&str),
) -> Result<Plan, BatchError> {
    let mut tasks = Vec::new();
    let mut maps: BTreeMap<Option<std::path::PathBuf>, (Map, Input)> = BTreeMap::new();
    for job in &manifest.jobs {
        if !maps.contains_key(&job.osm) {
            let (map, _) = setup::load_map(job.osm.as_deref())
                .map_err(|e| BatchError::Input(format!("job {:?}: {e}", job.name)))?;
            let input = Input {
                path: job
                    .osm
                    .as_ref()
                    .map_or(SAMPLE_INPUT.into(), |p| absolute(p)),
                sha256: setup::map_sha256(job.osm.as_deref()).map_err(input_err)?,
            };
            maps.insert(job.osm.clone(), (map, input));
        }
        let Some((map, osm)) = maps.get(&job.osm) else {
            continue;
        };
        let before = tasks.len();
        let at = |e: String| BatchError::Input(format!("job {:?}: {e}", job.name));
        match &job.spec {
            JobSpec::Prepare(p) => prepare_tasks(job, p, map, osm, &mut tasks).map_err(at)?,
            JobSpec::Eval(e) => eval_tasks(job, e, map, osm, &mut tasks).map_err(at)?,
            JobSpec::Render(r) => render_tasks(job, r, map, osm, &mut tasks).map_err(at)?,
        }
        progress(&format!(
            "job {:?}: {} {} tasks",
            job.name,
            tasks.len() - before,
            job.spec.kind().name()
        ));
    }
    let mut seen = BTreeMap::new();
    for t in &tasks {
        if let Some(other) = seen.insert(t.key.clone(), t.job.clone()) {
            return Err(BatchError::Input(format!(
                "jobs {other:?} and {:?} plan the same task {}: a duplicate job",
                t.job, t.key
            )));
        }
    }
    Ok(Plan {
        format: PLAN_FORMAT,
        wayglass_version: crate::VERSION.into(),
        manifest: Input {
            path: absolute(manifest_path),
            sha256: setup::sha256_hex(manifest_bytes),
        },
        store: store_url.to_owned(),
        tasks,
    })
}

/// `path` made absolute (as a string).
pub fn absolute(path: &Path) -> String {
    std::path::absolute(path)
        .unwrap_or_else(|_| path.to_owned())
        .display()
        .to_string()
}

fn task(kind: Kind, job: &Job, inputs: Vec<Input>, params: serde_json::Value) -> Task {
    let key = task_key(kind, &job.name, &inputs, &params);
    Task {
        kind,
        job: job.name.clone(),
        inputs,
        params,
        key,
    }
}

fn target_text(map: &Map, t: &Target) -> String {
    match t {
        Target::Name(n) => n.clone(),
        Target::Id(id) => format!("id:{id}"),
        Target::Point(p) => {
            let ll = map.frame.to_latlon(*p);
            format!("{:.9},{:.9}", ll.lat, ll.lon)
        }
    }
}

fn prepare_tasks(
    job: &Job,
    p: &PrepareJob,
    map: &Map,
    osm: &Input,
    tasks: &mut Vec<Task>,
) -> Result<(), String> {
    match &p.synthetic {
        None => {
            let dirs = setup::pano_dirs(&p.pano).map_err(|e| e.to_string())?;
            let tiles =
                crate::scenes::io::folder_tiles(map, dirs, p.tile_m).map_err(|e| e.to_string())?;
            for (cell, dirs) in tiles {
                let mut inputs = vec![osm.clone()];
                for d in &dirs {
                    let files = crate::scenes::io::hash_folder(d)
                        .map_err(|e| format!("{}: {e}", d.display()))?;
                    inputs.extend(files.into_iter().map(|(name, sha256)| Input {
                        path: absolute(&d.join(name)),
                        sha256,
                    }));
                }
                let folders: Vec<String> = dirs.iter().map(|d| absolute(d)).collect();
                let params = json!({
                    "source": "folders",
                    "tile": [cell.0, cell.1],
                    "tile_m": p.tile_m,
                    "folders": folders,
                });
                tasks.push(task(Kind::Prepare, job, inputs, params));
            }
        }
        Some(s) => {
            let size = match &s.size {
                Some(t) => parse_size(t)?,
                None => (1024, 512),
            };
            let sites = synthetic_sites(map, s)?;
            let mut tiles: BTreeMap<(i64, i64), Vec<[f64; 3]>> = BTreeMap::new();
            for (pos, heading) in sites {
                let ll = map.frame.to_latlon(pos);
                tiles
                    .entry(crate::scenes::tile_of(pos, p.tile_m))
                    .or_default()
                    .push([ll.lat, ll.lon, heading]);
            }
            for (cell, sites) in tiles {
                let params = json!({
                    "source": "synthetic",
                    "tile": [cell.0, cell.1],
                    "tile_m": p.tile_m,
                    "size": [size.0, size.1],
                    "sites": sites,
                });
                tasks.push(task(Kind::Prepare, job, vec![osm.clone()], params));
            }
        }
    }
    Ok(())
}

/// `"WxH"`, 2:1, each side 64 to 8192.
fn parse_size(t: &str) -> Result<(u32, u32), String> {
    let bad = || format!("size {t:?}: give WIDTHxHEIGHT, 2:1, 64 to 8192 wide");
    let (w, h) = t.split_once('x').ok_or_else(bad)?;
    let (w, h): (u32, u32) = (w.parse().map_err(|_| bad())?, h.parse().map_err(|_| bad())?);
    if w != 2 * h || !(64..=8192).contains(&w) {
        return Err(bad());
    }
    Ok((w, h))
}

/// Where synthetic panoramas stand (ENU) and face: every `every_m` along
/// the route, or along every walkable street edge in the box.
fn synthetic_sites(map: &Map, s: &super::manifest::Synthetic) -> Result<Vec<(DVec2, f64)>, String> {
    if let (Some(from), Some(to)) = (&s.from, &s.to) {
        let r = find_route(map, from, to)?;
        return Ok(crate::route::stations_along(&r.points_enu, s.every_m));
    }
    let Some([south, west, north, east]) = s.bbox else {
        return Err("synthetic needs from and to, or bbox".into());
    };
    if !(south < north && west < east) {
        return Err(format!(
            "bbox [{south}, {west}, {north}, {east}] is not south, west, north, east"
        ));
    }
    let lo = map.frame.to_enu(LatLon::new(south, west));
    let hi = map.frame.to_enu(LatLon::new(north, east));
    let inside = |p: DVec2| p.x >= lo.x && p.x <= hi.x && p.y >= lo.y && p.y <= hi.y;
    let g = &map.graph;
    let mut out = Vec::new();
    for e in &g.edges {
        let (Some(a), Some(b)) = (g.nodes.get(e.a as usize), g.nodes.get(e.b as usize)) else {
            continue;
        };
        let (a, b) = (a.pos_enu, b.pos_enu);
        let len = a.distance(b);
        if len <= 0.0 {
            continue;
        }
        let heading = crate::frame::bearing_deg(b - a);
        let n = (len / s.every_m).floor() as usize;
        for i in 0..=n {
            let p = a + (b - a) * (i as f64 * s.every_m / len);
            if inside(p) {
                out.push((p, heading));
            }
        }
    }
    if out.is_empty() {
        return Err("no walkable street in the bbox".into());
    }
    Ok(out)
}

fn eval_tasks(
    job: &Job,
    e: &EvalJob,
    map: &Map,
    osm: &Input,
    tasks: &mut Vec<Task>,
) -> Result<(), String> {
    use crate::eval::matrix::Matrix;
    let routes: Vec<(String, String, String)> = match &e.routes {
        RoutesSpec::Named(n) if n == "matrix" => Matrix::default()
            .routes
            .iter()
            .map(|r| {
                (
                    r.name.clone(),
                    format!("{:.9},{:.9}", r.from.lat, r.from.lon),
                    target_text(map, &r.target),
                )
            })
            .collect(),
        RoutesSpec::Named(n) => {
            let count = n
                .strip_prefix("random:")
                .and_then(|c| c.parse::<usize>().ok())
                .filter(|c| (1..=1000).contains(c))
                .ok_or_else(|| {
                    format!("routes {n:?}: give \"matrix\", \"random:N\" (N 1 to 1000) or a list")
                })?;
            let sampled = crate::eval::routes::random_routes(map, count, e.route_seed)
                .map_err(|e| e.to_string())?;
            sampled
                .routes
                .iter()
                .map(|r| {
                    let ll = map.frame.to_latlon(r.from_enu);
                    (
                        r.name.clone(),
                        format!("{:.9},{:.9}", ll.lat, ll.lon),
                        target_text(map, &r.target),
                    )
                })
                .collect()
        }
        RoutesSpec::List(l) => l
            .iter()
            .map(|r| (r.name.clone(), r.from.clone(), r.to.clone()))
            .collect(),
    };
    for w in &e.worlds {
        if !["ideal", "realistic"].contains(&w.as_str()) {
            return Err(format!("world {w:?}: ideal or realistic"));
        }
    }
    for n in &e.noise {
        super::noise_preset(n)?;
    }
    for s in &e.sensors {
        super::sensors_of(s)?;
    }
    crate::session::setup::parse_adapter(&e.adapter).map_err(|e| e.to_string())?;
    if e.worlds.is_empty() || e.seeds.is_empty() || e.noise.is_empty() || e.sensors.is_empty() {
        return Err("worlds, seeds, noise and sensors each need one or more".into());
    }
    let cells: Vec<[&str; 2]> = e
        .noise
        .iter()
        .flat_map(|n| e.sensors.iter().map(move |s| [n.as_str(), s.as_str()]))
        .collect();
    for (name, from, to) in &routes {
        // Found now, so that a bad route fails the plan.
        find_route(map, from, to).map_err(|e| format!("route {name:?}: {e}"))?;
        for w in &e.worlds {
            for seed in &e.seeds {
                let params = json!({
                    "route": {"name": name, "from": from, "to": to},
                    "world": w,
                    "seed": seed,
                    "cells": cells,
                    "adapter": e.adapter,
                });
                tasks.push(task(Kind::Eval, job, vec![osm.clone()], params));
            }
        }
    }
    Ok(())
}

fn render_tasks(
    job: &Job,
    r: &RenderJob,
    map: &Map,
    osm: &Input,
    tasks: &mut Vec<Task>,
) -> Result<(), String> {
    let route = find_route(map, &r.from, &r.to)?;
    let walk = super::render_walk(map, &route, r.walk_hz)?;
    r.display
        .parse::<crate::camera::DisplayProfile>()
        .map_err(|e| e.to_string())?;
    crate::session::setup::parse_adapter(&r.adapter).map_err(|e| e.to_string())?;
    let n = walk.len();
    let mut start = 0;
    while start < n {
        let end = (start + r.frames_per_task).min(n);
        let params = json!({
            "from": r.from,
            "to": r.to,
            "walk_hz": r.walk_hz,
            "display": r.display,
            "adapter": r.adapter,
            "frames": [start, end],
        });
        tasks.push(task(Kind::Render, job, vec![osm.clone()], params));
        start = end;
    }
    Ok(())
}
