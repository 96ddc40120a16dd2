//! [`TimeLeft`]: a job's rays still to trace, predicted from the work its finished tiles took, from which the job
//! tells its time left (the rays left at its rays per second so far).
//!
//! Tiles differ in cost by ten times or more (a glass ball's, an object's edges under adaptive sampling), and
//! they are handed out centre first, so "seconds per tile so far times tiles left" is wrong for most of a job:
//! the expensive centre makes it pessimistic, or a cheap one optimistic. Instead each tile not yet done is
//! predicted to cost, per pixel, what the finished tile nearest to it cost per pixel: nearest by tile grid
//! (Manhattan) distance, ties going to the lower tile index so the figure is the same whatever order the tiles
//! came in. Where the costs are uniform the prediction is exact.
//!
//! The cost is bounded whatever the job: the grid is read as at most [`MAX_SIDE`] x [`MAX_SIDE`] cells, each a
//! block of tiles (a tile each up to 64 x 64 tiles, e.g. 1920 x 1080 in tiles of 32), holding its finished
//! pixels and their rays; a cell with finished pixels predicts its own unfinished ones at its own mean. A finished
//! tile is one addition; the prediction is one breadth-first pass over the cells (at most 4096), made at most
//! every [`REFRESH`] however many tiles arrive and watchers ask, and the cells are allocated at the first
//! finished tile and freed when the job ends.

use std::time::{Duration, Instant};

use crate::tile_grid::TileGrid;

/// The most cells along either side of the map.
pub const MAX_SIDE: u32 = 64;
/// How stale the prediction may be: watchers are sent a status every 250 ms, and a job of many tiles finishes
/// tens of thousands a second, so it is made again at most this often rather than per tile or per watcher.
pub const REFRESH: Duration = Duration::from_millis(100);

/// One cell's finished work.
#[derive(Debug, Clone, Copy, Default)]
struct Cell {
    /// Pixels of its finished tiles.
    pixels: u64,
    /// Rays of its finished tiles.
    rays: u64,
}

/// A job's finished work by region, and the rays predicted for the rest.
#[derive(Debug, Clone)]
pub struct TimeLeft {
    /// The job's tiles.
    grid: TileGrid,
    /// Tiles along a side of one cell, so the map has at most [`MAX_SIDE`] cells a side.
    block: u32,
    /// Cells in a row.
    columns: u32,
    /// Rows of cells.
    rows: u32,
    /// The cells row by row; empty until a tile is finished, and again once the job ends.
    cells: Vec<Cell>,
    /// The last prediction, and when it was made.
    predicted: Option<(Instant, Option<f64>)>,
    /// Whether a tile was finished since the last prediction.
    stale: bool,
}

impl TimeLeft {
    /// The map of `grid`'s tiles, none finished.
    pub fn new(grid: TileGrid) -> TimeLeft {
        let block = grid.columns().max(grid.rows()).div_ceil(MAX_SIDE).max(1);
        let (columns, rows) = (grid.columns().div_ceil(block), grid.rows().div_ceil(block));
        TimeLeft { grid, block, columns, rows, cells: Vec::new(), predicted: None, stale: false }
    }

    /// Tile `index` is finished: `pixels` of them, which took `rays`.
    pub fn finished(&mut self, index: u32, pixels: u64, rays: u64) {
        let Some(cell) = self.cell_of(index) else { return };
        if self.cells.is_empty() {
            self.cells = vec![Cell::default(); self.columns as usize * self.rows as usize];
        }
        if let Some(cell) = self.cells.get_mut(cell) {
            cell.pixels = cell.pixels.saturating_add(pixels);
            cell.rays = cell.rays.saturating_add(rays);
        }
        self.stale = true;
    }

    /// The job ended: nothing is left to predict, and the cells' memory goes.
    pub fn clear(&mut self) {
        self.cells = Vec::new();
        self.predicted = None;
        self.stale = false;
    }

    /// The rays predicted for what is not finished, made again if a tile was finished since and the last
    /// prediction is [`REFRESH`] old; `None` before any tile is finished.
    pub fn rays_left(&mut self, now: Instant) -> Option<f64> {
        let due = match self.predicted {
            Some((at, Some(_))) => self.stale && now.saturating_duration_since(at) >= REFRESH,
            // Nothing was known: trying costs nothing until a tile is finished, and the first one is seen at once.
            _ => true,
        };
        if due {
            self.predicted = Some((now, self.predict()));
            self.stale = false;
        }
        self.predicted.and_then(|(_, rays)| rays)
    }

