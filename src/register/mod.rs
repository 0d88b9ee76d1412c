//! Registering the glasses' camera frame against a panorama: the heading,
//! measured from the image.
//!
//! Takes a frame of the glasses' camera (rigid with the display and
//! calibrated to it, so that it shares the display's pose), its
//! [`Intrinsics`], the pose the localiser gives for it (after smoothing or
//! fusion), and a [`PanoramaReference`]: a panorama's pixels placed in the
//! map's frame by their depth, with its sky as directions. Gives the
//! heading correction that lines the frame up with the panorama as seen
//! from that pose ([`Registration`]), or says why there is none
//! ([`RegisterError`]).
//!
//! Pitch and roll come from the glasses' gravity sensor and are taken as
//! they are. Heading is what localisers get worst (IMAGO's 2 degrees move
//! a highlight by a tenth of the Moverio's view), and a turn about the
//! vertical is exactly a shift in azimuth. So both images are resampled
//! onto one grid of azimuth (from the pose's heading) by elevation,
//! [`RegisterOptions::cell_deg`] a cell, about the pose's position:
//!
//! - the frame through its intrinsics and the pose's rotation (bilinear);
//! - the panorama by projecting its points from the pose's position, the
//!   nearest winning each cell and each covering the cells its panorama
//!   pixel covers from there; the sky fills what no point reaches.
//!
//! The correction is the shift, within three of the pose's claimed heading
//! sigmas (at least [`RegisterOptions::min_search_deg`], at most
//! [`RegisterOptions::max_search_deg`]), that maximises the zero-mean
//! normalised cross-correlation of the two grids' brightness (so the
//! camera's gain and offset do not matter), refined to a fraction of a
//! cell by a parabola through the peak. A match is refused when it is
//! weak, compares too little of the frame, or has a rival peak nearly as
//! good (a repeating facade).
//!
//! By default the position is taken as given: its error shows as
//! parallax, which the shift absorbs for what is far and cannot for what
//! is near. With [`RegisterOptions::position_search_m`] the eye's position
//! is searched too, on a grid around the pose's, and the match's position
//! offset weighed against the pose's own accuracy like the heading
//! ([`Registration::fused_position`]). So a
//! registration's sigma is the matching's own (about 0.03 degrees with the
//! position exact) and [`RegisterOptions::parallax_deg_per_m`] per metre
//! of the pose's claimed position accuracy, and [`Registration::apply`]
//! weighs the measured offset against the pose's own heading by their
//! variances: a rough localiser's heading is all but replaced, a fused
//! one's corrected in part. A stream's filter takes it in instead
//! ([`crate::pose::smooth::PoseSmoother::absorb`]), so that the frames after it
//! start from it too. A match at the very end of the span searched says
//! the pose's heading may be off by more than it claims: it is searched
//! once more, [`RegisterOptions::edge_retry_factor`] times wider.

use glam::{DQuat, DVec3};
use image::RgbImage;

use crate::camera::Intrinsics;
use crate::cloud::{camera_centre, cloud_from_panorama, CloudOptions};
use crate::frame::{bearing_deg, bearing_diff_deg, LocalFrame};
use crate::panorama::Panorama;
use crate::pose::Pose;
use rayon::prelude::*;

pub mod six_dof;
pub use six_dof::{register_pose, register_pose_traced, PoseRegisterOptions, RegistrationTrace};

/// How far the reference keeps the panorama's points, metres: beyond it
/// they count as sky (a few pixels of parallax at most).
pub const REFERENCE_RANGE_M: f64 = 250.0;

/// The most cells a registration grid may have.
const MAX_GRID_CELLS: usize = 4_000_000;

/// The widest splat of one panorama point, in cells each side.
const MAX_SPLAT_CELLS: i64 = 6;

/// What is wrong with a registration's input, or why a match is refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RegisterError {
    /// The panorama cannot be turned into points.
    #[error("cannot use the panorama as a reference")]
    Reference(#[from] crate::cloud::CloudError),
    /// The panorama's image is too small to be a reference.
    #[error("cannot use the panorama as a reference: its image is {width} x {height}")]
    ReferenceTooSmall {
        /// Its width.
        width: u32,
        /// Its height.
        height: u32,
    },
    /// The frame's size is not the intrinsics'.
    #[error("the camera frame is {width} x {height}, its intrinsics say {k_width} x {k_height}")]
    FrameSize {
        /// The frame's width.
        width: u32,
        /// The frame's height.
        height: u32,
        /// The intrinsics' width.
        k_width: u32,
        /// The intrinsics' height.
        k_height: u32,
    },
    /// The intrinsics or the pose hold a non-finite or non-positive value.
    #[error("the {0} is not finite or not positive")]
    BadInput(&'static str),
    /// The options are out of range.
    #[error("registration option {0} is out of range")]
    BadOption(&'static str),
    /// The panorama has more pixels than a reference is built from.
    #[error("the panorama is {width} x {height}, more than the {MAX_REFERENCE_PIXELS} pixels a registration reference is made of")]
    ReferenceTooLarge {
        /// Width, pixels.
        width: u32,
        /// Height, pixels.
        height: u32,
    },
    /// The grid the frame spans would be too large.
    #[error("the frame spans {0} grid cells, more than {MAX_GRID_CELLS}")]
    TooLarge(usize),
    /// Too little of the frame could be compared with the panorama.
    #[error("only {:.0}% of the frame could be compared with the panorama", 100.0 * .0)]
    TooLittleOverlap(f64),
    /// The best match is too weak to trust.
    #[error("the best match scores {0:.2}, below the {1:.2} asked for")]
    WeakMatch(f64, f64),
    /// The best match lies at the end of the span searched: the heading is
    /// likely beyond it.
    #[error("the best match lies at the end of the {0:.2} degrees searched")]
    AtSearchEdge(f64),
    /// Neither the full pose nor the heading alone could be measured.
    #[error("full pose: {pose}; heading: {heading}")]
    Neither {
        /// Why not the full pose.
        pose: Box<RegisterError>,
        /// Why not the heading.
        heading: Box<RegisterError>,
    },
    /// The frame is too small to find features in.
    #[error("the camera frame is {width} x {height}, too small to register")]
    FrameTooSmall {
        /// Its width.
        width: u32,
        /// Its height.
        height: u32,
    },
    /// The frame is further from a camera's shape than 4:1 either way.
    #[error(
        "the camera frame is {width} x {height}, not a camera's shape (at most 4:1 either way)"
    )]
    FrameAspect {
        /// Its width.
        width: u32,
        /// Its height.
        height: u32,
    },
    /// Too few features to match (a black, saturated or featureless
    /// frame, or a view of sky).
    #[error("only {found} features in {what}, {needed} needed")]
    TooFewFeatures {
        /// How many were found.
        found: usize,
        /// How many are needed.
        needed: usize,
        /// Where.
        what: &'static str,
    },
    /// Too few of the features were found in the frame.
    #[error("only {matches} of {features} features matched in the frame, {needed} needed")]
    TooFewMatches {
        /// Matches made.
        matches: usize,
        /// Features looked for.
        features: usize,
        /// Matches needed.
        needed: usize,
    },
    /// No pose agrees with enough of the matches.
    #[error("no pose agrees with the {matches} matches")]
    NoPose {
        /// Matches made.
        matches: usize,
    },
    /// Too few matches agree with the pose found.
    #[error("only {inliers} of {matches} matches agree with the pose, {needed} needed")]
    TooFewInliers {
        /// Matches that agree.
        inliers: usize,
        /// Matches made.
        matches: usize,
        /// Inliers needed.
        needed: usize,
    },
    /// The matches do not determine the pose well.
    #[error("degenerate geometry: {0}")]
    Degenerate(&'static str),
    /// The pose found lies too far from the prediction to trust.
    #[error("the pose found is {metres:.2} m and {degrees:.2} degrees from the prediction")]
    FarCorrection {
        /// How far, metres.
        metres: f64,
        /// How far turned, degrees.
        degrees: f64,
    },
    /// Another heading matches nearly as well.
    #[error(
        "ambiguous: {best_deg:+.2} degrees scores {best:.3}, {rival_deg:+.2} degrees {rival:.3}"
    )]
    Ambiguous {
        /// The best offset, degrees.
        best_deg: f64,
        /// Its score.
        best: f64,
        /// The rival peak's offset, degrees.
        rival_deg: f64,
        /// Its score.
        rival: f64,
    },
}

