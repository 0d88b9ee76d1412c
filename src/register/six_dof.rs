//! The glasses' camera registered as a full pose: six degrees of freedom
//! from features matched against the panorama seen from the predicted pose.
//!
//! Takes a camera frame, its [`Intrinsics`], the pose predicted for it and
//! a [`PanoramaReference`]; gives a [`Registration`] whose
//! [`FullPose`] carries the measured pose's offsets and their covariance,
//! or the reason there is none ([`RegisterError`]).
//!
//! 1. **The panorama seen from the predicted pose.** The reference's
//!    points (every panorama pixel placed by its depth) are splatted into
//!    a view at the frame's resolution divided by
//!    [`PoseRegisterOptions::downsample`] (by default the factor that
//!    brings the frame's pixels per degree to the panorama's), the nearest
//!    winning each pixel; what no point reaches is the panorama's sky, by
//!    direction. Each view pixel keeps the depth of the point that drew
//!    it, so a feature found there lifts to 3-D (its pixel's centre at
//!    that depth).
//! 2. **Features on the view.** Corners (the smaller eigenvalue of the
//!    brightness's structure tensor), the strongest in each cell of a grid
//!    so that they spread over the frame, each on a point of the
//!    panorama's depth.
//! 3. **Matched across another day's light.** The frame and the view are
//!    compared as gradient magnitudes (a facade lit from the other side
//!    keeps its edges, not its brightness), each patch normalised to zero
//!    mean and unit variance (gain and offset drop out). First the shift of
//!    the whole view that best matches (the heading's error and most of the
//!    position's), searched over the pose's claimed uncertainty; then each
//!    feature within [`PoseRegisterOptions::local_search_px`] of it, kept
//!    when its best score is high and unrivalled, to a fraction of a pixel.
//! 4. **The pose solved.** P3P (Lambda Twist, `lambda-twist`) in ARRSAC
//!    (`arrsac`) on the matches' bearings and points, then Gauss-Newton on
//!    the inliers with Huber weights (hand-written: a few lines on a 6 x 6
//!    system, and it gives the covariance the crates do not). The
//!    covariance is the reprojection error's variance through the normal
//!    equations, plus the reference's own pose uncertainty
//!    ([`RegisterOptions::reference_sigma_m`],
//!    [`RegisterOptions::reference_sigma_deg`]): the frame is placed
//!    against the panorama, no better than the panorama is placed.
//!
//! A match is refused with its reason when the frame or the view has too
//! few features (a black, saturated or featureless frame), when too few
//! matches agree on one pose, when they crowd into a small part of the
//! frame, or when the pose they give is ill-conditioned or far from the
//! prediction.

use arrsac::Arrsac;
use cv_core::nalgebra::{Matrix6, Unit, Vector3, Vector4, Vector6};
use cv_core::sample_consensus::Consensus;
use cv_core::{FeatureWorldMatch, WorldPoint, WorldToCamera};
use glam::{DMat3, DQuat, DVec2, DVec3};
use image::RgbImage;
use lambda_twist::LambdaTwist;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::{
    check_inputs, claimed_sigmas, luma, PanoramaReference, RegisterError, RegisterOptions,
};
use crate::camera::Intrinsics;
use crate::frame::bearing_diff_deg;
use crate::pose::registration::{FullPose, Registration};
use crate::pose::Pose;

/// The most pixels the view may have.
const MAX_VIEW_PIXELS: usize = 640 * 400;

/// The widest view, pixels: a wider frame is downsampled further.
const MAX_VIEW_WIDTH: u32 = 640;

/// Parameters of a six-degree-of-freedom registration.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PoseRegisterOptions {
    /// The view's pixels are this many of the frame's across; 0: the
    /// factor that brings the frame's pixels per degree down to at most
    /// 1.8 times the panorama's.
    pub downsample: u32,
    /// The grid of cells the features are spread over, columns x rows.
    pub cells: [u32; 2],
    /// The least corner strength (smaller structure-tensor eigenvalue of
    /// brightness in `[0, 1]`, summed over a 5 x 5 window).
    pub min_corner: f32,
    /// A patch is this many pixels either side of its centre.
    pub patch_radius_px: u32,
    /// Each feature is searched this far around the view's shift, pixels.
    pub local_search_px: u32,
    /// The least normalised correlation a match must reach.
    pub min_score: f32,
    /// A second peak (two pixels or more away) within this of the best
    /// makes a match ambiguous.
    pub rival_margin: f32,
    /// A match within this of the pose is an inlier, view pixels.
    pub inlier_px: f64,
    /// Fewest inliers a pose is accepted with.
    pub min_inliers: usize,
    /// Least fraction of the matches that must be inliers.
    pub min_inlier_fraction: f64,
    /// The inliers must span at least this fraction of the frame's width
    /// or height (else the geometry is degenerate).
    pub min_spread: f64,
    /// A measured pose further than this from the prediction is refused,
    /// metres ...
    pub max_correction_m: f64,
    /// ... or turned further than this, degrees.
    pub max_correction_deg: f64,
    /// A pose whose position sigma is larger than this is refused as
    /// ill-conditioned, metres.
    pub max_sigma_m: f64,
    /// The reprojection error's sigma is taken as at least this, view
    /// pixels.
    pub min_pixel_sigma_px: f64,
    /// The pitch and roll the glasses' gravity sensor gives, one sigma,
    /// degrees: what the camera's tilt is weighed against.
    pub gravity_tilt_sigma_deg: f64,
    /// The whole view's shift is searched over this many of the pose's
    /// claimed sigmas (heading, and the position's parallax at 10 m).
    pub search_sigmas: f64,
    /// ... at most this far, degrees.
    pub max_search_deg: f64,
}

