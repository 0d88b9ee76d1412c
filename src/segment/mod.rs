//! Segmentation of a panorama's point cloud with OSM polygons.
//!
//! Takes a [`PointCloud`] in the map's frame and the map (building
//! footprints with heights, intersection polygons, street buffers); gives a
//! [`Segmentation`]: one [`Label`] and instance per point, the ground plane
//! it estimated, and counts. The method is the thesis's (4.2.3, 4.3.2),
//! made tolerant of real data:
//!
//! 1. **Ground** is estimated from the cloud itself (the camera height may
//!    be unknown or wrong): the mode of the heights of the lower half of
//!    the points, refined by a least-squares plane (slope at most 10%) over
//!    the points near it; a point within a band of the plane (three robust
//!    standard deviations of the plane's residuals, 0.15 to 0.6 m) is
//!    ground.
//! 2. **Intersection k / street**: a ground point inside intersection k's
//!    polygon, or on a walkable street's buffer outside intersections
//!    ([`crate::map::ground::GroundIndex`], exact).
//! 3. **Alignment** ([`align`], on by default): the footprints near the
//!    cloud are moved (a shift and a turn, within 3 m and 4 degrees) onto
//!    the walls the cloud found, where that fits the walls clearly better.
//! 4. **Building k**: any other point on or inside building k's (moved)
//!    footprint,
//!    or up to [`SegmentOptions::tolerance_m`] (1.5 m) outside it, within
//!    its height range above the ground (with slack: OSM heights are often
//!    off). Where buildings compete, the nearer footprint wins (0 inside).
//!    A raster over the cloud's region (1 m cells) keeps, per cell, the
//!    footprint edges within reach, so each point tests a handful of edges
//!    exactly; cells deep inside one footprint need no test at all.
//! 5. **Other**: everything else (trees, cars, noise).
//!
//! Optional outlier removal ([`outliers`]) runs first; [`eval`] scores a
//! segmentation against a synthetic panorama's truth. Across panoramas,
//! [`pairs`] registers two segmentations' walls to each other, and
//! [`align::panorama_motions_with`] solves the panoramas' pose errors from
//! those pairs and every panorama's alignments together.

pub mod align;
pub mod eval;
pub mod outliers;
pub mod pairs;
pub mod report;

use std::time::Instant;

use geo::{BoundingRect, Contains};
use glam::{DVec2, DVec3};
use rayon::prelude::*;

use crate::cloud::{PointCloud, PointLabels};
use crate::map::grid::CellGrid;
use crate::map::ground::{seg_dist, GroundClass, GroundIndex};
use crate::map::{Building, Map};

/// A point's class. The numbers are the PLY `label` property.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize)]
#[serde(rename_all = "snake_case")]
#[repr(u8)]
pub enum Label {
    /// Above the ground and not a building: trees, cars, noise.
    Other = 0,
    /// The ground away from streets.
    Ground = 1,
    /// The ground on a walkable street outside intersections.
    Street = 2,
    /// The ground inside an intersection's polygon (instance: its id).
    Intersection = 3,
    /// A building (instance: its index in the map's buildings).
    Building = 4,
}

impl Label {
    /// The label of a PLY `label` value.
    pub fn from_u8(v: u8) -> Option<Self> {
        Some(match v {
            0 => Self::Other,
            1 => Self::Ground,
            2 => Self::Street,
            3 => Self::Intersection,
            4 => Self::Building,
            _ => return None,
        })
    }

    /// A display colour for the label (see-through friendly, for previews).
    pub fn colour(self) -> [u8; 3] {
        match self {
            Self::Other => [150, 150, 150],
            Self::Ground => [110, 95, 80],
            Self::Street => [60, 60, 70],
            Self::Intersection => [255, 120, 0],
            Self::Building => [60, 170, 255],
        }
    }

    /// Whether the label is one of the ground's.
    pub fn is_ground(self) -> bool {
        matches!(self, Self::Ground | Self::Street | Self::Intersection)
    }
}

/// Options of the segmentation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegmentOptions {
    /// A point up to this far outside a footprint still belongs to it.
    pub tolerance_m: f64,
    /// Points above a building's tagged height by up to this fraction of it
    /// plus [`SegmentOptions::height_slack_m`] still belong to it.
    pub height_slack_fraction: f64,
    /// See [`SegmentOptions::height_slack_fraction`]; also the slack below
    /// a raised building's bottom.
    pub height_slack_m: f64,
    /// The ground band; `None`: three robust standard deviations of the
    /// plane fit, 0.15 to 0.6 m.
    pub ground_tolerance_m: Option<f64>,
    /// Remove outliers first (IMAGO's double threshold).
    pub remove_outliers: Option<outliers::OutlierOptions>,
    /// Lay the footprints on the cloud's walls before labelling
    /// ([`align`]); `None`: use them as mapped.
    pub align: Option<align::AlignOptions>,
}

