//! A contact sheet of the glasses' camera registered in six degrees of
//! freedom against the realistic world's panoramas, with its errors
//! against the truth.
//!
//! `cargo run --release --example registration_sheet -- OSM_PBF OUT_DIR [SEED] [ROUTE]`
//!
//! Along a route of the matrix (default "Ateneum"; world seed 1), every
//! 25th frame of the walk with a panorama within 25 m is registered from
//! a pose off the truth by IMAGO-sized errors (0.5 m and 2 degrees, drawn
//! per frame) against the nearest panorama, at its pose as the pipeline
//! refined it, which is what a session registers against
//! (`REGISTRATION_SHEET_METADATA=1`: its metadata pose). Each tile: the
//! camera frame at the view's scale with its matches (green: inliers,
//! red: the rest), the panorama seen from the predicted pose with its
//! features (yellow), and a line of text on stderr with the
//! registration's outcome and its error against the true eye.
//! `OUT_DIR/registration_sheet.png` holds the three best accepted, the
//! three worst accepted and three refusals (green and red borders); the
//! errors go to `OUT_DIR/registration_errors.csv`: against the true eye,
//! and against the true eye carried into the reference's frame
//! (`pos_err_rel_m`, `heading_err_rel_deg`: the station's truth moved as
//! the reference's pose is off), which is the registration's own error,
//! apart from its reference's.
//! `REGISTRATION_SHEET_IDEAL=1` uses the ideal world's exact panoramas
//! (the realistic camera still), `REGISTRATION_SHEET_WITHOUT=GROUPS` the
//! realistic world with groups switched off, `REGISTRATION_SHEET_EXACT=1`
//! the true pose as the prediction, `REGISTRATION_SHEET_K1=K` the camera's
//! radial distortion (default the realistic camera's -0.06),
//! `REGISTRATION_SHEET_OPTIONS=JSON` other registration options.

use std::io::Write;
use std::path::PathBuf;

use anyhow::{Context, Result};
use glam::DVec2;
use image::{imageops, Rgba, RgbaImage};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use wayglass::eval::matrix::{Matrix, NoisePreset, Sensors};
use wayglass::eval::prepare;
use wayglass::map::{Map, MapOptions};
use wayglass::register::{register_pose_traced, PanoramaReference, RegisterOptions};
use wayglass::route::router::route;
use wayglass::sim::realistic::{glasses_camera_frame, Realism};
use wayglass::sim::walk::{destination_centre, walk_poses};

fn draw_cross(img: &mut RgbaImage, x: f32, y: f32, c: Rgba<u8>) {
    for d in -3i32..=3 {
        for (xx, yy) in [(x as i32 + d, y as i32), (x as i32, y as i32 + d)] {
            if xx >= 0 && yy >= 0 && (xx as u32) < img.width() && (yy as u32) < img.height() {
                img.put_pixel(xx as u32, yy as u32, c);
            }
        }
    }
}

