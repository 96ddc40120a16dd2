//! A data directory whose disk fills up mid-job (issue 15, case 11): the coordinator refuses new submissions
//! with one clear error, keeps answering `farm jobs`, holds the workers' finished tiles back without making
//! them reconnect, marks no tile done that its store does not have, and resumes by itself once space is freed;
//! the job then finishes byte for byte as `farm render` makes it.
//!
//! The data directory is a small tmpfs, mounted for the test (root only: the test says it skipped otherwise),
//! and a filler file takes its free space.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use farm_proto::pb::{JobState, ListJobsResponse};
use farm_tests::farm::{free_port, Security, TestFarm};
use farm_tests::scenes::reference_png;
use farm_tests::temp::TempDir;

/// Long enough for any of these steps on a loaded two-core machine.
const TIMEOUT: Duration = Duration::from_secs(180);

/// The default scene in 4800 tiles at 64 spp: long enough to fill the disk twice in the middle of it.
const JOB: [&str; 8] = ["--width", "640", "--height", "480", "--spp", "64", "--tile", "8"];

/// A tmpfs mounted on a fresh directory, unmounted when dropped (after the processes using it are gone).
struct Tmpfs {
    /// The mount point.
    dir: TempDir,
}

impl Tmpfs {
    /// Mounts a tmpfs of `size` (as `mount -o size=` takes it); `None` when not root.
    fn mount(name: &str, size: &str) -> Option<Tmpfs> {
        // SAFETY: geteuid has no preconditions and only reads the process's credentials.
        if unsafe { libc::geteuid() } != 0 {
            return None;
        }
        let dir = TempDir::new(name);
        let target = dir.path().display().to_string();
        let mounted =
            Command::new("mount").args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs", &target]).status();
        assert!(mounted.is_ok_and(|status| status.success()), "mounting a tmpfs on {target}");
        Some(Tmpfs { dir })
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg("-l").arg(self.dir.path()).status();
    }
}

/// Takes every free byte of the file system `path` is on, in a file there; returns how many it took.
fn fill(path: &Path) -> u64 {
    let mut file = std::fs::File::create(path).unwrap_or_else(|error| panic!("creating {}: {error}", path.display()));
    let mut written = 0;
    for chunk in [1 << 20, 4096, 512] {
        let block = vec![0x5a_u8; chunk];
        while file.write_all(&block).is_ok() {
            written += chunk as u64;
        }
    }
    let _ = file.sync_all();
    written
}

/// Job 1's tiles done.
fn done(listing: &ListJobsResponse) -> u32 {
    listing.jobs.iter().find(|job| job.job_id == 1).map_or(0, |job| job.tiles_done)
}

/// The store's outage as `farm jobs` gets it: the reason, empty while the store can be written.
fn unwritable(listing: &ListJobsResponse) -> String {
    listing.stats.as_ref().map(|stats| stats.store_unwritable.clone()).unwrap_or_default()
}

/// How often a worker's log says it lost or could not reach the coordinator.
fn reconnects(log: &str) -> usize {
    log.lines().filter(|line| line.contains("lost the coordinator") || line.contains("could not reach")).count()
}

