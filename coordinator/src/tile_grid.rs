//! [`TileGrid`]: a job's tiles as a function of their index, so a job holds four numbers instead of a vector of
//! rectangles: a 16384 x 16384 job in tiles of one pixel has 268 million of them.

use farm_core::render::Tile;

/// The tiles covering an image, `size` x `size` each (smaller at the right and bottom edges), numbered row by
/// row from the top-left exactly as [`Tile::grid`] yields them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TileGrid {
    /// The image width, which the last column's tiles end at.
    width: u32,
    /// The image height, which the last row's tiles end at.
    height: u32,
    /// The tile side (at least 1).
    size: u32,
    /// Tiles in a row, so an index splits into its row and column.
    columns: u32,
    /// Rows of tiles.
    rows: u32,
}

impl TileGrid {
    /// The grid of a `width` x `height` image in tiles of `size` (0 is taken as 1, as [`Tile::grid`] does).
    pub fn new(width: u32, height: u32, size: u32) -> TileGrid {
        let size = size.max(1);
        TileGrid { width, height, size, columns: width.div_ceil(size), rows: height.div_ceil(size) }
    }

    /// The number of tiles, which may exceed `u32` only beyond any `--max-pixels` a job can pass.
    pub fn count(&self) -> u64 {
        u64::from(self.columns) * u64::from(self.rows)
    }

    /// Tiles in a row.
    pub fn columns(&self) -> u32 {
        self.columns
    }

    /// Rows of tiles.
    pub fn rows(&self) -> u32 {
        self.rows
    }

    /// Tile `index`, or `None` past the last one.
    pub fn tile(&self, index: u32) -> Option<Tile> {
        if u64::from(index) >= self.count() {
            return None;
        }
        Some(self.at(index / self.columns, index % self.columns))
    }

    /// The tile at `row` and `column`, both inside the grid.
    pub fn at(&self, row: u32, column: u32) -> Tile {
        let (x, y) = (column * self.size, row * self.size);
        Tile { x, y, width: self.size.min(self.width - x), height: self.size.min(self.height - y) }
    }

    /// The index of the tile at `row` and `column`, both inside the grid (so it fits: the count does).
    pub fn index(&self, row: u32, column: u32) -> u32 {
        row * self.columns + column
    }

    /// The image size, for the order's centre.
    pub fn image(&self) -> (u32, u32) {
        (self.width, self.height)
    }
}

#[cfg(test)]
mod tests {
    use farm_core::render::Tile;

    use super::TileGrid;

    #[test]
    fn every_index_is_the_tile_the_grid_iterator_yields() {
        for (width, height, size) in [(90, 90, 30), (37, 23, 8), (1, 1, 1), (5, 300, 7), (64, 3, 0)] {
            let grid = TileGrid::new(width, height, size);
            let tiles: Vec<Tile> = Tile::grid(width, height, size).collect();
            assert_eq!(grid.count(), tiles.len() as u64, "{width}x{height}/{size}");
            for (index, tile) in tiles.iter().enumerate() {
                assert_eq!(grid.tile(index as u32), Some(*tile), "{width}x{height}/{size} tile {index}");
            }
            assert_eq!(grid.tile(tiles.len() as u32), None);
        }
    }
}
