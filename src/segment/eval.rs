//! Scoring a segmentation against truth.
//!
//! Takes the labels of a [`Segmentation`] and, per point, the truth (from a
//! synthetic panorama's truth image, through each point's source pixel),
//! gives point-level precision and recall per class and per building. A
//! building point counts as correct only when its building is the right
//! one; an intersection point only when its intersection is.

use std::collections::BTreeMap;

use serde::Serialize;

use super::{Label, Segmentation};
use crate::cloud::PointCloud;
use crate::map::{Map, OsmId};
use crate::panorama::folder::{TruthClass, TruthImage};

/// What a point was labelled, in the truth's terms.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PointClass {
    /// Other (or no truth).
    Other,
    /// Ground off the streets.
    Ground,
    /// A street.
    Street,
    /// Intersection `id`.
    Intersection(usize),
    /// A building.
    Building(OsmId),
}

impl PointClass {
    fn is_ground(self) -> bool {
        matches!(self, Self::Ground | Self::Street | Self::Intersection(_))
    }
}

impl From<TruthClass> for PointClass {
    fn from(t: TruthClass) -> Self {
        match t {
            TruthClass::Sky => Self::Other,
            TruthClass::Ground => Self::Ground,
            TruthClass::Street => Self::Street,
            TruthClass::Intersection(i) => Self::Intersection(i),
            TruthClass::Building(b) => Self::Building(b),
        }
    }
}

/// Precision and recall of one class.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct PrecisionRecall {
    /// Correct / predicted; `None` when nothing was predicted.
    pub precision: Option<f64>,
    /// Correct / truth; `None` when the truth has none.
    pub recall: Option<f64>,
    /// Points predicted in the class.
    pub predicted: usize,
    /// Points of the class in the truth.
    pub truth: usize,
    /// Points predicted in the class and right (instance included).
    pub correct: usize,
}

impl PrecisionRecall {
    fn finish(mut self) -> Self {
        self.precision = (self.predicted > 0).then(|| self.correct as f64 / self.predicted as f64);
        self.recall = (self.truth > 0).then(|| self.correct as f64 / self.truth as f64);
        self
    }
}

/// Scores of one building.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BuildingScore {
    /// Its OSM id.
    pub osm_id: String,
    /// Its name.
    pub name: Option<String>,
    /// Precision and recall.
    #[serde(flatten)]
    pub scores: PrecisionRecall,
}

/// Scores against the truth.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TruthScores {
    /// Points with a truth value.
    pub points: usize,
    /// Any building, instance right.
    pub building: PrecisionRecall,
    /// Any intersection, instance right.
    pub intersection: PrecisionRecall,
    /// The ground surface (ground, street and intersection together).
    pub ground: PrecisionRecall,
    /// Streets.
    pub street: PrecisionRecall,
    /// Per building, most truth points first.
    pub per_building: Vec<BuildingScore>,
}

/// The classes a segmentation gave its points.
pub fn predicted_classes(seg: &Segmentation, map: &Map) -> Vec<PointClass> {
    (0..seg.cloud.len())
        .map(|i| match seg.label(i) {
            Label::Other => PointClass::Other,
            Label::Ground => PointClass::Ground,
            Label::Street => PointClass::Street,
            Label::Intersection => {
                PointClass::Intersection(seg.labels.instances[i].max(0) as usize)
            }
            Label::Building => map
                .buildings
                .get(seg.labels.instances[i].max(0) as usize)
                .map_or(PointClass::Other, |b| PointClass::Building(b.osm_id)),
        })
        .collect()
}

/// The truth of each point of a cloud, through its source pixel; `None`
/// where the cloud has no pixels or the pixel is outside the image.
pub fn truth_of_points(cloud: &PointCloud, truth: &TruthImage) -> Vec<Option<PointClass>> {
    if cloud.pixels.len() != cloud.len() {
        return vec![None; cloud.len()];
    }
    cloud
        .pixels
        .iter()
        .map(|px| {
            truth
                .class_at(px[0] as u32, px[1] as u32)
                .map(PointClass::from)
        })
        .collect()
}

/// Scores predicted classes against the truth. Points without truth count
/// as "other" in the truth (clutter added to a cloud has none).
pub fn score(pred: &[PointClass], truth: &[Option<PointClass>], map: &Map) -> TruthScores {
    let mut building = PrecisionRecall::default();
    let mut intersection = PrecisionRecall::default();
    let mut ground = PrecisionRecall::default();
    let mut street = PrecisionRecall::default();
    let mut per: BTreeMap<OsmId, PrecisionRecall> = BTreeMap::new();
    let mut points = 0;
    for (p, t) in pred.iter().zip(truth) {
        let t = t.unwrap_or(PointClass::Other);
        points += 1;
        let same = *p == t;
        let tally = |pr: &mut PrecisionRecall, in_pred: bool, in_truth: bool| {
            pr.predicted += in_pred as usize;
            pr.truth += in_truth as usize;
            pr.correct += (in_pred && in_truth && same) as usize;
        };
        let is_b = |c: PointClass| matches!(c, PointClass::Building(_));
        let is_i = |c: PointClass| matches!(c, PointClass::Intersection(_));
        tally(&mut building, is_b(*p), is_b(t));
        tally(&mut intersection, is_i(*p), is_i(t));
        tally(
            &mut street,
            *p == PointClass::Street,
            t == PointClass::Street,
        );
        ground.predicted += p.is_ground() as usize;
        ground.truth += t.is_ground() as usize;
        ground.correct += (p.is_ground() && t.is_ground()) as usize;
        if let PointClass::Building(id) = p {
            per.entry(*id).or_default().predicted += 1;
        }
        if let PointClass::Building(id) = t {
            let e = per.entry(id).or_default();
            e.truth += 1;
            e.correct += same as usize;
        }
    }
    let mut per_building: Vec<BuildingScore> = per
        .into_iter()
        .map(|(id, s)| BuildingScore {
            osm_id: id.to_string(),
            name: map
                .building_by_id(id)
                .ok()
                .and_then(|i| map.buildings[i].display_name().map(str::to_owned)),
            scores: s.finish(),
        })
        .collect();
    per_building.sort_by(|a, b| {
        b.scores
            .truth
            .cmp(&a.scores.truth)
            .then(a.osm_id.cmp(&b.osm_id))
    });
    TruthScores {
        points,
        building: building.finish(),
        intersection: intersection.finish(),
        ground: ground.finish(),
        street: street.finish(),
        per_building,
    }
}