impl Default for PoseRegisterOptions {
    fn default() -> Self {
        Self {
            downsample: 0,
            cells: [14, 8],
            min_corner: 2e-3,
            patch_radius_px: 4,
            local_search_px: 4,
            min_score: 0.55,
            rival_margin: 0.04,
            inlier_px: 1.5,
            min_inliers: 12,
            min_inlier_fraction: 0.3,
            min_spread: 0.3,
            max_correction_m: 4.0,
            max_correction_deg: 12.0,
            max_sigma_m: 2.0,
            min_pixel_sigma_px: 0.3,
            gravity_tilt_sigma_deg: 0.5,
            search_sigmas: 3.0,
            max_search_deg: 10.0,
        }
    }
}

impl PoseRegisterOptions {
    pub(super) fn check(&self) -> Result<(), RegisterError> {
        let ok = self.downsample <= 64
            && (1..=64).contains(&self.cells[0])
            && (1..=64).contains(&self.cells[1])
            && self.min_corner.is_finite()
            && (1..=16).contains(&self.patch_radius_px)
            && self.local_search_px <= 32
            && self.min_score.is_finite()
            && self.rival_margin.is_finite()
            && self.inlier_px.is_finite()
            && self.inlier_px > 0.0
            && self.min_inliers >= 4
            && (0.0..=1.0).contains(&self.min_inlier_fraction)
            && (0.0..=1.0).contains(&self.min_spread)
            && self.max_correction_m.is_finite()
            && self.max_correction_m > 0.0
            && self.max_correction_deg.is_finite()
            && self.max_correction_deg > 0.0
            && self.max_sigma_m.is_finite()
            && self.max_sigma_m > 0.0
            && self.min_pixel_sigma_px.is_finite()
            && self.min_pixel_sigma_px > 0.0
            && self.gravity_tilt_sigma_deg.is_finite()
            && self.gravity_tilt_sigma_deg > 0.0
            && self.search_sigmas.is_finite()
            && self.search_sigmas >= 0.0
            && self.max_search_deg.is_finite()
            && (0.0..=45.0).contains(&self.max_search_deg);
        if ok {
            Ok(())
        } else {
            Err(RegisterError::BadOption("pose"))
        }
    }
}

/// A grey image.
#[derive(Debug, Clone)]
struct Plane {
    w: usize,
    h: usize,
    v: Vec<f32>,
}

impl Plane {
    fn at(&self, x: usize, y: usize) -> f32 {
        self.v[y * self.w + x]
    }
}

/// A pinhole at the view's scale.
#[derive(Debug, Clone, Copy)]
struct ViewK {
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    w: usize,
    h: usize,
}

impl ViewK {
    fn of(k: &Intrinsics, factor: u32) -> Self {
        let f = factor as f64;
        Self {
            fx: k.fx / f,
            fy: k.fy / f,
            cx: k.cx / f,
            cy: k.cy / f,
            w: (k.width / factor) as usize,
            h: (k.height / factor) as usize,
        }
    }

    /// The normalised image position (`x / z`, `y / z`) of view position
    /// `(u, v)` (pixel centres at half-integers).
    fn normalised(&self, u: f64, v: f64) -> DVec2 {
        DVec2::new((u - self.cx) / self.fx, (v - self.cy) / self.fy)
    }
}

/// The frame's brightness averaged over `factor` x `factor` blocks.
fn downsample_luma(frame: &RgbImage, factor: u32, w: usize, h: usize) -> Plane {
    let f = factor as usize;
    let mut v = vec![0f32; w * h];
    let inv = 1.0 / (f * f) as f32;
    for (y, row) in v.chunks_mut(w).enumerate() {
        for (x, out) in row.iter_mut().enumerate() {
            let mut acc = 0.0;
            for yy in y * f..(y + 1) * f {
                for xx in x * f..(x + 1) * f {
                    acc += luma(frame.get_pixel(xx as u32, yy as u32).0);
                }
            }
            *out = acc * inv;
        }
    }
    Plane { w, h, v }
}

/// A 3 x 3 box blur (edges clamped).
fn blur3(p: &Plane) -> Plane {
    let (w, h) = (p.w, p.h);
    let mut out = vec![0f32; w * h];
    for y in 0..h {
        for x in 0..w {
            let mut acc = 0.0;
            for dy in -1i64..=1 {
                for dx in -1i64..=1 {
                    let xx = (x as i64 + dx).clamp(0, w as i64 - 1) as usize;
                    let yy = (y as i64 + dy).clamp(0, h as i64 - 1) as usize;
                    acc += p.at(xx, yy);
                }
            }
            out[y * w + x] = acc / 9.0;
        }
    }
    Plane { w, h, v: out }
}

/// The brightness's gradients (central differences; zero at the border).
fn gradients(p: &Plane) -> (Plane, Plane) {
    let (w, h) = (p.w, p.h);
    let (mut gx, mut gy) = (vec![0f32; w * h], vec![0f32; w * h]);
    for y in 1..h.saturating_sub(1) {
        for x in 1..w.saturating_sub(1) {
            gx[y * w + x] = 0.5 * (p.at(x + 1, y) - p.at(x - 1, y));
            gy[y * w + x] = 0.5 * (p.at(x, y + 1) - p.at(x, y - 1));
        }
    }
    (Plane { w, h, v: gx }, Plane { w, h, v: gy })
}