    /// The rays predicted for what is not finished, now; `None` before any tile is finished.
    pub fn predict(&self) -> Option<f64> {
        let nearest = self.nearest_finished()?;
        let mut rays = 0.0;
        for (index, cell) in self.cells.iter().enumerate() {
            let left = self.cell_pixels(index as u32).saturating_sub(cell.pixels);
            if left == 0 {
                continue;
            }
            let source = nearest.get(index).and_then(|&source| self.cells.get(source as usize));
            if let Some(source) = source.filter(|source| source.pixels > 0) {
                rays += left as f64 * (source.rays as f64 / source.pixels as f64);
            }
        }
        Some(rays)
    }

    /// The cell of tile `index`, by its place in the grid.
    fn cell_of(&self, index: u32) -> Option<usize> {
        let columns = self.grid.columns().max(1);
        let (row, column) = (index / columns, index % columns);
        if row >= self.grid.rows() {
            return None;
        }
        Some((row / self.block * self.columns + column / self.block) as usize)
    }

    /// The pixels of cell `index`: the image area its block of tiles covers (edge cells are smaller).
    fn cell_pixels(&self, index: u32) -> u64 {
        let (row, column) = (index / self.columns.max(1), index % self.columns.max(1));
        let (first_row, first_column) = (row * self.block, column * self.block);
        let last_row = ((row + 1) * self.block).min(self.grid.rows()).saturating_sub(1);
        let last_column = ((column + 1) * self.block).min(self.grid.columns()).saturating_sub(1);
        if first_row > last_row || first_column > last_column {
            return 0;
        }
        let (first, last) = (self.grid.at(first_row, first_column), self.grid.at(last_row, last_column));
        let width = u64::from(last.x + last.width - first.x);
        let height = u64::from(last.y + last.height - first.y);
        width * height
    }

    /// For every cell, the finished cell nearest to it (itself if it has finished pixels), by Manhattan distance
    /// with ties to the lower index: a breadth-first pass from every finished cell at once, one ring at a time,
    /// each cell of a ring taking the lowest source among its neighbours of the ring before (a nearest source of
    /// a cell is a nearest source of the neighbour one step towards it). `None` when no cell has finished pixels.
    fn nearest_finished(&self) -> Option<Vec<u32>> {
        const UNSEEN: u32 = u32::MAX;
        let count = self.cells.len();
        let mut nearest = vec![UNSEEN; count];
        let mut distance = vec![UNSEEN; count];
        let mut ring: Vec<u32> = Vec::new();
        for (index, cell) in self.cells.iter().enumerate() {
            if cell.pixels > 0 {
                nearest[index] = index as u32;
                distance[index] = 0;
                ring.push(index as u32);
            }
        }
        if ring.is_empty() {
            return None;
        }
        let (columns, rows) = (self.columns, self.rows);
        let mut step = 0;
        while !ring.is_empty() {
            step += 1;
            let mut next = Vec::new();
            for &cell in &ring {
                let (row, column) = (cell / columns, cell % columns);
                let source = nearest[cell as usize];
                let neighbours = [
                    (row > 0).then(|| cell - columns),
                    (column > 0).then(|| cell - 1),
                    (column + 1 < columns).then(|| cell + 1),
                    (row + 1 < rows).then(|| cell + columns),
                ];
                for neighbour in neighbours.into_iter().flatten() {
                    let at = neighbour as usize;
                    if distance[at] == UNSEEN {
                        distance[at] = step;
                        nearest[at] = source;
                        next.push(neighbour);
                    } else if distance[at] == step && source < nearest[at] {
                        nearest[at] = source;
                    }
                }
            }
            ring = next;
        }
        Some(nearest)
    }
}

#[cfg(test)]
mod tests {
    use std::time::{Duration, Instant};

    use super::{TimeLeft, MAX_SIDE, REFRESH};
    use crate::tile_grid::TileGrid;

