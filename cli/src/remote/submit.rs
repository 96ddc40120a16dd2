//! `farm submit`: reads the scene file and every file it references (on this machine: the coordinator never
//! opens a path a client names), checks that they are under the upload root ([`super::upload_root`]), uploads
//! them as a bundle, follows the job with a progress bar and writes the
//! image, byte for byte what `farm render` writes for the same scene and settings.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{bail, Context};
use bytes::Bytes;
use farm_core::render::default_scene_bundle;
use farm_core::scene::SceneBundle;
use farm_proto::dial::Dial;
use farm_proto::pb::{submit_request::Part, FileChunk, FileEntry, JobSpec, JobStatus, SubmitRequest};
use farm_proto::CHUNK_BYTES;

use super::connect::{connect, status_error};
use super::fetch::{download, follow_reconnecting};
use super::job_ref::JobRef;
use super::progress::require_done;
use super::shown;
use super::upload_root::{files_under_root, listing};
use crate::image_args::ImageArgs;

/// What `farm submit` was asked.
#[derive(Debug, Clone)]
pub struct SubmitArgs {
    /// The coordinator, and how to reach it.
    pub coordinator: Dial,
    /// The scene, the image file and the settings replacing the scene file's, as `farm render` takes them.
    pub image: ImageArgs,
    /// Tile side; `None` leaves it to the coordinator.
    pub tile_size: Option<u32>,
    /// Higher runs first.
    pub priority: i32,
    /// Queue the job, print its id and return, instead of following it.
    pub detach: bool,
    /// The folder every uploaded file must be under; `None` for the scene file's.
    pub root: Option<PathBuf>,
    /// List what would be uploaded and stop, sending nothing.
    pub dry_run: bool,
    /// Who submits, as the monitor and `farm jobs` show it (`user@host` by default: the token is shared).
    pub submitter: String,
}

/// `user@host` for the submitter: the login name (`$USER`, else `$LOGNAME`) at this machine's host name
/// (the kernel's, else `$HOSTNAME`); `unknown` for what cannot be found.
pub fn default_submitter() -> String {
    let user = std::env::var("USER").or_else(|_| std::env::var("LOGNAME")).unwrap_or_default();
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .or_else(|_| std::fs::read_to_string("/etc/hostname"))
        .map(|host| host.trim().to_owned())
        .ok()
        .filter(|host| !host.is_empty())
        .or_else(|| std::env::var("HOSTNAME").ok())
        .unwrap_or_default();
    let or_unknown = |text: String| if text.trim().is_empty() { "unknown".to_owned() } else { text.trim().to_owned() };
    format!("{}@{}", or_unknown(user), or_unknown(host))
}

/// What happened, for the summary line.
#[derive(Debug, Clone)]
pub enum SubmitOutcome {
    /// `--detach`: the job, to name in later commands.
    Queued(JobRef),
    /// `--dry-run`: what would be uploaded, to print.
    Listed(String),
    /// The image was written.
    Written {
        /// The job.
        job: JobRef,
        /// The summary line.
        summary: String,
    },
}

