//! Crash safety end to end: a coordinator with `--data-dir` killed (SIGKILL) or stopped (SIGTERM) in the middle
//! of a job, restarted on the same address with the same data directory, finishes the job byte-identical to
//! `farm render` without rendering a finished tile again, while `farm submit` rides out the restart and the
//! workers rejoin. A coordinator restarted without one tells the clients of its lost jobs so, instead of handing
//! them the new job that took the same id. And results a worker does not hold, refused over gRPC without losing
//! the good ones.

use std::path::Path;
use std::time::Duration;

use farm_proto::blob::BLOB_FORMAT;
use farm_proto::pb::worker_client::WorkerClient;
use farm_proto::pb::{
    worker_event, CompleteRequest, JobState, JoinRequest, LeaseRequest, ListJobsResponse, TileResult,
};
use farm_proto::version::RENDERER_VERSION;
use farm_tests::farm::{assert_success, free_port, Security, TestFarm};
use farm_tests::rpc::{block_on, channel, list, wait_for};
use farm_tests::scenes::{quick_scene, reference_png, reference_render};
use farm_tests::temp::TempDir;
use tonic::Code;

/// Long enough for any of these jobs on a loaded two-core machine.
const JOB_TIMEOUT: Duration = Duration::from_secs(180);

/// The default scene, long enough to stop in the middle: 1200 tiles at 25 samples per pixel.
const JOB: [&str; 8] = ["--width", "640", "--height", "480", "--spp", "25", "--tile", "16"];

/// How the coordinator is taken down mid-job.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Stop {
    /// SIGKILL: no chance to do anything.
    Kill,
    /// SIGTERM: a graceful stop, which must exit 0.
    Terminate,
}

/// Job 1's (tiles done, tiles total).
fn progress(listing: &ListJobsResponse) -> (u32, u32) {
    listing.jobs.iter().find(|job| job.job_id == 1).map_or((0, 1), |job| (job.tiles_done, job.tiles_total))
}

fn recovers_after(stop: Stop, name: &str) {
    let data = TempDir::new(&format!("{name}-data"));
    let mut farm = TestFarm::start_durable(name, data.path());
    let output = farm.dir.join("resumed.png");
    let mut args = vec!["submit".to_owned(), "-o".to_owned(), output.display().to_string()];
    args.extend(JOB.iter().map(|arg| (*arg).to_owned()));
    let mut submit = farm.spawn_farm("submit", &args.iter().map(String::as_str).collect::<Vec<_>>());
    let before = wait_for(&farm.url, "a fifth of the tiles", JOB_TIMEOUT, |listing| {
        let (done, total) = progress(listing);
        done * 5 >= total
    });
    let (done_before, total) = progress(&before);
    match stop {
        Stop::Kill => farm.kill_coordinator(),
        Stop::Terminate => {
            let status = farm.terminate_coordinator(Duration::from_secs(30));
            let status = status.unwrap_or_else(|| panic!("SIGTERM: the coordinator did not exit within 30 s"));
            assert!(status.success(), "SIGTERM: the coordinator exits 0, not {status:?}: {}", farm.coordinator_log());
        }
    }
    farm.restart_coordinator();
    // The tiles the store had are the restarted job's done tiles that this coordinator did not accept itself.
    let after = list(&farm.url);
    let (done_after, total_after) = progress(&after);
    assert_eq!(total_after, total, "the same job, resumed");
    let accepted_since = after.stats.unwrap_or_default().tiles_done;
    let restored = done_after - accepted_since as u32;
    assert!(restored >= 1 && restored < total, "restored {restored} of {total} tiles");
    if stop == Stop::Terminate {
        assert!(restored >= done_before, "a graceful stop commits every tile it had: {restored} < {done_before}");
    }
    let status = submit.wait_timeout(JOB_TIMEOUT).unwrap_or_else(|| panic!("farm submit did not finish"));
    assert!(status.success(), "farm submit across the restart: {status:?}\n{}", submit.log());
    let image = std::fs::read(&output).unwrap_or_else(|error| panic!("reading {}: {error}", output.display()));
    let reference = reference_png(None, &JOB);
    assert!(image == reference, "the resumed job's PNG ({} bytes) differs from farm render's", image.len());
    let listing = wait_for(&farm.url, "the job to be done", JOB_TIMEOUT, |listing| {
        listing.jobs.first().is_some_and(|job| job.state() == JobState::Done)
    });
    let stats = listing.stats.clone().unwrap_or_default();
    assert_eq!(
        stats.tiles_done,
        u64::from(total - restored),
        "after the restart exactly the missing tiles were accepted: none of the {restored} stored was redone"
    );
    assert_eq!(listing.workers.len(), 2, "both workers rejoined the restarted coordinator");
    // The normal resume path alarms nobody: a worker drops what it rendered for the broken connection (the
    // coordinator took those leases back) instead of sending results the restarted coordinator must refuse.
    let log = farm.coordinator_log();
    assert!(!log.contains("tile result refused"), "no refusals on the resume path: {log}");
    for index in 0..2 {
        let log = farm.worker(index).log();
        assert!(!log.contains("refused some results"), "worker {index}: {log}");
    }
    assert!(listing.workers.iter().all(|worker| worker.tiles_done > 0), "{listing:?}");
}

