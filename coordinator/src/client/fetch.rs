//! Downloading a finished job's image file: `farm fetch ID -o OUT`, and the end of `farm submit`.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use farm_core::render::ImageFormat;
use farm_proto::dial::Dial;
use farm_proto::pb::{FetchRequest, JobStatus, OutputFormat};

use super::connect::{connect, status_error, Client};
use super::progress::{follow, require_done};

/// What `farm fetch` needs.
#[derive(Debug, Clone)]
pub struct FetchArgs {
    /// The coordinator, and how to reach it.
    pub coordinator: Dial,
    /// The job.
    pub job: u64,
    /// Where to write the image.
    pub output: PathBuf,
}

/// Waits for the job to finish (with a progress bar), then writes its image.
pub async fn run(args: &FetchArgs) -> anyhow::Result<u64> {
    check_extension(&args.output, None)?;
    let mut client = connect(&args.coordinator).await?;
    let status = follow(&mut client, args.job).await?;
    require_done(&status)?;
    check_extension(&args.output, Some(&status))?;
    download(&mut client, args.job, &args.output).await
}

/// Whether `path`'s extension names a format this client writes, and (given a status) the job's.
pub fn check_extension(path: &Path, status: Option<&JobStatus>) -> anyhow::Result<()> {
    let wanted = ImageFormat::from_path(path)?;
    let Some(status) = status else { return Ok(()) };
    let job_format = status.format();
    let compatible = matches!(
        (wanted, job_format),
        (ImageFormat::Png8 | ImageFormat::Png16, OutputFormat::Png8 | OutputFormat::Png16)
            | (ImageFormat::Exr, OutputFormat::Exr)
    );
    if !compatible {
        let extension = if job_format == OutputFormat::Exr { ".exr" } else { ".png" };
        bail!(
            "job {} was rendered as {}; name the output file with {extension}",
            status.job_id,
            job_format.as_str_name()
        );
    }
    Ok(())
}

/// Downloads the finished job's file to `path` (through a temporary file beside it, so an interrupted download
/// leaves no half image under the real name); returns its size.
pub async fn download(client: &mut Client, job: u64, path: &Path) -> anyhow::Result<u64> {
    let mut stream = client.fetch(FetchRequest { job_id: job }).await.map_err(status_error)?.into_inner();
    let partial = path
        .with_extension(format!("{}.part", path.extension().and_then(|extension| extension.to_str()).unwrap_or("out")));
    let mut file = std::fs::File::create(&partial).with_context(|| format!("creating {}", partial.display()))?;
    let mut written: u64 = 0;
    let mut total = None;
    while let Some(chunk) = stream.message().await.map_err(status_error)? {
        if chunk.offset != written {
            bail!("the coordinator sent the image out of order (offset {} after {written} bytes)", chunk.offset);
        }
        total = Some(chunk.total_size);
        file.write_all(&chunk.data).with_context(|| format!("writing {}", partial.display()))?;
        written += chunk.data.len() as u64;
    }
    if total != Some(written) {
        bail!("the image download ended after {written} bytes of {}", total.unwrap_or(0));
    }
    file.sync_all().with_context(|| format!("writing {}", partial.display()))?;
    std::fs::rename(&partial, path).with_context(|| format!("renaming {} to {}", partial.display(), path.display()))?;
    Ok(written)
}
