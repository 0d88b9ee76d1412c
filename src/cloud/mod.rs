//! The local point cloud: a panorama's pixels placed in the map's frame.
//!
//! Takes a [`Panorama`] (image, depth, pose) and the map's [`LocalFrame`],
//! gives a [`PointCloud`]: positions in ENU metres relative to the map
//! origin (f32), colours, and the image pixel each point came from. This is
//! the thesis's Algorithm 3 derived afresh (its printed formulas carry
//! typos): each sampled pixel's ray, from the panorama convention of
//! [`crate::panorama`], scaled by the depth along it, from a camera
//! `camera_height_m` above the ground at z = 0. Sky, pixels without depth
//! and points beyond `max_range_m` are dropped.
//!
//! PLY files are read and written by [`ply`].

pub mod ply;

use glam::{DVec2, DVec3};
use rayon::prelude::*;

use crate::frame::{LatLon, LocalFrame};
use crate::panorama::Panorama;

/// A point cloud in a map's ENU frame.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PointCloud {
    /// The map origin the positions are relative to.
    pub origin: Option<LatLon>,
    /// Positions, ENU metres (x east, y north, z up; ground at z = 0).
    pub positions: Vec<[f32; 3]>,
    /// Colours.
    pub colors: Vec<[u8; 3]>,
    /// The source image pixel `[x, y]` of each point (empty if unknown).
    pub pixels: Vec<[u16; 2]>,
}

/// A label per point of a cloud, in its order: what segmentation gives
/// (`crate::segment::Segmentation::labels`) and a labelled PLY carries.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PointLabels {
    /// The label of each point (`crate::segment::Label` as a byte).
    pub labels: Vec<u8>,
    /// The instance of each point (building or intersection index, -1 for
    /// none).
    pub instances: Vec<i32>,
}

impl PointLabels {
    /// Number of points labelled.
    pub fn len(&self) -> usize {
        self.labels.len()
    }

    /// Whether no point is labelled.
    pub fn is_empty(&self) -> bool {
        self.labels.is_empty()
    }
}

impl PointCloud {
    /// Number of points.
    pub fn len(&self) -> usize {
        self.positions.len()
    }

    /// Whether there are no points.
    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }
}

/// Options for building a cloud.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CloudOptions {
    /// Sample every `step` image pixels in each direction; `None`: the depth
    /// map's resolution (one point per depth cell).
    pub step: Option<u32>,
    /// Points farther than this from the camera are dropped, metres.
    pub max_range_m: f64,
}

impl Default for CloudOptions {
    fn default() -> Self {
        Self {
            step: None,
            max_range_m: 100.0,
        }
    }
}

/// What is wrong with a cloud request.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CloudError {
    /// The step is zero or too large.
    #[error("step {step} must be between 1 and the image width {width}")]
    BadStep {
        /// The step asked for.
        step: u32,
        /// The image width.
        width: u32,
    },
    /// The maximum range is not positive.
    #[error("the maximum range {0} m is not positive")]
    BadRange(f64),
    /// The image is too large for 16-bit pixel coordinates.
    #[error("the image is {0} pixels wide; point pixels are 16-bit")]
    TooWide(u32),
    /// The step would sample far more points than the depth map resolves.
    #[error("step {step} on a {width} x {height} panorama gives {points} points, {per_cell} per cell of its {depth_width} x {depth_height} depth map; at most {max} are made (limits::MAX_SAMPLES_PER_DEPTH_CELL a cell, limits::MAX_CLOUD_POINTS in all): use step {min_step} or more")]
    TooManyPoints {
        /// The step asked for.
        step: u32,
        /// The image's size.
        width: u32,
        /// The image's height.
        height: u32,
        /// The points it would give.
        points: u64,
        /// Of them, per depth cell.
        per_cell: u64,
        /// The depth map's size.
        depth_width: u32,
        /// The depth map's height.
        depth_height: u32,
        /// The most points made.
        max: u64,
        /// The smallest step within them.
        min_step: u32,
    },
}

/// The most points [`cloud_from_panorama`] makes of a `w` x `h` panorama
/// with a `dw` x `dh` depth map: [`crate::limits::MAX_SAMPLES_PER_DEPTH_CELL`]
/// a cell, and [`crate::limits::MAX_CLOUD_POINTS`] in all. Past the depth
/// map's resolution a point adds only the image's colour on the same
/// plane, and a 16384 x 8192 panorama at step 1 (134 million points) would
/// take some 5 GB.
///
/// ```
/// // A full-resolution Street View panorama, its 512 x 256 depth map:
/// // step 4 (4096 x 2048 points, 64 a cell) is the finest.
/// assert_eq!(wayglass::cloud::max_points(512, 256), 8_388_608);
/// ```
pub fn max_points(dw: u32, dh: u32) -> u64 {
    (dw.max(1) as u64 * dh.max(1) as u64 * crate::limits::MAX_SAMPLES_PER_DEPTH_CELL)
        .min(crate::limits::MAX_CLOUD_POINTS as u64)
}

