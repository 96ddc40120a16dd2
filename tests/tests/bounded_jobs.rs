//! What a job costs the coordinator, and that nothing it keeps grows forever: a job of tens of millions of tiles
//! is taken under a container-sized address-space limit and costs nothing until its tiles are handed out;
//! finished jobs can be deleted, and the number kept is capped; and the farm goes on rendering other jobs byte
//! for byte as `farm render` does.

use std::time::Duration;

use farm_proto::pb::farm_client::FarmClient;
use farm_proto::pb::{
    submit_request::Part, FileChunk, FileEntry, JobSpec, JobState, ListJobsRequest, SubmitRequest, SubmitResponse,
};
use farm_tests::farm::{assert_success, TestFarm};
use farm_tests::memory::{limit_address_space, peak_resident_bytes};
use farm_tests::rpc::{block_on, channel};
use farm_tests::scenes::{quick_scene, reference_png};
use tonic::{Code, Status};

/// Long enough for any of these jobs on a loaded two-core machine.
const JOB_TIMEOUT: Duration = Duration::from_secs(180);

/// Submits the quick scene with `args`, waits for its image, and checks it is `farm render`'s.
fn render_quick_scene(farm: &TestFarm, name: &str, args: &[&str]) {
    let scene = quick_scene().display().to_string();
    let output = farm.dir.join(&format!("{name}.png"));
    let mut submit = vec!["submit", &scene, "-o"];
    let output_arg = output.display().to_string();
    submit.push(&output_arg);
    submit.extend_from_slice(args);
    assert_success(&farm.farm(&submit), name);
    let image = std::fs::read(&output).unwrap_or_else(|error| panic!("reading {}: {error}", output.display()));
    assert!(image == reference_png(Some(quick_scene()), &[]), "{name}: the farm's image differs from farm render's");
}

/// 8192 x 8192 in tiles of one pixel is 67 million tiles: laid out up front (36 bytes a tile, sorted), it
/// needed more than a 2 GiB address space and aborted the coordinator, losing every job it held.
#[test]
fn a_job_of_67_million_tiles_costs_nothing_until_its_tiles_are_handed_out() {
    let mut farm = TestFarm::start("bounded-grid", 5_000);
    let pid = farm.coordinator_pid();
    limit_address_space(pid, 2 << 30);
    let huge =
        farm.submit_detached(&farm.dir.join("detached.png"), &["--width", "8192", "--height", "8192", "--tile", "1"]);
    let listing = farm.list();
    let job = listing.jobs.iter().find(|job| job.job_id == huge).unwrap_or_else(|| panic!("{listing:?}"));
    assert_eq!(job.tiles_total, 8192 * 8192);
    assert_eq!(job.state(), JobState::Queued);
    let queued_peak = peak_resident_bytes(pid);
    assert!(queued_peak < 128 << 20, "the queued job made a peak of {queued_peak} bytes");

    // Its tiles are handed out centre first, and a later job of higher priority renders byte for byte.
    farm.add_worker(2);
    farm.wait_for("tiles of the huge job", JOB_TIMEOUT, |listing| {
        listing.jobs.iter().any(|job| job.job_id == huge && job.tiles_done >= 1000)
    });
    render_quick_scene(&farm, "after-huge", &["--priority", "1"]);
    assert_success(&farm.farm(&["cancel", &huge.to_string()]), "farm cancel");
    let peak = peak_resident_bytes(pid);
    // The film of the huge job (8192 x 8192 x 3 bytes, 192 MiB) is allocated at its first tile, untouched pages
    // cost nothing; the tiles handed out cost their leases.
    assert!(peak < 512 << 20, "peak {peak} bytes");
    eprintln!("coordinator peak RSS: {queued_peak} bytes with the job queued, {peak} bytes after");
}

/// `farm ARGS`, expected to fail: its stderr.
fn refused(farm: &TestFarm, args: &[&str]) -> String {
    let output = farm.farm(args);
    let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
    assert_eq!(output.status.code(), Some(1), "farm {args:?} should fail: {stderr}");
    assert!(stderr.starts_with("farm: ") && stderr.lines().count() == 1, "one line: {stderr}");
    stderr
}