fn magnitude(gx: &Plane, gy: &Plane) -> Plane {
    Plane {
        w: gx.w,
        h: gx.h,
        v: gx.v.iter().zip(&gy.v).map(|(a, b)| a.hypot(*b)).collect(),
    }
}

/// The panorama seen from the predicted camera: brightness, and the depth
/// of the point that drew each pixel.
struct View {
    luma: Plane,
    /// Per pixel: the depth along the optical axis (infinite: sky).
    z: Vec<f32>,
}

fn render_view(
    reference: &PanoramaReference,
    world_from_camera: DQuat,
    centre: DVec3,
    kv: &ViewK,
) -> View {
    let (w, h) = (kv.w, kv.h);
    let m = glam::Mat3::from_quat(world_from_camera.inverse().as_quat());
    let c = centre.as_vec3();
    let (fx, fy, cx, cy) = (kv.fx as f32, kv.fy as f32, kv.cx as f32, kv.cy as f32);
    let mut z = vec![f32::INFINITY; w * h];
    let mut lum = vec![0f32; w * h];
    for p in &reference.points {
        let d = glam::Vec3::from(p.pos_enu) - c;
        let pc = m * d;
        if pc.z < 0.5 {
            continue;
        }
        let (u, v) = (fx * pc.x / pc.z + cx, fy * pc.y / pc.z + cy);
        if !(u > -2.0 && v > -2.0 && u < w as f32 + 2.0 && v < h as f32 + 2.0) {
            continue;
        }
        // Half the point's footprint, pixels: a near point covers more.
        let r = (0.5 * p.size_m * fx / pc.z).ceil().clamp(0.0, 3.0) as i64;
        let (ui, vi) = (u.floor() as i64, v.floor() as i64);
        for yy in (vi - r).max(0)..=(vi + r).min(h as i64 - 1) {
            for xx in (ui - r).max(0)..=(ui + r).min(w as i64 - 1) {
                let i = yy as usize * w + xx as usize;
                if pc.z < z[i] {
                    z[i] = pc.z;
                    lum[i] = p.luma;
                }
            }
        }
    }
    // The sky: the panorama along each ray's direction.
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            if z[i].is_infinite() {
                let dir = world_from_camera
                    * DVec3::new(
                        (x as f64 + 0.5 - kv.cx) / kv.fx,
                        (y as f64 + 0.5 - kv.cy) / kv.fy,
                        1.0,
                    );
                lum[i] = reference.luma_along(dir.normalize());
            }
        }
    }
    View {
        luma: Plane { w, h, v: lum },
        z,
    }
}

/// A feature of the view: its pixel and its point.
#[derive(Debug, Clone, Copy)]
struct Feature {
    x: usize,
    y: usize,
    point: DVec3,
}

/// The strongest corner of each grid cell that lies on a point, at least
/// `margin` from the border.
fn features(
    view: &View,
    kv: &ViewK,
    world_from_camera: DQuat,
    o: &PoseRegisterOptions,
    margin: usize,
) -> Vec<Feature> {
    let p = &view.luma;
    let (w, h) = (p.w, p.h);
    let (gx, gy) = gradients(p);
    let mut strength = vec![0f32; w * h];
    for y in margin.max(3)..h.saturating_sub(margin.max(3)) {
        for x in margin.max(3)..w.saturating_sub(margin.max(3)) {
            let (mut a, mut b, mut c) = (0f32, 0f32, 0f32);
            for yy in y - 2..=y + 2 {
                for xx in x - 2..=x + 2 {
                    let (ix, iy) = (gx.at(xx, yy), gy.at(xx, yy));
                    a += ix * ix;
                    b += ix * iy;
                    c += iy * iy;
                }
            }
            // The smaller eigenvalue of [[a, b], [b, c]] (Shi-Tomasi), in
            // f32 per pixel: `segment::pairs` solves the same matrix in f64
            // for its eigenvector, which this hot loop does not need.
            let half_tr = 0.5 * (a + c);
            strength[y * w + x] = half_tr - (0.25 * (a - c) * (a - c) + b * b).sqrt();
        }
    }
    let [cols, rows] = [o.cells[0] as usize, o.cells[1] as usize];
    let mut out = Vec::new();
    for r in 0..rows {
        for cidx in 0..cols {
            let (x0, x1) = (cidx * w / cols, (cidx + 1) * w / cols);
            let (y0, y1) = (r * h / rows, (r + 1) * h / rows);
            let mut best: Option<(f32, usize, usize)> = None;
            for y in y0..y1 {
                for x in x0..x1 {
                    let s = strength[y * w + x];
                    if s >= o.min_corner && best.is_none_or(|b| s > b.0) {
                        best = Some((s, x, y));
                    }
                }
            }
            let Some((_, x, y)) = best else { continue };
            // The nearest depth within a pixel (a corner against the sky
            // lies on its building), the pixel's centre lifted to it: the
            // point that drew the pixel may lie up to its splat's radius
            // off the centre.
            let mut near: Option<f32> = None;
            for yy in y.saturating_sub(1)..=(y + 1).min(h - 1) {
                for xx in x.saturating_sub(1)..=(x + 1).min(w - 1) {
                    let z = view.z[yy * w + xx];
                    if z.is_finite() && near.is_none_or(|n| z < n) {
                        near = Some(z);
                    }
                }
            }
            if let Some(z) = near {
                let n = kv.normalised(x as f64 + 0.5, y as f64 + 0.5);
                let z = z as f64;
                out.push(Feature {
                    x,
                    y,
                    point: world_from_camera * DVec3::new(n.x * z, n.y * z, z),
                });
            }
        }
    }
    out
}