    /// The pixels of tile `index`.
    fn pixels(grid: TileGrid, index: u32) -> u64 {
        grid.tile(index).map_or(0, |tile| tile.pixel_count() as u64)
    }

    /// The map with `tiles` finished, tile `i` at `cost(i)` rays a pixel.
    fn finished(grid: TileGrid, tiles: &[u32], cost: impl Fn(u32) -> u64) -> TimeLeft {
        let mut map = TimeLeft::new(grid);
        for &index in tiles {
            map.finished(index, pixels(grid, index), pixels(grid, index) * cost(index));
        }
        map
    }

    #[test]
    fn with_uniform_costs_the_prediction_is_exact() {
        // 10 x 5 tiles of 16 px, the last column and row cut short.
        let grid = TileGrid::new(150, 70, 16);
        let done = [22, 23, 3, 49, 0];
        let map = finished(grid, &done, |_| 7);
        let left: u64 = (0..grid.count() as u32).filter(|index| !done.contains(index)).map(|i| pixels(grid, i)).sum();
        assert_eq!(map.predict(), Some((left * 7) as f64));
        assert_eq!(TimeLeft::new(grid).predict(), None, "nothing finished, nothing known");
        let all: Vec<u32> = (0..grid.count() as u32).collect();
        assert_eq!(finished(grid, &all, |_| 7).predict(), Some(0.0));
    }

    #[test]
    fn the_prediction_follows_the_expensive_region() {
        // One row of 8 tiles of 10 x 10: the two left ones finished at 1 ray a pixel, the right one at 10.
        let grid = TileGrid::new(80, 10, 10);
        let map = finished(grid, &[0, 1, 7], |index| if index == 7 { 10 } else { 1 });
        // Tiles 2, 3 and 4 are nearest tile 1 (4 is as near tile 7, and tile 1 has the lower index), 5 and 6
        // tile 7.
        assert_eq!(map.predict(), Some(100.0 * (3.0 * 1.0 + 2.0 * 10.0)));
        // The same tiles finished in another order predict the same.
        let reversed = finished(grid, &[7, 1, 0], |index| if index == 7 { 10 } else { 1 });
        assert_eq!(reversed.predict(), map.predict());
        // Tiles per second would have said 5 tiles at the mean tile's 400 rays: 2000, not 2300.
    }

    #[test]
    fn in_two_dimensions_the_nearest_finished_tile_sets_the_cost() {
        // 4 x 4 tiles of one pixel: the top-left one cheap, the bottom-right one dear.
        let grid = TileGrid::new(4, 4, 1);
        let map = finished(grid, &[0, 15], |index| if index == 15 { 100 } else { 1 });
        // Manhattan distances to (0, 0) and (3, 3): five unfinished tiles nearer the first, five nearer the
        // second, and the four of the anti-diagonal at equal distance, which go to tile 0, the lower index.
        assert_eq!(map.predict(), Some(9.0 * 1.0 + 5.0 * 100.0));
    }

    #[test]
    fn a_job_of_many_tiles_is_read_in_at_most_max_side_squared_cells() {
        let grid = TileGrid::new(16384, 16384, 8);
        let map = finished(grid, &[0, 2048 * 2048 - 1, 5000], |_| 3);
        assert!(map.columns <= MAX_SIDE && map.rows <= MAX_SIDE && map.cells.len() <= (MAX_SIDE * MAX_SIDE) as usize);
        let left = 16384_u64 * 16384 - 3 * 64;
        assert_eq!(map.predict(), Some((left * 3) as f64), "uniform costs stay exact in coarse cells");
    }

    #[test]
    fn the_prediction_is_made_again_at_most_every_refresh() {
        let grid = TileGrid::new(20, 10, 10);
        let mut map = TimeLeft::new(grid);
        let start = Instant::now();
        assert_eq!(map.rays_left(start), None);
        map.finished(0, 100, 500);
        assert_eq!(map.rays_left(start), Some(500.0), "the first tile is seen at once");
        map.finished(1, 100, 500);
        assert_eq!(map.rays_left(start + Duration::from_millis(10)), Some(500.0), "within REFRESH: the last one");
        assert_eq!(map.rays_left(start + REFRESH), Some(0.0));
        map.clear();
        assert!(map.cells.is_empty());
    }
}