/// Refuses a step that samples more than [`max_points`].
fn check_points(step: u32, (w, h): (u32, u32), (dw, dh): (u32, u32)) -> Result<(), CloudError> {
    let points = |s: u32| (w / s) as u64 * (h / s) as u64;
    let max = max_points(dw, dh);
    if points(step) <= max {
        return Ok(());
    }
    let min_step = (step..=w.max(1))
        .find(|&s| points(s) <= max)
        .unwrap_or(w.max(1));
    Err(CloudError::TooManyPoints {
        step,
        width: w,
        height: h,
        points: points(step),
        per_cell: points(step) / (dw.max(1) as u64 * dh.max(1) as u64),
        depth_width: dw,
        depth_height: dh,
        max,
        min_step,
    })
}

/// The camera centre of a panorama in a map's frame: its ground position
/// and the camera height above ground at z = 0.
pub fn camera_centre(pano: &Panorama, frame: &LocalFrame) -> DVec3 {
    let g: DVec2 = frame.to_enu(pano.pose.pos);
    DVec3::new(g.x, g.y, pano.pose.camera_height_m)
}

/// Builds the point cloud of a panorama.
pub fn cloud_from_panorama(
    pano: &Panorama,
    frame: &LocalFrame,
    options: &CloudOptions,
) -> Result<PointCloud, CloudError> {
    let (w, h) = (pano.image.width(), pano.image.height());
    if w > u16::MAX as u32 + 1 || h > u16::MAX as u32 + 1 {
        return Err(CloudError::TooWide(w));
    }
    let (dw, dh) = pano.depth.size();
    let step = options.step.unwrap_or((w / dw.max(1)).max(1));
    if step == 0 || step > w {
        return Err(CloudError::BadStep { step, width: w });
    }
    check_points(step, (w, h), (dw, dh))?;
    if options.max_range_m.is_nan() || options.max_range_m <= 0.0 {
        return Err(CloudError::BadRange(options.max_range_m));
    }
    let cam = camera_centre(pano, frame);
    let heading = pano.pose.heading_deg;
    let half = step / 2;
    let xs: Vec<u32> = (0..w / step).map(|i| i * step + half).collect();
    let ys: Vec<u32> = (0..h / step).map(|i| i * step + half).collect();
    // Trigonometry per column and per row.
    // Each sample looks along the centre of its step x step block: with
    // the default step that is the depth cell's centre, the ray the plane
    // map was made for. (A ray off it meets the cell's plane beyond the
    // surface's edge where a wall ends inside the cell: points in the air.)
    let centre = |i: u32| (i * step) as f64 + 0.5 * step as f64;
    let cols: Vec<(f64, f64)> = (0..xs.len() as u32)
        .map(|i| {
            crate::panorama::azimuth_deg(centre(i), w as f64, heading)
                .to_radians()
                .sin_cos()
        })
        .collect();
    let depth = &pano.depth;
    let image = &pano.image;
    let max_r = options.max_range_m;
    let plane_frame = crate::panorama::gsv::PlaneFrame::new(heading);
    type Row = (Vec<[f32; 3]>, Vec<[u8; 3]>, Vec<[u16; 2]>);
    let rows: Vec<Row> = ys
        .par_iter()
        .enumerate()
        .map(|(j, &y)| {
            let yc = centre(j as u32);
            let (se, ce) = crate::panorama::elevation_deg(yc, h as f64)
                .to_radians()
                .sin_cos();
            let v_frac = yc / h as f64;
            let mut pos = Vec::with_capacity(xs.len());
            let mut col = Vec::with_capacity(xs.len());
            let mut pix = Vec::with_capacity(xs.len());
            for (i, &x) in xs.iter().enumerate() {
                let (sa, ca) = cols[i];
                let dir = DVec3::new(ce * sa, ce * ca, se);
                let u_frac = centre(i as u32) / w as f64;
                let Some(t) = depth.depth_at(u_frac, v_frac, dir, &plane_frame) else {
                    continue;
                };
                if t > max_r {
                    continue;
                }
                let p = cam + dir * t;
                pos.push([p.x as f32, p.y as f32, p.z as f32]);
                col.push(image.get_pixel(x, y).0);
                pix.push([x as u16, y as u16]);
            }
            (pos, col, pix)
        })
        .collect();
    let n: usize = rows.iter().map(|r| r.0.len()).sum();
    let mut cloud = PointCloud {
        origin: Some(frame.origin()),
        positions: Vec::with_capacity(n),
        colors: Vec::with_capacity(n),
        pixels: Vec::with_capacity(n),
    };
    for (p, c, x) in rows {
        cloud.positions.extend(p);
        cloud.colors.extend(c);
        cloud.pixels.extend(x);
    }
    Ok(cloud)
}

