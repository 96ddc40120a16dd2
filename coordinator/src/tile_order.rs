//! [`CenterOut`]: the order a job's tiles are handed out in: nearest the image centre first, spiralling
//! outwards, so a preview of the interesting part shows early and a cancelled job has rendered what matters most.
//!
//! The order is the grid sorted by the distance of each tile's centre from the image centre, ties in grid
//! order, but it is never sorted nor stored: along a row of tiles the distance grows both ways from the
//! row's centre-most tile, and across rows it grows both ways from the centre row, so the order is a merge of
//! those runs. A heap holds the next tile of each row reached so far (two runs a row) and one "opener" for the
//! next row above and below, which joins the merge only when the distance reaches that row. A job's order
//! costs a few words per row reached, nothing per tile, and each next tile is a heap step.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use crate::tile_grid::TileGrid;

/// What a heap entry stands for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Run {
    /// The tiles of `row` from `column` on, stepping `step` (-1 leftwards, 1 rightwards) away from the centre.
    Tiles {
        /// The row.
        row: u32,
        /// The next column of the run.
        column: u32,
        /// The run's direction.
        step: i8,
    },
    /// Row `row` is not reached yet; then the next row in direction `step` (-1 upwards, 1 downwards).
    Row {
        /// The row.
        row: u32,
        /// Where the row after it lies.
        step: i8,
    },
}

/// A heap entry: ordered by the squared distance (in doubled coordinates, so exact in integers) and then the
/// tile index, which is the sort's own order; a row's opener carries the smallest key any tile of its row can
/// have, so it is opened before any of them is due.
type Entry = Reverse<(u128, u32, Run)>;

/// The tile indices of a grid, centre first; each exactly once.
#[derive(Debug, Clone)]
pub struct CenterOut {
    /// The grid the indices are of.
    grid: TileGrid,
    /// The first column whose tiles' centres are not left of the image centre: the rows' runs start either side.
    split_column: u32,
    /// The smallest squared horizontal distance of any column, which every row's opener adds to its own.
    nearest_column: u128,
    /// The next tile of each run reached so far, and the openers of the next rows.
    heap: BinaryHeap<Entry>,
}

/// Twice the signed distance of the centre of a tile starting at `start`, `length` long, from the centre of an
/// image `extent` long.
fn doubled_offset(start: u32, length: u32, extent: u32) -> i128 {
    i128::from(start) * 2 + i128::from(length) - i128::from(extent)
}

/// The square of a doubled offset.
fn squared(offset: i128) -> u128 {
    offset.unsigned_abs() * offset.unsigned_abs()
}

impl CenterOut {
    /// The order of `grid`'s tiles.
    pub fn new(grid: TileGrid) -> CenterOut {
        let split_column = first_not_before_centre(grid.columns(), |column| column_offset(&grid, column));
        let nearest_column = [split_column.checked_sub(1), Some(split_column)]
            .into_iter()
            .flatten()
            .filter(|&column| column < grid.columns())
            .map(|column| squared(column_offset(&grid, column)))
            .min()
            .unwrap_or(0);
        let mut order = CenterOut { grid, split_column, nearest_column, heap: BinaryHeap::new() };
        if grid.columns() > 0 {
            let split_row = first_not_before_centre(grid.rows(), |row| row_offset(&grid, row));
            if let Some(above) = split_row.checked_sub(1) {
                order.open_later(above, -1);
            }
            order.open_later(split_row, 1);
        }
        order
    }

    /// Queues the opener of `row` (if the grid has it), whose successor lies in direction `step`.
    fn open_later(&mut self, row: u32, step: i8) {
        if row >= self.grid.rows() {
            return;
        }
        let key = squared(row_offset(&self.grid, row)) + self.nearest_column;
        self.heap.push(Reverse((key, self.grid.index(row, 0), Run::Row { row, step })));
    }

    /// Queues the tile at `row` and `column` (if the grid has it) as the head of its run.
    fn queue_tile(&mut self, row: u32, column: Option<u32>, step: i8) {
        let Some(column) = column.filter(|&column| column < self.grid.columns()) else { return };
        let key = squared(row_offset(&self.grid, row)) + squared(column_offset(&self.grid, column));
        self.heap.push(Reverse((key, self.grid.index(row, column), Run::Tiles { row, column, step })));
    }
}