/// A patch of `p` around `(x, y)`, zero-mean and unit-norm; `None` when it
/// is flat.
fn patch(p: &Plane, x: usize, y: usize, r: usize) -> Option<Vec<f32>> {
    let mut v = Vec::with_capacity((2 * r + 1) * (2 * r + 1));
    for yy in y - r..=y + r {
        v.extend_from_slice(&p.v[yy * p.w + x - r..=yy * p.w + x + r]);
    }
    let mean = v.iter().sum::<f32>() / v.len() as f32;
    let mut norm = 0.0;
    for a in &mut v {
        *a -= mean;
        norm += *a * *a;
    }
    if norm < 1e-10 {
        return None;
    }
    let inv = 1.0 / norm.sqrt();
    v.iter_mut().for_each(|a| *a *= inv);
    Some(v)
}

/// The normalised correlation of the unit patch `a` with `p`'s patch at
/// `(x, y)`; `None` where it is flat.
fn zncc_at(a: &[f32], p: &Plane, x: usize, y: usize, r: usize) -> Option<f32> {
    let n = ((2 * r + 1) * (2 * r + 1)) as f32;
    let (mut s, mut ss, mut sa) = (0f32, 0f32, 0f32);
    let mut k = 0;
    for yy in y - r..=y + r {
        let row = &p.v[yy * p.w + x - r..=yy * p.w + x + r];
        for b in row {
            s += b;
            ss += b * b;
            sa += a[k] * b;
            k += 1;
        }
    }
    let var = ss - s * s / n;
    (var > 1e-10).then(|| sa / var.sqrt())
}

/// The shift of the whole view (view pixels) that best matches the frame,
/// searched to `sx`, `sy` either way: every second shift, then around the
/// best; each compared on a lattice of every second pixel.
fn global_shift(view: &Plane, frame: &Plane, sx: i64, sy: i64) -> Option<(i64, i64, f64)> {
    let (w, h) = (view.w as i64, view.h as i64);
    let score = |dx: i64, dy: i64| -> Option<f64> {
        let (mut n, mut sa, mut sb, mut saa, mut sbb, mut sab) =
            (0f64, 0f64, 0f64, 0f64, 0f64, 0f64);
        let (x0, x1) = ((-dx).max(0), (w - dx).min(w));
        let (y0, y1) = ((-dy).max(0), (h - dy).min(h));
        for y in (y0..y1).step_by(2) {
            for x in (x0..x1).step_by(2) {
                let a = view.v[(y * w + x) as usize] as f64;
                let b = frame.v[((y + dy) * w + x + dx) as usize] as f64;
                n += 1.0;
                sa += a;
                sb += b;
                saa += a * a;
                sbb += b * b;
                sab += a * b;
            }
        }
        if n < 0.25 * (w * h) as f64 / 4.0 {
            return None;
        }
        let va = saa - sa * sa / n;
        let vb = sbb - sb * sb / n;
        (va > 1e-12 && vb > 1e-12).then(|| (sab - sa * sb / n) / (va * vb).sqrt())
    };
    let mut best: Option<(i64, i64, f64)> = None;
    let consider = |dx: i64, dy: i64, best: &mut Option<(i64, i64, f64)>| {
        if let Some(s) = score(dx, dy) {
            if best.is_none_or(|b| s > b.2) {
                *best = Some((dx, dy, s));
            }
        }
    };
    for dy in (-sy..=sy).step_by(2) {
        for dx in (-sx..=sx).step_by(2) {
            consider(dx, dy, &mut best);
        }
    }
    let (bx, by, _) = best?;
    for dy in by - 1..=by + 1 {
        for dx in bx - 1..=bx + 1 {
            if dx.abs() <= sx + 1 && dy.abs() <= sy + 1 {
                consider(dx, dy, &mut best);
            }
        }
    }
    best
}

/// A feature found in the frame: where (view pixels, centres at
/// half-integers), its point, and the feature it is.
#[derive(Debug, Clone, Copy)]
struct Match {
    at: DVec2,
    point: DVec3,
    feature: Feature,
}

fn parabola(l: f32, c: f32, r: f32) -> f64 {
    let d = l - 2.0 * c + r;
    if d.abs() < 1e-9 {
        0.0
    } else {
        (0.5 * (l - r) / d).clamp(-0.5, 0.5) as f64
    }
}

