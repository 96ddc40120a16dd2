//! Downloading a finished job's image file: `farm fetch ID -o OUT`, and the end of `farm submit`.
//!
//! Both ride out a coordinator restart: while the coordinator is unavailable (stopped, killed, restarting)
//! they retry with a growing pause, up to [`PATIENCE`], then go on watching the same job, which a coordinator
//! with `--data-dir` resumes. Every other failure (unauthenticated, invalid, a limit, an unknown job) is
//! reported at once.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use farm_core::render::ImageFormat;
use farm_proto::dial::Dial;
use farm_proto::pb::{FetchRequest, JobState, JobStatus, OutputFormat, WatchRequest};
use tonic::{Code, Status};

use super::connect::{connect, status_error, Client};
use super::job_ref::JobRef;
use super::progress::{follow, require_done};

/// How long the client waits for an unavailable coordinator to come back.
pub const PATIENCE: Duration = Duration::from_secs(600);
/// The first pause before asking again, doubled each time up to [`MAX_PAUSE`].
const FIRST_PAUSE: Duration = Duration::from_millis(100);
/// The longest pause between attempts.
const MAX_PAUSE: Duration = Duration::from_secs(2);
/// How many times in a row a watch may break while the coordinator answers before the error is reported.
const BREAKS_WHILE_ANSWERING: u32 = 5;

/// What `farm fetch` needs.
#[derive(Debug, Clone)]
pub struct FetchArgs {
    /// The coordinator, and how to reach it.
    pub coordinator: Dial,
    /// The job.
    pub job: JobRef,
    /// Where to write the image.
    pub output: PathBuf,
    /// `--partial`: for a cancelled job, write the tiles it finished (the others black) instead of failing.
    pub partial: bool,
}

/// Waits for the job to finish (with a progress bar), then writes its image (a cancelled job's partial image
/// with `--partial`).
pub async fn run(args: &FetchArgs) -> anyhow::Result<u64> {
    check_extension(&args.output, None)?;
    let mut client = connect(&args.coordinator).await?;
    let status = follow_reconnecting(&mut client, args.job).await?;
    let partial = args.partial && status.state() == JobState::Cancelled;
    if !partial {
        require_done(&status)?;
    }
    check_extension(&args.output, Some(&status))?;
    download(&mut client, args.job, &args.output, partial).await
}

/// What asking the coordinator about a job says about whether to try again.
enum Probe {
    /// The job has finished: its last status (boxed: a status is large beside the other answers).
    Finished(Box<JobStatus>),
    /// The coordinator answers and the job goes on.
    Answering,
    /// The coordinator is not there (yet): try again.
    Unavailable(Status),
    /// A refusal that trying again cannot change.
    Refused(Status),
}

/// Whether a failed call says the coordinator is away rather than refusing: UNAVAILABLE; a transport failure on
/// this side (a connection that broke mid-call, which tonic reports as UNKNOWN with the transport error as its
/// source; a status the coordinator sent has no source); or CANCELLED, which the coordinator never sends and
/// hyper reports for a stream whose connection was reset (a coordinator container killed behind Docker's proxy).
fn coordinator_away(status: &Status) -> bool {
    match status.code() {
        Code::Unavailable | Code::Cancelled => true,
        Code::Unknown => std::error::Error::source(status).is_some(),
        _ => false,
    }
}

/// Asks for the job's first status once.
async fn probe(client: &mut Client, job: JobRef) -> Probe {
    let classify =
        |status: Status| if coordinator_away(&status) { Probe::Unavailable(status) } else { Probe::Refused(status) };
    let mut stream = match client.watch(WatchRequest { job_id: job.id, coordinator_instance: job.instance }).await {
        Ok(response) => response.into_inner(),
        Err(status) => return classify(status),
    };
    match stream.message().await {
        Ok(Some(status)) if matches!(status.state(), JobState::Done | JobState::Failed | JobState::Cancelled) => {
            Probe::Finished(Box::new(status))
        }
        Ok(_) => Probe::Answering,
        Err(status) => classify(status),
    }
}

/// Tells the user once per outage, and waits before the next attempt; an error once [`PATIENCE`] is spent.
struct Outage {
    /// When the coordinator was first found unavailable, for the current outage.
    since: Option<Instant>,
    /// The next pause.
    pause: Duration,
}

impl Outage {
    fn new() -> Outage {
        Outage { since: None, pause: FIRST_PAUSE }
    }

    /// The coordinator answers again.
    fn over(&mut self) {
        if self.since.take().is_some() {
            eprintln!("farm: the coordinator is back");
        }
        self.pause = FIRST_PAUSE;
    }

