//! [`Film`]: a job's image as its tiles come in: the image file's own samples, in one image-shaped buffer.
//!
//! Workers send each tile as the image file's own samples (8- or 16-bit sRGB codes, or linear floats for EXR:
//! [`ImageFormat::samples`]), so storing a tile is copying its rows into place: no per-tile or per-pixel
//! allocation, and the buffer is exactly what the encoder takes. A 16384 x 16384 8-bit job holds 768 MiB here
//! (3 bytes a pixel), against 3 GiB as floats. The buffer is allocated at the first tile, zeroed by the
//! allocator (so pages no tile has reached yet cost nothing), and handed to the encoder when the last tile is in.

use farm_core::render::{ImageFormat, Tile};

/// How a tile's samples compare with what the film holds for it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Comparison {
    /// The same bytes.
    Same,
    /// Different bytes; the first differing byte's offset within the tile's samples.
    Differs(usize),
}

/// The samples of every tile stored so far, row-major over the whole image.
#[derive(Debug)]
pub struct Film {
    /// The image width, for the row stride.
    width: u32,
    /// The image height, for the buffer's size.
    height: u32,
    /// What one pixel's samples are.
    format: ImageFormat,
    /// The image's samples; empty until the first tile arrives.
    samples: Vec<u8>,
    /// Set once the samples are freed for good ([`Film::clear`]), so a partial image is no longer offered.
    cleared: bool,
}

impl Film {
    /// An empty film for a `width` x `height` image.
    pub fn new(width: u32, height: u32, format: ImageFormat) -> Film {
        Film { width, height, format, samples: Vec::new(), cleared: false }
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
    /// `samples` has [`Film::tile_bytes`] bytes.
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

    /// Compares `samples` with the tile in the film, byte for byte.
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

    /// Frees the samples for good (the job failed, or its finished tiles are no longer kept).
    pub fn clear(&mut self) {
        self.samples = Vec::new();
        self.cleared = true;
    }

    /// A copy of the whole image's samples as they are, the tiles not in yet all zeros (black), for a
    /// cancelled job's partial image; `None` once [`Film::clear`] freed them.
    pub fn snapshot(&self) -> Option<Vec<u8>> {
        if self.cleared {
            return None;
        }
        if self.samples.is_empty() {
            return Some(vec![0; self.stride() * self.height as usize]);
        }
        Some(self.samples.clone())
    }

    /// The whole image's samples, for the encoder ([`ImageFormat::encode_samples`]); the film is empty
    /// afterwards.
    pub fn take(&mut self) -> Vec<u8> {
        if self.samples.is_empty() {
            return vec![0; self.stride() * self.height as usize];
        }
        std::mem::take(&mut self.samples)
    }
}

#[cfg(test)]
mod tests {
    use farm_core::render::{encode, Image, ImageFormat, Tile, TilePixels};

    use super::{Comparison, Film};

    #[test]
    fn tiles_land_in_their_rows_and_compare_byte_for_byte() {
        let mut film = Film::new(4, 3, ImageFormat::Png8);
        let tile = Tile { x: 1, y: 1, width: 2, height: 2 };
        let samples: Vec<u8> = (1..=12).collect();
        film.insert(&tile, &samples);
        assert_eq!(film.compare(&tile, &samples), Comparison::Same);
        let mut other = samples.clone();
        other[7] = 0;
        assert_eq!(film.compare(&tile, &other), Comparison::Differs(7));
        let image = film.take();
        assert_eq!(image.len(), 36);
        assert_eq!(&image[15..21], &[1, 2, 3, 4, 5, 6], "row 1 from column 1");
        assert_eq!(&image[27..33], &[7, 8, 9, 10, 11, 12], "row 2 from column 1");
        assert!(image[..15].iter().all(|&byte| byte == 0));
    }

    /// Linear values that exercise every branch of the conversion: negatives, NaN, the sRGB knee, above 1.
    fn value(index: usize) -> f32 {
        const SPECIAL: [f32; 8] = [-1.0, f32::NAN, 0.0, 0.003_130_8, 0.5, 1.0, 7.5, f32::INFINITY];
        if index.is_multiple_of(5) {
            SPECIAL[(index / 5) % SPECIAL.len()]
        } else {
            (index as f32 * 0.618_034).fract() * 1.1
        }
    }

    /// A job's file, from tiles coded one by one and placed on the film, is the file of the whole image.
    #[test]
    fn tiles_through_the_store_encode_to_the_cores_bytes() {
        let (width, height) = (37, 23);
        let tiles: Vec<TilePixels> = Tile::grid(width, height, 8)
            .enumerate()
            .map(|(n, tile)| {
                let pixels = (0..tile.pixel_count())
                    .map(|i| {
                        let base = (n * 1000 + i) * 3;
                        [value(base), value(base + 1), value(base + 2)]
                    })
                    .collect();
                TilePixels { tile, pixels, rays: Default::default() }
            })
            .collect();
        let image = Image::from_tiles(width, height, &tiles).unwrap_or_else(|error| panic!("{error}"));
        for format in [ImageFormat::Png8, ImageFormat::Png16, ImageFormat::Exr] {
            let mut film = Film::new(width, height, format);
            for tile in tiles.iter().rev() {
                film.insert(&tile.tile, &format.samples(&tile.pixels));
            }
            let ours = format.encode_samples(width, height, film.take()).unwrap_or_else(|error| panic!("{error}"));
            let whole = encode(&image, format).unwrap_or_else(|error| panic!("{error}"));
            assert!(ours == whole, "{format:?}: the farm's file differs from the whole image's");
        }
    }
}