/// Moves a cloud's positions from the frame around `cloud.origin` into
/// `frame` (through WGS84, exact), when the origins differ.
pub fn reframe(cloud: &mut PointCloud, frame: &LocalFrame) {
    let Some(origin) = cloud.origin else {
        cloud.origin = Some(frame.origin());
        return;
    };
    if origin == frame.origin() {
        return;
    }
    let from = LocalFrame::new(origin);
    cloud.positions.par_iter_mut().for_each(|p| {
        if p.iter().all(|v| v.is_finite()) {
            let q = frame.to_enu(from.to_latlon(DVec2::new(p[0] as f64, p[1] as f64)));
            p[0] = q.x as f32;
            p[1] = q.y as f32;
        }
    });
    cloud.origin = Some(frame.origin());
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::panorama::{DepthGrid, DepthMap, PanoramaPose};

    fn pano_with_wall(heading_deg: f64) -> (Panorama, LocalFrame) {
        // A panorama whose only depth is a 10 m wide patch of pixels at the
        // centre column and horizon, 20 m away.
        let (w, h) = (360u32, 180u32);
        let mut depth_m = vec![0.0f32; (w * h) as usize];
        for y in 85..95 {
            for x in 175..185 {
                depth_m[(y * w + x) as usize] = 20.0;
            }
        }
        let origin = LatLon::new(60.17, 24.94);
        let frame = LocalFrame::new(origin);
        let pano = Panorama::new(
            PanoramaPose {
                pos: origin,
                heading_deg,
                camera_height_m: 2.5,
            },
            image::RgbImage::from_pixel(w, h, image::Rgb([200, 100, 50])),
            DepthMap::Grid(DepthGrid {
                width: w,
                height: h,
                depth_m,
            }),
        )
        .unwrap();
        (pano, frame)
    }

    fn centroid(c: &PointCloud) -> DVec3 {
        let s: DVec3 = c
            .positions
            .iter()
            .map(|p| DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64))
            .sum();
        s / c.len() as f64
    }

    #[test]
    fn a_wall_in_the_centre_column_lands_along_the_heading() {
        let (pano, frame) = pano_with_wall(0.0);
        let cloud = cloud_from_panorama(
            &pano,
            &frame,
            &CloudOptions {
                step: Some(1),
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(cloud.len(), 100);
        let c = centroid(&cloud);
        // Due north, 20 m, at camera height.
        assert!(
            c.x.abs() < 0.1 && (c.y - 20.0).abs() < 0.1 && (c.z - 2.5).abs() < 0.1,
            "{c}"
        );
        assert_eq!(cloud.colors[0], [200, 100, 50]);
        // A heading of 90 degrees turns the cloud by 90 degrees: east.
        let (pano, frame) = pano_with_wall(90.0);
        let cloud = cloud_from_panorama(
            &pano,
            &frame,
            &CloudOptions {
                step: Some(1),
                ..Default::default()
            },
        )
        .unwrap();
        let c = centroid(&cloud);
        assert!((c.x - 20.0).abs() < 0.1 && c.y.abs() < 0.1, "{c}");
    }

    #[test]
    fn range_and_step_limits() {
        let (pano, frame) = pano_with_wall(0.0);
        let near = cloud_from_panorama(
            &pano,
            &frame,
            &CloudOptions {
                step: Some(1),
                max_range_m: 15.0,
            },
        )
        .unwrap();
        assert!(near.is_empty());
        let coarse = cloud_from_panorama(
            &pano,
            &frame,
            &CloudOptions {
                step: Some(5),
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(coarse.len(), 4);
        assert!(cloud_from_panorama(
            &pano,
            &frame,
            &CloudOptions {
                step: Some(0),
                ..Default::default()
            }
        )
        .is_err());
        assert!(cloud_from_panorama(
            &pano,
            &frame,
            &CloudOptions {
                step: Some(1),
                max_range_m: f64::NAN
            }
        )
        .is_err());
    }
}