    /// The coordinator is unavailable: waits, or gives up with `status` once patience is spent.
    async fn wait(&mut self, status: Status, job: JobRef) -> anyhow::Result<()> {
        let since = *self.since.get_or_insert_with(|| {
            eprintln!("farm: lost the coordinator ({}); retrying, job {job} goes on", status.message());
            Instant::now()
        });
        if since.elapsed() >= PATIENCE {
            return Err(status_error(status)).context(format!("the coordinator was away for {PATIENCE:?}"));
        }
        tokio::time::sleep(self.pause).await;
        self.pause = (self.pause * 2).min(MAX_PAUSE);
        Ok(())
    }
}

/// Follows `job` until it finishes, like [`follow`], riding out a coordinator that goes away and comes back
/// (UNAVAILABLE); any other error is reported at once, among them a coordinator that came back as another
/// instance and so no longer has the job.
pub async fn follow_reconnecting(client: &mut Client, job: JobRef) -> anyhow::Result<JobStatus> {
    let mut outage = Outage::new();
    let mut breaks = 0;
    loop {
        let error = match follow(client, job).await {
            Ok(status) => return Ok(status),
            Err(error) => error,
        };
        // The error's text does not carry the status code: ask again, and look at the code.
        loop {
            match probe(client, job).await {
                Probe::Finished(status) => return Ok(*status),
                Probe::Answering => {
                    outage.over();
                    break;
                }
                Probe::Unavailable(status) => outage.wait(status, job).await?,
                Probe::Refused(status) => return Err(status_error(status)),
            }
        }
        breaks += 1;
        if breaks > BREAKS_WHILE_ANSWERING {
            return Err(error);
        }
    }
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
        let extension = farm_proto::format::extension(job_format);
        bail!(
            "job {} was rendered as {}, which is written only as a {extension} file (farm fetch does not \
             convert): name the output file with {extension}, e.g. -o {}",
            status.job_id,
            farm_proto::format::human_name(job_format),
            path.with_extension(&extension[1..]).display()
        );
    }
    Ok(())
}

/// Downloads the finished job's file (a cancelled job's partial image if `partial`) to `path` (through a
/// temporary file beside it, so an interrupted download leaves no half image under the real name); returns its
/// size. A download the coordinator's going away broke is started again once it is back.
pub async fn download(client: &mut Client, job: JobRef, path: &Path, partial: bool) -> anyhow::Result<u64> {
    let mut outage = Outage::new();
    loop {
        match download_once(client, job, path, partial).await {
            Ok(written) => return Ok(written),
            Err(Failure::Status(status)) if coordinator_away(&status) => outage.wait(status, job).await?,
            Err(Failure::Status(status)) => return Err(status_error(status)),
            Err(Failure::Other(error)) => return Err(error),
        }
    }
}

/// Why one download attempt failed.
enum Failure {
    /// A call or the stream failed with this status.
    Status(Status),
    /// Anything else (the file, a broken stream's contents).
    Other(anyhow::Error),
}

impl From<anyhow::Error> for Failure {
    fn from(error: anyhow::Error) -> Failure {
        Failure::Other(error)
    }
}

/// One download attempt.
async fn download_once(client: &mut Client, job: JobRef, path: &Path, partial: bool) -> Result<u64, Failure> {
    let request = FetchRequest { job_id: job.id, coordinator_instance: job.instance, partial };
    let mut stream = client.fetch(request).await.map_err(Failure::Status)?.into_inner();
    let partial = path
        .with_extension(format!("{}.part", path.extension().and_then(|extension| extension.to_str()).unwrap_or("out")));
    let mut file = std::fs::File::create(&partial).with_context(|| format!("creating {}", partial.display()))?;
    let mut written: u64 = 0;
    let mut total = None;
    while let Some(chunk) = stream.message().await.map_err(Failure::Status)? {
        if chunk.offset != written {
            return Err(anyhow::anyhow!(
                "the coordinator sent the image out of order (offset {} after {written} bytes)",
                chunk.offset
            )
            .into());
        }
        total = Some(chunk.total_size);
        file.write_all(&chunk.data).with_context(|| format!("writing {}", partial.display()))?;
        written += chunk.data.len() as u64;
    }
    if total != Some(written) {
        return Err(anyhow::anyhow!("the image download ended after {written} bytes of {}", total.unwrap_or(0)).into());
    }
    file.sync_all().with_context(|| format!("writing {}", partial.display()))?;
    std::fs::rename(&partial, path).with_context(|| format!("renaming {} to {}", partial.display(), path.display()))?;
    Ok(written)
}