fn main() -> Result<()> {
    let usage = "usage: registration_sheet OSM_PBF OUT_DIR [SEED] [ROUTE]";
    let mut args = std::env::args().skip(1);
    let osm = PathBuf::from(args.next().context(usage)?);
    let out = PathBuf::from(args.next().context(usage)?);
    let seed: u64 = args.next().map_or(Ok(1), |s| s.parse()).context(usage)?;
    let wanted_route = args.next().unwrap_or_else(|| "Ateneum".into());
    std::fs::create_dir_all(&out)?;
    let map = Map::load(&osm, &MapOptions::default())?;
    let m = Matrix::default();
    let mr = m
        .routes
        .iter()
        .find(|r| r.name.contains(&wanted_route))
        .context("no such route in the matrix")?;
    let r = route(&map, map.frame.to_enu(mr.from), &mr.target)?;
    // `REGISTRATION_SHEET_IDEAL`: the ideal world's exact panoramas (the
    // camera still the realistic one's), to see the registration apart
    // from the panoramas' pose errors.
    let ideal = std::env::var_os("REGISTRATION_SHEET_IDEAL").is_some();
    // `REGISTRATION_SHEET_WITHOUT=GROUP,...`: the realistic world with
    // these groups switched off.
    let mut realism = Realism::default();
    if let Ok(groups) = std::env::var("REGISTRATION_SHEET_WITHOUT") {
        for g in groups.split(',') {
            realism = realism.without(g).map_err(anyhow::Error::msg)?;
        }
    }
    let options = Matrix::options(
        (!ideal).then_some(realism),
        seed,
        NoisePreset::Imago,
        Sensors::Camera,
    );
    let world = prepare(&map, &r, &options)?;
    let poses = walk_poses(&map, &r, destination_centre(&map, &r));
    let mut camera = Realism::default().camera.context("camera knobs")?;
    if let Ok(k1) = std::env::var("REGISTRATION_SHEET_K1") {
        camera.k1 = k1.parse().context("REGISTRATION_SHEET_K1")?;
    }
    // Options to try, as JSON (`REGISTRATION_SHEET_OPTIONS='{"pose": {"min_score": 0.5}}'`).
    let ro: RegisterOptions = match std::env::var("REGISTRATION_SHEET_OPTIONS") {
        Ok(j) => serde_json::from_str(&j).context("REGISTRATION_SHEET_OPTIONS")?,
        Err(_) => RegisterOptions::default(),
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5ee7);
    let mut tiles: Vec<(u8, f64, RgbaImage)> = Vec::new();
    let mut csv = std::fs::File::create(out.join("registration_errors.csv"))?;
    writeln!(
        csv,
        "frame,outcome,pos_err_before_m,pos_err_after_m,heading_err_before_deg,heading_err_after_deg,height_err_after_m,inliers,matches,pos_err_rel_m,heading_err_rel_deg"
    )?;
    let mut references: Vec<Option<PanoramaReference>> = vec![None; world.panoramas.len()];
    let metadata = std::env::var_os("REGISTRATION_SHEET_METADATA").is_some();
    let reference_pose = |pi: usize| {
        if metadata {
            world.panoramas[pi].pose
        } else {
            world.panos[pi].pose
        }
    };
    for (i, (tp, _)) in poses.iter().enumerate().step_by(25) {
        let eye = world.scene.on_ground(tp);
        let g = DVec2::new(eye.pos_enu.x, eye.pos_enu.y);
        let Some((pi, d)) = world
            .panoramas
            .iter()
            .enumerate()
            .map(|(pi, p)| {
                let c = map.frame.to_enu(p.pose.pos);
                (pi, (c - g).length())
            })
            .min_by(|a, b| a.1.total_cmp(&b.1))
        else {
            continue;
        };
        if d > 25.0 {
            continue;
        }
        if references[pi].is_none() {
            // The pose the pipeline registers against: the refined one,
            // unless `REGISTRATION_SHEET_METADATA` asks for the metadata's.
            let mut pano = (*world.panoramas[pi]).clone();
            pano.pose = reference_pose(pi);
            references[pi] = Some(PanoramaReference::new(&pano, &map.frame)?);
        }
        let reference = references[pi].as_ref().context("reference")?;
        let (img, kc) = glasses_camera_frame(&world.scene, &eye, 0.0, &camera, i as u64);
        // The prediction: the truth off by IMAGO-sized errors.
        let exact = std::env::var_os("REGISTRATION_SHEET_EXACT").is_some();
        let scale_err = if exact { 0.0 } else { 1.0 };
        let dh: f64 = rng.random_range(-2.0..2.0) * scale_err;
        let dp = DVec2::new(rng.random_range(-0.5..0.5), rng.random_range(-0.5..0.5)) * scale_err;
        // The panorama's cloud stands on its own ground (its camera a
        // camera height above zero), the world's terrain climbs: the eye's
        // height in the cloud's frame is the truth's less the ground under
        // the panorama.
        let pano_ground = world
            .scene
            .ground_height_at(map.frame.to_enu(world.panoramas[pi].pose.pos));
        let true_z = eye.pos_enu.z - pano_ground;
        let mut pred = wayglass::pose::Pose::from_angles(
            eye.t,
            g + dp,
            tp.pos_enu.z,
            eye.heading_deg() + dh,
            eye.pitch_deg(),
            0.0,
        );
        pred.accuracy_m = Some(0.5);
        pred.heading_accuracy_deg = Some(2.0);
        let (res, trace) = register_pose_traced(&img, &kc, &pred, reference, &ro);
        // The true eye carried into the reference's frame: where the eye
        // stands relative to the panorama as its pose places it (the
        // station's truth moved as the reference is off), which is what a
        // registration against it can find and what its cloud is drawn
        // from.
        let station = &world.stations[pi];
        let placed = reference_pose(pi);
        let turn_deg = placed.heading_deg - station.heading_deg;
        let g_rel = map.frame.to_enu(placed.pos)
            + wayglass::frame::rotate_cw_deg(g - station.pos_enu, turn_deg);
        let heading_rel = eye.heading_deg() + turn_deg;
        let (outcome, rank, err_after) = match &res {
            Ok(reg) => {
                let h = pred.heading_deg() + reg.heading_offset_deg;
                let p = pred.pos_enu() + DVec2::from(reg.position_offset_enu);
                let dz = reg
                    .full
                    .map_or(0.0, |f| pred.pos_enu.z + f.height_offset_m - true_z);
                let eh = wayglass::frame::bearing_diff_deg(eye.heading_deg(), h);
                let ep = (p - g).length();
                let ep_rel = (p - g_rel).length();
                let eh_rel = wayglass::frame::bearing_diff_deg(heading_rel, h);
                writeln!(
                    csv,
                    "{i},ok,{:.3},{ep:.3},{:.3},{eh:.3},{dz:.3},{},{},{ep_rel:.3},{eh_rel:.3}",
                    dp.length(),
                    dh,
                    reg.full.map_or(0, |f| f.inliers),
                    reg.full.map_or(0, |f| f.matches)
                )?;
                (format!("ok: heading error {dh:+.2} -> {eh:+.2} deg, position {:.2} -> {ep:.2} m, height {dz:+.2} m", dp.length()), 0u8, ep + eh.abs() * 0.2)
            }
            Err(e) => {
                writeln!(csv, "{i},refused,{:.3},,{:.3},,,,,,", dp.length(), dh)?;
                (format!("refused: {e}"), 1u8, 0.0)
            }
        };
        eprintln!("frame {i} pano {pi} ({d:.1} m): {outcome}");
        let f = trace.factor.max(1);
        let mut left = image::DynamicImage::ImageLuma8(trace.frame.clone()).to_rgba8();
        let mut right = image::DynamicImage::ImageLuma8(trace.view.clone()).to_rgba8();
        for p in &trace.features {
            draw_cross(&mut right, p[0], p[1], Rgba([255, 220, 0, 255]));
        }
        for (j, (_, at)) in trace.matches.iter().enumerate() {
            let c = if trace.inliers.get(j).copied().unwrap_or(false) {
                Rgba([0, 230, 0, 255])
            } else {
                Rgba([255, 40, 40, 255])
            };
            draw_cross(&mut left, at[0], at[1], c);
        }
        let scale = |im: &RgbaImage| {
            imageops::resize(
                im,
                im.width() * f,
                im.height() * f,
                imageops::FilterType::Nearest,
            )
        };
        let (left, right) = (scale(&left), scale(&right));
        let mut tile = RgbaImage::from_pixel(
            left.width() + right.width() + 4,
            left.height().max(right.height()) + 6,
            Rgba([
                if rank == 0 { 0 } else { 160 },
                if rank == 0 { 120 } else { 0 },
                0,
                255,
            ]),
        );
        imageops::overlay(&mut tile, &left, 0, 6);
        imageops::overlay(&mut tile, &right, i64::from(left.width()) + 4, 6);
        tile.save(out.join(format!("registration_{i:05}.png")))?;
        tiles.push((rank, err_after, tile));
    }
    // The sheet: the three best accepted, the three worst accepted, and
    // three refusals (every tile is written alone as well).
    tiles.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));
    let accepted = tiles.iter().filter(|t| t.0 == 0).count();
    let picked: Vec<usize> = (0..accepted.min(3))
        .chain(accepted.saturating_sub(3).max(3.min(accepted))..accepted)
        .chain(
            (accepted..tiles.len())
                .step_by(((tiles.len() - accepted) / 3).max(1))
                .take(3),
        )
        .collect();
    let tiles: Vec<_> = picked.into_iter().map(|i| tiles[i].clone()).collect();
    let (w, h) = tiles.iter().fold((1, 0), |(w, h), t| {
        (t.2.width().max(w), h + t.2.height() + 4)
    });
    let mut sheet = RgbaImage::from_pixel(w, h.max(1), Rgba([0, 0, 0, 255]));
    let mut y = 0;
    for t in &tiles {
        imageops::overlay(&mut sheet, &t.2, 0, y);
        y += i64::from(t.2.height()) + 4;
    }
    sheet.save(out.join("registration_sheet.png"))?;
    Ok(())
}
