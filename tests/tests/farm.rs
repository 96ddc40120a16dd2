//! The farm end to end: a real coordinator and real workers on 127.0.0.1 ephemeral ports, driven by the real
//! `farm` client, with workers killed, frozen and added mid-job. Every image must be `farm render`'s, byte for
//! byte.

use std::path::Path;
use std::time::{Duration, Instant};

use farm_proto::pb::{JobState, ListJobsResponse, Sampling};
use farm_tests::farm::{assert_success, TestFarm};
use farm_tests::rpc::{list, wait_for};
use farm_tests::scenes::{quick_scene, reference_png, reference_render};

/// Long enough for any of these jobs on a loaded two-core machine.
const JOB_TIMEOUT: Duration = Duration::from_secs(120);

/// A job long enough to interrupt: 300 tiles of the quick scene at 16 samples per pixel.
const LONG_JOB: [&str; 8] = ["--width", "320", "--height", "240", "--spp", "16", "--tile", "16"];

fn read(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|error| panic!("reading {}: {error}", path.display()))
}

/// Asserts two PNG files are the same bytes, without printing megabytes when they are not.
fn assert_same_png(farm_png: &[u8], reference: &[u8], what: &str) {
    assert!(!reference.is_empty(), "{what}: empty reference");
    assert!(
        farm_png == reference,
        "{what}: the farm's PNG ({} bytes) differs from farm render's ({} bytes)",
        farm_png.len(),
        reference.len()
    );
}

/// The first job's tile counts.
fn progress(listing: &ListJobsResponse, job: u64) -> (u32, u32) {
    listing
        .jobs
        .iter()
        .find(|status| status.job_id == job)
        .map_or((0, 1), |status| (status.tiles_done, status.tiles_total))
}

/// `farm submit SCENE -o OUT ARGS` as argument strings.
fn submit_args(scene: Option<&Path>, output: &Path, args: &[&str]) -> Vec<String> {
    let mut all = vec!["submit".to_owned()];
    all.extend(scene.map(|scene| scene.display().to_string()));
    all.extend(["-o".to_owned(), output.display().to_string()]);
    all.extend(args.iter().map(|arg| (*arg).to_owned()));
    all
}

fn strs(args: &[String]) -> Vec<&str> {
    args.iter().map(String::as_str).collect()
}

#[test]
fn the_default_scene_through_two_workers_is_farm_renders_png() {
    let mut farm = TestFarm::start("default", 10_000);
    farm.add_worker(1);
    farm.add_worker(1);
    let output = farm.dir.join("default.png");
    let size = ["--width", "160", "--height", "120"];
    let run = farm.farm(&strs(&submit_args(None, &output, &size)));
    assert_success(&run, "farm submit");
    assert_same_png(&read(&output), &reference_png(None, &size), "default scene");
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(stdout.starts_with("job 1: 160x120 at 4 spp"), "summary line: {stdout}");
}

#[test]
fn an_adaptive_job_of_the_default_scene_through_two_workers_is_farm_renders_png_rays_and_levels() {
    let mut farm = TestFarm::start("adaptive", 10_000);
    farm.add_worker(1);
    farm.add_worker(1);
    let output = farm.dir.join("adaptive.png");
    // The same tiles as farm render's (16 px): a tile's border corners are traced by both tiles beside it, so the
    // primary rays, unlike the image and the levels, depend on the tiling.
    let args = ["--width", "160", "--height", "120", "--sampling", "adaptive", "--max-level", "3", "--tile", "16"];
    let run = farm.farm(&strs(&submit_args(None, &output, &args)));
    assert_success(&run, "farm submit --sampling adaptive");
    let (reference, stats) = reference_render(None, &args);
    assert_same_png(&read(&output), &reference, "adaptive default scene");
    let listing = list(&farm.url);
    let job = &listing.jobs[0];
    assert_eq!(job.state(), JobState::Done);
    assert_eq!(job.sampling(), Sampling::Adaptive);
    assert_eq!(job.sampling_label, stats["sampling"].as_str().unwrap_or_default(), "farm render's label");
    assert_eq!(Some(job.primary_rays), stats["rays"]["primary"].as_u64(), "the same primary rays");
    let levels: Vec<u64> =
        stats["levels"].as_array().into_iter().flatten().filter_map(|count| count.as_u64()).collect();
    assert!(levels.len() > 1, "some pixels were split: {stats}");
    assert_eq!(job.levels, levels, "the same level histogram");
    assert_eq!((job.pixels_done, job.rays), (160 * 120, stats["rays_total"].as_u64().unwrap_or_default()));
    assert_eq!(job.eta_s, 0.0, "a done job has no time left");
    let stdout = String::from_utf8_lossy(&run.stdout);
    let label = format!("job 1: 160x120 at {}, 80 tiles; ", job.sampling_label);
    let spent = format!("{:.2} rays a pixel; levels 0: ", stats["rays_per_pixel"].as_f64().unwrap_or_default());
    assert!(stdout.starts_with(&label) && stdout.contains(&spent), "summary line: {stdout}");
    let jobs = farm.farm(&["jobs"]);
    let jobs = String::from_utf8_lossy(&jobs.stdout);
    assert!(jobs.contains(&format!("{}: {spent}", job.sampling_label)), "farm jobs shows where the rays went: {jobs}");
    let watched = farm.farm(&["watch", "1"]);
    let watched = String::from_utf8_lossy(&watched.stdout);
    assert!(watched.starts_with("job 1: done, 80/80 tiles, adaptive (") && watched.contains(&spent), "{watched}");
}