impl RegisterError {
    /// Whether the input was fine and the match was refused (too few
    /// features, matches or inliers, degenerate or far): another method
    /// may still measure something.
    pub fn is_refusal(&self) -> bool {
        matches!(
            self,
            Self::TooFewFeatures { .. }
                | Self::TooFewMatches { .. }
                | Self::NoPose { .. }
                | Self::TooFewInliers { .. }
                | Self::Degenerate(_)
                | Self::FarCorrection { .. }
                | Self::TooLittleOverlap(_)
        )
    }
}

/// Parameters of a registration.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RegisterOptions {
    /// Grid cell size, degrees.
    pub cell_deg: f64,
    /// The search spans at least this much either side, degrees.
    pub min_search_deg: f64,
    /// And at most this much, degrees.
    pub max_search_deg: f64,
    /// The search spans this many of the pose's heading sigmas.
    pub search_sigmas: f64,
    /// The heading sigma assumed when the pose claims none, degrees.
    pub unclaimed_heading_accuracy_deg: f64,
    /// The least correlation a match must reach.
    pub min_score: f64,
    /// The least fraction of the frame's cells a match must compare.
    pub min_overlap: f64,
    /// A rival peak more than `rival_apart_deg` from the best and within
    /// `rival_margin` of its score makes the match ambiguous.
    pub rival_margin: f64,
    /// See `rival_margin`, degrees.
    pub rival_apart_deg: f64,
    /// The matching's own error (one sigma), degrees: what is left with
    /// the position exact.
    pub match_sigma_deg: f64,
    /// What the pose's position error adds to the match's error (parallax),
    /// degrees per metre of claimed accuracy.
    pub parallax_deg_per_m: f64,
    /// The position sigma assumed when the pose claims none, metres.
    pub unclaimed_accuracy_m: f64,
    /// Search the ground position too, from this step (metres) down to a
    /// quarter of it, 1.75 steps either way; 0: the position as given.
    pub position_search_m: f64,
    /// The error of a position so found (one sigma per axis), metres.
    pub position_match_sigma_m: f64,
    /// A best match at the end of the span searched is searched once more
    /// over this many times the span (within `max_search_deg`), the pose's
    /// heading sigma taken as that much larger: a pose that claims more
    /// than it has is caught rather than refused for ever. 1: no retry.
    pub edge_retry_factor: f64,
    /// The reference panorama's own position uncertainty, metres (one
    /// sigma per axis): added to what either method measures, since a
    /// frame is placed against the panorama no better than the panorama
    /// is placed. The default is what the panoramas' poses are off by in
    /// the realistic world after the pipeline's correction, Street View's
    /// as the pipeline meets it: 0.83 m RMS over the matrix's four routes
    /// and two world seeds (0.5-1.4 m a route), 0.59 m an axis.
    pub reference_sigma_m: f64,
    /// The reference panorama's own heading uncertainty, degrees: 0.69
    /// degrees RMS there (0.48-0.95 a route).
    pub reference_sigma_deg: f64,
    /// What is measured: the heading alone, or the full pose.
    pub method: RegisterMethod,
    /// The full pose's parameters.
    pub pose: six_dof::PoseRegisterOptions,
}

/// What a registration measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RegisterMethod {
    /// The heading alone, by correlating brightness over azimuth
    /// ([`register_heading`]): the default until the full pose holds the
    /// ideal world's figures (on Stockmann's route it lost three frames).
    #[default]
    Heading,
    /// The full pose, six degrees of freedom, from features matched and
    /// P3P in RANSAC ([`six_dof::register_pose`]); where that is refused
    /// for too little to match (a narrow camera, a near wall), the heading
    /// alone ([`Registrar::register`]).
    Pose,
}