/// The ids `farm jobs` lists.
fn listed_ids(farm: &TestFarm) -> Vec<u64> {
    farm.list().jobs.iter().map(|job| job.job_id).collect()
}

/// Finished jobs were never freed and could not be deleted; a restart laid every old job out again.
#[test]
fn finished_jobs_are_deleted_on_request_and_beyond_the_cap_and_stay_gone_after_a_restart() {
    let data = farm_tests::temp::TempDir::new("bounded-delete-data");
    let data_dir = data.path().display().to_string();
    let listen = format!("127.0.0.1:{}", farm_tests::farm::free_port());
    let args = ["--data-dir", data_dir.as_str(), "--keep-jobs", "2"];
    let mut farm = TestFarm::start_on("bounded-delete", 5_000, &listen, Default::default(), &args);

    // No worker yet: the jobs stay queued until cancelled.
    let first = farm.submit_detached(&farm.dir.join("detached.png"), &[]);
    let message = refused(&farm, &["delete", &first.to_string()]);
    assert!(message.contains(&format!("job {first} is queued; cancel it first")), "{message}");
    assert_success(&farm.farm(&["cancel", &first.to_string()]), "farm cancel");
    let deleted = farm.farm(&["delete", &first.to_string()]);
    assert_success(&deleted, "farm delete");
    assert_eq!(String::from_utf8_lossy(&deleted.stdout).trim(), format!("job {first} deleted (cancelled)"));
    assert!(!listed_ids(&farm).contains(&first));
    let message = refused(&farm, &["delete", &first.to_string()]);
    assert!(message.contains(&format!("no job {first}")), "{message}");

    // Three cancelled jobs, then a fourth submission: only the newest two finished ones are kept.
    let cancelled: Vec<u64> = (0..3)
        .map(|_| {
            let id = farm.submit_detached(
                &farm.dir.join("detached.png"),
                &["--width", "2048", "--height", "2048", "--tile", "1"],
            );
            assert_success(&farm.farm(&["cancel", &id.to_string()]), "farm cancel");
            id
        })
        .collect();
    let last = farm.submit_detached(&farm.dir.join("detached.png"), &[]);
    assert_eq!(listed_ids(&farm), [cancelled[1], cancelled[2], last], "the oldest finished job is forgotten");
    let message = refused(&farm, &["fetch", &cancelled[0].to_string(), "-o", "unused.png"]);
    assert!(message.contains(&format!("no job {}", cancelled[0])), "{message}");

    // A restart reads back only what is kept, without laying out the cancelled jobs' 4 million tiles each.
    assert!(farm.terminate_coordinator(JOB_TIMEOUT).is_some_and(|status| status.success()));
    farm.restart_coordinator();
    assert_eq!(listed_ids(&farm), [cancelled[1], cancelled[2], last]);
    let restarted_peak = peak_resident_bytes(farm.coordinator_pid());
    assert!(restarted_peak < 128 << 20, "the restarted coordinator peaked at {restarted_peak} bytes");
    eprintln!("restarted coordinator peak RSS: {restarted_peak} bytes");

    // The farm goes on: the queued job renders byte for byte, and a done job is deleted with its image.
    farm.add_worker(2);
    let output = farm.dir.join("last.png").display().to_string();
    assert_success(&farm.farm(&["fetch", &last.to_string(), "-o", &output]), "farm fetch");
    let image = std::fs::read(&output).unwrap_or_else(|error| panic!("reading {output}: {error}"));
    assert!(image == reference_png(Some(quick_scene()), &[]), "the resumed job's image differs from farm render's");
    assert_success(&farm.farm(&["delete", &last.to_string()]), "farm delete of a done job");
    let message = refused(&farm, &["fetch", &last.to_string(), "-o", &output]);
    assert!(message.contains(&format!("no job {last}")), "{message}");
    render_quick_scene(&farm, "after-delete", &[]);
}

