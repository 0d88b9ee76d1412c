//! The segmentation report: counts per label, per building and per
//! intersection, the ground, outlier removal and time per stage.

use std::collections::BTreeMap;

use serde::Serialize;

use super::{eval::TruthScores, GroundPlane, Label, Segmentation, StageTimes};
use crate::map::Map;

/// Points of one building.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BuildingCount {
    /// Index in the map's buildings (the PLY `instance`).
    pub index: usize,
    /// OSM id.
    pub osm_id: String,
    /// Name.
    pub name: Option<String>,
    /// Points labelled with it.
    pub points: usize,
    /// Lowest and highest point above the ground, metres.
    pub height_range_m: [f64; 2],
    /// Its tagged height, metres.
    pub tagged_height_m: f64,
}

/// Points of one intersection.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct IntersectionCount {
    /// The intersection's id (the PLY `instance`).
    pub id: usize,
    /// Its street names.
    pub streets: Vec<String>,
    /// Points labelled with it.
    pub points: usize,
    /// Area of the 0.5 m cells its points fall in, square metres.
    pub area_covered_m2: f64,
    /// Its polygon's area, square metres.
    pub polygon_area_m2: f64,
}

/// The report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SegmentReport {
    /// Points labelled.
    pub points: usize,
    /// Points per label.
    pub counts: BTreeMap<Label, usize>,
    /// The estimated ground.
    pub ground: GroundPlane,
    /// Outlier removal: whether it ran and how many points went.
    pub outliers_enabled: bool,
    /// Points outlier removal dropped.
    pub outliers_removed: usize,
    /// Points with non-finite coordinates (labelled other).
    pub non_finite_skipped: usize,
    /// Per building, most points first.
    pub buildings: Vec<BuildingCount>,
    /// Per intersection, most points first.
    pub intersections: Vec<IntersectionCount>,
    /// The footprints moved onto the cloud's walls before labelling.
    pub alignments: Vec<super::align::Alignment>,
    /// Milliseconds per stage.
    pub times_ms: StageTimes,
    /// Scores against the truth, when given.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub truth: Option<TruthScores>,
}

/// Summarises a segmentation.
pub fn report(seg: &Segmentation, map: &Map, outliers_enabled: bool) -> SegmentReport {
    use geo::Area;
    let mut counts: BTreeMap<Label, usize> = BTreeMap::new();
    let mut buildings: BTreeMap<usize, (usize, f64, f64)> = BTreeMap::new();
    let mut isects: BTreeMap<usize, (usize, std::collections::HashSet<(i64, i64)>)> =
        BTreeMap::new();
    for i in 0..seg.cloud.len() {
        let label = seg.label(i);
        *counts.entry(label).or_default() += 1;
        let p = seg.cloud.positions[i];
        let inst = seg.labels.instances[i];
        match label {
            Label::Building if inst >= 0 => {
                let z = p[2] as f64 - seg.ground.z_at(p[0] as f64, p[1] as f64);
                let e =
                    buildings
                        .entry(inst as usize)
                        .or_insert((0, f64::INFINITY, f64::NEG_INFINITY));
                e.0 += 1;
                e.1 = e.1.min(z);
                e.2 = e.2.max(z);
            }
            Label::Intersection if inst >= 0 => {
                let e = isects.entry(inst as usize).or_default();
                e.0 += 1;
                e.1.insert((
                    (p[0] as f64 / 0.5).floor() as i64,
                    (p[1] as f64 / 0.5).floor() as i64,
                ));
            }
            _ => {}
        }
    }
    let round = |v: f64| (v * 100.0).round() / 100.0;
    let mut buildings: Vec<BuildingCount> = buildings
        .into_iter()
        .filter_map(|(index, (points, lo, hi))| {
            let b = map.buildings.get(index)?;
            Some(BuildingCount {
                index,
                osm_id: b.osm_id.to_string(),
                name: b.display_name().map(str::to_owned),
                points,
                height_range_m: [round(lo), round(hi)],
                tagged_height_m: b.height_m,
            })
        })
        .collect();
    buildings.sort_by(|a, b| b.points.cmp(&a.points).then(a.index.cmp(&b.index)));
    let mut intersections: Vec<IntersectionCount> = isects
        .into_iter()
        .filter_map(|(id, (points, cells))| {
            let isect = map.intersections.get(id)?;
            Some(IntersectionCount {
                id,
                streets: isect
                    .street_names()
                    .into_iter()
                    .map(str::to_owned)
                    .collect(),
                points,
                area_covered_m2: cells.len() as f64 * 0.25,
                polygon_area_m2: round(isect.polygon.unsigned_area()),
            })
        })
        .collect();
    intersections.sort_by(|a, b| b.points.cmp(&a.points).then(a.id.cmp(&b.id)));
    SegmentReport {
        points: seg.cloud.len(),
        counts,
        ground: seg.ground,
        outliers_enabled,
        outliers_removed: seg.outliers_removed,
        non_finite_skipped: seg.non_finite,
        buildings,
        intersections,
        alignments: seg.alignments.clone(),
        times_ms: seg.times,
        truth: None,
    }
}