impl Default for RegisterOptions {
    fn default() -> Self {
        Self {
            cell_deg: 0.1,
            min_search_deg: 1.0,
            max_search_deg: 8.0,
            search_sigmas: 3.0,
            unclaimed_heading_accuracy_deg: 2.0,
            min_score: 0.5,
            min_overlap: 0.5,
            rival_margin: 0.03,
            rival_apart_deg: 0.5,
            match_sigma_deg: 0.03,
            parallax_deg_per_m: 0.75,
            unclaimed_accuracy_m: 1.0,
            position_search_m: 0.0,
            position_match_sigma_m: 0.3,
            edge_retry_factor: 3.0,
            reference_sigma_m: 0.6,
            reference_sigma_deg: 0.7,
            method: RegisterMethod::default(),
            pose: six_dof::PoseRegisterOptions::default(),
        }
    }
}

pub use crate::pose::registration::Registration;

/// One panorama pixel in the map's frame.
#[derive(Debug, Clone, Copy)]
struct RefPoint {
    pos_enu: [f32; 3],
    /// How wide its pixel is where it lies, metres.
    size_m: f32,
    /// Its brightness in the panorama, `[0, 1]`.
    luma: f32,
}

/// A panorama made ready to register frames against: its pixels placed in
/// the map's frame by their depth (within [`REFERENCE_RANGE_M`]), and its
/// brightness to sample.
#[derive(Debug, Clone)]
pub struct PanoramaReference {
    /// The panorama's camera centre, ENU metres.
    pub centre_enu: DVec3,
    points: Vec<RefPoint>,
    heading_deg: f64,
    width: u32,
    height: u32,
    luma: Vec<f32>,
}

/// Brightness of an sRGB pixel, in `[0, 1]` (Rec. 601 weights).
fn luma(c: [u8; 3]) -> f32 {
    (0.299 * c[0] as f32 + 0.587 * c[1] as f32 + 0.114 * c[2] as f32) / 255.0
}

/// Most pixels of a panorama a registration reference is made of (a
/// 8192 x 4096 panorama; every pixel becomes a point).
pub const MAX_REFERENCE_PIXELS: u64 = 8192 * 4096;

impl PanoramaReference {
    /// Places every pixel of `pano` in `frame`'s ENU frame.
    pub fn new(pano: &Panorama, frame: &LocalFrame) -> Result<Self, RegisterError> {
        // Checked before a point per pixel is made (about 30 bytes each).
        let (w, h) = (pano.image.width(), pano.image.height());
        if w as u64 * h as u64 > MAX_REFERENCE_PIXELS {
            return Err(RegisterError::ReferenceTooLarge {
                width: w,
                height: h,
            });
        }
        let cloud = cloud_from_panorama(
            pano,
            frame,
            &CloudOptions {
                step: Some(1),
                max_range_m: REFERENCE_RANGE_M,
            },
        )?;

        let centre = camera_centre(pano, frame);
        if w < 2 || h < 2 {
            return Err(RegisterError::ReferenceTooSmall {
                width: w,
                height: h,
            });
        }
        let pixel_rad = std::f64::consts::TAU / w as f64;
        let points = cloud
            .positions
            .iter()
            .zip(&cloud.colors)
            .map(|(p, c)| {
                let range = (DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64) - centre).length();
                RefPoint {
                    pos_enu: *p,
                    size_m: (range * pixel_rad) as f32,
                    luma: luma(*c),
                }
            })
            .collect();
        Ok(Self {
            centre_enu: centre,
            points,
            heading_deg: pano.pose.heading_deg,
            width: w,
            height: h,
            luma: pano.image.pixels().map(|p| luma(p.0)).collect(),
        })
    }

    /// The panorama's brightness along ENU direction `dir` from its centre
    /// (bilinear, wrapping round in azimuth).
    fn luma_along(&self, dir: DVec3) -> f32 {
        let (w, h) = (self.width as usize, self.height as usize);
        // `image_pos_of_dir`'s convention, without its `hypot` (this runs
        // for every cell of every prediction).
        let az = dir.x.atan2(dir.y).to_degrees();
        let el = dir
            .z
            .atan2((dir.x * dir.x + dir.y * dir.y).sqrt())
            .to_degrees();
        let mut frac = (az - self.heading_deg) / 360.0 + 0.5;
        frac -= frac.floor();
        let (u, v) = (frac * w as f64, (90.0 - el) / 180.0 * h as f64);
        let (x, y) = (u - 0.5, (v - 0.5).clamp(0.0, (h - 1) as f64));
        let x0f = x.floor();
        let (fx, fy) = ((x - x0f) as f32, (y - y.floor()) as f32);
        let x0 = (x0f as i64).rem_euclid(w as i64) as usize;
        let x1 = (x0 + 1) % w;
        let y0 = y.floor() as usize;
        let y1 = (y0 + 1).min(h - 1);
        let at = |xx: usize, yy: usize| self.luma[yy * w + xx];
        let top = at(x0, y0) * (1.0 - fx) + at(x1, y0) * fx;
        let bottom = at(x0, y1) * (1.0 - fx) + at(x1, y1) * fx;
        top * (1.0 - fy) + bottom * fy
    }
}

/// An azimuth x elevation grid of values (the prediction's ranges).
struct Grid {
    /// Azimuth of column 0's left edge relative to the heading, degrees.
    az0_deg: f64,
    /// Elevation of row 0's top edge, degrees.
    el0_deg: f64,
    cell_deg: f64,
    values: Vec<f32>,
}

impl Grid {
    fn cell_of(&self, az_rel_deg: f64, el_deg: f64) -> (i64, i64) {
        (
            ((az_rel_deg - self.az0_deg) / self.cell_deg).floor() as i64,
            ((self.el0_deg - el_deg) / self.cell_deg).floor() as i64,
        )
    }
}

/// Azimuth (degrees, relative to `heading_deg`) and elevation (degrees) of
/// an ENU direction.
fn az_el_deg(d: DVec3, heading_deg: f64) -> (f64, f64) {
    let az = bearing_deg(glam::DVec2::new(d.x, d.y));
    (
        bearing_diff_deg(heading_deg, az),
        d.z.atan2((d.x * d.x + d.y * d.y).sqrt()).to_degrees(),
    )
}