impl Default for SegmentOptions {
    fn default() -> Self {
        Self {
            tolerance_m: 1.5,
            height_slack_fraction: 0.25,
            height_slack_m: 2.0,
            ground_tolerance_m: None,
            remove_outliers: None,
            align: Some(align::AlignOptions::default()),
        }
    }
}

/// The estimated ground: `z = a x + b y + c` (ENU metres).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GroundPlane {
    /// Slope along east.
    pub a: f64,
    /// Slope along north.
    pub b: f64,
    /// Height at the origin.
    pub c: f64,
    /// Half-width of the band counted as ground, metres.
    pub tolerance_m: f64,
    /// Robust standard deviation of the ground points about the plane.
    pub sigma_m: f64,
}

impl GroundPlane {
    /// The ground's height at `(x, y)`.
    pub fn z_at(&self, x: f64, y: f64) -> f64 {
        self.a * x + self.b * y + self.c
    }
}

/// What is wrong with a segmentation's input.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SegmentError {
    /// No points.
    #[error("the cloud is empty")]
    Empty,
    /// No finite points.
    #[error("none of the cloud's {0} points has finite coordinates")]
    NoFinitePoints(usize),
    /// The cloud does not overlap the map.
    #[error("the cloud (centre {centre_e:.0} E, {centre_n:.0} N) is {distance_m:.0} m from the nearest street of the map: is it in another frame, or outside the extract?")]
    OutsideMap {
        /// Cloud centre east.
        centre_e: f64,
        /// Cloud centre north.
        centre_n: f64,
        /// Distance to the map's nearest street.
        distance_m: f64,
    },
    /// Too few points near the ground to find it.
    #[error("cannot find the ground: {0}")]
    NoGround(String),
    /// A bad option.
    #[error("bad option: {0}")]
    BadOption(String),
}

/// Time spent per stage, milliseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct StageTimes {
    /// Outlier removal.
    pub outliers_ms: f64,
    /// Ground estimation.
    pub ground_ms: f64,
    /// Building the per-cloud indexes.
    pub index_ms: f64,
    /// Aligning the footprints to the cloud.
    pub align_ms: f64,
    /// Labelling the points.
    pub label_ms: f64,
}

/// A labelled cloud.
#[derive(Debug, Clone)]
pub struct Segmentation {
    /// The cloud (without the points outlier removal dropped).
    pub cloud: PointCloud,
    /// Its points' labels and instances, in its order.
    pub labels: PointLabels,
    /// The estimated ground.
    pub ground: GroundPlane,
    /// Points outlier removal dropped (0 when off).
    pub outliers_removed: usize,
    /// Points with non-finite coordinates, labelled other.
    pub non_finite: usize,
    /// The footprints moved onto the cloud's walls before labelling.
    pub alignments: Vec<align::Alignment>,
    /// The buildings near the cloud whose walls it confirms where they are
    /// mapped ([`align::align_and_confirm`]): not moved, and as good as
    /// aligned.
    pub confirmed: Vec<usize>,
    /// Time per stage.
    pub times: StageTimes,
}

impl Segmentation {
    /// The label of point `i`.
    pub fn label(&self, i: usize) -> Label {
        Label::from_u8(self.labels.labels[i]).unwrap_or(Label::Other)
    }

    /// How building `b`'s footprint was moved onto this cloud, if it was.
    pub fn alignment_of(&self, b: usize) -> Option<&align::Alignment> {
        self.alignments.iter().find(|a| a.building == b)
    }
}

/// Segments a cloud; `camera` (the panorama's centre), when known, scales
/// outlier removal by range. Builds the map-wide indexes each call: a
/// program that segments many clouds keeps a [`Segmenter`].
pub fn segment(
    cloud: &PointCloud,
    map: &Map,
    camera: Option<DVec3>,
    options: &SegmentOptions,
) -> Result<Segmentation, SegmentError> {
    Segmenter::new(map, &map.buildings, options)?.segment(cloud, camera)
}

/// Segments a cloud against `buildings` in place of the map's own (for
/// example footprints shifted to model OSM's errors); intersections and
/// streets come from `map`.
pub fn segment_with_buildings(
    cloud: &PointCloud,
    map: &Map,
    buildings: &[Building],
    camera: Option<DVec3>,
    options: &SegmentOptions,
) -> Result<Segmentation, SegmentError> {
    Segmenter::new(map, buildings, options)?.segment(cloud, camera)
}

