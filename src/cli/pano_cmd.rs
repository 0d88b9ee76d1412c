//! `wayglass pano synth`, `wayglass pano synth-route` and `wayglass cloud`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use wayglass::cloud::{cloud_from_panorama, ply, CloudOptions};
use wayglass::frame::LatLon;
use wayglass::panorama::folder::{read_pano_folder, DepthChoice};
use wayglass::route::{given::line_from_geojson, stations_along};
use wayglass::sim::folder::write_synth_folder;
use wayglass::sim::synth::{SynthOptions, SynthScene};

use super::map_cmd::load_map;
use super::write_output;

/// Parses `WxH`.
/// WIDTHxHEIGHT, each 1..=16384.
pub fn parse_any_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("expected WIDTHxHEIGHT, got {s:?}"))?;
    let w: u32 = w
        .trim()
        .parse()
        .map_err(|_| format!("bad width in {s:?}"))?;
    let h: u32 = h
        .trim()
        .parse()
        .map_err(|_| format!("bad height in {s:?}"))?;
    if w == 0 || h == 0 || w > 16384 || h > 16384 {
        return Err(format!("{s}: width and height must be 1 to 16384"));
    }
    Ok((w, h))
}

pub fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = parse_any_size(s)?;
    if h == 0 || w != 2 * h {
        return Err(format!(
            "{s} is not 2:1 (equirectangular panoramas are twice as wide as tall)"
        ));
    }
    if w > 16384 {
        return Err(format!("{s} is wider than 16384"));
    }
    Ok((w, h))
}

/// A window's size, WIDTHxHEIGHT, at most `limits::MAX_FRAME_SIDE` a side.
#[cfg_attr(not(feature = "viewer"), allow(dead_code))]
pub fn parse_window_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = parse_any_size(s)?;
    let max = wayglass::limits::MAX_FRAME_SIDE;
    if w == 0 || h == 0 || w > max || h > max {
        return Err(format!(
            "{} is not 1..={max} a side (limits::MAX_FRAME_SIDE)",
            wayglass::limits::echo(s)
        ));
    }
    Ok((w, h))
}

pub struct SynthArgs {
    pub size: (u32, u32),
    pub depth_size: (u32, u32),
    pub camera_height_m: f64,
}

impl SynthArgs {
    fn options(&self) -> Result<SynthOptions> {
        if !(self.camera_height_m.is_finite() && (0.1..=50.0).contains(&self.camera_height_m)) {
            bail!(
                "--camera-height {} m is outside 0.1..=50",
                self.camera_height_m
            );
        }
        Ok(SynthOptions {
            size: self.size,
            depth_size: self.depth_size,
            camera_height_m: self.camera_height_m,
            ..SynthOptions::default()
        })
    }
}

pub fn synth(
    osm: Option<&Path>,
    at: LatLon,
    heading_deg: f64,
    args: &SynthArgs,
    out: &Path,
) -> Result<()> {
    let options = args.options()?;
    if !heading_deg.is_finite() {
        bail!("--heading must be a finite number of degrees");
    }
    let (map, _) = load_map(osm)?;
    let pos = map.frame.to_enu(at);
    check_inside(&map, pos, at)?;
    let t0 = Instant::now();
    let scene = SynthScene::from_map(&map);
    let t1 = Instant::now();
    let synth = scene.render(&map.frame, pos, heading_deg, &options);
    let t2 = Instant::now();
    write_synth_folder(out, &synth, &scene, &map.frame)
        .map_err(|e| super::Internal(e.to_string()))?;
    eprintln!(
        "wrote {} ({} x {}; scene {:.0} ms, render {:.0} ms)",
        out.display(),
        options.size.0,
        options.size.1,
        (t1 - t0).as_secs_f64() * 1e3,
        (t2 - t1).as_secs_f64() * 1e3
    );
    Ok(())
}

