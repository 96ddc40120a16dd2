//! [`Image`]: a whole image in linear RGB, assembled from tiles.

use super::error::RenderError;
use super::tile::TilePixels;

/// A `width` x `height` image, linear RGB `f32` per pixel, row by row from the top-left.
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    /// Columns.
    width: u32,
    /// Rows.
    height: u32,
    /// The pixels, row-major; black until a tile covers them.
    pixels: Vec<[f32; 3]>,
}

impl Image {
    /// A black image.
    pub fn new(width: u32, height: u32) -> Image {
        Image { width, height, pixels: vec![[0.0; 3]; width as usize * height as usize] }
    }

    /// An image assembled from `tiles`; pixels no tile covers stay black.
    pub fn from_tiles<'a>(
        width: u32,
        height: u32,
        tiles: impl IntoIterator<Item = &'a TilePixels>,
    ) -> Result<Image, RenderError> {
        let mut image = Image::new(width, height);
        for tile in tiles {
            image.insert(tile)?;
        }
        Ok(image)
    }

    /// The width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// The height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// Every pixel, row-major from the top-left.
    pub fn pixels(&self) -> &[[f32; 3]] {
        &self.pixels
    }

    /// The pixel in column `x`, row `y` (0 at the top), if it is inside the image.
    pub fn pixel(&self, x: u32, y: u32) -> Option<[f32; 3]> {
        if x >= self.width || y >= self.height {
            return None;
        }
        self.pixels.get(y as usize * self.width as usize + x as usize).copied()
    }

    /// The same image with `f` applied to every pixel, as a [`ViewTransform`](super::ViewTransform) does.
    pub fn map_pixels(&self, f: impl Fn([f32; 3]) -> [f32; 3]) -> Image {
        Image { width: self.width, height: self.height, pixels: self.pixels.iter().map(|&pixel| f(pixel)).collect() }
    }

    /// Copies a rendered tile into place. A tile from elsewhere (a worker) is checked: it must lie inside the
    /// image and hold exactly its pixels.
    pub fn insert(&mut self, tile: &TilePixels) -> Result<(), RenderError> {
        if !tile.tile.fits(self.width, self.height) {
            return Err(RenderError::TileOutside { tile: tile.tile, width: self.width, height: self.height });
        }
        tile.tile.place(&tile.pixels, &mut self.pixels, self.width)
    }
}
