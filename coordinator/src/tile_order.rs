//! The order a job's tiles are handed out in: nearest the image centre first, spiralling outwards, so a
//! preview of the interesting part shows early and a cancelled job has rendered what matters most.

use farm_core::render::Tile;

/// The indices of `tiles` (a `width` x `height` image's grid) sorted by the distance of each tile's centre from
/// the image centre, ties in grid order. Integer arithmetic in doubled coordinates, so the order is exact and
/// the same on every machine.
pub fn center_out(tiles: &[Tile], width: u32, height: u32) -> Vec<u32> {
    let distance = |tile: &Tile| {
        let dx = i64::from(2 * tile.x + tile.width) - i64::from(width);
        let dy = i64::from(2 * tile.y + tile.height) - i64::from(height);
        dx * dx + dy * dy
    };
    let mut order: Vec<u32> = (0..tiles.len() as u32).collect();
    order.sort_by_key(|&index| (tiles.get(index as usize).map_or(i64::MAX, distance), index));
    order
}

#[cfg(test)]
mod tests {
    use farm_core::render::Tile;

    use super::center_out;

    #[test]
    fn the_centre_tile_comes_first_and_corners_last() {
        let tiles: Vec<Tile> = Tile::grid(90, 90, 30).collect();
        let order = center_out(&tiles, 90, 90);
        assert_eq!(order.len(), 9);
        assert_eq!(order[0], 4, "the middle of a 3x3 grid");
        let corners = [0, 2, 6, 8];
        assert!(order[5..].iter().all(|index| corners.contains(index)), "{order:?}");
        let mut sorted = order.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, (0..9).collect::<Vec<u32>>(), "every tile exactly once");
    }
}