/// A long-lived segmenter: the map's ground and footprint indexes, built
/// once, for any number of clouds.
pub struct Segmenter<'a> {
    map: &'a Map,
    buildings: &'a [Building],
    options: SegmentOptions,
    /// The region (ENU metres, south-west and north-east) the indexes
    /// cover, for a segmenter of a region: a cloud reaching outside it gets
    /// indexes of its own. `None`: the whole map's (no building outside
    /// them, and the ground index is exact everywhere).
    region: Option<(DVec2, DVec2)>,
    ground_index: std::borrow::Cow<'a, GroundIndex>,
    building_index: BuildingIndex,
    /// Milliseconds spent building the indexes.
    pub index_ms: f64,
}

impl<'a> Segmenter<'a> {
    /// Builds the indexes over the whole map for `buildings` (usually
    /// `&map.buildings`).
    pub fn new(
        map: &'a Map,
        buildings: &'a [Building],
        options: &SegmentOptions,
    ) -> Result<Self, SegmentError> {
        check_tolerance(options)?;
        let t = Instant::now();
        let (mut lo, mut hi) = (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY));
        for n in &map.graph.nodes {
            lo = lo.min(n.pos_enu);
            hi = hi.max(n.pos_enu);
        }
        for b in buildings {
            if let Some(r) = b.footprint.bounding_rect() {
                lo = lo.min(DVec2::new(r.min().x, r.min().y));
                hi = hi.max(DVec2::new(r.max().x, r.max().y));
            }
        }
        if !lo.is_finite() {
            lo = DVec2::ZERO;
            hi = DVec2::ONE;
        }
        let pad = index_pad(options);
        // Built once per map and shared with the synthetic street view.
        let ground_index = std::borrow::Cow::Borrowed(map.ground_index());
        let building_index = BuildingIndex::new(buildings, lo - pad, hi + pad, options.tolerance_m);
        Ok(Self {
            map,
            buildings,
            options: *options,
            region: None,
            ground_index,
            building_index,
            index_ms: t.elapsed().as_secs_f64() * 1e3,
        })
    }

    /// Builds the indexes over the region `min_enu..max_enu` only (ENU
    /// metres), for clouds that lie in it: a stream along a route indexes
    /// the panoramas' reach, not the whole map (the indexes of central
    /// Helsinki take some 45 MB; a route's reach a few). The labels are the
    /// same as [`Segmenter::new`]'s: a cloud reaching outside the region
    /// is labelled with indexes built for its own extent.
    pub fn for_region(
        map: &'a Map,
        buildings: &'a [Building],
        options: &SegmentOptions,
        min_enu: DVec2,
        max_enu: DVec2,
    ) -> Result<Self, SegmentError> {
        check_tolerance(options)?;
        if !(min_enu.is_finite() && max_enu.is_finite() && min_enu.cmple(max_enu).all()) {
            return Err(SegmentError::BadOption(format!(
                "region {min_enu}..{max_enu} is not a box"
            )));
        }
        let t = Instant::now();
        let pad = index_pad(options);
        let (ground_index, building_index) =
            region_indexes(map, buildings, options, min_enu, max_enu);
        Ok(Self {
            map,
            buildings,
            options: *options,
            region: Some((min_enu - pad, max_enu + pad)),
            ground_index: std::borrow::Cow::Owned(ground_index),
            building_index,
            index_ms: t.elapsed().as_secs_f64() * 1e3,
        })
    }

    /// Segments one cloud (in the map's frame).
    pub fn segment(
        &self,
        cloud: &PointCloud,
        camera: Option<DVec3>,
    ) -> Result<Segmentation, SegmentError> {
        self.segment_cow(std::borrow::Cow::Borrowed(cloud), camera)
    }

    /// [`Segmenter::segment`] of a cloud the caller is done with: the
    /// segmentation keeps it instead of a copy.
    pub fn segment_owned(
        &self,
        cloud: PointCloud,
        camera: Option<DVec3>,
    ) -> Result<Segmentation, SegmentError> {
        self.segment_cow(std::borrow::Cow::Owned(cloud), camera)
    }

    fn segment_cow(
        &self,
        cloud: std::borrow::Cow<'_, PointCloud>,
        camera: Option<DVec3>,
    ) -> Result<Segmentation, SegmentError> {
        let (map, buildings, options) = (self.map, self.buildings, &self.options);
        if cloud.is_empty() {
            return Err(SegmentError::Empty);
        }
        let mut times = StageTimes {
            index_ms: self.index_ms,
            ..StageTimes::default()
        };
        let t0 = Instant::now();
        let (work, outliers_removed) = match &options.remove_outliers {
            Some(o) => {
                let (c, n) = outliers::remove_outliers(&cloud, camera, o);
                (std::borrow::Cow::Owned(c), n)
            }
            None => (cloud, 0),
        };
        times.outliers_ms = t0.elapsed().as_secs_f64() * 1e3;

        let t1 = Instant::now();
        // The cloud's region and finite points.
        let (lo, hi, n_finite) = work
            .positions
            .par_iter()
            .with_min_len(8192)
            .fold(
                || {
                    (
                        DVec2::splat(f64::INFINITY),
                        DVec2::splat(f64::NEG_INFINITY),
                        0usize,
                    )
                },
                |(lo, hi, n), p| {
                    if p.iter().all(|v| v.is_finite()) {
                        let q = DVec2::new(p[0] as f64, p[1] as f64);
                        (lo.min(q), hi.max(q), n + 1)
                    } else {
                        (lo, hi, n)
                    }
                },
            )
            .reduce(
                || {
                    (
                        DVec2::splat(f64::INFINITY),
                        DVec2::splat(f64::NEG_INFINITY),
                        0usize,
                    )
                },
                |a, b| (a.0.min(b.0), a.1.max(b.1), a.2 + b.2),
            );
        if n_finite == 0 {
            return Err(SegmentError::NoFinitePoints(work.len()));
        }
        let centre = 0.5 * (lo + hi);
        if let Some((_, nearest)) = map.index.nearest_edge(centre) {
            let d = (nearest - centre).length();
            let half_extent = 0.5 * (hi - lo).length();
            if d > half_extent + 300.0 {
                return Err(SegmentError::OutsideMap {
                    centre_e: centre.x,
                    centre_n: centre.y,
                    distance_m: d,
                });
            }
        }
        let ground = estimate_ground(&work, options)?;
        times.ground_ms = t1.elapsed().as_secs_f64() * 1e3;

        let t2 = Instant::now();
        // The buildings the alignment may move and the moved index holds.
        let reach = DVec2::splat((options.tolerance_m + 2.0).max(5.0));
        let near = match options.align {
            Some(_) => near_buildings(buildings, lo - reach, hi + reach),
            None => Vec::new(),
        };
        let (alignments, confirmed) = match &options.align {
            Some(ao) => {
                let stride = (work.len() / ALIGN_SAMPLE).max(1);
                let walls: Vec<DVec2> = work
                    .positions
                    .iter()
                    .step_by(stride)
                    .filter(|p| p.iter().all(|v| v.is_finite()))
                    .filter(|p| {
                        p[2] as f64 - ground.z_at(p[0] as f64, p[1] as f64)
                            > ground.tolerance_m + 0.5
                    })
                    .map(|p| DVec2::new(p[0] as f64, p[1] as f64))
                    .collect();
                align::align_and_confirm(&walls, buildings, &near, ao)
            }
            None => (Vec::new(), Vec::new()),
        };
        // With footprints moved, the labelling uses an index of the
        // buildings near the cloud as moved.
        let local = (!alignments.is_empty()).then(|| {
            let moved: Vec<Building> = near
                .iter()
                .map(|&b| {
                    let mut c = buildings[b].clone();
                    if let Some(a) = alignments.iter().find(|a| a.building == b) {
                        c.footprint = a.apply_footprint(&c.footprint);
                    }
                    c
                })
                .collect();
            let index = BuildingIndex::new(&moved, lo - reach, hi + reach, options.tolerance_m);
            (index, moved, near)
        });
        times.align_ms = t2.elapsed().as_secs_f64() * 1e3;

        let t3 = Instant::now();
        // A cloud reaching outside the indexed region: indexes of its own
        // extent (the same labels, built for this cloud).
        let inside = self
            .region
            .is_none_or(|(rlo, rhi)| lo.cmpge(rlo).all() && hi.cmple(rhi).all());
        let own = (!inside).then(|| region_indexes(map, buildings, options, lo, hi));
        let (ground_index, building_index) = match &own {
            Some((g, b)) => (g, b),
            None => (&*self.ground_index, &self.building_index),
        };
        let labelled: Vec<(u8, i32)> = work
            .positions
            .par_iter()
            .with_min_len(4096)
            .map(|p| {
                if !p.iter().all(|v| v.is_finite()) {
                    return (Label::Other as u8, -1);
                }
                let (x, y, z) = (p[0] as f64, p[1] as f64, p[2] as f64);
                let z_rel = z - ground.z_at(x, y);
                let q = DVec2::new(x, y);
                if z_rel <= ground.tolerance_m && z_rel >= -3.0 * ground.tolerance_m {
                    return match ground_index.classify(q) {
                        GroundClass::Plain => (Label::Ground as u8, -1),
                        GroundClass::Street => (Label::Street as u8, -1),
                        GroundClass::Intersection(k) => (Label::Intersection as u8, k as i32),
                    };
                }
                let hit = match &local {
                    Some((index, moved, near)) => {
                        index.classify(q, z_rel, moved, options).map(|i| near[i])
                    }
                    None => building_index.classify(q, z_rel, buildings, options),
                };
                match hit {
                    Some(b) => (Label::Building as u8, b as i32),
                    None => (Label::Other as u8, -1),
                }
            })
            .collect();
        let out = work.into_owned();
        let labels = PointLabels {
            labels: labelled.iter().map(|l| l.0).collect(),
            instances: labelled.iter().map(|l| l.1).collect(),
        };
        times.label_ms = t3.elapsed().as_secs_f64() * 1e3;
        let non_finite = out.len() - n_finite;
        Ok(Segmentation {
            cloud: out,
            labels,
            ground,
            outliers_removed,
            non_finite,
            alignments,
            confirmed,
            times,
        })
    }
}