fn match_features(
    feats: &[Feature],
    view_g: &Plane,
    frame_g: &Plane,
    shift: (i64, i64),
    o: &PoseRegisterOptions,
) -> Vec<Match> {
    let r = o.patch_radius_px as usize;
    let s = o.local_search_px as i64;
    let (w, h) = (frame_g.w as i64, frame_g.h as i64);
    let mut out = Vec::new();
    let side = (2 * s + 1) as usize;
    for f in feats {
        let Some(a) = patch(view_g, f.x, f.y, r) else {
            continue;
        };
        let (cx, cy) = (f.x as i64 + shift.0, f.y as i64 + shift.1);
        let mut scores = vec![f32::NEG_INFINITY; side * side];
        let mut best: Option<(f32, i64, i64)> = None;
        for dy in -s..=s {
            for dx in -s..=s {
                let (x, y) = (cx + dx, cy + dy);
                if x < r as i64 || y < r as i64 || x >= w - r as i64 || y >= h - r as i64 {
                    continue;
                }
                if let Some(z) = zncc_at(&a, frame_g, x as usize, y as usize, r) {
                    scores[((dy + s) as usize) * side + (dx + s) as usize] = z;
                    if best.is_none_or(|b| z > b.0) {
                        best = Some((z, dx, dy));
                    }
                }
            }
        }
        let Some((z, bx, by)) = best else { continue };
        if z < o.min_score {
            continue;
        }
        let rival = (-s..=s)
            .flat_map(|dy| (-s..=s).map(move |dx| (dx, dy)))
            .filter(|(dx, dy)| (dx - bx).abs() >= 2 || (dy - by).abs() >= 2)
            .map(|(dx, dy)| scores[((dy + s) as usize) * side + (dx + s) as usize])
            .fold(f32::NEG_INFINITY, f32::max);
        if rival > z - o.rival_margin {
            continue;
        }
        let at_score = |dx: i64, dy: i64| {
            if dx.abs() > s || dy.abs() > s {
                return z;
            }
            let v = scores[((dy + s) as usize) * side + (dx + s) as usize];
            if v.is_finite() {
                v
            } else {
                z
            }
        };
        let sub_x = parabola(at_score(bx - 1, by), z, at_score(bx + 1, by));
        let sub_y = parabola(at_score(bx, by - 1), z, at_score(bx, by + 1));
        out.push(Match {
            at: DVec2::new(
                (cx + bx) as f64 + 0.5 + sub_x,
                (cy + by) as f64 + 0.5 + sub_y,
            ),
            point: f.point,
            feature: *f,
        });
    }
    out
}

/// A pose: the camera's rotation to the world and its centre (relative to
/// the predicted centre).
#[derive(Debug, Clone, Copy)]
struct Solved {
    world_from_camera: DMat3,
    centre: DVec3,
}

/// The reprojection residual of `m` (normalised image units) under `s`,
/// with its Jacobian with respect to a turn of the camera in the world's
/// frame (radians) and a move of its centre (metres); `None` behind.
fn residual(s: &Solved, obs: DVec2, point: DVec3) -> Option<(DVec2, [[f64; 6]; 2])> {
    let r = s.world_from_camera.transpose();
    let v = point - s.centre;
    let p = r * v;
    if p.z < 0.1 {
        return None;
    }
    let (x, y) = (p.x / p.z, p.y / p.z);
    let res = obs - DVec2::new(x, y);
    // d p / d omega = R^T [v]x, d p / d c = -R^T.
    let vx = DMat3::from_cols(
        DVec3::new(0.0, v.z, -v.y),
        DVec3::new(-v.z, 0.0, v.x),
        DVec3::new(v.y, -v.x, 0.0),
    );
    let dw = r * vx;
    let dc = -r;
    let mut j = [[0.0; 6]; 2];
    for col in 0..3 {
        let (mw, mc) = (dw.col(col), dc.col(col));
        j[0][col] = (mw.x - x * mw.z) / p.z;
        j[1][col] = (mw.y - y * mw.z) / p.z;
        j[0][col + 3] = (mc.x - x * mc.z) / p.z;
        j[1][col + 3] = (mc.y - y * mc.z) / p.z;
    }
    Some((res, j))
}

/// Gauss-Newton with Huber weights (`huber` in normalised units) on the
/// matches; the pose and the unweighted normal matrix.
fn refine(
    mut s: Solved,
    obs: &[(DVec2, DVec3)],
    huber: f64,
    iterations: usize,
) -> Option<(Solved, Matrix6<f64>)> {
    for _ in 0..iterations {
        let (mut hm, mut g) = (Matrix6::<f64>::zeros(), Vector6::<f64>::zeros());
        for (o, p) in obs {
            let Some((r, j)) = residual(&s, *o, *p) else {
                continue;
            };
            let w = if r.length() > huber {
                huber / r.length()
            } else {
                1.0
            };
            for (row, rv) in [r.x, r.y].into_iter().enumerate() {
                let jr = Vector6::from_row_slice(&j[row]);
                hm += w * jr * jr.transpose();
                g += w * jr * rv;
            }
        }
        let step = hm.try_inverse()? * g;
        if !step.iter().all(|v| v.is_finite()) {
            return None;
        }
        let omega = DVec3::new(step[0], step[1], step[2]);
        let turn = DMat3::from_quat(DQuat::from_scaled_axis(omega));
        s.world_from_camera = turn * s.world_from_camera;
        s.centre += DVec3::new(step[3], step[4], step[5]);
        if step.norm() < 1e-9 {
            break;
        }
    }
    let mut hm = Matrix6::<f64>::zeros();
    for (o, p) in obs {
        if let Some((_, j)) = residual(&s, *o, *p) {
            for row in &j {
                let jr = Vector6::from_row_slice(row);
                hm += jr * jr.transpose();
            }
        }
    }
    Some((s, hm))
}

/// The RANSAC's inlier threshold on Lambda Twist's residual, `1 - cos` of
/// the angle between bearings, for `px` view pixels at focal length `f`.
fn bearing_threshold(px: f64, f: f64) -> f64 {
    1.0 - (px / f).atan().cos()
}