#[test]
fn a_worker_killed_mid_job_changes_nothing_and_its_tiles_return_at_once() {
    // A 10 s lease timeout: the killed worker's tiles must come back because its connection closed, not
    // because its leases expired.
    let mut farm = TestFarm::start("sigkill", 10_000);
    farm.add_worker(1);
    farm.add_worker(1);
    let output = farm.dir.join("killed.png");
    let mut submit = farm.spawn_farm("submit", &strs(&submit_args(Some(quick_scene()), &output, &LONG_JOB)));
    wait_for(&farm.url, "a fifth of the tiles", JOB_TIMEOUT, |listing| {
        let (done, total) = progress(listing, 1);
        done * 5 >= total
    });
    farm.worker(0).kill();
    let status = submit.wait_timeout(JOB_TIMEOUT).unwrap_or_else(|| panic!("farm submit did not finish"));
    assert!(status.success(), "farm submit: {status:?}\n{}", submit.log());
    assert_same_png(&read(&output), &reference_png(Some(quick_scene()), &LONG_JOB), "after SIGKILL");
    let listing = list(&farm.url);
    let stats = listing.stats.unwrap_or_default();
    assert_eq!(listing.workers.len(), 1, "the killed worker has left");
    assert_eq!(stats.leases_expired, 0, "its tiles came back on disconnect, before any lease expired");
}

#[test]
fn a_frozen_workers_leases_expire_and_go_to_the_other_worker() {
    let mut farm = TestFarm::start("sigstop", 1_000);
    farm.add_worker(1);
    farm.add_worker(1);
    let output = farm.dir.join("frozen.png");
    let mut submit = farm.spawn_farm("submit", &strs(&submit_args(Some(quick_scene()), &output, &LONG_JOB)));
    wait_for(&farm.url, "a fifth of the tiles", JOB_TIMEOUT, |listing| {
        let (done, total) = progress(listing, 1);
        done * 5 >= total
    });
    farm.worker(0).stop();
    let status = submit.wait_timeout(JOB_TIMEOUT);
    farm.worker(0).resume();
    let status = status.unwrap_or_else(|| panic!("farm submit did not finish"));
    assert!(status.success(), "farm submit: {status:?}\n{}", submit.log());
    assert_same_png(&read(&output), &reference_png(Some(quick_scene()), &LONG_JOB), "after SIGSTOP");
    let stats = list(&farm.url).stats.unwrap_or_default();
    assert!(stats.leases_expired >= 1, "the frozen worker's leases expired: {stats:?}");
    // Once resumed, the frozen worker's late results are duplicates: compared, never different.
    std::thread::sleep(Duration::from_millis(500));
    assert_eq!(list(&farm.url).stats.unwrap_or_default().duplicate_mismatches, 0);
}

#[test]
fn a_worker_joining_mid_job_takes_tiles() {
    let mut farm = TestFarm::start("join", 10_000);
    farm.add_worker(1);
    let output = farm.dir.join("joined.png");
    let mut submit = farm.spawn_farm("submit", &strs(&submit_args(Some(quick_scene()), &output, &LONG_JOB)));
    wait_for(&farm.url, "the job to start", JOB_TIMEOUT, |listing| progress(listing, 1).0 > 0);
    let late = farm.add_worker(1);
    let status = submit.wait_timeout(JOB_TIMEOUT).unwrap_or_else(|| panic!("farm submit did not finish"));
    assert!(status.success(), "farm submit: {status:?}\n{}", submit.log());
    assert_same_png(&read(&output), &reference_png(Some(quick_scene()), &LONG_JOB), "with a late worker");
    let listing = list(&farm.url);
    let name = format!("worker-{late}");
    let joined = listing.workers.iter().find(|worker| worker.name == name);
    assert!(joined.is_some_and(|worker| worker.tiles_done > 0), "the late worker rendered tiles: {listing:?}");
}

