//! IMAGO's distance-based double-threshold outlier removal (its 2.1.3).
//!
//! Takes a cloud, gives the cloud without its outliers. First, points far
//! from every cluster go: a point with fewer than
//! [`OutlierOptions::min_neighbours`] others within a radius is a
//! distance-based outlier (Knorr and Ng's DB(p, D)). Then, over what is
//! left, points whose mean distance to their `k` nearest neighbours
//! exceeds the global mean of those means by [`OutlierOptions::factor`] go.
//!
//! A panorama's samples spread with range (one pixel subtends more metres
//! farther away), so when the camera centre is known both the radius and
//! the neighbour distances are taken relative to each point's range; a far
//! facade is then no more "outlying" than a near one.

use glam::DVec3;
use rayon::prelude::*;
use rstar::primitives::GeomWithData;
use rstar::RTree;

use crate::cloud::PointCloud;

/// Parameters of the double threshold.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OutlierOptions {
    /// First threshold: the radius, metres (or, with a camera, the fraction
    /// of the point's range, at least 0.3 m).
    pub radius: f64,
    /// First threshold: fewest neighbours within the radius.
    pub min_neighbours: usize,
    /// Second threshold: neighbours averaged.
    pub k: usize,
    /// Second threshold: a point's mean neighbour distance may exceed the
    /// global mean by this factor.
    pub factor: f64,
}

impl Default for OutlierOptions {
    fn default() -> Self {
        Self {
            radius: 0.05,
            min_neighbours: 3,
            k: 8,
            factor: 3.0,
        }
    }
}

type Entry = GeomWithData<[f32; 3], u32>;

/// Removes outliers; returns the kept cloud and how many points went.
/// Points with non-finite coordinates are kept (the segmentation labels
/// them other).
pub fn remove_outliers(
    cloud: &PointCloud,
    camera: Option<DVec3>,
    o: &OutlierOptions,
) -> (PointCloud, usize) {
    let n = cloud.len();
    let finite: Vec<bool> = cloud
        .positions
        .iter()
        .map(|p| p.iter().all(|v| v.is_finite()))
        .collect();
    let tree = RTree::bulk_load(
        cloud
            .positions
            .iter()
            .enumerate()
            .filter(|(i, _)| finite[*i])
            .map(|(i, p)| GeomWithData::new(*p, i as u32))
            .collect::<Vec<Entry>>(),
    );
    let range = |p: &[f32; 3]| -> f64 {
        camera.map_or(1.0, |c| {
            (DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64) - c)
                .length()
                .max(1.0)
        })
    };
    let radius_of = |p: &[f32; 3]| -> f64 {
        if camera.is_some() {
            (o.radius * range(p)).max(0.3)
        } else {
            o.radius.max(1e-3)
        }
    };
    // First threshold.
    let keep1: Vec<bool> = (0..n)
        .into_par_iter()
        .map(|i| {
            if !finite[i] {
                return true;
            }
            let p = &cloud.positions[i];
            let r = radius_of(p) as f32;
            tree.locate_within_distance(*p, r * r)
                .take(o.min_neighbours + 1)
                .count()
                > o.min_neighbours
        })
        .collect();
    // Second threshold over the survivors.
    let tree2 = RTree::bulk_load(
        tree.iter()
            .filter(|e| keep1[e.data as usize])
            .copied()
            .collect::<Vec<Entry>>(),
    );
    let means: Vec<Option<f64>> = (0..n)
        .into_par_iter()
        .map(|i| {
            if !finite[i] || !keep1[i] {
                return None;
            }
            let p = &cloud.positions[i];
            let mut sum = 0.0;
            let mut count = 0;
            for e in tree2.nearest_neighbor_iter(*p).skip(1).take(o.k) {
                let q = e.geom();
                let d =
                    ((q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2) + (q[2] - p[2]).powi(2)).sqrt();
                sum += d as f64;
                count += 1;
            }
            (count > 0).then(|| sum / count as f64 / range(p))
        })
        .collect();
    let valid: Vec<f64> = means.iter().flatten().copied().collect();
    let global = valid.iter().sum::<f64>() / valid.len().max(1) as f64;
    let keep: Vec<bool> = (0..n)
        .map(|i| !finite[i] || (keep1[i] && means[i].is_some_and(|m| m <= o.factor * global)))
        .collect();
    let mut out = PointCloud {
        origin: cloud.origin,
        ..Default::default()
    };
    for i in (0..n).filter(|&i| keep[i]) {
        out.positions.push(cloud.positions[i]);
        if let Some(c) = cloud.colors.get(i) {
            out.colors.push(*c);
        }
        if let Some(p) = cloud.pixels.get(i) {
            out.pixels.push(*p);
        }
    }
    let removed = n - out.len();
    (out, removed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn drops_isolated_points_and_keeps_the_wall() {
        // A 10 x 10 m wall sampled every 0.1 m, plus five lone points.
        let mut positions = Vec::new();
        for i in 0..100 {
            for j in 0..100 {
                positions.push([i as f32 * 0.1, 20.0, j as f32 * 0.1]);
            }
        }
        let lone = [
            [5.0, 10.0, 3.0],
            [30.0, 5.0, 1.0],
            [-8.0, 15.0, 6.0],
            [4.0, 18.0, 20.0],
            [2.0, 26.0, 4.0],
        ];
        positions.extend_from_slice(&lone);
        let cloud = PointCloud {
            colors: vec![[0, 0, 0]; positions.len()],
            positions,
            ..Default::default()
        };
        let o = OutlierOptions {
            radius: 0.5,
            ..Default::default()
        };
        let (kept, removed) = remove_outliers(&cloud, None, &o);
        assert_eq!(removed, 5);
        assert_eq!(kept.len(), 10_000);
        assert!(kept.positions.iter().all(|p| p[1] == 20.0));
    }
}
