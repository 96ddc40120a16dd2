//! `farm`: the tilefarm command-line client. Parses the command line and prints each command's last line; the
//! commands themselves are the `farm_cli` library's.

use std::path::PathBuf;

use clap::{Parser, Subcommand};
use farm_cli::image_args::ImageArgs;
use farm_cli::remote::control;
use farm_cli::remote::fetch::{self, FetchArgs};
use farm_cli::remote::job_ref::JobRef;
use farm_cli::remote::jobs::{self, state_name};
use farm_cli::remote::progress::require_done;
use farm_cli::remote::shown;
use farm_cli::remote::submit::{self, SubmitArgs, SubmitOutcome};
use farm_cli::render::{self, RenderArgs};
use farm_cli::trace_rays::{self, TraceRaysArgs};
use farm_startup::CoordinatorArgs;

#[derive(Parser)]
#[command(name = "farm", version, about = "tilefarm: a distributed Whitted-style tile-render farm")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Renders a scene on this machine's cores and writes a PNG (sRGB) or EXR (linear); prints one summary line.
    Render(RenderArgs),
    /// Nearest hits for a file of rays (the raw formats of shared/peers/raykit.py); prints one JSON line last.
    TraceRays(TraceRaysArgs),
    /// Renders a scene on a farm: uploads it and every file it references, shows progress, writes the image.
    Submit {
        #[command(flatten)]
        image: ImageArgs,
        /// Tile side in pixels (default: the coordinator's); changes the speed, never the image.
        #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
        tile: Option<u32>,
        /// Jobs with a higher priority get tiles first; equal priorities run in submission order.
        #[arg(long, default_value_t = 0, allow_negative_numbers = true)]
        priority: i32,
        /// Queue the job, print its reference (ID@INSTANCE) and return; collect it later with `farm fetch JOB -o OUT`.
        #[arg(long)]
        detach: bool,
        /// Upload only files under DIR (symbolic links resolved); default: the scene file's folder. A file the
        /// scene names outside it is refused by name.
        #[arg(long, value_name = "DIR")]
        root: Option<PathBuf>,
        /// List the files that would be uploaded (after the --root check) and stop, without connecting.
        #[arg(long)]
        dry_run: bool,
        /// Who submits, as the web monitor shows it [default: USER@HOST]; a label, not checked (the token is
        /// the farm's, shared).
        #[arg(long, value_name = "NAME")]
        submitter: Option<String>,
        #[command(flatten)]
        farm: CoordinatorArgs,
    },
    /// Changes a queued or running job's priority: higher gets tiles first, from the next lease on.
    Priority {
        /// The job: ID@INSTANCE as `farm submit --detach` prints it, or the ID `farm jobs` lists.
        id: JobRef,
        /// The new priority.
        #[arg(allow_negative_numbers = true)]
        priority: i32,
        #[command(flatten)]
        farm: CoordinatorArgs,
    },
    /// Pauses a queued or running job: no more of its tiles go out, and its workers drop the ones they hold.
    Pause {
        /// The job: ID@INSTANCE as `farm submit --detach` prints it, or the ID `farm jobs` lists.
        id: JobRef,
        #[command(flatten)]
        farm: CoordinatorArgs,
    },
    /// Resumes a paused job: its tiles go out again.
    Resume {
        /// The job: ID@INSTANCE as `farm submit --detach` prints it, or the ID `farm jobs` lists.
        id: JobRef,
        #[command(flatten)]
        farm: CoordinatorArgs,
    },
    /// Lists the coordinator's jobs and counters.
    Jobs {
        #[command(flatten)]
        farm: CoordinatorArgs,
    },
    /// Follows a job with a progress bar until it finishes.
    Watch {
        /// The job: ID@INSTANCE as `farm submit --detach` prints it, or the ID `farm jobs` lists.
        id: JobRef,
        #[command(flatten)]
        farm: CoordinatorArgs,
    },
    /// Waits for a job to finish and writes its image.
    Fetch {
        /// The job: ID@INSTANCE as `farm submit --detach` prints it, or the ID `farm jobs` lists.
        id: JobRef,
        /// The image to write; its extension must match the job's format (.png or .exr).
        #[arg(short, long, default_value = "render.png")]
        output: PathBuf,
        /// For a cancelled job, write the tiles it finished (every other pixel black) instead of failing.
        #[arg(long)]
        partial: bool,
        #[command(flatten)]
        farm: CoordinatorArgs,
    },
    /// Cancels a job: its tiles are no longer handed out, and its workers drop them at once.
    Cancel {
        /// The job: ID@INSTANCE as `farm submit --detach` prints it, or the ID `farm jobs` lists.
        id: JobRef,
        #[command(flatten)]
        farm: CoordinatorArgs,
    },
    /// Deletes a finished (done, cancelled or failed) job: the coordinator forgets it, its image and its
    /// stored data.
    Delete {
        /// The job: ID@INSTANCE as `farm submit --detach` prints it, or the ID `farm jobs` lists.
        id: JobRef,
        #[command(flatten)]
        farm: CoordinatorArgs,
    },
}