#[test]
fn a_full_disk_holds_new_work_back_and_the_job_resumes_by_itself_once_space_is_freed() {
    let Some(mount) = Tmpfs::mount("disk-full-data", "24m") else {
        eprintln!("skipped: mounting a small tmpfs as the data dir needs root");
        return;
    };
    let data = mount.dir.path().display().to_string();
    let filler: PathBuf = mount.dir.join("filler");
    let listen = format!("127.0.0.1:{}", free_port());
    let mut farm = TestFarm::start_on("disk-full", 10_000, &listen, Security::default(), &["--data-dir", &data]);
    farm.add_worker(1);
    farm.add_worker(1);
    let output = farm.dir.join("job.png");
    let mut args = vec!["submit".to_owned(), "-o".to_owned(), output.display().to_string()];
    args.extend(JOB.iter().map(|arg| (*arg).to_owned()));
    let mut submit = farm.spawn_farm("submit", &args.iter().map(String::as_str).collect::<Vec<_>>());
    let started = farm.wait_for("a tenth of the tiles", TIMEOUT, |listing| {
        listing.jobs.first().is_some_and(|job| job.tiles_done * 10 >= job.tiles_total)
    });
    let total = started.jobs[0].tiles_total;

    // The disk fills: the next commit that needs space starts the outage.
    let filled = fill(&filler);
    let outage = farm.wait_for("the store to be found unwritable", TIMEOUT, |listing| !unwritable(listing).is_empty());
    let reason = unwritable(&outage);
    assert!(
        reason.contains(&data) && reason.contains("disk is full"),
        "names the data dir and the full disk: {reason}"
    );
    assert!(done(&outage) < total, "the job was still running when the disk filled ({filled} bytes of filler)");
    // Nothing is taken that the store cannot keep: the job stands still, and says why in `farm jobs`.
    std::thread::sleep(Duration::from_secs(3));
    let still = farm.list();
    assert_eq!(done(&still), done(&outage), "no tile done while the store cannot be written");
    let jobs = farm.farm(&["jobs"]);
    assert!(jobs.status.success(), "farm jobs answers during the outage: {jobs:?}");
    let jobs_text = String::from_utf8_lossy(&jobs.stdout);
    assert!(jobs_text.contains("running") && jobs_text.contains("cannot be written"), "{jobs_text}");
    // A new submission is refused with one clear error, and queues nothing.
    let refused = farm.farm(&["submit", "--detach", "--width", "64", "--height", "48"]);
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert!(!refused.status.success(), "a submission during the outage is refused: {stderr}");
    assert!(
        stderr.contains("resource exhausted") && stderr.contains(&data) && stderr.contains("disk is full"),
        "RESOURCE_EXHAUSTED naming the data dir and the full disk: {stderr}"
    );
    assert_eq!(stderr.matches("cannot be written").count(), 1, "said once: {stderr}");
    assert_eq!(farm.list().jobs.len(), 1, "the refused submission queued nothing");
    // The workers hold their tiles on the same connection: none reconnected.
    for index in 0..2 {
        let log = farm.worker(index).log();
        assert_eq!(reconnects(&log), 0, "worker {index} did not reconnect: {log}");
    }
    let log = farm.coordinator_log();
    assert_eq!(log.matches("THE JOB STORE CANNOT BE WRITTEN").count(), 1, "the outage is logged once: {log}");

    // Space is freed: the coordinator takes the held tiles and submissions again by itself.
    std::fs::remove_file(&filler).unwrap_or_else(|error| panic!("removing the filler: {error}"));
    let _ = farm.wait_for("the job to go on after space was freed", TIMEOUT, |listing| {
        unwritable(listing).is_empty() && done(listing) > done(&still)
    });
    assert!(farm.coordinator_log().contains("the job store can be written again"), "{}", farm.coordinator_log());

    // It fills again; this time the coordinator is killed in the outage and restarted on the same data dir:
    // every tile it counted done is one its store has.
    let _ = fill(&filler);
    let second = farm.wait_for("the second outage", TIMEOUT, |listing| {
        listing.stats.as_ref().is_some_and(|stats| stats.store_outages == 2)
    });
    assert!(done(&second) < total, "the job was still running at the second fill");
    let counted = done(&farm.list());
    for index in 0..2 {
        let log = farm.worker(index).log();
        assert_eq!(reconnects(&log), 0, "worker {index} never reconnected through two outages: {log}");
        assert!(log.contains("keeping them and sending them again"), "worker {index} held its tiles: {log}");
    }
    farm.kill_coordinator();
    std::fs::remove_file(&filler).unwrap_or_else(|error| panic!("removing the filler: {error}"));
    farm.restart_coordinator();
    let after = farm.list();
    let restored = done(&after) - after.stats.as_ref().map_or(0, |stats| stats.tiles_done) as u32;
    assert!(restored >= counted, "the store has every tile counted done: {restored} stored, {counted} counted");

    let status = submit.wait_timeout(TIMEOUT).unwrap_or_else(|| panic!("farm submit did not finish"));
    assert!(status.success(), "farm submit through the outages: {status:?}\n{}", submit.log());
    let image = std::fs::read(&output).unwrap_or_else(|error| panic!("reading {}: {error}", output.display()));
    assert!(image == reference_png(None, &JOB), "the job's PNG ({} bytes) is farm render's", image.len());
    let listing = farm.wait_for("the job to be done", TIMEOUT, |listing| {
        listing.jobs.first().is_some_and(|job| job.state() == JobState::Done)
    });
    assert!(unwritable(&listing).is_empty(), "{listing:?}");
}