/// A 3 x 3 binomial blur (1 2 1 each way), NaN where any input is: both
/// grids alike, so that the correlation peak is smooth enough for the
/// parabola.
fn smooth(v: &[f32], w: usize, h: usize) -> Vec<f32> {
    let mut out = vec![f32::NAN; v.len()];
    for y in 1..h.saturating_sub(1) {
        for x in 1..w.saturating_sub(1) {
            let mut acc = 0.0;
            for (dy, wy) in [(-1i64, 1.0f32), (0, 2.0), (1, 1.0)] {
                for (dx, wx) in [(-1i64, 1.0f32), (0, 2.0), (1, 1.0)] {
                    let i = (y as i64 + dy) as usize * w + (x as i64 + dx) as usize;
                    acc += v[i] * wx * wy;
                }
            }
            out[y * w + x] = acc / 16.0;
        }
    }
    out
}

/// The panorama's brightness seen from `eye` on the grid whose column 0
/// starts `az0_deg` from `heading_deg`: first how far each cell's ray goes
/// (the nearest of the points that cover it), then the panorama's
/// brightness where the ray ends, seen from the panorama's centre (along
/// the ray's direction where no point covers it: the sky, or what is
/// beyond the reference's range). Smoothed as the frame is.
#[allow(clippy::too_many_arguments)]
fn predict(
    reference: &PanoramaReference,
    points: &[RefPoint],
    eye: DVec3,
    heading: f64,
    az0_deg: f64,
    el0_deg: f64,
    cell: f64,
    cols: usize,
    rows: usize,
    (el_min, el_max): (f64, f64),
    rays: &GridRays,
) -> (Vec<f32>, Vec<f32>) {
    let mut range = Grid {
        az0_deg,
        el0_deg,
        cell_deg: cell,
        values: vec![f32::INFINITY; rows * cols],
    };
    // A cheap test before the trigonometry: the point lies within the
    // grid's azimuths (a cone about the heading) and elevations.
    let forward = crate::frame::dir_from_bearing(heading);
    let half_az = az0_deg.abs().max((az0_deg + cols as f64 * cell).abs());
    let cos_half = (half_az.min(89.0) + 2.0).to_radians().cos();
    let (tan_lo, tan_hi) = (
        (el_min - 1.0).max(-89.0).to_radians().tan(),
        (el_max + 1.0).min(89.0).to_radians().tan(),
    );
    for p in points {
        let rel = DVec3::new(
            p.pos_enu[0] as f64,
            p.pos_enu[1] as f64,
            p.pos_enu[2] as f64,
        ) - eye;
        let flat = (rel.x * rel.x + rel.y * rel.y).sqrt();
        if flat < 0.3
            || rel.x * forward.x + rel.y * forward.y < cos_half * flat
            || rel.z < tan_lo * flat
            || rel.z > tan_hi * flat
        {
            continue;
        }
        let (az, el) = az_el_deg(rel, heading);
        let r = rel.length();
        let size_deg = (p.size_m as f64 / r).to_degrees();
        let half = ((0.5 * size_deg / cell).ceil() as i64).clamp(0, MAX_SPLAT_CELLS);
        let (cx, cy) = range.cell_of(az, el);
        for y in (cy - half).max(0)..=(cy + half).min(rows as i64 - 1) {
            for x in (cx - half).max(0)..=(cx + half).min(cols as i64 - 1) {
                let i = y as usize * cols + x as usize;
                range.values[i] = range.values[i].min(r as f32);
            }
        }
    }
    let pred: Vec<f32> = (0..rows * cols)
        .into_par_iter()
        .map(|i| {
            let t = range.values[i];
            if t.is_finite() {
                reference.luma_along(eye + rays.dirs[i] * t as f64 - reference.centre_enu)
            } else {
                rays.beyond[i]
            }
        })
        .collect();
    (smooth(&pred, cols, rows), range.values)
}

/// What every prediction of one registration shares: each cell's ray
/// (ENU, unit), and the panorama's brightness along it where no point
/// covers the cell (the sky, or what lies beyond the reference's range),
/// which does not depend on the eye.
struct GridRays {
    dirs: Vec<DVec3>,
    beyond: Vec<f32>,
}

impl GridRays {
    fn new(
        reference: &PanoramaReference,
        heading: f64,
        (az0_deg, el0_deg, cell): (f64, f64, f64),
        cols: usize,
        rows: usize,
    ) -> Self {
        let dirs: Vec<DVec3> = (0..rows * cols)
            .map(|i| {
                let (c, r) = (i % cols, i / cols);
                let az = az0_deg + (c as f64 + 0.5) * cell;
                let el = el0_deg - (r as f64 + 0.5) * cell;
                crate::panorama::dir_from_az_el(heading + az, el)
            })
            .collect();
        let beyond = dirs.par_iter().map(|d| reference.luma_along(*d)).collect();
        Self { dirs, beyond }
    }
}

/// ZNCC of the frame's grid (`cols` x `rows`) against the prediction's
/// (`pred_cols` x `rows`), shifted by
/// `0..=2 * shifts` cells (those in `window` alone when given; the others
/// score -2), with the fraction of the frame's `frame_cells` each compares.
fn correlate(
    obs: &[f32],
    pred: &[f32],
    (cols, pred_cols, rows): (usize, usize, usize),
    shifts: i64,
    window: Option<(i64, i64)>,
    frame_cells: usize,
) -> Vec<(f64, f64)> {
    (0..=2 * shifts)
        .into_par_iter()
        .map(|s| {
            if let Some((lo, hi)) = window {
                if s < lo || s > hi {
                    return (-2.0, 0.0);
                }
            }
            let (mut n, mut sx, mut sy, mut sxx, mut syy, mut sxy) =
                (0.0f64, 0.0f64, 0.0f64, 0.0f64, 0.0f64, 0.0f64);
            for r in 0..rows {
                let orow = &obs[r * cols..(r + 1) * cols];
                let prow = &pred[r * pred_cols + s as usize..r * pred_cols + s as usize + cols];
                for (a, b) in orow.iter().zip(prow) {
                    if a.is_nan() || b.is_nan() {
                        continue;
                    }
                    let (a, b) = (*a as f64, *b as f64);
                    n += 1.0;
                    sx += a;
                    sy += b;
                    sxx += a * a;
                    syy += b * b;
                    sxy += a * b;
                }
            }
            let overlap = n / frame_cells as f64;
            let var = (n * sxx - sx * sx) * (n * syy - sy * sy);
            let zncc = if n >= 2.0 && var > 1e-12 {
                (n * sxy - sx * sy) / var.sqrt()
            } else {
                -1.0
            };
            (zncc, overlap)
        })
        .collect()
}

