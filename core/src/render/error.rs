//! [`RenderError`]: what can stop a render once the scene is loaded.
//!
//! Every message is one line a user can act on: the CLI prints it after `farm: `, and a worker can send it
//! back to the coordinator as it is.

use std::io;
use std::path::PathBuf;

use super::tile::Tile;

/// Why a tile, an image or its file could not be made.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// A render setting is out of range (from the command line, or from a job that did not come from a
    /// validated scene file).
    #[error("{setting}: {message}")]
    InvalidSetting {
        /// Which setting, as the user would name it (e.g. `spp`, `--threads`).
        setting: &'static str,
        /// What is wrong with its value.
        message: String,
    },

    /// A tile that is empty or reaches outside the image.
    #[error(
        "tile at ({}, {}) of {}x{} pixels does not fit in the {width}x{height} image",
        tile.x, tile.y, tile.width, tile.height
    )]
    TileOutside {
        /// The tile that was asked for.
        tile: Tile,
        /// The image's width.
        width: u32,
        /// The image's height.
        height: u32,
    },

    /// A tile whose pixel buffer does not hold exactly its pixels (a corrupt result from a worker).
    #[error(
        "tile at ({}, {}) of {}x{} pixels came with {pixels} pixels",
        tile.x, tile.y, tile.width, tile.height
    )]
    TilePixelCount {
        /// The tile the pixels claim to be.
        tile: Tile,
        /// How many pixels came with it.
        pixels: usize,
    },

    /// The output file's name does not say which format to write.
    #[error("{}: unknown image format (the name must end in .png or .exr)", path.display())]
    UnknownFormat {
        /// The file name given.
        path: PathBuf,
    },

    /// A PNG or EXR encoder refused the image (in practice, only sizes beyond the format's limits).
    #[error("encoding the image as {format}: {message}")]
    Encode {
        /// `PNG` or `EXR`.
        format: &'static str,
        /// The encoder's reason.
        message: String,
    },

    /// The image file could not be written.
    #[error("{}: {source}", path.display())]
    Write {
        /// Where it was being written.
        path: PathBuf,
        /// The operating system's reason.
        source: io::Error,
    },
}

impl RenderError {
    /// An [`RenderError::InvalidSetting`] about `setting`.
    pub(crate) fn invalid(setting: &'static str, message: impl Into<String>) -> RenderError {
        RenderError::InvalidSetting { setting, message: message.into() }
    }
}