#[test]
fn a_coordinator_killed_mid_job_resumes_it_from_its_data_dir() {
    recovers_after(Stop::Kill, "recover-kill");
}

#[test]
fn a_coordinator_stopped_with_sigterm_exits_zero_and_resumes_the_job() {
    recovers_after(Stop::Terminate, "recover-term");
}

#[test]
fn an_adaptive_jobs_primary_rays_and_levels_survive_restarts_mid_job_and_once_done() {
    let data = TempDir::new("adaptive-data");
    let mut farm = TestFarm::start_durable("adaptive-restart", data.path());
    // 1200 tiles split wherever corners differ at all: long enough to kill the coordinator in the middle.
    let job = ["--width", "640", "--height", "480", "--tile", "16", "--sampling", "adaptive", "--threshold", "0"];
    let job = [&job[..], &["--max-level", "2"]].concat();
    let output = farm.dir.join("adaptive.png");
    let scene = quick_scene().display().to_string();
    let mut args = vec!["submit", scene.as_str(), "-o"];
    let output_arg = output.display().to_string();
    args.push(&output_arg);
    args.extend_from_slice(&job);
    let mut submit = farm.spawn_farm("submit", &args);
    wait_for(&farm.url, "a fifth of the tiles", JOB_TIMEOUT, |listing| {
        let (done, total) = progress(listing);
        done * 5 >= total
    });
    farm.kill_coordinator();
    farm.restart_coordinator();
    // The restored tiles bring their figures back: every restored pixel is counted at some level.
    let after = list(&farm.url);
    let restored = after.jobs.first().cloned().unwrap_or_else(|| panic!("no job after the restart: {after:?}"));
    assert!(restored.tiles_done > 0 && restored.pixels_done > 0, "{restored:?}");
    assert_eq!(restored.levels.iter().sum::<u64>(), restored.pixels_done, "{restored:?}");
    assert!(restored.primary_rays >= restored.pixels_done, "at least a corner a pixel: {restored:?}");
    let status = submit.wait_timeout(JOB_TIMEOUT).unwrap_or_else(|| panic!("farm submit did not finish"));
    assert!(status.success(), "farm submit across the restart: {status:?}\n{}", submit.log());
    let (reference, stats) = reference_render(Some(quick_scene()), &job);
    let image = std::fs::read(&output).unwrap_or_else(|error| panic!("reading {}: {error}", output.display()));
    assert!(image == reference, "the resumed adaptive job's PNG ({} bytes) differs from farm render's", image.len());
    let levels: Vec<u64> =
        stats["levels"].as_array().into_iter().flatten().filter_map(|count| count.as_u64()).collect();
    let expected = (stats["rays"]["primary"].as_u64(), levels, stats["rays_total"].as_u64());
    let figures = |listing: &ListJobsResponse| {
        let job = listing.jobs.first().cloned().unwrap_or_default();
        (Some(job.primary_rays), job.levels, Some(job.rays))
    };
    let done = wait_for(&farm.url, "the job to be done", JOB_TIMEOUT, |listing| {
        listing.jobs.first().is_some_and(|job| job.state() == JobState::Done)
    });
    assert_eq!(figures(&done), expected, "the stored tiles' figures and the new ones add up to farm render's");
    // Done, its tiles are gone from the store; the figures are kept with its image (a graceful stop commits
    // the image file, which a kill could come before: the job would be encoded again from its tiles).
    let stopped = farm.terminate_coordinator(Duration::from_secs(30));
    assert!(stopped.is_some_and(|status| status.success()), "SIGTERM: {stopped:?}");
    farm.restart_coordinator();
    let again = list(&farm.url);
    assert_eq!(again.jobs[0].state(), JobState::Done, "read back done, its tiles gone: {again:?}");
    assert_eq!(figures(&again), expected, "a done job's figures survive a restart: {again:?}");
    assert_eq!(again.jobs[0].pixels_done, 640 * 480);
}