#[test]
fn two_jobs_at_once_both_complete() {
    let mut farm = TestFarm::start("two-jobs", 10_000);
    farm.add_worker(1);
    farm.add_worker(1);
    let small = ["--width", "160", "--height", "120", "--tile", "8"];
    let large = ["--width", "320", "--height", "240", "--tile", "16"];
    let (first, second) = (farm.dir.join("first.png"), farm.dir.join("second.png"));
    let mut a = farm.spawn_farm("submit-a", &strs(&submit_args(Some(quick_scene()), &first, &small)));
    let mut b_args = submit_args(Some(quick_scene()), &second, &large);
    b_args.extend(["--priority".to_owned(), "1".to_owned()]);
    let mut b = farm.spawn_farm("submit-b", &strs(&b_args));
    for (process, name) in [(&mut a, "first"), (&mut b, "second")] {
        let status = process.wait_timeout(JOB_TIMEOUT).unwrap_or_else(|| panic!("the {name} submit did not finish"));
        assert!(status.success(), "{name}: {status:?}\n{}", process.log());
    }
    assert_same_png(&read(&first), &reference_png(Some(quick_scene()), &small), "first job");
    assert_same_png(&read(&second), &reference_png(Some(quick_scene()), &large), "second job");
    let listing = list(&farm.url);
    assert_eq!(listing.jobs.len(), 2);
    assert!(listing.jobs.iter().all(|job| job.state() == JobState::Done), "{listing:?}");
    let stats = listing.stats.unwrap_or_default();
    assert_eq!(stats.scenes_prepared, 1, "one scene, prepared once for both jobs: {stats:?}");
    assert_eq!(stats.scene_fetches, 2, "one download per worker: {stats:?}");
}

#[test]
fn a_cancelled_job_stops_and_frees_its_workers_within_a_second() {
    let mut farm = TestFarm::start("cancel", 10_000);
    farm.add_worker(1);
    farm.add_worker(1);
    let scene = quick_scene().display().to_string();
    let huge = ["submit", &scene, "--detach", "--width", "640", "--height", "480", "--spp", "64", "--tile", "16"];
    let queued = farm.farm(&huge);
    assert_success(&queued, "farm submit --detach");
    let id = String::from_utf8_lossy(&queued.stdout).trim().to_owned();
    assert!(id.starts_with("1@"), "--detach prints the job reference, ID@INSTANCE: {id}");
    wait_for(&farm.url, "the job to start", JOB_TIMEOUT, |listing| progress(listing, 1).0 > 0);
    let cancelled = farm.farm(&["cancel", &id]);
    assert_success(&cancelled, "farm cancel");
    assert_eq!(String::from_utf8_lossy(&cancelled.stdout).trim(), "job 1 cancelled");
    let at_cancel = progress(&list(&farm.url), 1).0;
    // Freed: a new job's first tiles come back from both workers within a second of the cancel.
    let started = Instant::now();
    let next = farm
        .spawn_farm("next", &["submit", &scene, "-o", &farm.dir.join("next.png").display().to_string(), "--tile", "8"]);
    let listing = wait_for(&farm.url, "both workers to render the next job", JOB_TIMEOUT, |listing| {
        listing.workers.iter().all(|worker| worker.tiles_done > 0) && progress(listing, 2).0 > 0
    });
    let freed = started.elapsed();
    drop(next);
    assert!(freed < Duration::from_secs(1), "the workers took {freed:?} to leave the cancelled job");
    let after = progress(&listing, 1).0;
    assert!(after <= at_cancel + 2, "the cancelled job took {} more tiles after the cancel", after - at_cancel);
    assert_eq!(listing.jobs[0].state(), JobState::Cancelled);
    let watched = farm.farm(&["watch", &id]);
    assert!(!watched.status.success());
    assert!(String::from_utf8_lossy(&watched.stderr).contains("job 1 was cancelled"));
}

#[test]
fn a_second_job_on_the_same_scene_ships_no_scene_bytes() {
    let mut farm = TestFarm::start("cache", 10_000);
    farm.add_worker(1);
    farm.add_worker(1);
    let (first, second) = (farm.dir.join("first.png"), farm.dir.join("second.png"));
    let first_args = ["--tile", "16"];
    assert_success(&farm.farm(&strs(&submit_args(Some(quick_scene()), &first, &first_args))), "first submit");
    let after_first = list(&farm.url).stats.unwrap_or_default();
    let second_args = ["--width", "200", "--height", "100", "--tile", "8"];
    assert_success(&farm.farm(&strs(&submit_args(Some(quick_scene()), &second, &second_args))), "second submit");
    let after_second = list(&farm.url).stats.unwrap_or_default();
    assert!(after_first.scene_bytes_shipped > 0, "the first job shipped the scene: {after_first:?}");
    assert_eq!(after_second.scene_bytes_shipped, after_first.scene_bytes_shipped, "no bytes for the second job");
    assert_eq!(after_second.scene_fetches, after_first.scene_fetches);
    assert_eq!(
        (after_second.scenes_prepared, after_second.scene_cache_hits),
        (1, 1),
        "prepared once: {after_second:?}"
    );
    assert_same_png(&read(&first), &reference_png(Some(quick_scene()), &first_args), "first job");
    assert_same_png(&read(&second), &reference_png(Some(quick_scene()), &second_args), "second job");
}