impl Iterator for CenterOut {
    type Item = u32;

    fn next(&mut self) -> Option<u32> {
        while let Some(Reverse((_, index, run))) = self.heap.pop() {
            match run {
                Run::Row { row, step } => {
                    self.queue_tile(row, self.split_column.checked_sub(1), -1);
                    self.queue_tile(row, Some(self.split_column), 1);
                    self.open_later(row.wrapping_add_signed(i32::from(step)), step);
                }
                Run::Tiles { row, column, step } => {
                    self.queue_tile(row, column.checked_add_signed(i32::from(step)), step);
                    return Some(index);
                }
            }
        }
        None
    }
}

/// Twice the horizontal distance of `column`'s tile centres from the image centre.
fn column_offset(grid: &TileGrid, column: u32) -> i128 {
    let tile = grid.at(0, column);
    doubled_offset(tile.x, tile.width, grid.image().0)
}

/// Twice the vertical distance of `row`'s tile centres from the image centre.
fn row_offset(grid: &TileGrid, row: u32) -> i128 {
    let tile = grid.at(row, 0);
    doubled_offset(tile.y, tile.height, grid.image().1)
}

/// The first of `count` positions whose `offset` (increasing with the position) is not negative; `count` if none.
fn first_not_before_centre(count: u32, offset: impl Fn(u32) -> i128) -> u32 {
    let (mut low, mut high) = (0, count);
    while low < high {
        let middle = low + (high - low) / 2;
        if offset(middle) >= 0 {
            high = middle;
        } else {
            low = middle + 1;
        }
    }
    low
}

#[cfg(test)]
mod tests {
    use farm_core::render::Tile;

    use super::CenterOut;
    use crate::tile_grid::TileGrid;

    /// The order as a sort of the whole grid: what the coordinator did before, and what the merge must equal.
    fn sorted(width: u32, height: u32, size: u32) -> Vec<u32> {
        let tiles: Vec<Tile> = Tile::grid(width, height, size).collect();
        let distance = |tile: &Tile| {
            let dx = i64::from(2 * tile.x + tile.width) - i64::from(width);
            let dy = i64::from(2 * tile.y + tile.height) - i64::from(height);
            dx * dx + dy * dy
        };
        let mut order: Vec<u32> = (0..tiles.len() as u32).collect();
        order.sort_by_key(|&index| (distance(&tiles[index as usize]), index));
        order
    }

    #[test]
    fn the_merge_is_the_sorted_order_on_every_kind_of_grid() {
        let sizes = [(90, 90, 30), (37, 23, 8), (1, 1, 1), (1, 40, 1), (40, 1, 1), (33, 65, 4), (64, 64, 1)];
        for (width, height, size) in sizes.into_iter().chain((1..12).map(|size| (50, 31, size))) {
            let order: Vec<u32> = CenterOut::new(TileGrid::new(width, height, size)).collect();
            assert_eq!(order, sorted(width, height, size), "{width}x{height} in tiles of {size}");
        }
    }

    #[test]
    fn the_centre_tile_comes_first_and_corners_last() {
        let order: Vec<u32> = CenterOut::new(TileGrid::new(90, 90, 30)).collect();
        assert_eq!(order[0], 4, "the middle of a 3x3 grid");
        assert!(order[5..].iter().all(|index| [0, 2, 6, 8].contains(index)), "{order:?}");
    }

    #[test]
    fn the_order_of_a_huge_grid_costs_nothing_up_front() {
        let mut order = CenterOut::new(TileGrid::new(16384, 16384, 1));
        assert!(order.heap.len() <= 2, "only the two centre rows' openers: {}", order.heap.len());
        let first: Vec<u32> = order.by_ref().take(4).collect();
        let centre = 8192 * 16384 + 8192;
        let mut expected = vec![centre - 16385, centre - 16384, centre - 1, centre];
        expected.sort_unstable();
        assert_eq!(first, expected, "the four pixels around the centre, in grid order");
        assert!(order.heap.len() < 16, "{} entries after four tiles", order.heap.len());
    }
}
