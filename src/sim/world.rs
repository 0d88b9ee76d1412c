//! The world a test walks in: the map's buildings moved the way OSM's
//! footprints are off from the buildings they trace.
//!
//! Takes the map's buildings and a [`WorldError`]; gives the world's
//! buildings, each group of overlapping footprints shifted, turned and
//! re-heightened together by one seeded draw.

use geo::{Centroid, Rotate, Translate};
use glam::DVec2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::map::buildings::overlap_groups;
use crate::map::Building;

/// How far the world is from the map.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct WorldError {
    /// Largest shift, metres.
    pub shift_m: f64,
    /// Largest rotation, degrees.
    pub rotate_deg: f64,
    /// Largest relative height error.
    pub height_fraction: f64,
}

impl Default for WorldError {
    fn default() -> Self {
        Self {
            shift_m: 1.5,
            rotate_deg: 2.0,
            height_fraction: 0.2,
        }
    }
}

/// The world: the map's buildings, perturbed.
pub fn perturb_world(buildings: &[Building], error: &WorldError, seed: u64) -> Vec<Building> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x05ee_d0f3_071d);
    let groups = overlap_groups(buildings);
    // One draw per group, in index order.
    let draws: Vec<(DVec2, f64, f64)> = (0..buildings.len())
        .map(|_| {
            let a: f64 = rng.random_range(0.0..std::f64::consts::TAU);
            let r: f64 = rng.random_range(0.0..=error.shift_m);
            let rot: f64 = rng.random_range(-error.rotate_deg..=error.rotate_deg);
            let h: f64 = rng.random_range(-error.height_fraction..=error.height_fraction);
            (DVec2::new(a.cos(), a.sin()) * r, rot, h)
        })
        .collect();
    let centre_of_group = |g: usize| -> geo::Point<f64> {
        let pts: Vec<geo::Point<f64>> = (0..buildings.len())
            .filter(|&i| groups[i] == g)
            .filter_map(|i| buildings[i].footprint.centroid())
            .collect();
        let n = pts.len().max(1) as f64;
        geo::Point::new(
            pts.iter().map(|p| p.x()).sum::<f64>() / n,
            pts.iter().map(|p| p.y()).sum::<f64>() / n,
        )
    };
    buildings
        .iter()
        .enumerate()
        .map(|(i, b)| {
            let g = groups[i];
            let (shift, rot, h) = draws[g];
            let mut out = b.clone();
            out.footprint = out.footprint.rotate_around_point(rot, centre_of_group(g));
            out.footprint.translate_mut(shift.x, shift.y);
            out.height_m = (b.height_m * (1.0 + h)).max(b.min_height_m + 0.5);
            out
        })
        .collect()
}

/// A world to walk in: its buildings (heights above the map's origin),
/// which map building each stands for, the ground's classes, its terrain
/// and its clutter.
#[derive(Debug, Clone)]
pub struct World {
    /// The world's buildings and building parts.
    pub buildings: Vec<Building>,
    /// Per building: the map building it stands for (none: one the map
    /// lacks).
    pub stands_for: Vec<Option<usize>>,
    /// Where the world's streets and junctions are (the map's own, or
    /// moved).
    pub ground: crate::map::ground::GroundIndex,
    /// The ground's shape; `None`: flat at 0.
    pub terrain: Option<super::synth::Terrain>,
    /// Trees, poles, signs, cars and people.
    pub clutter: Vec<super::clutter::ClutterPart>,
}

impl World {
    /// The ideal world: the map's buildings, moved rigidly by `error`
    /// (none: the map itself), on the map's flat ground, with no clutter.
    pub fn ideal(map: &crate::map::Map, error: Option<&WorldError>, seed: u64) -> Self {
        let buildings = match error {
            Some(e) => perturb_world(&map.buildings, e, seed),
            None => map.buildings.clone(),
        };
        Self {
            stands_for: (0..buildings.len()).map(Some).collect(),
            buildings,
            ground: map.ground_index().clone(),
            terrain: None,
            clutter: Vec::new(),
        }
    }

    /// Its ray-caster.
    pub fn scene(&self) -> super::synth::SynthScene {
        super::synth::SynthScene::with_extras(
            &self.buildings,
            self.stands_for.clone(),
            self.ground.clone(),
            self.terrain,
            self.clutter.clone(),
        )
    }

    /// The world's buildings that stand for map building `map_index`.
    pub fn parts_of(&self, map_index: usize) -> impl Iterator<Item = &Building> + '_ {
        self.buildings
            .iter()
            .zip(&self.stands_for)
            .filter(move |(_, s)| **s == Some(map_index))
            .map(|(b, _)| b)
    }

    /// The ground's height at `p` (0 on flat ground).
    pub fn ground_height_at(&self, p: DVec2) -> f64 {
        self.terrain.map_or(0.0, |t| t.height_at(p))
    }
}