#[test]
fn a_finished_jobs_result_is_fetched_after_a_restart() {
    let data = TempDir::new("refetch-data");
    let listen = format!("127.0.0.1:{}", free_port());
    let data_dir = data.path().display().to_string();
    let mut farm = TestFarm::start_on("refetch", 10_000, &listen, Security::default(), &["--data-dir", &data_dir]);
    farm.add_worker(1);
    let scene = quick_scene().display().to_string();
    let first = farm.dir.join("first.png");
    assert_success(&farm.farm(&["submit", &scene, "-o", &first.display().to_string()]), "farm submit");
    farm.kill_coordinator();
    farm.restart_coordinator();
    let again = farm.dir.join("again.png");
    // The job reference `farm submit --detach` prints (ID@INSTANCE) stays valid: the store keeps the instance.
    let reference = format!("1@{:016x}", list(&farm.url).coordinator_instance);
    assert_success(
        &farm.farm(&["fetch", &reference, "-o", &again.display().to_string()]),
        "farm fetch after a restart",
    );
    assert!(farm.coordinator_log().contains("jobs survive a restart"), "{}", farm.coordinator_log());
    let read = |path: &Path| std::fs::read(path).unwrap_or_else(|error| panic!("{}: {error}", path.display()));
    assert!(read(&first) == read(&again), "the stored file is the one written before");
    assert!(read(&first) == reference_png(Some(quick_scene()), &[]), "and farm render's");
}

#[test]
fn a_client_whose_job_died_with_the_coordinator_is_told_so_and_never_gets_another_jobs_image() {
    let listen = format!("127.0.0.1:{}", free_port());
    let mut farm = TestFarm::start_on("lost-job", 10_000, &listen, Security::default(), &[]);
    farm.add_worker(1);
    let mine = farm.dir.join("mine.png");
    let mut args = vec!["submit".to_owned(), "-o".to_owned(), mine.display().to_string()];
    args.extend(JOB.iter().map(|arg| (*arg).to_owned()));
    let mut submit = farm.spawn_farm("submit", &args.iter().map(String::as_str).collect::<Vec<_>>());
    let before = wait_for(&farm.url, "the first tiles", JOB_TIMEOUT, |listing| progress(listing).0 > 0);
    assert!(farm.coordinator_log().contains("jobs do not survive a restart"), "{}", farm.coordinator_log());
    farm.kill_coordinator();
    farm.restart_coordinator();
    let after = list(&farm.url);
    assert_ne!(after.coordinator_instance, before.coordinator_instance, "a restart without a store is a new instance");
    assert!(!after.jobs_survive_restart);
    // Someone else's small job takes id 1 on the new instance.
    let small = ["--width", "64", "--height", "48", "--spp", "1"];
    let mut detach = vec!["submit", "--detach"];
    detach.extend(small);
    let queued = farm.farm(&detach);
    assert_success(&queued, "farm submit --detach");
    let reference = String::from_utf8_lossy(&queued.stdout).trim().to_owned();
    assert_eq!(reference, format!("1@{:016x}", after.coordinator_instance), "--detach prints the job reference");
    let status = submit.wait_timeout(JOB_TIMEOUT).unwrap_or_else(|| panic!("farm submit did not finish"));
    let log = submit.log();
    assert!(!status.success(), "the first client must fail, not succeed: {log}");
    assert!(log.contains("job 1 is gone") && log.contains("--data-dir"), "it says the job is gone and why: {log}");
    assert!(!mine.exists(), "the first client wrote no image (the other job's would be wrong)");
    // The new job, whose tile ids the worker's leftover tiles of the old one could collide with, is right.
    let theirs = farm.dir.join("theirs.png");
    assert_success(&farm.farm(&["fetch", &reference, "-o", &theirs.display().to_string()]), "farm fetch");
    let image = std::fs::read(&theirs).unwrap_or_else(|error| panic!("reading {}: {error}", theirs.display()));
    assert!(image == reference_png(None, &small), "the new job's image is farm render's");
    // A reference to the old instance is refused on every call, not answered for the new job 1.
    let old = format!("1@{:016x}", before.coordinator_instance);
    for command in
        [["fetch", &old, "-o", &theirs.display().to_string()].as_slice(), &["watch", &old], &["cancel", &old]]
    {
        let output = farm.farm(command);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(!output.status.success() && stderr.contains("job 1 is gone"), "{command:?}: {stderr}");
    }
}

