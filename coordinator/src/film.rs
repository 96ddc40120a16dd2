//! [`Film`]: a job's image as its tiles come in: the image file's own samples, in one image-shaped buffer, in
//! memory or (past `--max-film-bytes`) on disk.
//!
//! Workers send each tile as the image file's own samples (8- or 16-bit sRGB codes, or linear floats for EXR:
//! [`ImageFormat::samples`]), so storing a tile is copying its rows into place: no per-tile or per-pixel
//! allocation, and the buffer is exactly what the encoder takes. A 16384 x 16384 8-bit job holds 768 MiB here
//! (3 bytes a pixel), 3 GiB as EXR floats. The buffer is allocated at the first tile if the
//! [`FilmBudget`] has that much left, zeroed by the allocator (so pages no tile has reached yet cost nothing);
//! otherwise the film is a [`SpillFile`] of the same shape. Either way the encoder gets the same bytes.

use std::sync::Arc;

use farm_core::render::{ImageFormat, Tile};

use crate::film_budget::{FilmBudget, Reservation};
use crate::film_spill::{FilmError, SpillFile};

/// How a tile's samples compare with what the film holds for it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Comparison {
    /// The same bytes.
    Same,
    /// Different bytes; the first differing byte's offset within the tile's samples.
    Differs(usize),
}

/// Where a film's samples are.
#[derive(Debug)]
enum Samples {
    /// Nowhere yet: no tile has arrived (or they were freed).
    Empty,
    /// In memory, within the budget.
    Memory {
        /// The image's samples, row-major.
        samples: Vec<u8>,
        /// Their bytes of the budget.
        held: Reservation,
    },
    /// On disk: the budget had not enough left at the first tile.
    Spilled(SpillFile),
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
    /// The budget the samples are held from, and where they spill.
    budget: Arc<FilmBudget>,
    /// The image's samples.
    samples: Samples,
    /// Set once the samples are freed for good ([`Film::clear`]), so a partial image is no longer offered.
    cleared: bool,
}

/// A whole image's samples on their way to the encoder, not yet in memory if they were spilled.
#[derive(Debug)]
pub struct FilmSamples {
    /// The whole image's bytes.
    bytes: u64,
    /// The budget a spilled image is read back within.
    budget: Arc<FilmBudget>,
    /// Where they are.
    source: Source,
}

/// Where a [`FilmSamples`]' bytes are.
#[derive(Debug)]
enum Source {
    /// A film's own buffer, with its reservation.
    Memory(Vec<u8>, Reservation),
    /// A copy of a film in memory (a cancelled job's partial image).
    Copy(Vec<u8>),
    /// A film's spill file.
    Spilled(SpillFile),
    /// No tile ever arrived: all zeros.
    Blank,
}

/// A whole image in memory, for the encoder, and the budget it holds until dropped.
#[derive(Debug)]
pub struct Loaded {
    /// The samples, row-major.
    pub samples: Vec<u8>,
    /// Their bytes of the budget, while the encoder has them (`None` for a copy the budget never counted).
    pub held: Option<Reservation>,
}

impl Film {
    /// An empty film for a `width` x `height` image, held within `budget`.
    pub fn new(width: u32, height: u32, format: ImageFormat, budget: Arc<FilmBudget>) -> Film {
        Film { width, height, format, budget, samples: Samples::Empty, cleared: false }
    }

    /// The bytes a tile's samples must have.
    pub fn tile_bytes(&self, tile: &Tile) -> usize {
        tile.pixel_count() * self.format.pixel_bytes()
    }

    /// Bytes in one image row.
    fn stride(&self) -> usize {
        self.width as usize * self.format.pixel_bytes()
    }

    /// Bytes in the whole image.
    fn image_bytes(&self) -> u64 {
        self.stride() as u64 * u64::from(self.height)
    }