fn check_inside(map: &wayglass::map::Map, pos: glam::DVec2, at: LatLon) -> Result<()> {
    let (_, nearest) = map
        .index
        .nearest_edge(pos)
        .context("the map has no streets")?;
    let d = (nearest - pos).length();
    if d > 500.0 {
        bail!("{at} is {d:.0} m from the nearest street of the map: outside the extract?");
    }
    Ok(())
}

pub fn synth_route(
    osm: Option<&Path>,
    line: Option<&Path>,
    along: Option<&str>,
    every_m: f64,
    args: &SynthArgs,
    out: &Path,
) -> Result<()> {
    let options = args.options()?;
    if !(every_m.is_finite() && every_m >= 1.0) {
        bail!("--every must be at least 1 m");
    }
    let points: Vec<LatLon> = match (line, along) {
        (Some(f), None) => {
            let text =
                wayglass::limits::read_text(f, wayglass::limits::MAX_ROUTE_BYTES, "a route")?;
            line_from_geojson(&text).with_context(|| format!("{}", f.display()))?
        }
        (None, Some(s)) => s
            .split([';', ' '])
            .filter(|p| !p.trim().is_empty())
            .map(|p| p.parse::<LatLon>().map_err(anyhow::Error::msg))
            .collect::<Result<_>>()?,
        _ => bail!("give the polyline as --line FILE.geojson or --along \"LAT,LON;LAT,LON;...\""),
    };
    if points.len() < 2 {
        bail!("the polyline needs at least two points");
    }
    let (map, _) = load_map(osm)?;
    let enu: Vec<glam::DVec2> = points.iter().map(|p| map.frame.to_enu(*p)).collect();
    for (p, ll) in enu.iter().zip(&points) {
        check_inside(&map, *p, *ll)?;
    }
    let stations = stations_along(&enu, every_m);
    let scene = SynthScene::from_map(&map);
    std::fs::create_dir_all(out)
        .map_err(|e| super::Internal(format!("cannot create {}: {e}", out.display())))?;
    let mut index = Vec::new();
    for (i, (pos, heading)) in stations.iter().enumerate() {
        let dir: PathBuf = out.join(format!("pano_{i:03}"));
        let synth = scene.render(&map.frame, *pos, *heading, &options);
        let meta = write_synth_folder(&dir, &synth, &scene, &map.frame)
            .map_err(|e| super::Internal(e.to_string()))?;
        index.push(serde_json::json!({
            "dir": format!("pano_{i:03}"),
            "lat": meta.lat,
            "lon": meta.lon,
            "heading_deg": meta.heading_deg,
        }));
        eprintln!("[{}/{}] {}", i + 1, stations.len(), dir.display());
    }
    let o = map.frame.origin();
    let json =
        serde_json::json!({ "map_origin": [o.lat, o.lon], "every_m": every_m, "panoramas": index });
    write_output(
        &out.join("panos.json"),
        serde_json::to_string_pretty(&json)?.as_bytes(),
    )?;
    Ok(())
}

pub fn cloud(
    pano: &Path,
    depth: DepthChoice,
    step: Option<u32>,
    max_range_m: f64,
    out: &Path,
) -> Result<()> {
    let loaded = read_pano_folder(pano, depth)?;
    let frame = match loaded.meta.map_origin {
        Some([lat, lon]) => wayglass::frame::LocalFrame::new(LatLon::new(lat, lon)),
        None => wayglass::frame::LocalFrame::new(loaded.panorama.pose.pos),
    };
    let t0 = Instant::now();
    let cloud = cloud_from_panorama(
        &loaded.panorama,
        &frame,
        &CloudOptions { step, max_range_m },
    )?;
    let ms = t0.elapsed().as_secs_f64() * 1e3;
    let mut bytes = Vec::new();
    ply::write_ply(&cloud, None, &mut bytes)?;
    write_output(out, &bytes)?;
    eprintln!(
        "wrote {} points to {} ({ms:.0} ms)",
        cloud.len(),
        out.display()
    );
    Ok(())
}
