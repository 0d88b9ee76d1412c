//! A uniform grid of square cells over a region of the ENU plane: the
//! raster the ground and building indexes keep their per-cell lists in.
//!
//! Takes a region and a cell size; gives cell coordinates of positions,
//! the cells a box covers, cell centres and row-major cell indices.

use glam::DVec2;

/// Most cells the map's indexes give a grid (ground classes, footprint
/// edges): 64 MiB of `u32` classes. A region larger than that at the asked
/// cell size gets coarser cells ([`CellGrid::covering`]), which the indexes
/// keep exact through their per-cell candidates.
pub const MAX_CELLS: i64 = 16 * 1024 * 1024;

/// Square cells of `cell_m` from `min`, `dims` of them across and up.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CellGrid {
    /// The south-west corner of cell (0, 0), ENU metres.
    pub min: DVec2,
    /// The side of a cell, metres.
    pub cell_m: f64,
    /// Cells across (east) and up (north).
    pub dims: (i64, i64),
}

impl CellGrid {
    /// The cells covering `min..max`: `cell_m` wide where that makes at
    /// most `max_cells` cells, else the cells are doubled in size until it
    /// does (and there is at least one). Memory is bounded by `max_cells`
    /// whatever the region, however far apart its contents lie.
    ///
    /// ```
    /// # use glam::DVec2;
    /// # use wayglass::map::grid::CellGrid;
    /// let g = CellGrid::covering(DVec2::ZERO, DVec2::new(10.5, 3.0), 2.0, 100);
    /// assert_eq!(g.dims, (6, 2));
    /// assert_eq!(g.cell_of(DVec2::new(4.1, 1.0)), Some((2, 0)));
    /// assert_eq!(g.cell_of(DVec2::new(-0.1, 1.0)), None);
    /// assert_eq!(g.centre(2, 0), DVec2::new(5.0, 1.0));
    /// assert_eq!(g.cell_range(DVec2::new(-5.0, 1.0), DVec2::new(3.0, 9.0)), (0, 0, 1, 1));
    /// // A region too large for the budget gets coarser cells.
    /// let wide = CellGrid::covering(DVec2::ZERO, DVec2::new(1000.0, 1000.0), 1.0, 10_000);
    /// assert_eq!((wide.cell_m, wide.dims), (16.0, (63, 63)));
    /// ```
    pub fn covering(min: DVec2, max: DVec2, cell_m: f64, max_cells: i64) -> Self {
        let max_cells = max_cells.max(1);
        let side = |lo: f64, hi: f64, c: f64| ((hi - lo) / c).ceil().max(1.0);
        let mut cell_m = if cell_m.is_finite() && cell_m > 0.0 {
            cell_m
        } else {
            1.0
        };
        for _ in 0..2100 {
            if side(min.x, max.x, cell_m) * side(min.y, max.y, cell_m) <= max_cells as f64 {
                break;
            }
            cell_m *= 2.0;
        }
        // A span past f64's range (or NaN) never fits: square sides then.
        let root = (max_cells as f64).sqrt().floor().max(1.0);
        let fit = |lo: f64, hi: f64| {
            let s = side(lo, hi, cell_m);
            if s.is_finite() && s <= max_cells as f64 {
                s as i64
            } else {
                root as i64
            }
        };
        let (mut w, mut h) = (fit(min.x, max.x), fit(min.y, max.y));
        if w.saturating_mul(h) > max_cells {
            (w, h) = (root as i64, root as i64);
        }
        Self {
            min,
            cell_m,
            dims: (w, h),
        }
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        (self.dims.0 * self.dims.1) as usize
    }

    /// Whether the grid has no cells (never, for one made by
    /// [`CellGrid::covering`]).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The centre of cell `(cx, cy)`.
    pub fn centre(&self, cx: i64, cy: i64) -> DVec2 {
        self.min + (DVec2::new(cx as f64, cy as f64) + 0.5) * self.cell_m
    }

    /// The cells `(x0, y0, x1, y1)` (inclusive) the box `lo..hi` touches,
    /// clamped to the grid (empty when `x1 < x0` or `y1 < y0`).
    pub fn cell_range(&self, lo: DVec2, hi: DVec2) -> (i64, i64, i64, i64) {
        let (min, c) = (self.min, self.cell_m);
        (
            (((lo.x - min.x) / c).floor() as i64).max(0),
            (((lo.y - min.y) / c).floor() as i64).max(0),
            (((hi.x - min.x) / c).floor() as i64).min(self.dims.0 - 1),
            (((hi.y - min.y) / c).floor() as i64).min(self.dims.1 - 1),
        )
    }

    /// The cell holding `p`, if it lies in the grid.
    pub fn cell_of(&self, p: DVec2) -> Option<(i64, i64)> {
        let cx = ((p.x - self.min.x) / self.cell_m).floor() as i64;
        let cy = ((p.y - self.min.y) / self.cell_m).floor() as i64;
        (cx >= 0 && cy >= 0 && cx < self.dims.0 && cy < self.dims.1).then_some((cx, cy))
    }

    /// The row-major index of cell `(cx, cy)`.
    pub fn index(&self, cx: i64, cy: i64) -> usize {
        (cy * self.dims.0 + cx) as usize
    }
}