/// The pose from the matches: P3P in ARRSAC, then refined.
fn solve(
    matches: &[Match],
    kv: &ViewK,
    o: &PoseRegisterOptions,
) -> Result<(Solved, Matrix6<f64>, Vec<usize>, f64), RegisterError> {
    let obs: Vec<(DVec2, DVec3)> = matches
        .iter()
        .map(|m| (kv.normalised(m.at.x, m.at.y), m.point))
        .collect();
    let data: Vec<FeatureWorldMatch<Unit<Vector3<f64>>>> = obs
        .iter()
        .map(|(n, p)| {
            FeatureWorldMatch(
                Unit::new_normalize(Vector3::new(n.x, n.y, 1.0)),
                WorldPoint(Vector4::new(p.x, p.y, p.z, 1.0)),
            )
        })
        .collect();
    let mut arrsac = Arrsac::new(
        bearing_threshold(o.inlier_px, kv.fx),
        ChaCha8Rng::seed_from_u64(0x5eed_9a7e),
    );
    let (model, inliers): (WorldToCamera, Vec<usize>) = arrsac
        .model_inliers(&LambdaTwist::new(), data.iter().cloned())
        .ok_or(RegisterError::NoPose {
            matches: matches.len(),
        })?;
    let rot = model.0.rotation.matrix();
    let t = model.0.translation.vector;
    let camera_from_world = DMat3::from_cols_array(&[
        rot[(0, 0)],
        rot[(1, 0)],
        rot[(2, 0)],
        rot[(0, 1)],
        rot[(1, 1)],
        rot[(2, 1)],
        rot[(0, 2)],
        rot[(1, 2)],
        rot[(2, 2)],
    ]);
    let world_from_camera = camera_from_world.transpose();
    let start = Solved {
        world_from_camera,
        centre: -(world_from_camera * DVec3::new(t.x, t.y, t.z)),
    };
    if !(start.centre.is_finite() && start.world_from_camera.is_finite()) {
        return Err(RegisterError::NoPose {
            matches: matches.len(),
        });
    }
    let in_obs: Vec<(DVec2, DVec3)> = inliers.iter().map(|&i| obs[i]).collect();
    let huber = o.inlier_px / kv.fx;
    let (s, _) = refine(start, &in_obs, huber, 8).ok_or(RegisterError::Degenerate(
        "the inliers' normal equations are singular",
    ))?;
    // The inliers again, under the refined pose, and a last refinement.
    let inliers: Vec<usize> = obs
        .iter()
        .enumerate()
        .filter(|(_, (n, p))| {
            residual(&s, *n, *p).is_some_and(|(r, _)| r.length() * kv.fx <= o.inlier_px)
        })
        .map(|(i, _)| i)
        .collect();
    let in_obs: Vec<(DVec2, DVec3)> = inliers.iter().map(|&i| obs[i]).collect();
    let (s, hm) = refine(s, &in_obs, huber, 4).ok_or(RegisterError::Degenerate(
        "the inliers' normal equations are singular",
    ))?;
    let sq: f64 = in_obs
        .iter()
        .filter_map(|(n, p)| residual(&s, *n, *p))
        .map(|(r, _)| r.length_squared())
        .sum();
    let dof = (2 * in_obs.len()).saturating_sub(6).max(1) as f64;
    let sigma = (sq / dof).sqrt().max(o.min_pixel_sigma_px / kv.fx);
    Ok((s, hm, inliers, sigma))
}

/// What a registration saw, for contact sheets and debugging
/// ([`register_pose_traced`]).
#[derive(Debug, Clone, Default)]
pub struct RegistrationTrace {
    /// The view's downsampling factor from the frame.
    pub factor: u32,
    /// The panorama seen from the predicted pose (brightness).
    pub view: image::GrayImage,
    /// The frame at the view's scale (brightness).
    pub frame: image::GrayImage,
    /// The view's features, view pixels.
    pub features: Vec<[f32; 2]>,
    /// The shift of the whole view found, view pixels.
    pub shift_px: [i64; 2],
    /// Each match: the feature in the view and where the frame has it.
    pub matches: Vec<([f32; 2], [f32; 2])>,
    /// Per match, whether it agrees with the pose.
    pub inliers: Vec<bool>,
}

fn to_gray(p: &Plane) -> image::GrayImage {
    image::GrayImage::from_fn(p.w as u32, p.h as u32, |x, y| {
        image::Luma([(p.at(x as usize, y as usize).clamp(0.0, 1.0) * 255.0).round() as u8])
    })
}

/// Registers `frame` (intrinsics `k`, taken at `pose`) against
/// `reference` in six degrees of freedom: see the [module's
/// doc](self).
pub fn register_pose(
    frame: &RgbImage,
    k: &Intrinsics,
    pose: &Pose,
    reference: &PanoramaReference,
    options: &RegisterOptions,
) -> Result<Registration, RegisterError> {
    register_inner(frame, k, pose, reference, options, None)
}

/// [`register_pose`], and what it saw on the way.
pub fn register_pose_traced(
    frame: &RgbImage,
    k: &Intrinsics,
    pose: &Pose,
    reference: &PanoramaReference,
    options: &RegisterOptions,
) -> (Result<Registration, RegisterError>, RegistrationTrace) {
    let mut trace = RegistrationTrace::default();
    let r = register_inner(frame, k, pose, reference, options, Some(&mut trace));
    (r, trace)
}

