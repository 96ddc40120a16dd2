//! What an operator reads (issue 19, points 4 and 5), end to end with real processes: log lines that neither
//! alarm nor contradict each other, progress that shows without a terminal, messages that name the fix (an
//! adaptive job too deep for `--max-spp`, a bad sampling knob), and a cancelled job's finished tiles fetched as
//! a partial image.

use std::process::Command;
use std::time::{Duration, Instant};

use farm_proto::pb::{JobState, ListJobsResponse};
use farm_tests::bins::binary;
use farm_tests::farm::{assert_success, free_port, TestFarm};
use farm_tests::process::Process;
use farm_tests::scenes::{quick_scene, reference_png};
use farm_tests::temp::TempDir;

/// Long enough for any of these jobs on a loaded two-core machine.
const JOB_TIMEOUT: Duration = Duration::from_secs(120);
/// A job that outlasts a few progress lines on one thread: 1200 tiles of the quick scene.
const LONG_JOB: [&str; 8] = ["--width", "640", "--height", "480", "--spp", "16", "--tile", "16"];

/// Job 1's status in a listing.
fn job_one(listing: &ListJobsResponse) -> Option<&farm_proto::pb::JobStatus> {
    listing.jobs.iter().find(|job| job.job_id == 1)
}

/// The number after `key=` on the first line of `log` that contains `marker`.
fn field(log: &str, marker: &str, key: &str) -> Option<u64> {
    let line = log.lines().find(|line| line.contains(marker))?;
    let value = line.split_whitespace().find_map(|word| word.strip_prefix(&format!("{key}=")))?;
    value.parse().ok()
}

