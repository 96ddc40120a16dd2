//! [`TileStore`]: a job's finished tiles, held as the image file's own samples in one image-shaped buffer.
//!
//! Workers send each tile as final samples (8- or 16-bit sRGB codes, or linear floats for EXR; see
//! [`farm_proto::samples`]), so storing a tile is copying its rows into place: no per-tile or per-pixel
//! allocation, and the buffer is exactly what the encoder takes. A 16384 x 16384 8-bit job holds 768 MiB here
//! (3 bytes a pixel), against 3 GiB as floats. The buffer is allocated at the first tile, zeroed by the
//! allocator (so pages no tile has reached yet cost nothing), and handed to the encoder when the last tile is in.

use farm_core::render::Tile;
use farm_proto::samples::SampleFormat;

/// How a tile's samples compare with what the store holds for it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Comparison {
    /// The same bytes.
    Same,
    /// Different bytes; the first differing byte's offset within the tile's samples.
    Differs(usize),
}

/// The samples of every tile stored so far, row-major over the whole image.
#[derive(Debug)]
pub struct TileStore {
    /// The image width, for the row stride.
    width: u32,
    /// The image height, for the buffer's size.
    height: u32,
    /// What one pixel's samples are.
    format: SampleFormat,
    /// The image's samples; empty until the first tile arrives.
    samples: Vec<u8>,
}

impl TileStore {
    /// An empty store for a `width` x `height` image.
    pub fn new(width: u32, height: u32, format: SampleFormat) -> TileStore {
        TileStore { width, height, format, samples: Vec::new() }
    }

    /// The bytes a tile's samples must have.
    pub fn tile_bytes(&self, tile: &Tile) -> usize {
        tile.pixel_count() * self.format.pixel_bytes()
    }

    /// Bytes in one image row.
    fn stride(&self) -> usize {
        self.width as usize * self.format.pixel_bytes()
    }

    /// The byte ranges of the tile's rows in the buffer.
    fn rows(&self, tile: &Tile) -> impl Iterator<Item = std::ops::Range<usize>> {
        let (stride, pixel) = (self.stride(), self.format.pixel_bytes());
        let (x, width) = (tile.x as usize, tile.width as usize);
        (tile.y as usize..(tile.y + tile.height) as usize).map(move |row| {
            let start = row * stride + x * pixel;
            start..start + width * pixel
        })
    }

    /// Copies a tile's samples into place. The caller has checked that the tile lies in the image and that
    /// `samples` has [`TileStore::tile_bytes`] bytes.
    pub fn insert(&mut self, tile: &Tile, samples: &[u8]) {
        if self.samples.is_empty() {
            self.samples = vec![0; self.stride() * self.height as usize];
        }
        let row_bytes = tile.width as usize * self.format.pixel_bytes();
        let ranges: Vec<_> = self.rows(tile).collect();
        for (range, source) in ranges.into_iter().zip(samples.chunks_exact(row_bytes)) {
            if let Some(target) = self.samples.get_mut(range) {
                target.copy_from_slice(source);
            }
        }
    }

    /// Compares `samples` with the stored tile, byte for byte.
    pub fn compare(&self, tile: &Tile, samples: &[u8]) -> Comparison {
        let row_bytes = tile.width as usize * self.format.pixel_bytes();
        for (row, (range, source)) in self.rows(tile).zip(samples.chunks_exact(row_bytes)).enumerate() {
            let stored = self.samples.get(range).unwrap_or_default();
            if let Some(column) = stored.iter().zip(source).position(|(a, b)| a != b) {
                return Comparison::Differs(row * row_bytes + column);
            }
        }
        Comparison::Same
    }

    /// Frees the samples (the job was cancelled or failed).
    pub fn clear(&mut self) {
        self.samples = Vec::new();
    }

    /// The whole image's samples, for the encoder; the store is empty afterwards.
    pub fn take(&mut self) -> Vec<u8> {
        if self.samples.is_empty() {
            return vec![0; self.stride() * self.height as usize];
        }
        std::mem::take(&mut self.samples)
    }
}

#[cfg(test)]
mod tests {
    use farm_core::render::Tile;
    use farm_proto::samples::SampleFormat;

    use super::{Comparison, TileStore};

    #[test]
    fn tiles_land_in_their_rows_and_compare_byte_for_byte() {
        let mut store = TileStore::new(4, 3, SampleFormat::Srgb8);
        let tile = Tile { x: 1, y: 1, width: 2, height: 2 };
        let samples: Vec<u8> = (1..=12).collect();
        store.insert(&tile, &samples);
        assert_eq!(store.compare(&tile, &samples), Comparison::Same);
        let mut other = samples.clone();
        other[7] = 0;
        assert_eq!(store.compare(&tile, &other), Comparison::Differs(7));
        let image = store.take();
        assert_eq!(image.len(), 36);
        assert_eq!(&image[15..21], &[1, 2, 3, 4, 5, 6], "row 1 from column 1");
        assert_eq!(&image[27..33], &[7, 8, 9, 10, 11, 12], "row 2 from column 1");
        assert!(image[..15].iter().all(|&byte| byte == 0));
    }
}