#[test]
fn results_the_worker_does_not_hold_are_refused_and_the_good_ones_kept() {
    let farm = TestFarm::start("refused", 10_000);
    let scene = quick_scene().display().to_string();
    let queued = farm.farm(&["submit", &scene, "--detach", "--tile", "16"]);
    assert_success(&queued, "farm submit --detach");
    block_on(async {
        let mut client = WorkerClient::new(channel(&farm.url).await);
        let join = JoinRequest {
            renderer_version: RENDERER_VERSION.to_owned(),
            blob_format: BLOB_FORMAT,
            ..Default::default()
        };
        let mut events = client.join(join).await.unwrap_or_else(|status| panic!("join: {status}")).into_inner();
        let (worker_id, session) = match events.message().await {
            Ok(Some(event)) => match event.event {
                Some(worker_event::Event::Welcome(welcome)) => (welcome.worker_id, welcome.session),
                other => panic!("the first event: {other:?}"),
            },
            other => panic!("no welcome: {other:?}"),
        };
        let grant = client
            .lease(LeaseRequest { worker_id, want: 1, session: session.clone() })
            .await
            .unwrap_or_else(|status| panic!("lease: {status}"))
            .into_inner();
        let lease = grant.leases.first().cloned().unwrap_or_else(|| panic!("no lease: {grant:?}"));
        let samples = vec![0u8; (lease.width * lease.height * 3) as usize];
        let good = TileResult {
            job_id: lease.job_id,
            tile: lease.tile,
            attempt: lease.attempt,
            samples: samples.clone().into(),
            ..Default::default()
        };
        let forged = TileResult { tile: lease.tile + 1, ..good.clone() };
        let request = CompleteRequest {
            worker_id,
            results: vec![good, forged],
            want: 1,
            released: Vec::new(),
            session: session.clone(),
        };
        let status = match client.complete(request).await {
            Ok(response) => panic!("a forged result was accepted: {response:?}"),
            Err(status) => status,
        };
        assert_eq!(status.code(), Code::FailedPrecondition, "{status:?}");
        assert!(status.message().contains("1 of 2 tile results refused"), "{}", status.message());
        let wrong_job = TileResult { job_id: 77, tile: 0, attempt: 1, samples: samples.into(), ..Default::default() };
        let request = CompleteRequest {
            worker_id,
            results: vec![wrong_job],
            want: 1,
            released: Vec::new(),
            session: session.clone(),
        };
        let status = client.complete(request).await.err().unwrap_or_else(|| panic!("job 77 accepted"));
        assert_eq!(status.code(), Code::FailedPrecondition, "{status:?}");
    });
    let listing = list(&farm.url);
    let stats = listing.stats.clone().unwrap_or_default();
    assert_eq!(stats.results_rejected, 2, "both refusals counted: {stats:?}");
    assert_eq!(stats.tiles_done, 1, "the good result of the refused batch was kept");
    assert_eq!(progress(&listing).0, 1);
}