/// The data directory's budget: past it, new submissions are refused with one line naming the flag and
/// `farm delete`; deleting a finished job (and so its scene and image) lets them in again.
#[test]
fn a_full_data_budget_refuses_submissions_until_finished_jobs_are_deleted() {
    let data = farm_tests::temp::TempDir::new("bounded-budget-data");
    let data_dir = data.path().display().to_string();
    // An empty store takes a few pages; the quick scene's bundle (80 KB) and its image take it past this.
    let args = ["--data-dir", data_dir.as_str(), "--max-data-bytes", "100000"];
    let mut farm = TestFarm::start_with_args("bounded-budget", 5_000, &args);
    farm.add_worker(2);
    let done = farm.submit_detached(&farm.dir.join("detached.png"), &[]);
    farm.wait_for("the job to finish", JOB_TIMEOUT, |listing| {
        listing.jobs.iter().any(|job| job.job_id == done && job.state() == JobState::Done)
    });
    let scene = quick_scene().display().to_string();
    let message = refused(&farm, &["submit", &scene, "--detach"]);
    assert!(message.contains("more than --max-data-bytes (100000)") && message.contains("farm delete"), "{message}");
    assert!(farm.list().jobs.len() == 1, "the refused submission queued nothing");
    assert_success(&farm.farm(&["delete", &done.to_string()]), "farm delete");
    render_quick_scene(&farm, "after-budget", &[]);
}

/// The quick scene uploaded over gRPC with this label.
fn submit_labelled(url: &str, label: String) -> Result<SubmitResponse, Status> {
    let dir = quick_scene().parent().map(std::path::Path::to_path_buf).unwrap_or_default();
    let names = ["scene.toml", "room.obj", "room.mtl", "short_block.obj", "tall_block.obj", "glass_sphere.obj"];
    let files: Vec<Vec<u8>> = names
        .iter()
        .map(|name| std::fs::read(dir.join(name)).unwrap_or_else(|error| panic!("reading {name}: {error}")))
        .collect();
    let entries =
        names.iter().zip(&files).map(|(name, bytes)| FileEntry { name: (*name).to_owned(), size: bytes.len() as u64 });
    let spec = JobSpec { scene_name: "scene.toml".into(), files: entries.collect(), label, ..JobSpec::default() };
    let mut messages = vec![SubmitRequest { part: Some(Part::Spec(spec)) }];
    for (file, bytes) in files.into_iter().enumerate() {
        let chunk = FileChunk { file: file as u32, data: bytes.into() };
        messages.push(SubmitRequest { part: Some(Part::Chunk(chunk)) });
    }
    block_on(async {
        let mut client = FarmClient::new(channel(url).await);
        client.submit(tokio_stream::iter(messages)).await.map(tonic::Response::into_inner)
    })
}

/// Two jobs with 2.5 MB labels made every `ListJobs` fail for good (OUT_OF_RANGE, the answer passed the
/// message limit), and jobs could not be deleted.
#[test]
fn labels_are_bounded_and_the_listing_comes_in_pages_that_fit_a_message() {
    // The smallest message limit, and labels up to 64 KiB: 40 jobs' labels are 2.5 MB, too many for one page.
    let args = ["--max-message-bytes", "3211264", "--max-label-bytes", "65536"];
    let mut farm = TestFarm::start_with_args("bounded-listing", 5_000, &args);
    let refused = submit_labelled(&farm.url, "x".repeat(2_500_000));
    let status = refused.err().unwrap_or_else(|| panic!("a 2.5 MB label was taken"));
    assert_eq!(status.code(), Code::ResourceExhausted, "{}", status.message());
    assert_eq!(status.message(), "the job label is 2500000 bytes, more than --max-label-bytes (65536)");

    let ids: Vec<u64> = (0..40)
        .map(|n| {
            let label = format!("{n:02}").repeat(32_000);
            submit_labelled(&farm.url, label).unwrap_or_else(|status| panic!("job {n}: {status}")).job_id
        })
        .collect();
    let first_page = block_on(async {
        let mut client = FarmClient::new(channel(&farm.url).await);
        client.list_jobs(ListJobsRequest::default()).await.map(tonic::Response::into_inner)
    })
    .unwrap_or_else(|status| panic!("the first page: {status}"));
    let on_page = first_page.jobs.len();
    assert!(on_page > 0 && on_page < ids.len(), "{on_page} of {} jobs on the first page", ids.len());
    assert_eq!(first_page.next_after_job_id, ids[on_page - 1], "the next page starts after the page's last job");
    let listed: Vec<u64> = farm.list().jobs.iter().map(|job| job.job_id).collect();
    assert_eq!(listed, ids, "every job, over the pages");
    let jobs = farm.farm(&["jobs"]);
    assert_success(&jobs, "farm jobs");
    assert_eq!(String::from_utf8_lossy(&jobs.stdout).matches("3939").count(), 32_000 / 2, "job 39's label");

    // The farm goes on: a job of higher priority renders byte for byte.
    farm.add_worker(2);
    render_quick_scene(&farm, "after-labels", &["--priority", "1"]);
}

