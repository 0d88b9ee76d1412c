//! A contact sheet of the realistic world: for frames around the route's
//! first turn, facing the destination on the approach, and at arrival, the panorama the frame used (the part facing
//! the walker), the glasses' camera frame, and the overlay drawn on what
//! the walker sees.
//!
//! `cargo run --release --example realistic_sheet -- OSM_PBF OUT_DIR`
//! writes `OUT_DIR/sheet_NNNNN.png` per frame and `OUT_DIR/sheet.png`
//! with them all, for the station -> Ateneum route, world seed 1, IMAGO's
//! noise with tracking and the camera.

use std::path::PathBuf;

use anyhow::{Context, Result};
use glam::DVec2;
use image::{imageops, Rgba, RgbaImage};
use wayglass::camera::{Camera, DisplayProfile, Eye, DEFAULT_IPD_M};
use wayglass::eval::matrix::{Matrix, NoisePreset, Sensors};
use wayglass::eval::prepare;
use wayglass::frame::LatLon;
use wayglass::map::{Map, MapOptions};
use wayglass::overlay::Background;
use wayglass::render::{text::Fonts, AdapterPreference, Renderer};
use wayglass::route::router::{route, Target};
use wayglass::session::{Session, SessionConfig};
use wayglass::sim::clutter::days;
use wayglass::sim::localiser::reported_poses;
use wayglass::sim::realistic::{glasses_camera_frame, Realism};
use wayglass::sim::walk::{destination_centre, walk_poses};