/// Polls `read` until `condition` holds on what it returns, or `timeout` passes; returns the last value.
fn poll(timeout: Duration, read: impl Fn() -> String, condition: impl Fn(&str) -> bool) -> String {
    let deadline = Instant::now() + timeout;
    loop {
        let text = read();
        if condition(&text) || Instant::now() >= deadline {
            return text;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

#[test]
fn a_worker_that_never_reached_the_coordinator_says_it_could_not_reach_it() {
    let dir = TempDir::new("unreachable");
    let url = format!("http://127.0.0.1:{}", free_port());
    let mut command = Command::new(binary("farm-worker"));
    command.args(["--coordinator", &url, "--threads", "1"]).env("RUST_LOG", "info").env_remove("FARM_TOKEN");
    let worker = Process::spawn("worker", command, &dir.join("worker.log"));
    let log = poll(Duration::from_secs(20), || worker.log(), |log| log.matches("retry_in_ms").count() >= 3);
    assert!(log.contains("could not reach the coordinator; retrying"), "{log}");
    assert!(!log.contains("lost"), "a worker that never joined lost nothing: {log}");
}

#[test]
fn a_stopping_worker_and_the_coordinator_count_the_same_released_leases() {
    let farm = TestFarm::start("released", 10_000);
    let command = farm.worker_command(&["--threads", "1", "--prefetch", "4", "--name", "stopping"]);
    let mut worker = Process::spawn("worker", command, &farm.dir.join("worker.log"));
    farm.joined_workers_at_least(1);
    let scene = quick_scene().display().to_string();
    let mut args = vec!["submit", scene.as_str(), "--detach"];
    args.extend(LONG_JOB);
    assert_success(&farm.farm(&args), "farm submit --detach");
    farm.wait_for("the first tiles", JOB_TIMEOUT, |listing| job_one(listing).is_some_and(|job| job.tiles_done > 2));
    worker.signal(libc::SIGTERM);
    let status = worker.wait_timeout(Duration::from_secs(20)).unwrap_or_else(|| panic!("the worker kept on"));
    assert!(status.success(), "{status:?}: {}", worker.log());
    let coordinator = poll(Duration::from_secs(10), || farm.coordinator_log(), |log| log.contains("worker left"));
    let worker_log = worker.log();
    let by_worker = field(&worker_log, "stopping: giving back", "released")
        .unwrap_or_else(|| panic!("no released= in the worker's stop line: {worker_log}"));
    let at_leaving = field(&coordinator, "worker left", "released")
        .unwrap_or_else(|| panic!("no released= in the coordinator's line: {coordinator}"));
    assert!(by_worker >= 1, "a worker with prefetch 4 had leases waiting: {worker_log}");
    assert_eq!(at_leaving, by_worker, "both logs count the leases given back\n{worker_log}\n{coordinator}");
    let given_back = field(&coordinator, "leases given back by a stopping worker", "released");
    assert_eq!(given_back, Some(by_worker), "{coordinator}");
}

#[test]
fn farm_watch_without_a_terminal_prints_a_progress_line_every_few_seconds() {
    let mut farm = TestFarm::start("watch-lines", 10_000);
    farm.add_worker(1);
    let scene = quick_scene().display().to_string();
    // Long enough that it is still running at the first line: 1200 tiles at 64 samples per pixel.
    let mut args = vec!["submit", scene.as_str(), "--detach", "--width", "640", "--height", "480", "--spp", "64"];
    args.extend(["--tile", "16"]);
    assert_success(&farm.farm(&args), "farm submit --detach");
    // Its stderr is a file, as in a CI job or under a service manager.
    let watch = farm.spawn_farm("watch", &["watch", "1"]);
    let started = Instant::now();
    let is_progress = |line: &str| line.starts_with("farm: job 1: ") && line.contains(" tiles, ") && line.contains('%');
    let log = poll(Duration::from_secs(30), || watch.log(), |log| log.lines().any(is_progress));
    let elapsed = started.elapsed();
    let lines: Vec<&str> = log.lines().filter(|line| is_progress(line)).collect();
    assert!(!lines.is_empty(), "a progress line within 30 s while the job runs: {log:?}");
    assert!(elapsed >= Duration::from_secs(4), "the first line after about 5 s, not at once: {lines:?}");
    assert!(lines[0].contains(" s left"), "with the coordinator's time left: {lines:?}");
    let running = farm.list();
    assert!(job_one(&running).is_some_and(|job| job.state() == JobState::Running), "still running: {running:?}");
    assert_success(&farm.farm(&["cancel", "1"]), "farm cancel");
}

#[test]
fn a_cancelled_jobs_finished_tiles_are_fetched_with_partial_and_a_wrong_extension_names_the_right_one() {
    let mut farm = TestFarm::start("partial", 10_000);
    farm.add_worker(1);
    let scene = quick_scene().display().to_string();
    let job = ["--width", "320", "--height", "240", "--spp", "16", "--tile", "16"];
    let mut args = vec!["submit", scene.as_str(), "--detach"];
    args.extend(job);
    assert_success(&farm.farm(&args), "farm submit --detach");
    farm.wait_for("a tenth of the tiles", JOB_TIMEOUT, |listing| {
        job_one(listing).is_some_and(|job| job.tiles_done * 10 >= job.tiles_total)
    });
    assert_success(&farm.farm(&["cancel", "1"]), "farm cancel");
    let listing = farm.list();
    let cancelled = job_one(&listing).cloned().unwrap_or_else(|| panic!("no job 1: {listing:?}"));
    assert_eq!(cancelled.state(), JobState::Cancelled);
    let (done, total) = (cancelled.tiles_done as usize, cancelled.tiles_total as usize);
    assert!(done < total, "cancelled before the end: {done}/{total}");

    let output = farm.dir.join("partial.png");
    let output_arg = output.display().to_string();
    let refused = farm.farm(&["fetch", "1", "-o", &output_arg]);
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert!(!refused.status.success() && stderr.contains("fetch --partial"), "names --partial: {stderr}");
    let exr = farm.dir.join("job1.exr").display().to_string();
    let wrong = farm.farm(&["fetch", "1", "--partial", "-o", &exr]);
    let stderr = String::from_utf8_lossy(&wrong.stderr);
    assert!(!wrong.status.success(), "{stderr}");
    assert!(stderr.contains("rendered as 8-bit PNG") && stderr.contains("job1.png"), "{stderr}");
    assert!(!stderr.contains("OUTPUT_FORMAT"), "no wire names for people: {stderr}");

    assert_success(&farm.farm(&["fetch", "1", "--partial", "-o", &output_arg]), "farm fetch --partial");
    let decode = |bytes: &[u8]| {
        image::load_from_memory(bytes).unwrap_or_else(|error| panic!("decoding a PNG: {error}")).to_rgb8()
    };
    let partial = decode(&std::fs::read(&output).unwrap_or_else(|error| panic!("reading the partial: {error}")));
    let reference = decode(&reference_png(Some(quick_scene()), &job));
    assert_eq!(partial.dimensions(), reference.dimensions());
    // Tile by tile: each is the finished tile of `farm render`'s image, or black.
    let (mut same, mut same_and_not_black) = (0, 0);
    for tile_y in 0..240 / 16 {
        for tile_x in 0..320 / 16 {
            let pixels = |image: &image::RgbImage| -> Vec<[u8; 3]> {
                (0..16 * 16).map(|i| image.get_pixel(tile_x * 16 + i % 16, tile_y * 16 + i / 16).0).collect()
            };
            let (ours, theirs) = (pixels(&partial), pixels(&reference));
            let black = ours.iter().all(|pixel| *pixel == [0, 0, 0]);
            assert!(ours == theirs || black, "tile ({tile_x}, {tile_y}) is neither farm render's nor black");
            if ours == theirs {
                same += 1;
                same_and_not_black += usize::from(!theirs.iter().all(|pixel| *pixel == [0, 0, 0]));
            }
        }
    }
    assert!(
        same >= done && same_and_not_black <= done,
        "{same} tiles as rendered ({same_and_not_black} not black), {done} done"
    );
}

#[test]
fn an_adaptive_job_too_deep_for_max_spp_or_with_a_bad_knob_is_refused_in_one_line_naming_it() {
    let farm = TestFarm::start_with_args("adaptive-refusals", 10_000, &["--max-spp", "1024"]);
    let scene = quick_scene().display().to_string();
    let output = farm.dir.join("refused.png").display().to_string();
    let refused = |knobs: &[&str]| {
        let mut args = vec!["submit", scene.as_str(), "-o", output.as_str()];
        args.extend_from_slice(knobs);
        let run = farm.farm(&args);
        let stderr = String::from_utf8_lossy(&run.stderr).into_owned();
        assert_eq!(run.status.code(), Some(1), "{knobs:?}: {stderr}");
        assert_eq!(stderr.lines().count(), 1, "one line: {stderr:?}");
        assert!(stderr.starts_with("farm: ") && stderr.ends_with(" (invalid argument)\n"), "{stderr:?}");
        stderr
    };
    // (2^5 + 1)^2 = 1089 samples a pixel at most: more than the coordinator allows, refused from the spec alone.
    let deep = refused(&["--sampling", "adaptive", "--max-level", "5"]);
    assert!(deep.starts_with("farm: max_level: 5 takes up to 1089 samples a pixel"), "{deep}");
    assert!(deep.contains("the coordinator's --max-spp (1024)"), "names the limit: {deep}");
    // The renderer's own messages, as farm render gives them.
    let negative = refused(&["--sampling", "adaptive", "--threshold=-1"]);
    assert!(negative.contains("threshold: -1 is not a finite number >= 0"), "{negative}");
    let six = refused(&["--sampling", "adaptive", "--max-level", "6"]);
    assert!(six.contains("max_level: 6 is more than 5"), "{six}");
    let spp = refused(&["--sampling", "adaptive", "--spp", "4"]);
    assert!(spp.contains("spp: applies to grid sampling; adaptive sampling takes threshold and max_level"), "{spp}");
    let stray = refused(&["--max-level", "2"]);
    assert!(stray.contains("max_level: applies to adaptive sampling; this render samples a grid"), "{stray}");
    assert!(farm.list().jobs.is_empty(), "nothing refused was queued");
    // One level less is within the limit.
    let taken = farm.farm(&["submit", &scene, "--detach", "--sampling", "adaptive", "--max-level", "4"]);
    assert_success(&taken, "farm submit --max-level 4");
    let listing = farm.list();
    let queued = job_one(&listing).unwrap_or_else(|| panic!("no job 1: {listing:?}"));
    assert_eq!(queued.sampling_label, "adaptive (threshold 0.1, max level 4)");
    let jobs = String::from_utf8_lossy(&farm.farm(&["jobs"]).stdout).into_owned();
    assert!(jobs.contains(" adaptive ") && jobs.contains("       adaptive (threshold 0.1, max level 4)"), "{jobs}");
}