/// Submits the job, and unless detached, waits for it and writes the image.
pub async fn run(args: &SubmitArgs) -> anyhow::Result<SubmitOutcome> {
    let started = Instant::now();
    let format = args.image.format()?;
    let label = args.image.scene_name();
    let bundle = match &args.image.scene {
        Some(path) => {
            let bundle = SceneBundle::from_scene_file(path)?;
            let (root, files) = files_under_root(path, args.root.as_deref(), &bundle)?;
            if args.dry_run {
                return Ok(SubmitOutcome::Listed(listing(&root, &files)));
            }
            bundle
        }
        None => {
            let bundle = default_scene_bundle().context("the built-in default scene")?;
            if args.dry_run {
                let total = bundle.total_bytes();
                return Ok(SubmitOutcome::Listed(format!(
                    "the built-in default scene: {} files, {total} bytes from the binary; nothing was sent",
                    bundle.files.len()
                )));
            }
            bundle
        }
    };
    let upload_bytes = bundle.total_bytes();
    let mut client = connect(&args.coordinator).await?;
    let spec = JobSpec {
        scene_name: bundle.scene_name.clone(),
        files: bundle
            .files
            .iter()
            .map(|(name, bytes)| FileEntry { name: name.clone(), size: bytes.len() as u64 })
            .collect(),
        width: args.image.width,
        height: args.image.height,
        spp: args.image.spp,
        max_depth: args.image.max_depth,
        sampling: args.image.sampling.map(farm_proto::sampling::to_wire),
        threshold: args.image.threshold,
        max_level: args.image.max_level,
        caustic_quality: args.image.caustic_quality.map(|level| level.to_string()),
        tile_size: args.tile_size.unwrap_or(0),
        format: farm_proto::format::to_wire(format),
        priority: args.priority,
        label,
        submitter: args.submitter.clone(),
    };
    let response = client.submit(tokio_stream::iter(upload_messages(spec, bundle))).await.map_err(status_error)?;
    let response = response.into_inner();
    for warning in &response.warnings {
        eprintln!("farm: warning: {warning}");
    }
    let id = response.job_id;
    let job = JobRef::new(id, response.coordinator_instance);
    if let Some(status) = &response.status {
        eprintln!(
            "farm: job {id} queued: {}x{} at {}, {} tiles of {} px; scene {} ({upload_bytes} bytes uploaded)",
            status.width,
            status.height,
            sampled_at(status),
            status.tiles_total,
            status.tile_size,
            if response.scene_cached { "already prepared" } else { "prepared" },
        );
    }
    if args.detach {
        return Ok(SubmitOutcome::Queued(job));
    }
    let followed = tokio::select! {
        status = follow_reconnecting(&mut client, job) => status?,
        _ = tokio::signal::ctrl_c() => bail!(
            "interrupted; job {id} goes on: `farm fetch {job} -o {}` collects it, `farm cancel {job}` stops it",
            args.image.output.display()
        ),
    };
    require_done(&followed)?;
    let bytes = download(&mut client, job, &args.image.output, false).await?;
    let seconds = followed.render_s.max(1e-9);
    let spent = shown::rays_spent(&followed).map_or_else(String::new, |spent| format!("{spent}; "));
    let summary = format!(
        "job {id}: {}x{} at {}, {} tiles; {spent}{:.1} Mrays rendered in {:.3} s = {:.2} Mrays/s; job {:.3} s \
         (encoding included); wall {:.3} s; wrote {} ({bytes} bytes)",
        followed.width,
        followed.height,
        sampled_at(&followed),
        followed.tiles_total,
        followed.rays as f64 / 1e6,
        followed.render_s,
        followed.rays as f64 / seconds / 1e6,
        followed.running_s,
        started.elapsed().as_secs_f64(),
        args.image.output.display(),
    );
    Ok(SubmitOutcome::Written { job, summary })
}

/// How the summary lines name the sampling: `16 spp` for the grid (the words scripts have read these lines by),
/// else adaptive with its knobs.
fn sampled_at(status: &JobStatus) -> String {
    if shown::is_adaptive(status) {
        shown::sampling(status)
    } else {
        format!("{} spp", status.spp)
    }
}

/// The upload stream: the spec, then every file in the spec's order in chunks of at most [`CHUNK_BYTES`].
fn upload_messages(spec: JobSpec, bundle: SceneBundle) -> Vec<SubmitRequest> {
    let mut messages = vec![SubmitRequest { part: Some(Part::Spec(spec)) }];
    for (index, (_, bytes)) in bundle.files.into_iter().enumerate() {
        let bytes = Bytes::from(bytes);
        for start in (0..bytes.len()).step_by(CHUNK_BYTES) {
            let end = (start + CHUNK_BYTES).min(bytes.len());
            let chunk = FileChunk { file: index as u32, data: bytes.slice(start..end) };
            messages.push(SubmitRequest { part: Some(Part::Chunk(chunk)) });
        }
    }
    messages
}
