//! The glasses' camera, simulated: what it sees from the true pose in the
//! world, with what a panorama taken on another day did not see.
//!
//! Takes the world's ray-caster, a true pose and the camera's intrinsics;
//! gives an RGB frame.

use glam::DVec2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use super::synth::SynthScene;
use crate::camera::{Camera, Eye, Intrinsics, DEFAULT_IPD_M};
use crate::pose::Pose;

/// The glasses' camera frame as `eval` simulates it, for `true_pose`.
///
/// The world ray-cast from the true pose through `k` (the display's field
/// of view: the camera is taken as calibrated to the display, and no
/// wider), and then what a panorama taken on another day did not see and a
/// small camera adds, drawn from `seed`:
///
/// - up to three people in view, 4-25 m off, 0.5 m wide and 1.6-1.9 m
///   tall, of any shade from dark to light;
/// - an exposure gain of 0.75-1.25 and an offset of up to 0.06 of full
///   scale;
/// - pixel noise of 0.02 of full scale.
pub fn simulate_camera_frame(
    scene: &SynthScene,
    true_pose: &Pose,
    k: Intrinsics,
    seed: u64,
) -> image::RgbImage {
    let camera = Camera::new(true_pose, k, Eye::Mono, DEFAULT_IPD_M);
    let mut view = scene.render_view(&camera, 300.0);
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x0ca3_e7af_7a3e);
    let eye = camera.centre_enu;
    let half_fov = 0.5 * k.horizontal_fov_deg();
    let count = if half_fov.is_finite() && half_fov > 0.0 {
        rng.random_range(0..=3)
    } else {
        0
    };
    let people: Vec<(DVec2, f64, f32)> = (0..count)
        .map(|_| {
            let bearing = true_pose.heading_deg() + rng.random_range(-half_fov..half_fov);
            let dist: f64 = rng.random_range(4.0..25.0);
            let at = DVec2::new(eye.x, eye.y) + crate::frame::dir_from_bearing(bearing) * dist;
            (at, rng.random_range(1.6..1.9), rng.random_range(0.1..0.8))
        })
        .collect();
    let gain: f32 = rng.random_range(0.75..1.25);
    let offset: f32 = rng.random_range(-0.06..0.06);
    let (w, h) = (k.width, k.height);
    for y in 0..h {
        for x in 0..w {
            let i = (y * w + x) as usize;
            let dir = camera.ray_enu(x as f64 + 0.5, y as f64 + 0.5);
            let px = view.image.get_pixel_mut(x, y);
            // The nearest person the ray meets, each a board facing the
            // camera.
            for (at, height, shade) in &people {
                let n = (*at - DVec2::new(eye.x, eye.y)).normalize();
                let along = n.dot(DVec2::new(dir.x, dir.y));
                if along <= 1e-9 {
                    continue;
                }
                let t = n.dot(*at - DVec2::new(eye.x, eye.y)) / along;
                let hit = eye + dir * t;
                let side = DVec2::new(-n.y, n.x).dot(DVec2::new(hit.x, hit.y) - *at);
                if t < view.range_m[i] as f64
                    && side.abs() <= 0.25
                    && (0.0..=*height).contains(&hit.z)
                {
                    view.range_m[i] = t as f32;
                    let v = (shade * 255.0) as u8;
                    *px = image::Rgb([v, v, v]);
                }
            }
            for c in px.0.iter_mut() {
                let noise: f32 = rng.sample::<f32, _>(StandardNormal) * 0.02;
                let v = gain * (*c as f32 / 255.0) + offset + noise;
                *c = (v.clamp(0.0, 1.0) * 255.0).round() as u8;
            }
        }
    }
    view.image
}