fn register_inner(
    frame: &RgbImage,
    k: &Intrinsics,
    pose: &Pose,
    reference: &PanoramaReference,
    options: &RegisterOptions,
    mut trace: Option<&mut RegistrationTrace>,
) -> Result<Registration, RegisterError> {
    check_inputs(frame, k, pose, options)?;
    let (w, h) = (u64::from(k.width), u64::from(k.height));
    if w > 4 * h || h > 4 * w {
        return Err(RegisterError::FrameAspect {
            width: k.width,
            height: k.height,
        });
    }
    let o = &options.pose;
    o.check()?;
    let factor = view_factor(k, reference, o);
    let kv = ViewK::of(k, factor);
    let margin = (o.patch_radius_px + o.local_search_px) as usize + 2;
    if kv.w < 2 * margin + 16 || kv.h < 2 * margin + 8 {
        return Err(RegisterError::FrameTooSmall {
            width: k.width,
            height: k.height,
        });
    }
    if kv.w * kv.h > MAX_VIEW_PIXELS {
        return Err(RegisterError::TooLarge(kv.w * kv.h));
    }
    let half_fov = (0.5 * k.width as f64 / k.fx).atan().to_degrees();
    if half_fov > 80.0 {
        return Err(RegisterError::BadInput("field of view (over 160 degrees)"));
    }

    // 1. The panorama as seen from the predicted pose.
    let centre = pose.pos_enu;
    let view = render_view(reference, pose.world_from_camera, centre, &kv);
    let feats = features(&view, &kv, pose.world_from_camera, o, margin);
    if let Some(t) = trace.as_deref_mut() {
        t.factor = factor;
        t.view = to_gray(&view.luma);
        t.features = feats
            .iter()
            .map(|f| [f.x as f32 + 0.5, f.y as f32 + 0.5])
            .collect();
    }
    if feats.len() < o.min_inliers {
        return Err(RegisterError::TooFewFeatures {
            found: feats.len(),
            needed: o.min_inliers,
            what: "the panorama's view",
        });
    }

    // 2. The frame, and both as gradient magnitudes.
    let frame_l = blur3(&downsample_luma(frame, factor, kv.w, kv.h));
    if let Some(t) = trace.as_deref_mut() {
        t.frame = to_gray(&frame_l);
    }
    let (fgx, fgy) = gradients(&frame_l);
    let frame_g = magnitude(&fgx, &fgy);
    let frame_strength = frame_g.v.iter().filter(|g| **g > 0.004).count();
    if frame_strength < kv.w * kv.h / 50 {
        return Err(RegisterError::TooFewFeatures {
            found: frame_strength,
            needed: kv.w * kv.h / 50,
            what: "the camera frame (edge pixels)",
        });
    }
    let (vgx, vgy) = gradients(&blur3(&view.luma));
    let view_g = magnitude(&vgx, &vgy);

    // 3. The whole view's shift, then each feature.
    let (sigma_deg, accuracy_m) = claimed_sigmas(pose, options);
    // The position's parallax at 10 m, beside the heading's own error.
    let parallax_deg = (accuracy_m / 10.0).atan().to_degrees();
    let search_deg = (o.search_sigmas * sigma_deg.hypot(parallax_deg)).clamp(1.0, o.max_search_deg);
    let px_per_deg = kv.fx * 1f64.to_radians();
    let sx = (search_deg * px_per_deg).ceil() as i64;
    let sy = ((0.5 * search_deg).max(1.0) * px_per_deg).ceil() as i64;
    let (dx, dy, _) = global_shift(
        &view_g,
        &frame_g,
        sx.min(kv.w as i64 / 3),
        sy.min(kv.h as i64 / 3),
    )
    .ok_or(RegisterError::TooLittleOverlap(0.0))?;
    let matches = match_features(&feats, &view_g, &frame_g, (dx, dy), o);
    if let Some(t) = trace.as_deref_mut() {
        t.shift_px = [dx, dy];
        t.matches = matches
            .iter()
            .map(|m| {
                let f = &m.feature;
                (
                    [f.x as f32 + 0.5, f.y as f32 + 0.5],
                    [m.at.x as f32, m.at.y as f32],
                )
            })
            .collect();
    }
    if matches.len() < o.min_inliers {
        return Err(RegisterError::TooFewMatches {
            matches: matches.len(),
            features: feats.len(),
            needed: o.min_inliers,
        });
    }

    // 4. The pose.
    let (solved, hm, inliers, sigma_norm) = solve(&matches, &kv, o)?;
    if let Some(t) = trace {
        t.inliers = (0..matches.len()).map(|i| inliers.contains(&i)).collect();
    }
    let fraction = inliers.len() as f64 / matches.len() as f64;
    if inliers.len() < o.min_inliers || fraction < o.min_inlier_fraction {
        return Err(RegisterError::TooFewInliers {
            inliers: inliers.len(),
            matches: matches.len(),
            needed: o.min_inliers,
        });
    }
    let spread = inlier_spread(&matches, &inliers, &kv);
    if spread < o.min_spread {
        return Err(RegisterError::Degenerate(
            "the inliers crowd into a small part of the frame",
        ));
    }
    let cov = hm.try_inverse().ok_or(RegisterError::Degenerate(
        "the pose is not determined by the inliers",
    ))? * (sigma_norm * sigma_norm);
    let measured = Pose {
        world_from_camera: DQuat::from_mat3(&solved.world_from_camera).normalize(),
        pos_enu: centre + solved.centre,
        ..*pose
    };
    full_registration(
        pose,
        Measured {
            pose: &measured,
            cov: &cov,
            matches: &matches,
            inliers: &inliers,
            reprojection_px: sigma_norm * kv.fx,
            features: feats.len(),
            search_deg,
            prior_sigma_deg: sigma_deg,
            prior_accuracy_m: accuracy_m,
            reference_sigma: (options.reference_sigma_m, options.reference_sigma_deg),
        },
        o,
    )
}