    /// Whether the samples are on disk.
    #[cfg(test)]
    pub fn is_spilled(&self) -> bool {
        matches!(self.samples, Samples::Spilled(_))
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

    /// A buffer for the whole image: in memory if the budget has room, else a spill file.
    fn allocate(&self) -> Result<Samples, FilmError> {
        let bytes = self.image_bytes();
        if let Some(held) = self.budget.try_reserve(bytes) {
            return Ok(Samples::Memory { samples: vec![0; bytes as usize], held });
        }
        let dir = self.budget.spill_dir();
        tracing::info!(bytes, dir = %dir.display(), "the film budget (--max-film-bytes) is spent: a job's finished tiles go to disk");
        Ok(Samples::Spilled(SpillFile::create(dir, bytes)?))
    }

    /// Copies a tile's samples into place. The caller has checked that the tile lies in the image and that
    /// `samples` has [`Film::tile_bytes`] bytes. Fails only for a spilled film whose file cannot be written.
    pub fn insert(&mut self, tile: &Tile, samples: &[u8]) -> Result<(), FilmError> {
        if matches!(self.samples, Samples::Empty) {
            self.samples = self.allocate()?;
        }
        let row_bytes = tile.width as usize * self.format.pixel_bytes();
        let ranges: Vec<_> = self.rows(tile).collect();
        for (range, source) in ranges.into_iter().zip(samples.chunks_exact(row_bytes)) {
            match &mut self.samples {
                Samples::Memory { samples, .. } => {
                    if let Some(target) = samples.get_mut(range) {
                        target.copy_from_slice(source);
                    }
                }
                Samples::Spilled(file) => file.write_at(source, range.start as u64)?,
                Samples::Empty => {}
            }
        }
        Ok(())
    }

    /// Compares `samples` with the tile in the film, byte for byte. Fails only for a spilled film whose file
    /// cannot be read.
    pub fn compare(&self, tile: &Tile, samples: &[u8]) -> Result<Comparison, FilmError> {
        let row_bytes = tile.width as usize * self.format.pixel_bytes();
        let mut row_buffer = Vec::new();
        for (row, (range, source)) in self.rows(tile).zip(samples.chunks_exact(row_bytes)).enumerate() {
            let stored: &[u8] = match &self.samples {
                Samples::Memory { samples, .. } => samples.get(range).unwrap_or_default(),
                Samples::Spilled(file) => {
                    row_buffer.resize(range.len(), 0);
                    file.read_at(&mut row_buffer, range.start as u64)?;
                    &row_buffer
                }
                Samples::Empty => &[],
            };
            if let Some(column) = stored.iter().zip(source).position(|(a, b)| a != b) {
                return Ok(Comparison::Differs(row * row_bytes + column));
            }
        }
        Ok(Comparison::Same)
    }

    /// A copy of the samples of `rect` (which the caller has clipped to the image), row by row, the tiles not
    /// in yet all zeros; `None` when the film holds nothing (freed, or taken by the encoder). For the monitor's
    /// preview: the caller bounds `rect`, and a spilled film is read back row by row.
    pub fn region(&self, rect: &Tile) -> Option<Result<Vec<u8>, FilmError>> {
        if self.cleared {
            return None;
        }
        let mut copy = Vec::with_capacity(self.tile_bytes(rect));
        for range in self.rows(rect) {
            match &self.samples {
                Samples::Memory { samples, .. } => copy.extend_from_slice(samples.get(range).unwrap_or_default()),
                Samples::Spilled(file) => {
                    let start = copy.len();
                    copy.resize(start + range.len(), 0);
                    if let Err(error) = file.read_at(&mut copy[start..], range.start as u64) {
                        return Some(Err(error));
                    }
                }
                // Nothing arrived yet: the region is black, as the film would be. Taken by the encoder: none.
                Samples::Empty => return None,
            }
        }
        Some(Ok(copy))
    }

    /// Frees the samples for good (the job failed, or its finished tiles are no longer kept): memory goes back
    /// to the budget, a spill file is closed (and so gone).
    pub fn clear(&mut self) {
        self.samples = Samples::Empty;
        self.cleared = true;
    }

    /// The whole image's samples as they are, the tiles not in yet all zeros (black), for a cancelled job's
    /// partial image; `None` once [`Film::clear`] freed them. A film in memory is copied; a spilled one is read
    /// when the samples are loaded.
    pub fn snapshot(&self) -> Option<Result<FilmSamples, FilmError>> {
        if self.cleared {
            return None;
        }
        let source = match &self.samples {
            Samples::Empty => Ok(Source::Blank),
            Samples::Memory { samples, .. } => Ok(Source::Copy(samples.clone())),
            Samples::Spilled(file) => file.try_clone().map(Source::Spilled),
        };
        Some(source.map(|source| self.samples_from(source)))
    }

    /// The whole image's samples, for the encoder ([`ImageFormat::encode_samples`]); the film is empty
    /// afterwards.
    pub fn take(&mut self) -> FilmSamples {
        let source = match std::mem::replace(&mut self.samples, Samples::Empty) {
            Samples::Empty => Source::Blank,
            Samples::Memory { samples, held } => Source::Memory(samples, held),
            Samples::Spilled(file) => Source::Spilled(file),
        };
        self.samples_from(source)
    }

    /// Samples of this film's image from `source`.
    fn samples_from(&self, source: Source) -> FilmSamples {
        FilmSamples { bytes: self.image_bytes(), budget: Arc::clone(&self.budget), source }
    }
}

impl FilmSamples {
    /// The whole image in memory: at once for a film that was in memory; for a spilled (or blank) one once the
    /// budget has room for it ([`FilmBudget::reserve`]: call this on a blocking thread).
    pub fn load(self) -> Result<Loaded, FilmError> {
        match self.source {
            Source::Memory(samples, held) => Ok(Loaded { samples, held: Some(held) }),
            Source::Copy(samples) => Ok(Loaded { samples, held: None }),
            Source::Blank => {
                let held = self.budget.reserve(self.bytes);
                Ok(Loaded { samples: vec![0; self.bytes as usize], held: Some(held) })
            }
            Source::Spilled(file) => {
                let held = self.budget.reserve(self.bytes);
                Ok(Loaded { samples: file.read_all()?, held: Some(held) })
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use farm_core::render::{encode, Image, ImageFormat, Tile, TilePixels};

    use super::{Comparison, Film};
    use crate::film_budget::FilmBudget;

    /// A budget of `bytes`, spilling to the system's temporary directory.
    fn budget(bytes: u64) -> Arc<FilmBudget> {
        FilmBudget::new(bytes, std::env::temp_dir())
    }

    /// The whole image the film holds.
    fn image(film: &mut Film) -> Vec<u8> {
        film.take().load().unwrap_or_else(|error| panic!("{error}")).samples
    }

    #[test]
    fn tiles_land_in_their_rows_and_compare_byte_for_byte() {
        // 36 bytes: within a budget of 36 the film is in memory, within 35 it spills; both hold the same.
        for limit in [36, 35] {
            let mut film = Film::new(4, 3, ImageFormat::Png8, budget(limit));
            let tile = Tile { x: 1, y: 1, width: 2, height: 2 };
            let samples: Vec<u8> = (1..=12).collect();
            film.insert(&tile, &samples).unwrap_or_else(|error| panic!("{error}"));
            assert_eq!(film.is_spilled(), limit < 36);
            assert_eq!(film.compare(&tile, &samples).ok(), Some(Comparison::Same));
            let mut other = samples.clone();
            other[7] = 0;
            assert_eq!(film.compare(&tile, &other).ok(), Some(Comparison::Differs(7)));
            // Loaded and let go of (with its share of the budget) before the image is taken.
            let partial = film.snapshot().and_then(Result::ok).and_then(|samples| samples.load().ok());
            let partial = partial.map(|loaded| loaded.samples);
            let image = image(&mut film);
            assert_eq!(partial.as_ref(), Some(&image), "the snapshot is the image");
            assert_eq!(image.len(), 36);
            assert_eq!(&image[15..21], &[1, 2, 3, 4, 5, 6], "row 1 from column 1");
            assert_eq!(&image[27..33], &[7, 8, 9, 10, 11, 12], "row 2 from column 1");
            assert!(image[..15].iter().all(|&byte| byte == 0));
        }
    }

    #[test]
    fn a_film_in_memory_holds_the_budget_until_its_samples_are_encoded_or_freed() {
        let budget = budget(100);
        let tile = Tile { x: 0, y: 0, width: 4, height: 3 };
        let mut first = Film::new(4, 3, ImageFormat::Png16, Arc::clone(&budget));
        first.insert(&tile, &[1; 72]).unwrap_or_else(|error| panic!("{error}"));
        assert_eq!(budget.used(), 72);
        let mut second = Film::new(4, 3, ImageFormat::Png16, Arc::clone(&budget));
        second.insert(&tile, &[2; 72]).unwrap_or_else(|error| panic!("{error}"));
        assert!(second.is_spilled(), "72 + 72 is over 100");
        let loaded = first.take().load().unwrap_or_else(|error| panic!("{error}"));
        assert_eq!(budget.used(), 72, "the encoder holds the first film's share");
        drop(loaded);
        assert_eq!(budget.used(), 0);
        let loaded = second.take().load().unwrap_or_else(|error| panic!("{error}"));
        assert_eq!((loaded.samples, budget.used()), (vec![2; 72], 72), "read back within the budget");
        drop(loaded.held);
        let mut third = Film::new(4, 3, ImageFormat::Png16, Arc::clone(&budget));
        third.insert(&tile, &[3; 72]).unwrap_or_else(|error| panic!("{error}"));
        third.clear();
        assert_eq!(budget.used(), 0);
        assert!(third.snapshot().is_none());
    }

    #[test]
    fn a_spill_directory_that_cannot_be_written_is_one_clear_error() {
        let unwritable = FilmBudget::new(0, "/dev/null/films".into());
        let mut film = Film::new(4, 3, ImageFormat::Png8, unwritable);
        let tile = Tile { x: 0, y: 0, width: 1, height: 1 };
        let error = film.insert(&tile, &[1, 2, 3]).err().map(|error| error.to_string()).unwrap_or_default();
        assert!(error.contains("--max-film-bytes") && error.contains("/dev/null/films"), "{error}");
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

    /// A job's file, from tiles coded one by one and placed on the film, in memory or spilled, is the file of
    /// the whole image.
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
                TilePixels { tile, pixels, rays: Default::default(), levels: Vec::new() }
            })
            .collect();
        let image_of_tiles = Image::from_tiles(width, height, &tiles).unwrap_or_else(|error| panic!("{error}"));
        for format in [ImageFormat::Png8, ImageFormat::Png16, ImageFormat::Exr] {
            for limit in [u64::MAX, 0] {
                let mut film = Film::new(width, height, format, budget(limit));
                for tile in tiles.iter().rev() {
                    film.insert(&tile.tile, &format.samples(&tile.pixels)).unwrap_or_else(|error| panic!("{error}"));
                }
                assert_eq!(film.is_spilled(), limit == 0);
                let ours =
                    format.encode_samples(width, height, image(&mut film)).unwrap_or_else(|error| panic!("{error}"));
                let whole = encode(&image_of_tiles, format).unwrap_or_else(|error| panic!("{error}"));
                assert!(ours == whole, "{format:?}, budget {limit}: the farm's file differs from the whole image's");
            }
        }
    }
}