fn bilinear(img: &[f32], w: usize, h: usize, u: f64, v: f64) -> Option<f32> {
    let (x, y) = (u - 0.5, v - 0.5);
    if !(x >= 0.0 && y >= 0.0 && x <= (w - 1) as f64 && y <= (h - 1) as f64) {
        return None;
    }
    let (x0, y0) = (x.floor() as usize, y.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (fx, fy) = ((x - x0 as f64) as f32, (y - y0 as f64) as f32);
    let at = |xx: usize, yy: usize| img[yy * w + xx];
    let top = at(x0, y0) * (1.0 - fx) + at(x1, y0) * fx;
    let bottom = at(x0, y1) * (1.0 - fx) + at(x1, y1) * fx;
    Some(top * (1.0 - fy) + bottom * fy)
}

/// A rival to the peak at `best`: a usable local maximum of the scores
/// (by shift) at least `rival_apart_deg` from it, not at the span's edge,
/// within `rival_margin` of its score.
fn rival(scores: &[(f64, f64)], best: usize, o: &RegisterOptions, cell: f64) -> Option<usize> {
    let usable = |i: usize| scores[i].1 >= o.min_overlap;
    let score = scores[best].0;
    let apart = (o.rival_apart_deg / cell).ceil() as usize;
    (0..scores.len()).find(|&i| {
        if !usable(i) || i.abs_diff(best) <= apart {
            return false;
        }
        let left = i == 0 || scores[i - 1].0 <= scores[i].0;
        let right = i + 1 == scores.len() || scores[i + 1].0 <= scores[i].0;
        let edge = i == 0 || i + 1 == scores.len();
        left && right && !edge && scores[i].0 > score - o.rival_margin
    })
}

/// How far what the frame compares lies: the median, over the frame's
/// cells (`obs`, `cols` x `rows`) that a point covers at shift `best`, of
/// the inverse range (the parallax a metre of position error makes,
/// radians); 0 when none does.
fn median_inverse_range(
    obs: &[f32],
    ranges: &[f32],
    (cols, pred_cols, rows): (usize, usize, usize),
    best: usize,
) -> f64 {
    let mut inverse: Vec<f64> = (0..rows)
        .flat_map(|r| (0..cols).map(move |c| (r, c)))
        .filter(|&(r, c)| !obs[r * cols + c].is_nan())
        .map(|(r, c)| ranges[r * pred_cols + c + best])
        .filter(|t| t.is_finite() && *t > 0.0)
        .map(|t| 1.0 / t as f64)
        .collect();
    if inverse.is_empty() {
        0.0
    } else {
        let mid = inverse.len() / 2;
        *inverse.select_nth_unstable_by(mid, f64::total_cmp).1
    }
}

/// Checks the options and the intrinsics before anything is sized by them.
/// The checks every registration makes of its input: the frame's size
/// against its intrinsics, the options and intrinsics
/// ([`check_options`]), and the pose's values.
fn check_inputs(
    frame: &RgbImage,
    k: &Intrinsics,
    pose: &Pose,
    o: &RegisterOptions,
) -> Result<(), RegisterError> {
    if frame.width() != k.width || frame.height() != k.height {
        return Err(RegisterError::FrameSize {
            width: frame.width(),
            height: frame.height(),
            k_width: k.width,
            k_height: k.height,
        });
    }
    check_options(o, k)?;
    let finite = pose.pos_enu.is_finite()
        && pose.heading_deg().is_finite()
        && pose.world_from_camera.is_finite();
    if finite {
        Ok(())
    } else {
        Err(RegisterError::BadInput("pose"))
    }
}

/// The pose's claimed heading sigma (degrees) and position accuracy
/// (metres), the options' unclaimed ones where it claims none (or a
/// non-finite or negative one).
fn claimed_sigmas(pose: &Pose, o: &RegisterOptions) -> (f64, f64) {
    let valid = |s: &f64| s.is_finite() && *s >= 0.0;
    (
        pose.heading_accuracy_deg
            .filter(valid)
            .unwrap_or(o.unclaimed_heading_accuracy_deg),
        pose.accuracy_m
            .filter(valid)
            .unwrap_or(o.unclaimed_accuracy_m),
    )
}

impl RegisterOptions {
    /// The panoramas' pose uncertainty a survey-grade capture has (0.2 m
    /// an axis, 0.2 degrees: what a match against an exact panorama is
    /// left with), in place of the default's, which is Street View's after
    /// the pipeline's correction. `eval`'s ideal world, whose panoramas
    /// are exact, registers with it; the realistic world's Street View
    /// panoramas with the default.
    pub fn with_survey_grade_panoramas(self) -> Self {
        Self {
            reference_sigma_m: 0.2,
            reference_sigma_deg: 0.2,
            ..self
        }
    }

    /// Checks every parameter (the full pose's too) is a number in its
    /// range: [`RegisterError::BadOption`] names the first that is not.
    /// Every registration checks its options; a program that takes them
    /// from its user checks them once, up front.
    ///
    /// ```
    /// use wayglass::register::{RegisterError, RegisterOptions};
    /// let o = RegisterOptions::default();
    /// assert!(o.validate().is_ok());
    /// let survey = o.with_survey_grade_panoramas();
    /// assert!(survey.reference_sigma_deg < o.reference_sigma_deg);
    /// let bad = RegisterOptions { reference_sigma_m: -1.0, ..o };
    /// assert!(matches!(bad.validate(), Err(RegisterError::BadOption(_))));
    /// let mut bad_pose = o;
    /// bad_pose.pose.cells = [0, 8];
    /// assert_eq!(bad_pose.validate(), Err(RegisterError::BadOption("pose")));
    /// ```
    pub fn validate(&self) -> Result<(), RegisterError> {
        validate_options(self)?;
        self.pose.check()
    }
}

fn check_options(o: &RegisterOptions, k: &Intrinsics) -> Result<(), RegisterError> {
    validate_options(o)?;
    let k_ok = [k.fx, k.fy, k.cx, k.cy].iter().all(|v| v.is_finite())
        && k.fx > 0.0
        && k.fy > 0.0
        && k.width > 1
        && k.height > 1;
    if !k_ok {
        return Err(RegisterError::BadInput("intrinsics"));
    }
    Ok(())
}

fn validate_options(o: &RegisterOptions) -> Result<(), RegisterError> {
    if !(o.cell_deg.is_finite() && o.cell_deg >= 0.005 && o.cell_deg <= 5.0) {
        return Err(RegisterError::BadOption("cell_deg"));
    }
    if !(o.min_search_deg >= 0.0
        && o.max_search_deg >= o.min_search_deg
        && o.max_search_deg <= 45.0)
    {
        return Err(RegisterError::BadOption("search span"));
    }
    if !(o.search_sigmas.is_finite()
        && o.search_sigmas >= 0.0
        && o.unclaimed_heading_accuracy_deg.is_finite()
        && o.min_score.is_finite()
        && (0.0..=1.0).contains(&o.min_overlap)
        && o.rival_margin.is_finite()
        && o.rival_apart_deg.is_finite()
        && o.match_sigma_deg.is_finite()
        && o.match_sigma_deg >= 0.0
        && o.parallax_deg_per_m.is_finite()
        && o.parallax_deg_per_m >= 0.0
        && o.unclaimed_accuracy_m.is_finite()
        && o.position_search_m.is_finite()
        && (0.0..=5.0).contains(&o.position_search_m)
        && o.position_match_sigma_m.is_finite()
        && o.position_match_sigma_m > 0.0
        && o.edge_retry_factor.is_finite()
        && (1.0..=10.0).contains(&o.edge_retry_factor)
        && o.reference_sigma_m.is_finite()
        && o.reference_sigma_m >= 0.0
        && o.reference_sigma_deg.is_finite()
        && o.reference_sigma_deg >= 0.0)
    {
        return Err(RegisterError::BadOption("score thresholds"));
    }
    Ok(())
}

/// The frame's extent in azimuth (from `heading`) and elevation, degrees,
/// from its border seen through `k` and `world_from_camera`: `(az_min,
/// az_max, el_min, el_max)`.
fn frame_extent_deg(
    k: &Intrinsics,
    world_from_camera: &DQuat,
    heading: f64,
) -> (f64, f64, f64, f64) {
    let (mut az_min, mut az_max, mut el_min, mut el_max) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    let mut edge = |u: f64, v: f64| {
        let ray = DVec3::new((u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0);
        let (az, el) = az_el_deg(*world_from_camera * ray, heading);
        az_min = az_min.min(az);
        az_max = az_max.max(az);
        el_min = el_min.min(el);
        el_max = el_max.max(el);
    };
    let steps = 16;
    for i in 0..=steps {
        let f = i as f64 / steps as f64;
        let (wf, hf) = (k.width as f64, k.height as f64);
        edge(f * wf, 0.0);
        edge(f * wf, hf);
        edge(0.0, f * hf);
        edge(wf, f * hf);
    }
    (az_min, az_max, el_min, el_max)
}

/// Scores and ranges at every shift, for an eye and an optional window of
/// shifts.
type ShiftScores = (Vec<(f64, f64)>, Vec<f32>);

/// A pattern search over the ground position from `eye` (whose scores and
/// ranges are given): the 8 neighbours at the step, then at half and a
/// quarter of it, around the best so far (by its best usable score).
/// Gives the best eye with its scores and ranges.
fn search_position(
    o: &RegisterOptions,
    heading: f64,
    cell: f64,
    mut eye: DVec3,
    mut scores: Vec<(f64, f64)>,
    mut ranges: Vec<f32>,
    scores_at: impl Fn(DVec3, Option<(i64, i64)>) -> ShiftScores,
) -> (DVec3, Vec<(f64, f64)>, Vec<f32>) {
    let peak = |sc: &[(f64, f64)]| {
        sc.iter()
            .filter(|s| s.1 >= o.min_overlap)
            .map(|s| s.0)
            .fold(-2.0, f64::max)
    };
    let mut best_peak = peak(&scores);
    let f2 = crate::frame::dir_from_bearing(heading);
    let (fwd, right) = (DVec3::new(f2.x, f2.y, 0.0), DVec3::new(f2.y, -f2.x, 0.0));
    for step in [
        o.position_search_m,
        0.5 * o.position_search_m,
        0.25 * o.position_search_m,
    ] {
        let centre = eye;
        // Moving the eye by a step turns what is seen by less than a
        // degree beyond 30 m: the shifts near the best so far.
        let at_best = (0..scores.len())
            .max_by(|a, b| scores[*a].0.total_cmp(&scores[*b].0))
            .unwrap_or(0) as i64;
        let reach = (1.0 / cell).ceil() as i64;
        let window = Some((at_best - reach, at_best + reach));
        for (dl, df) in [
            (-1.0, -1.0),
            (0.0, -1.0),
            (1.0, -1.0),
            (-1.0, 0.0),
            (1.0, 0.0),
            (-1.0, 1.0),
            (0.0, 1.0),
            (1.0, 1.0),
        ] {
            let at = centre + (right * dl + fwd * df) * step;
            let (sc, rg) = scores_at(at, window);
            let p = peak(&sc);
            if p > best_peak {
                best_peak = p;
                eye = at;
                (scores, ranges) = (sc, rg);
            }
        }
    }
    (eye, scores, ranges)
}

/// Finds the heading correction of `pose` that lines `frame` up with
/// `reference`. A correction is applied with [`Registration::apply`]:
///
/// ```
/// use wayglass::register::Registration;
/// use wayglass::pose::Pose;
/// # use glam::DVec2;
/// let pose = Pose::from_angles(0.0, DVec2::ZERO, 1.6, 10.0, 5.0, 0.0);
/// // A 2 degree offset measured to 0.5 degrees (sigma), against a pose
/// // that claims 2 degrees: the pose moves by 2 * 4 / (4 + 0.25).
/// let r = Registration {
///     heading_offset_deg: 2.0,
///     score: 0.9,
///     overlap: 1.0,
///     search_deg: 6.0,
///     sigma_deg: 0.5,
///     prior_sigma_deg: 2.0,
///     position_offset_enu: [0.0, 0.0],
///     position_sigma_m: 0.0,
///     prior_accuracy_m: 0.5,
///     median_range_m: 20.0,
///     full: None,
/// };
/// let turned = r.apply(&pose);
/// assert!((turned.heading_deg() - (10.0 + 2.0 * 4.0 / 4.25)).abs() < 1e-9);
/// // It claims the fused sigma, sqrt(4 * 0.25 / 4.25).
/// assert!((turned.heading_accuracy_deg.unwrap() - (1.0f64 / 4.25).sqrt()).abs() < 1e-12);
/// // Only the heading moves: pitch and position stay.
/// assert!((turned.pitch_deg() - 5.0).abs() < 1e-9);
/// assert_eq!(turned.pos_enu, pose.pos_enu);
/// ```
pub fn register_heading(
    frame: &RgbImage,
    k: &Intrinsics,
    pose: &Pose,
    reference: &PanoramaReference,
    options: &RegisterOptions,
) -> Result<Registration, RegisterError> {
    let o = options;
    check_inputs(frame, k, pose, o)?;
    let heading = pose.heading_deg();
    let (w, h) = (k.width as usize, k.height as usize);
    let image: Vec<f32> = frame.pixels().map(|p| luma(p.0)).collect();
    let camera_from_world = pose.world_from_camera.inverse();
    let world_from_camera = pose.world_from_camera;

    // The frame's extent in azimuth and elevation, from its border.
    let (az_min, az_max, el_min, el_max) = frame_extent_deg(k, &world_from_camera, heading);
    if az_max - az_min > 170.0 {
        return Err(RegisterError::BadInput("field of view (over 170 degrees)"));
    }
    let (sigma, accuracy_m) = claimed_sigmas(pose, o);
    let search_deg = (o.search_sigmas * sigma).clamp(o.min_search_deg, o.max_search_deg);
    let cell = o.cell_deg;
    let shifts = (search_deg / cell).ceil() as i64;
    let cols = ((az_max - az_min) / cell).ceil() as usize + 1;
    let rows = ((el_max - el_min) / cell).ceil() as usize + 1;
    let pred_cols = cols + 2 * shifts as usize;
    let cells = rows.saturating_mul(pred_cols);
    if cells > MAX_GRID_CELLS {
        return Err(RegisterError::TooLarge(cells));
    }

    // The frame on the grid.
    let obs: Vec<f32> = (0..rows * cols)
        .map(|i| {
            let (c, r) = (i % cols, i / cols);
            let az = az_min + (c as f64 + 0.5) * cell;
            let el = el_max - (r as f64 + 0.5) * cell;
            let d = crate::panorama::dir_from_az_el(heading + az, el);
            let cam = camera_from_world * d;
            if cam.z <= 1e-6 {
                return f32::NAN;
            }
            let u = k.fx * cam.x / cam.z + k.cx;
            let v = k.fy * cam.y / cam.z + k.cy;
            bilinear(&image, w, h, u, v).unwrap_or(f32::NAN)
        })
        .collect();
    let obs = smooth(&obs, cols, rows);
    let frame_cells = obs.iter().filter(|v| !v.is_nan()).count();
    if frame_cells == 0 {
        return Err(RegisterError::TooLittleOverlap(0.0));
    }
    let pred_az0 = az_min - shifts as f64 * cell;
    // The correlation at every shift, the panorama seen from `eye`.
    // The points that may land on the grid from within the position
    // search: in a cone 10 degrees wider than the grid, or within 6 m.
    let points: Vec<RefPoint> = {
        let f2 = crate::frame::dir_from_bearing(heading);
        let half_az = pred_az0
            .abs()
            .max((pred_az0 + pred_cols as f64 * cell).abs());
        let cos_half = (half_az.min(80.0) + 10.0).to_radians().cos();
        let near_m = if o.position_search_m > 0.0 { 6.0 } else { 0.0 };
        reference
            .points
            .iter()
            .filter(|p| {
                let rel = glam::DVec2::new(
                    p.pos_enu[0] as f64 - pose.pos_enu.x,
                    p.pos_enu[1] as f64 - pose.pos_enu.y,
                );
                let flat = rel.length();
                flat < near_m || rel.dot(f2) >= cos_half * flat
            })
            .copied()
            .collect()
    };
    let rays = GridRays::new(
        reference,
        heading,
        (pred_az0, el_max, cell),
        pred_cols,
        rows,
    );
    let scores_at = |eye: DVec3, window: Option<(i64, i64)>| {
        let (pred, ranges) = predict(
            reference,
            &points,
            eye,
            heading,
            pred_az0,
            el_max,
            cell,
            pred_cols,
            rows,
            (el_min, el_max),
            &rays,
        );
        let scores = correlate(
            &obs,
            &pred,
            (cols, pred_cols, rows),
            shifts,
            window,
            frame_cells,
        );
        (scores, ranges)
    };
    let mut eye = pose.pos_enu;
    let (mut scores, mut ranges) = scores_at(eye, None);
    if o.position_search_m > 0.0 {
        (eye, scores, ranges) = search_position(o, heading, cell, eye, scores, ranges, scores_at);
        if eye != pose.pos_enu {
            // The whole span again, for the peak's checks.
            (scores, ranges) = scores_at(eye, None);
        }
    }

    // Only shifts that compare enough of the frame take part.
    let usable = |i: usize| scores[i].1 >= o.min_overlap;
    let Some(best) = (0..scores.len())
        .filter(|i| usable(*i))
        .max_by(|a, b| scores[*a].0.total_cmp(&scores[*b].0))
    else {
        let most = scores.iter().map(|s| s.1).fold(0.0, f64::max);
        return Err(RegisterError::TooLittleOverlap(most));
    };
    let (score, overlap) = scores[best];
    let offset_of = |i: f64| (i - shifts as f64) * cell;
    let mut refined = best as f64;
    if best > 0 && best + 1 < scores.len() && usable(best - 1) && usable(best + 1) {
        let (l, c, r) = (scores[best - 1].0, score, scores[best + 1].0);
        let denom = l - 2.0 * c + r;
        if denom < -1e-12 {
            refined += (0.5 * (l - r) / denom).clamp(-0.5, 0.5);
        }
    }
    let best_deg = offset_of(refined);
    if score < o.min_score {
        return Err(RegisterError::WeakMatch(score, o.min_score));
    }
    if best == 0 || best + 1 == scores.len() {
        if o.edge_retry_factor > 1.0 && search_deg < o.max_search_deg {
            // The heading may be off by more than the pose claims: search
            // once more, wider, as if it claimed that much less.
            let mut wider = *pose;
            wider.heading_accuracy_deg = Some(sigma * o.edge_retry_factor);
            let once = RegisterOptions {
                edge_retry_factor: 1.0,
                ..*o
            };
            return register_heading(frame, k, &wider, reference, &once);
        }
        return Err(RegisterError::AtSearchEdge(search_deg));
    }
    // A rival: a local maximum far enough from the best.
    if let Some(i) = rival(&scores, best, o, cell) {
        return Err(RegisterError::Ambiguous {
            best_deg,
            best: score,
            rival_deg: offset_of(i as f64),
            rival: scores[i].0,
        });
    }
    let inverse_range_per_m = median_inverse_range(&obs, &ranges, (cols, pred_cols, rows), best);
    let mut reg = Registration {
        heading_offset_deg: best_deg,
        score,
        overlap,
        search_deg,
        sigma_deg: 0.0,
        prior_sigma_deg: sigma,
        position_offset_enu: [eye.x - pose.pos_enu.x, eye.y - pose.pos_enu.y],
        position_sigma_m: if o.position_search_m > 0.0 {
            o.position_match_sigma_m.hypot(o.reference_sigma_m)
        } else {
            0.0
        },
        prior_accuracy_m: accuracy_m,
        median_range_m: 1.0 / inverse_range_per_m,
        full: None,
    };
    // What is left of the position's error shows as parallax; the
    // panorama's own heading error is the match's too.
    reg.sigma_deg = o
        .match_sigma_deg
        .hypot(o.parallax_deg_per_m * reg.fused_position().1)
        .hypot(o.reference_sigma_deg);
    Ok(reg)
}

/// Why a stream's frame was not registered.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RegistrarError {
    /// The stream was not given the panoramas to register against.
    #[error("registration is not enabled: no panoramas to register against")]
    NotEnabled,
    /// No panorama lies near enough to the pose.
    #[error("no panorama within {0} m")]
    NoPanorama(f64),
    /// The match itself failed or was refused.
    #[error(transparent)]
    Register(#[from] RegisterError),
    /// The match was made, but the pose filter set it aside: it lies
    /// beyond the filter's gate ([`crate::pose::smooth::PoseSmoother::absorb`]).
    #[error("set aside by the filter (beyond its gate)")]
    SetAside,
}

/// How far from the pose a panorama may lie to register a frame against,
/// metres (the overlays' own radius by default).
pub const REGISTER_PANO_RADIUS_M: f64 = 25.0;

/// Registers a stream's camera frames against the panoramas along a route,
/// each against the one nearest its pose, keeping the references it built
/// for the next frames.
///
/// A [`PanoramaReference`] holds every pixel of its panorama placed in the
/// map (tens of megabytes for a Street View panorama), so only the
/// `keep` most recently used are kept; a walk moves from one panorama to
/// the next, so two are enough for a stream and every one for an
/// evaluation that may come back. The panoramas themselves stay the
/// caller's ([`Registrar::register`] takes the one to use), so that a
/// session and an evaluation share the panoramas they already hold.
#[derive(Debug)]
pub struct Registrar {
    /// How frames are matched.
    pub options: RegisterOptions,
    keep: usize,
    /// Panorama index and its reference (or why there is none), the most
    /// recently used last.
    references: Vec<(usize, Result<PanoramaReference, RegisterError>)>,
}

impl Registrar {
    /// A registrar that keeps at most `keep` references (at least one).
    pub fn new(options: RegisterOptions, keep: usize) -> Self {
        Self {
            options,
            keep: keep.max(1),
            references: Vec::new(),
        }
    }

    /// Registers `frame` (with intrinsics `k`, taken at `pose`) against
    /// `panoramas[near]`, the panorama nearest the pose within
    /// [`REGISTER_PANO_RADIUS_M`] (`None`, or an index beyond `panoramas`:
    /// [`RegistrarError::NoPanorama`]), building its reference in
    /// `map_frame` on first use. A panorama that cannot be a reference
    /// says so on every frame that would use it, without being rebuilt.
    pub fn register<P: std::borrow::Borrow<Panorama>>(
        &mut self,
        frame: &RgbImage,
        k: &Intrinsics,
        pose: &Pose,
        near: Option<usize>,
        panoramas: &[P],
        map_frame: &LocalFrame,
    ) -> Result<Registration, RegistrarError> {
        let (index, pano) = near
            .and_then(|i| Some((i, panoramas.get(i)?.borrow())))
            .ok_or(RegistrarError::NoPanorama(REGISTER_PANO_RADIUS_M))?;
        let at = match self.references.iter().position(|(i, _)| *i == index) {
            Some(at) => {
                // Most recently used last.
                let entry = self.references.remove(at);
                self.references.push(entry);
                self.references.len() - 1
            }
            None => {
                if self.references.len() >= self.keep {
                    drop(self.references.remove(0));
                }
                self.references
                    .push((index, PanoramaReference::new(pano, map_frame)));
                self.references.len() - 1
            }
        };
        match &self.references[at].1 {
            Ok(reference) => Ok(match self.options.method {
                RegisterMethod::Heading => {
                    register_heading(frame, k, pose, reference, &self.options)?
                }
                RegisterMethod::Pose => {
                    match register_pose(frame, k, pose, reference, &self.options) {
                        Ok(r) => r,
                        // Too little to solve the whole pose from (a
                        // narrow camera, a near wall): the heading alone.
                        Err(e) if e.is_refusal() => {
                            register_heading(frame, k, pose, reference, &self.options).map_err(
                                |h| RegisterError::Neither {
                                    pose: Box::new(e),
                                    heading: Box::new(h),
                                },
                            )?
                        }
                        Err(e) => return Err(e.into()),
                    }
                }
            }),
            Err(e) => Err(e.clone().into()),
        }
    }
}