fn main() -> Result<()> {
    let mut args = std::env::args().skip(1);
    let osm = PathBuf::from(
        args.next()
            .context("usage: realistic_sheet OSM_PBF OUT_DIR")?,
    );
    let out = PathBuf::from(
        args.next()
            .context("usage: realistic_sheet OSM_PBF OUT_DIR")?,
    );
    std::fs::create_dir_all(&out)?;
    let map = Map::load(&osm, &MapOptions::default())?;
    let r = route(
        &map,
        map.frame.to_enu(LatLon::new(60.17100, 24.94210)),
        &Target::Name("Ateneum".into()),
    )?;
    let options = Matrix::options(
        Some(Realism::default()),
        1,
        NoisePreset::Imago,
        Sensors::Camera,
    );
    let world = prepare(&map, &r, &options)?;
    let poses = walk_poses(&map, &r, destination_centre(&map, &r));
    let reported = reported_poses(&poses, &options.localiser());
    // Frames: the walk's approach to the first turn, and its last ones.
    let turn = r.turns.first().map(|t| t.at_enu).unwrap_or_default();
    let near_turn: Vec<usize> = (0..poses.len())
        .filter(|&i| {
            let p = poses[i].0.pos_enu;
            (DVec2::new(p.x, p.y) - turn).length() < 25.0
        })
        .collect();
    let mut wanted: Vec<usize> = near_turn.iter().step_by(12).copied().take(4).collect();
    // The approach: facing the destination from 15-80 m; then arrival.
    let dest = destination_centre(&map, &r).unwrap_or(turn);
    let facing: Vec<usize> = (0..poses.len())
        .filter(|&i| {
            let p = &poses[i].0;
            let to = dest - DVec2::new(p.pos_enu.x, p.pos_enu.y);
            let bearing = to.x.atan2(to.y).to_degrees();
            (15.0..80.0).contains(&to.length())
                && wayglass::frame::bearing_diff_deg(bearing, p.heading_deg()).abs() < 10.0
        })
        .collect();
    wanted.extend(facing.iter().step_by((facing.len() / 4).max(1)).take(4));
    wanted.extend((poses.len().saturating_sub(40)..poses.len()).step_by(39));

    let k = DisplayProfile::MoverioBt300
        .intrinsics()
        .scaled_to_width(480);
    let config = SessionConfig {
        display: DisplayProfile::Custom(k),
        stereo_ipd_m: None,
        background: Background::Transparent,
        registration_references: world.panoramas.len(),
        ..SessionConfig::default()
    };
    let mut renderer = Renderer::new(AdapterPreference::Cpu, Fonts::shipped())?;
    let mut session = Session::on_renderer(&map, &r, &world.panos, config, &mut renderer);
    let camera = Realism::default().camera.context("camera knobs")?;
    session.enable_registration(
        world.panoramas.clone(),
        options.register.unwrap_or_default(),
    )?;
    let mut tiles = Vec::new();
    for (i, ((tp, _), rep)) in poses.iter().zip(&reported).enumerate() {
        let want = wanted.contains(&i);
        session.config.render = want;
        let eye = world.scene.on_ground(tp);
        let (frame, cam_img) = if want {
            let (img, kc) = glasses_camera_frame(&world.scene, &eye, 0.0, &camera, i as u64);
            (session.frame_with_camera(rep, &img, &kc)?, Some(img))
        } else {
            (session.frame(rep)?, None)
        };
        let (Some(cam_img), Some((_, overlay))) = (cam_img, frame.images.first()) else {
            continue;
        };
        // What the walker sees: the world from the true eye, the walk's
        // light.
        let view = world.scene.render_view_with(
            &Camera::new(&eye, k, Eye::Mono, DEFAULT_IPD_M),
            300.0,
            &camera.shading(0),
            days::WALK,
            0.0,
        );
        let mut seen = image::DynamicImage::ImageRgb8(view.image).to_rgba8();
        imageops::overlay(&mut seen, overlay, 0, 0);
        // The panorama the frame used, the 120 degrees about the walker's
        // heading.
        let pano = frame
            .pano
            .and_then(|p| world.panoramas.get(p))
            .map(|p| {
                let (w, h) = p.image.dimensions();
                let rel = (tp.heading_deg() - p.pose.heading_deg).rem_euclid(360.0);
                let cx = ((0.5 + rel / 360.0) * w as f64) as i64;
                let span = (w as f64 / 3.0) as i64;
                let mut crop = RgbaImage::new(span as u32, h / 2);
                for y in 0..h / 2 {
                    for x in 0..span {
                        let sx = (cx - span / 2 + x).rem_euclid(w as i64) as u32;
                        let px = p.image.get_pixel(sx, y + h / 4);
                        crop.put_pixel(x as u32, y, Rgba([px[0], px[1], px[2], 255]));
                    }
                }
                imageops::resize(
                    &crop,
                    480,
                    (u64::from(h / 2) * 480 / span.max(1) as u64) as u32,
                    imageops::FilterType::Triangle,
                )
            })
            .unwrap_or_else(|| RgbaImage::from_pixel(480, 270, Rgba([0, 0, 0, 255])));
        let cam = image::DynamicImage::ImageRgb8(cam_img).to_rgba8();
        let tile_h = seen.height().max(cam.height()).max(pano.height());
        let mut tile = RgbaImage::from_pixel(480 * 3 + 8, tile_h, Rgba([20, 20, 20, 255]));
        imageops::overlay(&mut tile, &pano, 0, 0);
        imageops::overlay(&mut tile, &cam, 484, 0);
        imageops::overlay(&mut tile, &seen, 968, 0);
        tile.save(out.join(format!("sheet_{i:05}.png")))?;
        eprintln!(
            "frame {i}: pano {:?}, instruction {:?}, registered {}",
            frame.pano,
            frame.instruction,
            frame.heading_correction_deg.is_some()
        );
        tiles.push(tile);
    }
    let h: u32 = tiles.iter().map(|t| t.height() + 4).sum();
    let mut sheet = RgbaImage::from_pixel(480 * 3 + 8, h.max(1), Rgba([0, 0, 0, 255]));
    let mut y = 0;
    for t in &tiles {
        imageops::overlay(&mut sheet, t, 0, y);
        y += i64::from(t.height()) + 4;
    }
    sheet.save(out.join("sheet.png"))?;
    Ok(())
}