/// How far the indexes reach past what they are built for.
fn index_pad(options: &SegmentOptions) -> DVec2 {
    DVec2::splat(options.tolerance_m + 2.0)
}

/// The ground and building indexes of the region `lo..hi` (ENU metres),
/// grown by [`index_pad`].
fn region_indexes(
    map: &Map,
    buildings: &[Building],
    options: &SegmentOptions,
    lo: DVec2,
    hi: DVec2,
) -> (GroundIndex, BuildingIndex) {
    let pad = index_pad(options);
    (
        GroundIndex::new(map, lo - pad, hi + pad, 1.0),
        BuildingIndex::new(buildings, lo - pad, hi + pad, options.tolerance_m),
    )
}

/// The segmenter's tolerance, checked.
fn check_tolerance(options: &SegmentOptions) -> Result<(), SegmentError> {
    if !(options.tolerance_m.is_finite() && (0.0..=20.0).contains(&options.tolerance_m)) {
        return Err(SegmentError::BadOption(format!(
            "tolerance {} m is outside 0..=20",
            options.tolerance_m
        )));
    }
    Ok(())
}

/// Most wall points the alignment looks at (an even subsample).
const ALIGN_SAMPLE: usize = 40_000;

/// The buildings whose bounding boxes meet a region.
fn near_buildings(buildings: &[Building], lo: DVec2, hi: DVec2) -> Vec<usize> {
    buildings
        .iter()
        .enumerate()
        .filter(|(_, b)| {
            b.footprint.bounding_rect().is_some_and(|r| {
                r.max().x >= lo.x && r.max().y >= lo.y && r.min().x <= hi.x && r.min().y <= hi.y
            })
        })
        .map(|(i, _)| i)
        .collect()
}