/// Runs `sql` on the coordinator's database in `data_dir` (the coordinator stopped).
fn damage(data_dir: &std::path::Path, sql: &str) {
    let connection = rusqlite::Connection::open(data_dir.join("farm.sqlite"))
        .unwrap_or_else(|error| panic!("opening the store: {error}"));
    connection.execute_batch(sql).unwrap_or_else(|error| panic!("{sql}: {error}"));
}

/// The listed job `id`'s state and error.
fn job_state(farm: &TestFarm, id: u64) -> (JobState, String) {
    let listing = farm.list();
    let job = listing.jobs.iter().find(|job| job.job_id == id).unwrap_or_else(|| panic!("no job {id}: {listing:?}"));
    (job.state(), job.error.clone())
}

/// One bad row refused the whole store, a job whose settings did not decode disappeared, tampered bundles and
/// images were used as they were, and a stored id of -1 made the next id wrap to 0.
#[test]
fn a_damaged_store_fails_the_damaged_jobs_alone_and_checks_what_it_reads_back() {
    let data = farm_tests::temp::TempDir::new("bounded-store-data");
    let data_dir = data.path().display().to_string();
    let listen = format!("127.0.0.1:{}", farm_tests::farm::free_port());
    let args = ["--data-dir", data_dir.as_str()];
    let mut farm = TestFarm::start_on("bounded-store", 5_000, &listen, Default::default(), &args);
    let worker = farm.add_worker(2);
    render_quick_scene(&farm, "done-before", &[]);
    farm.worker(worker).kill();
    let (bad_format, bad_settings, good) = (
        farm.submit_detached(&farm.dir.join("detached.png"), &[]),
        farm.submit_detached(&farm.dir.join("detached.png"), &[]),
        farm.submit_detached(&farm.dir.join("detached.png"), &[]),
    );
    assert!(farm.terminate_coordinator(JOB_TIMEOUT).is_some_and(|status| status.success()));
    damage(
        data.path(),
        &format!(
            "UPDATE jobs SET format = 99 WHERE id = {bad_format}; UPDATE jobs SET settings = x'ff' WHERE id = {bad_settings}; \
             UPDATE results SET file = x'89504e47' WHERE job = 1; \
             INSERT INTO jobs SELECT -1, label, priority, settings, tile_size, format, bundle, 'queued', error, renderer, \
             submitter, paused, rays, primary_rays, levels FROM jobs WHERE id = {good};"
        ),
    );

    farm.restart_coordinator();
    let (state, error) = job_state(&farm, bad_format);
    assert_eq!(state, JobState::Failed);
    assert_eq!(error, "its stored row is damaged: its format column holds 99, not an output format");
    let (state, error) = job_state(&farm, bad_settings);
    assert_eq!(state, JobState::Failed);
    assert!(error.starts_with("its stored settings do not decode: "), "{error}");
    assert_eq!(job_state(&farm, good).0, JobState::Queued);
    assert_eq!(listed_ids(&farm), [1, bad_format, bad_settings, good], "the row with id -1 is refused");
    let message = refused(&farm, &["fetch", "1", "-o", &farm.dir.join("tampered.png").display().to_string()]);
    assert!(message.contains("an image file of job 1 that no longer matches its hash"), "{message}");
    assert_eq!(message.matches("the job store").count(), 1, "said once: {message}");

    // The rest goes on: the good job renders, the damaged ones are deleted, and the next id follows on.
    farm.add_worker(2);
    let output = farm.dir.join("good.png").display().to_string();
    assert_success(&farm.farm(&["fetch", &good.to_string(), "-o", &output]), "farm fetch");
    let image = std::fs::read(&output).unwrap_or_else(|error| panic!("reading {output}: {error}"));
    assert!(image == reference_png(Some(quick_scene()), &[]), "the good job's image differs from farm render's");
    for id in [bad_format, bad_settings] {
        assert_success(&farm.farm(&["delete", &id.to_string()]), "farm delete of a damaged job");
    }
    assert_eq!(farm.submit_detached(&farm.dir.join("detached.png"), &["--priority", "1"]), good + 1);
}