/// The line `farm pause` and `farm resume` print: what was done, and where the job stands.
fn print_control(id: u64, done: &str, status: &farm_proto::pb::JobStatus) {
    let state = state_name(status.state());
    println!("job {id} {done} ({state}, {}/{} tiles)", status.tiles_done, status.tiles_total);
}

fn main() {
    let cli: Cli = farm_startup::parse("farm");
    farm_startup::exit_on_error("farm", run(cli));
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Render(args) => println!("{}", render::run(&args)?.summary_line()),
        Command::TraceRays(args) => println!("{}", serde_json::to_string(&trace_rays::run(&args)?)?),
        Command::Submit { image, tile, priority, detach, root, dry_run, submitter, farm } => {
            let submitter = submitter.unwrap_or_else(submit::default_submitter);
            let args = SubmitArgs {
                coordinator: farm.dial()?,
                image,
                tile_size: tile,
                priority,
                detach,
                root,
                dry_run,
                submitter,
            };
            match block_on(submit::run(&args))? {
                SubmitOutcome::Queued(id) => println!("{id}"),
                SubmitOutcome::Listed(listing) => println!("{listing}"),
                SubmitOutcome::Written { summary, .. } => println!("{summary}"),
            }
        }
        Command::Jobs { farm } => print!("{}", jobs::format_listing(&block_on(jobs::list(&farm.dial()?))?)),
        Command::Watch { id, farm } => {
            let status = block_on(jobs::watch(&farm.dial()?, id))?;
            let (id, state, sampling) = (id.id, state_name(status.state()), shown::sampling_and_rays(&status));
            println!("job {id}: {state}, {}/{} tiles, {sampling}", status.tiles_done, status.tiles_total);
            require_done(&status)?;
        }
        Command::Fetch { id, output, partial, farm } => {
            let args = FetchArgs { coordinator: farm.dial()?, job: id, output, partial };
            let bytes = block_on(fetch::run(&args))?;
            println!("job {}: wrote {} ({bytes} bytes)", id.id, args.output.display());
        }
        Command::Cancel { id, farm } => {
            let state = block_on(jobs::cancel(&farm.dial()?, id))?;
            let id = id.id;
            match state {
                farm_proto::pb::JobState::Cancelled => println!("job {id} cancelled"),
                other => println!("job {id} had finished already: {}", state_name(other)),
            }
        }
        Command::Priority { id, priority, farm } => {
            let status = block_on(control::set_priority(&farm.dial()?, id, priority))?;
            println!("job {}: priority {}", id.id, status.priority);
        }
        Command::Pause { id, farm } => print_control(id.id, "paused", &block_on(control::pause(&farm.dial()?, id))?),
        Command::Resume { id, farm } => print_control(id.id, "resumed", &block_on(control::resume(&farm.dial()?, id))?),
        Command::Delete { id, farm } => {
            let state = block_on(jobs::delete(&farm.dial()?, id))?;
            println!("job {} deleted ({})", id.id, state_name(state));
        }
    }
    Ok(())
}

/// Runs a farm command on a single-threaded runtime: the client only waits on the network.
fn block_on<T>(future: impl std::future::Future<Output = anyhow::Result<T>>) -> anyhow::Result<T> {
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    runtime.block_on(future)
}