/// Most points the ground fit looks at (an even subsample of the cloud).
const GROUND_SAMPLE: usize = 60_000;

/// Fits the ground plane to an even subsample of the cloud's finite points.
pub fn estimate_ground(
    cloud: &PointCloud,
    options: &SegmentOptions,
) -> Result<GroundPlane, SegmentError> {
    let stride = (cloud.len() / GROUND_SAMPLE).max(1);
    let pts: Vec<[f64; 3]> = cloud
        .positions
        .iter()
        .step_by(stride)
        .filter(|p| p.iter().all(|v| v.is_finite()))
        .map(|p| [p[0] as f64, p[1] as f64, p[2] as f64])
        .collect();
    if pts.len() < 10 {
        return Err(SegmentError::NoGround(format!("only {} points", pts.len())));
    }
    let mut zs: Vec<f64> = pts.iter().map(|p| p[2]).collect();
    let mid = zs.len() / 2;
    let (lower, median, _) = zs.select_nth_unstable_by(mid, |a, b| a.total_cmp(b));
    let median = *median;
    let lowest = lower.iter().copied().fold(median, f64::min);
    // Mode of the lower half, in 10 cm bins (at most 100 001: a span of
    // 1e20 m, from a hostile cloud, must not wrap the count to nothing).
    let span_bins = ((median - lowest) / 0.1).ceil();
    let bins = if span_bins.is_finite() && span_bins >= 0.0 {
        span_bins.min(100_000.0) as usize + 1
    } else {
        100_001
    };
    let mut hist = vec![0usize; bins];
    for &z in lower.iter() {
        let b = (((z - lowest) / 0.1) as usize).min(bins - 1);
        hist[b] += 1;
    }
    let (mode_bin, _) = hist
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.cmp(b.1).then(b.0.cmp(&a.0)))
        .unwrap_or((0, &0));
    let mode = lowest + (mode_bin as f64 + 0.5) * 0.1;
    // Least-squares plane over the points near the mode, twice, with a
    // narrowing band.
    let mut plane = (0.0, 0.0, mode);
    let mut sigma = 0.1;
    for band in [0.5, 0.3] {
        let near: Vec<&[f64; 3]> = pts
            .iter()
            .filter(|p| (p[2] - (plane.0 * p[0] + plane.1 * p[1] + plane.2)).abs() <= band)
            .collect();
        if near.len() < 10 {
            return Err(SegmentError::NoGround(format!(
                "only {} points within {band} m of the most common low height",
                near.len()
            )));
        }
        // Centred to condition the normal equations.
        let n = near.len() as f64;
        let cx = near.iter().map(|p| p[0]).sum::<f64>() / n;
        let cy = near.iter().map(|p| p[1]).sum::<f64>() / n;
        let mut s = [[0.0f64; 3]; 3];
        let mut r = [0.0f64; 3];
        for p in &near {
            let v = [p[0] - cx, p[1] - cy, 1.0];
            for i in 0..3 {
                for j in 0..3 {
                    s[i][j] += v[i] * v[j];
                }
                r[i] += v[i] * p[2];
            }
        }
        if let Some([a, b, c]) = solve3(s, r) {
            let (a, b) = (a.clamp(-0.1, 0.1), b.clamp(-0.1, 0.1));
            plane = (a, b, c - a * cx - b * cy);
        }
        let mut residuals: Vec<f64> = near
            .iter()
            .map(|p| (p[2] - (plane.0 * p[0] + plane.1 * p[1] + plane.2)).abs())
            .collect();
        let mid = residuals.len() / 2;
        let (_, m, _) = residuals.select_nth_unstable_by(mid, |a, b| a.total_cmp(b));
        sigma = 1.4826 * *m;
    }
    let tolerance_m = options
        .ground_tolerance_m
        .unwrap_or((3.0 * sigma).clamp(0.15, 0.6));
    Ok(GroundPlane {
        a: plane.0,
        b: plane.1,
        c: plane.2,
        tolerance_m,
        sigma_m: sigma,
    })
}