/// What [`full_registration`] turns into a [`Registration`]: the pose
/// solved, its covariance and what it rests on, and what was searched from.
struct Measured<'a> {
    pose: &'a Pose,
    cov: &'a Matrix6<f64>,
    matches: &'a [Match],
    inliers: &'a [usize],
    reprojection_px: f64,
    features: usize,
    search_deg: f64,
    prior_sigma_deg: f64,
    prior_accuracy_m: f64,
    /// The reference's own pose uncertainty, metres per axis and degrees.
    reference_sigma: (f64, f64),
}

/// The view's downsampling factor.
fn view_factor(k: &Intrinsics, reference: &PanoramaReference, o: &PoseRegisterOptions) -> u32 {
    let by_width = k.width.div_ceil(MAX_VIEW_WIDTH).max(1);
    let chosen = if o.downsample > 0 {
        o.downsample
    } else {
        let frame_ppd = k.fx * 1f64.to_radians();
        let pano_ppd = reference.width as f64 / 360.0;
        (frame_ppd / (1.8 * pano_ppd)).ceil().max(1.0) as u32
    };
    chosen.max(by_width).max(1)
}

/// The larger of the inliers' spans across and down the frame, as
/// fractions of its width and height.
fn inlier_spread(matches: &[Match], inliers: &[usize], kv: &ViewK) -> f64 {
    let (mut lo, mut hi) = (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY));
    for &i in inliers {
        lo = lo.min(matches[i].at);
        hi = hi.max(matches[i].at);
    }
    let d = (hi - lo).max(DVec2::ZERO);
    (d.x / kv.w as f64).max(d.y / kv.h as f64)
}

fn full_registration(
    pose: &Pose,
    m: Measured,
    o: &PoseRegisterOptions,
) -> Result<Registration, RegisterError> {
    let Measured {
        pose: measured,
        cov,
        matches,
        inliers,
        reprojection_px,
        features,
        search_deg,
        prior_sigma_deg,
        prior_accuracy_m,
        reference_sigma: (reference_sigma_m, reference_sigma_deg),
    } = m;
    let heading_offset_deg = bearing_diff_deg(pose.heading_deg(), measured.heading_deg());
    let d = measured.pos_enu - pose.pos_enu;
    // The turn from the prediction to the measurement, in the camera's
    // frame: about x the pitch, about z the roll.
    let mut turn = pose.world_from_camera.inverse() * measured.world_from_camera;
    if turn.w < 0.0 {
        // The same turn, the short way round.
        turn = -turn;
    }
    let turn_cam = turn.to_scaled_axis();
    let angle_deg = turn_cam.length().to_degrees();
    if d.length() > o.max_correction_m || angle_deg > o.max_correction_deg {
        return Err(RegisterError::FarCorrection {
            metres: d.length(),
            degrees: angle_deg,
        });
    }
    // Heading is minus the turn about Up (clockwise positive).
    let deg = 1f64.to_degrees();
    let ref_deg2 = reference_sigma_deg.powi(2);
    let ref_m2 = reference_sigma_m.powi(2);
    let c = |i: usize, j: usize| cov[(i, j)];
    let covariance = [
        [
            c(2, 2) * deg * deg + ref_deg2,
            -c(2, 3) * deg,
            -c(2, 4) * deg,
        ],
        [-c(3, 2) * deg, c(3, 3) + ref_m2, c(3, 4)],
        [-c(4, 2) * deg, c(4, 3), c(4, 4) + ref_m2],
    ];
    let position_sigma_m = (0.5 * (covariance[1][1] + covariance[2][2])).sqrt();
    if !(position_sigma_m.is_finite() && covariance[0][0].is_finite())
        || position_sigma_m > o.max_sigma_m
    {
        return Err(RegisterError::Degenerate(
            "the inliers leave the position undetermined",
        ));
    }
    // The tilt's sigma: the world-frame turn's horizontal axes.
    let tilt_sigma_deg = (0.5 * (c(0, 0) + c(1, 1))).sqrt() * deg;
    let mut ranges: Vec<f64> = inliers
        .iter()
        .map(|&i| (matches[i].point - (measured.pos_enu - pose.pos_enu)).length())
        .collect();
    ranges.sort_by(f64::total_cmp);
    let median_range_m = ranges
        .get(ranges.len() / 2)
        .copied()
        .unwrap_or(f64::INFINITY);
    Ok(Registration {
        heading_offset_deg,
        score: inliers.len() as f64 / matches.len() as f64,
        overlap: matches.len() as f64 / features.max(1) as f64,
        search_deg,
        sigma_deg: covariance[0][0].sqrt(),
        prior_sigma_deg,
        position_offset_enu: [d.x, d.y],
        position_sigma_m,
        prior_accuracy_m,
        median_range_m,
        full: Some(FullPose {
            covariance,
            tilt_offset_deg: [turn_cam.x.to_degrees(), turn_cam.z.to_degrees()],
            tilt_sigma_deg: tilt_sigma_deg.hypot(reference_sigma_deg),
            prior_tilt_sigma_deg: o.gravity_tilt_sigma_deg,
            height_offset_m: d.z,
            height_sigma_m: c(5, 5).sqrt().hypot(reference_sigma_m),
            matches: matches.len(),
            inliers: inliers.len(),
            reprojection_px,
        }),
    })
}