/// A scene bundle changed in the store would render another image under the job's name: the resumed job fails
/// with the reason instead.
#[test]
fn a_tampered_bundle_fails_its_resumed_job() {
    let data = farm_tests::temp::TempDir::new("bounded-bundle-data");
    let data_dir = data.path().display().to_string();
    let listen = format!("127.0.0.1:{}", farm_tests::farm::free_port());
    let args = ["--data-dir", data_dir.as_str()];
    let mut farm = TestFarm::start_on("bounded-bundle", 5_000, &listen, Default::default(), &args);
    let queued = farm.submit_detached(&farm.dir.join("detached.png"), &[]);
    assert!(farm.terminate_coordinator(JOB_TIMEOUT).is_some_and(|status| status.success()));
    // The room's first line, rewritten: still an OBJ that loads, so only the hash can tell.
    damage(data.path(), "UPDATE bundle_files SET bytes = CAST(replace(CAST(bytes AS TEXT), 'v ', 'v  ') AS BLOB) WHERE name = 'room.obj';");
    farm.restart_coordinator();
    let listing = farm.wait_for("the resumed job to fail", JOB_TIMEOUT, |listing| {
        listing.jobs.iter().any(|job| job.job_id == queued && job.state() == JobState::Failed)
    });
    let job = listing.jobs.iter().find(|job| job.job_id == queued).unwrap_or_else(|| panic!("{listing:?}"));
    assert_eq!(
        job.error,
        "resuming after a restart: its stored scene bundle no longer matches its hash (the store was changed)"
    );
    farm.add_worker(2);
    render_quick_scene(&farm, "after-bundle", &[]);
}

/// A read-only data directory (a read-only mount: root ignores file modes) stops the coordinator before it
/// listens, with one line naming the store, rather than after it told its clients it was ready.
#[test]
fn a_read_only_data_dir_stops_the_coordinator_before_it_listens() {
    // SAFETY: geteuid has no preconditions and only reads the process's credentials.
    if unsafe { libc::geteuid() } != 0 {
        eprintln!("skipped: mounting a read-only file system needs root");
        return;
    }
    let mount = farm_tests::temp::TempDir::new("bounded-read-only");
    let data = mount.path().display().to_string();
    let mounted =
        std::process::Command::new("mount").args(["-t", "tmpfs", "-o", "ro,size=1m", "tmpfs", &data]).status();
    assert!(mounted.is_ok_and(|status| status.success()), "mounting a read-only tmpfs on {data}");
    let output = std::process::Command::new(farm_tests::bins::binary("farm-coordinator"))
        .args(["--listen", "127.0.0.1:0", "--data-dir", &data])
        .env_remove("FARM_TOKEN")
        .output();
    let _ = std::process::Command::new("umount").arg(&data).status();
    let output = output.unwrap_or_else(|error| panic!("running farm-coordinator: {error}"));
    let (stdout, stderr) = (String::from_utf8_lossy(&output.stdout), String::from_utf8_lossy(&output.stderr));
    assert_eq!(output.status.code(), Some(1), "{stderr}");
    assert!(!stdout.contains("listening on"), "it said it was listening: {stdout}");
    let last = stderr.lines().last().unwrap_or_default();
    assert!(last.starts_with("farm-coordinator: opening the job store") && last.contains("farm.sqlite"), "{stderr}");
    assert_eq!(last.matches("farm.sqlite").count(), 1, "the path said once: {last}");
    assert_eq!(last.to_lowercase().matches("unable to open").count(), 1, "the reason said once: {last}");
}
