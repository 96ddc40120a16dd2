//! The output format on the wire: the core's [`ImageFormat`] as the protobuf [`OutputFormat`] that a job spec,
//! a lease's job and a result carry, and back.

use farm_core::render::ImageFormat;

use crate::pb::OutputFormat;

impl From<ImageFormat> for OutputFormat {
    fn from(format: ImageFormat) -> OutputFormat {
        match format {
            ImageFormat::Png8 => OutputFormat::Png8,
            ImageFormat::Png16 => OutputFormat::Png16,
            ImageFormat::Exr => OutputFormat::Exr,
        }
    }
}

impl From<OutputFormat> for ImageFormat {
    fn from(format: OutputFormat) -> ImageFormat {
        match format {
            OutputFormat::Png8 => ImageFormat::Png8,
            OutputFormat::Png16 => ImageFormat::Png16,
            OutputFormat::Exr => ImageFormat::Exr,
        }
    }
}

/// The format a message's `format` field names; `None` for a value this version does not know.
pub fn from_wire(format: i32) -> Option<ImageFormat> {
    OutputFormat::try_from(format).ok().map(ImageFormat::from)
}

/// The `format` field's value for `format`.
pub fn to_wire(format: ImageFormat) -> i32 {
    OutputFormat::from(format).into()
}

/// A format as messages to people name it, e.g. `8-bit PNG`.
pub fn human_name(format: OutputFormat) -> &'static str {
    match format {
        OutputFormat::Png8 => "8-bit PNG",
        OutputFormat::Png16 => "16-bit PNG",
        OutputFormat::Exr => "32-bit float OpenEXR",
    }
}

/// The file name extension an image of `format` is written with.
pub fn extension(format: OutputFormat) -> &'static str {
    match format {
        OutputFormat::Png8 | OutputFormat::Png16 => ".png",
        OutputFormat::Exr => ".exr",
    }
}