pub(crate) fn solve3(m: [[f64; 3]; 3], r: [f64; 3]) -> Option<[f64; 3]> {
    let det = |m: &[[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det(&m);
    if d.abs() < 1e-9 {
        return None;
    }
    let mut out = [0.0; 3];
    for (k, o) in out.iter_mut().enumerate() {
        let mut mk = m;
        for i in 0..3 {
            mk[i][k] = r[i];
        }
        *o = det(&mk) / d;
    }
    Some(out)
}

#[derive(Debug, Clone, Copy)]
struct EdgeRec {
    a: DVec2,
    b: DVec2,
    /// Outward normal of this edge, of the previous and of the next edge
    /// of its ring (for the sign at vertices).
    n: DVec2,
    n_prev: DVec2,
    n_next: DVec2,
    building: u32,
}

const DEEP: u32 = 1 << 31;
/// Points this close to an outline are on it.
const ON_OUTLINE_M: f64 = 0.02;

/// Footprint edges per raster cell over a region.
struct BuildingIndex {
    grid: CellGrid,
    /// 0: nothing near; `DEEP | b`: deep inside building b; else
    /// `1 + start` into `lists` (length in `lens`).
    cells: Vec<u32>,
    lens: Vec<u16>,
    lists: Vec<u32>,
    edges: Vec<EdgeRec>,
    tolerance_m: f64,
}

impl BuildingIndex {
    fn new(buildings: &[Building], min: DVec2, max: DVec2, tolerance_m: f64) -> Self {
        let grid = CellGrid::covering(min, max, 1.0, crate::map::grid::MAX_CELLS);
        let (cell_m, dims) = (grid.cell_m, grid.dims);
        let n = grid.len();
        let half_diag = cell_m * std::f64::consts::FRAC_1_SQRT_2;
        let reach = tolerance_m + half_diag;
        let mut edges = Vec::new();
        // (cell, edge) pairs, sorted into per-cell lists below.
        let mut near: Vec<(u32, u32)> = Vec::new();
        let mut cells = vec![0u32; n];
        let centre = |cx: i64, cy: i64| grid.centre(cx, cy);
        let cell_range = |lo: DVec2, hi: DVec2| grid.cell_range(lo, hi);
        let mut deep_candidates: Vec<usize> = Vec::new();
        for (bi, b) in buildings.iter().enumerate() {
            let Some(r) = b.footprint.bounding_rect() else {
                continue;
            };
            if r.max().x < min.x || r.max().y < min.y || r.min().x > max.x || r.min().y > max.y {
                continue;
            }
            deep_candidates.push(bi);
            for poly in &b.footprint.0 {
                for ring in std::iter::once(poly.exterior()).chain(poly.interiors()) {
                    let segs: Vec<(DVec2, DVec2)> = ring
                        .lines()
                        .map(|l| {
                            (
                                DVec2::new(l.start.x, l.start.y),
                                DVec2::new(l.end.x, l.end.y),
                            )
                        })
                        .filter(|(a, b)| (*b - *a).length() > 1e-6)
                        .collect();
                    let m = segs.len();
                    let normal = |(a, b): (DVec2, DVec2)| {
                        let d = (b - a).normalize();
                        DVec2::new(d.y, -d.x)
                    };
                    for i in 0..m {
                        let (a, bb) = segs[i];
                        let e = edges.len() as u32;
                        edges.push(EdgeRec {
                            a,
                            b: bb,
                            n: normal(segs[i]),
                            n_prev: normal(segs[(i + m - 1) % m]),
                            n_next: normal(segs[(i + 1) % m]),
                            building: bi as u32,
                        });
                        let pad = DVec2::splat(reach);
                        let (x0, y0, x1, y1) = cell_range(a.min(bb) - pad, a.max(bb) + pad);
                        for cy in y0..=y1 {
                            for cx in x0..=x1 {
                                if seg_dist(centre(cx, cy), a, bb) <= reach {
                                    near.push(((cy * dims.0 + cx) as u32, e));
                                }
                            }
                        }
                    }
                }
            }
        }
        near.sort_unstable();
        let mut lists = Vec::with_capacity(near.len());
        let mut lens = vec![0u16; n];
        let mut at = 0;
        while at < near.len() {
            let i = near[at].0 as usize;
            let start = lists.len();
            while at < near.len() && near[at].0 as usize == i {
                if lists.len() - start < u16::MAX as usize {
                    lists.push(near[at].1);
                }
                at += 1;
            }
            cells[i] = 1 + start as u32;
            lens[i] = (lists.len() - start) as u16;
        }
        // Deep cells: centre inside a footprint (even-odd scanline over its
        // rings), no edge within reach.
        let mut xs = Vec::new();
        for &bi in &deep_candidates {
            let b = &buildings[bi];
            let Some(r) = b.footprint.bounding_rect() else {
                continue;
            };
            let (_, y0, _, y1) = cell_range(
                DVec2::new(r.min().x, r.min().y),
                DVec2::new(r.max().x, r.max().y),
            );
            for cy in y0..=y1 {
                let y = min.y + (cy as f64 + 0.5) * cell_m;
                for poly in &b.footprint.0 {
                    xs.clear();
                    for ring in std::iter::once(poly.exterior()).chain(poly.interiors()) {
                        for l in ring.lines() {
                            if (l.start.y <= y) != (l.end.y <= y) {
                                xs.push(
                                    l.start.x
                                        + (y - l.start.y) / (l.end.y - l.start.y)
                                            * (l.end.x - l.start.x),
                                );
                            }
                        }
                    }
                    xs.sort_by(|a, b| a.total_cmp(b));
                    for pair in xs.chunks_exact(2) {
                        let c0 = (((pair[0] - min.x) / cell_m - 0.5).ceil() as i64).max(0);
                        let c1 =
                            (((pair[1] - min.x) / cell_m - 0.5).floor() as i64).min(dims.0 - 1);
                        for cx in c0..=c1 {
                            let i = (cy * dims.0 + cx) as usize;
                            if cells[i] == 0 {
                                cells[i] = DEEP | bi as u32;
                            }
                        }
                    }
                }
            }
        }
        Self {
            grid,
            cells,
            lens,
            lists,
            edges,
            tolerance_m,
        }
    }

    /// The building a non-ground point belongs to.
    fn classify(
        &self,
        p: DVec2,
        z_rel: f64,
        buildings: &[Building],
        o: &SegmentOptions,
    ) -> Option<usize> {
        let z_ok = |b: usize| {
            let bd = &buildings[b];
            z_rel >= bd.min_height_m - o.height_slack_m
                && z_rel <= bd.height_m * (1.0 + o.height_slack_fraction) + o.height_slack_m
        };
        let (cx, cy) = self.grid.cell_of(p)?;
        let i = self.grid.index(cx, cy);
        let c = self.cells[i];
        if c == 0 {
            return None;
        }
        if c & DEEP != 0 {
            let b = (c & !DEEP) as usize;
            return z_ok(b).then_some(b);
        }
        let start = (c - 1) as usize;
        let list = &self.lists[start..start + self.lens[i] as usize];
        // Per building: the nearest of its listed edges and which side. A
        // cell rarely meets more than a few buildings: a small array, no
        // allocation.
        let mut best: [(u32, f64, bool); 12] = [(u32::MAX, f64::INFINITY, false); 12];
        let mut nb = 0usize;
        for &e in list {
            let er = &self.edges[e as usize];
            let ab = er.b - er.a;
            let t = ((p - er.a).dot(ab) / ab.length_squared()).clamp(0.0, 1.0);
            let q = er.a + ab * t;
            let d = (p - q).length();
            let normal = if t <= 0.0 {
                er.n + er.n_prev
            } else if t >= 1.0 {
                er.n + er.n_next
            } else {
                er.n
            };
            let inside = d < 1e-9 || (p - q).dot(normal) <= 0.0;
            let slot = match best[..nb].iter().position(|x| x.0 == er.building) {
                Some(k) => k,
                None if nb < best.len() => {
                    best[nb].0 = er.building;
                    nb += 1;
                    nb - 1
                }
                None => continue,
            };
            if d < best[slot].1 {
                best[slot].1 = d;
                best[slot].2 = inside;
            }
        }
        let mut winner: Option<(f64, f64, f64, u32)> = None;
        for &(b, d, inside) in &best[..nb] {
            // Beyond the tolerance of every listed edge, the side of the
            // nearest listed edge is not reliable: test the polygon.
            let inside = if d > self.tolerance_m {
                buildings[b as usize]
                    .footprint
                    .contains(&geo::Point::new(p.x, p.y))
            } else {
                inside
            };
            // On the outline (within float precision of the depth) counts
            // as on the footprint.
            let dist = if inside || d < ON_OUTLINE_M { 0.0 } else { d };
            if dist > self.tolerance_m || !z_ok(b as usize) {
                continue;
            }
            // Between footprints equally near (coincident outlines of
            // overlapping buildings), the one whose tagged height range
            // holds the point wins, then the nearer edge, then the lower
            // index (as the synthetic street view breaks such ties).
            let bd = &buildings[b as usize];
            let excess = (z_rel - bd.height_m).max(0.0) + (bd.min_height_m - z_rel).max(0.0);
            let key = (dist, excess, d, b);
            if winner.is_none_or(|w| key < w) {
                winner = Some(key);
            }
        }
        winner.map(|w| w.3 as usize)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cloud_with_points_1e20_m_down_is_an_error_not_a_panic() {
        // Issue 23's minimal case: 5 points at z = -1e20, 7 at z = 0. The
        // bin count once wrapped to 0 (`ceil() as usize + 1`).
        let mut positions = vec![[0.0f32, 0.0, -1e20]; 5];
        positions.extend((0..7).map(|i| [i as f32, 0.5 * i as f32, 0.0]));
        let cloud = PointCloud {
            origin: None,
            colors: vec![[0; 3]; positions.len()],
            positions,
            pixels: Vec::new(),
        };
        assert!(matches!(
            estimate_ground(&cloud, &SegmentOptions::default()),
            Err(SegmentError::NoGround(_))
        ));
        // And a flat, level cloud still gives its plane (z = 0).
        let flat: Vec<[f32; 3]> = (0..400)
            .map(|i| [(i % 20) as f32, (i / 20) as f32, 0.0])
            .collect();
        let cloud = PointCloud {
            origin: None,
            colors: vec![[0; 3]; flat.len()],
            positions: flat,
            pixels: Vec::new(),
        };
        let g = estimate_ground(&cloud, &SegmentOptions::default()).unwrap();
        assert!(g.z_at(5.0, 5.0).abs() < 1e-6);
    }

    #[test]
    fn solves_a_plane() {
        // z = 0.05 x - 0.02 y + 1.5 through four points.
        let pts = [
            (0.0, 0.0),
            (10.0, 0.0),
            (0.0, 10.0),
            (10.0, 10.0),
            (3.0, 7.0),
        ];
        let mut s = [[0.0; 3]; 3];
        let mut r = [0.0; 3];
        for (x, y) in pts {
            let z = 0.05 * x - 0.02 * y + 1.5;
            let v = [x, y, 1.0];
            for i in 0..3 {
                for j in 0..3 {
                    s[i][j] += v[i] * v[j];
                }
                r[i] += v[i] * z;
            }
        }
        let [a, b, c] = solve3(s, r).unwrap();
        assert!((a - 0.05).abs() < 1e-9 && (b + 0.02).abs() < 1e-9 && (c - 1.5).abs() < 1e-9);
    }
}
