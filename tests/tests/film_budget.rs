//! `--max-film-bytes`: jobs whose film does not fit in the budget keep their finished tiles on disk, and their
//! images are still byte for byte `farm render`'s; a cancelled spilled job's partial image is still fetched; and
//! a film far larger than the budget leaves the coordinator's memory alone while it renders.

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use farm_proto::pb::JobState;
use farm_tests::bins::binary;
use farm_tests::farm::{assert_success, TestFarm};
use farm_tests::memory::peak_resident_bytes;
use farm_tests::scenes::{quick_scene, reference_png};

/// Long enough for any of these jobs on a loaded two-core machine.
const JOB_TIMEOUT: Duration = Duration::from_secs(300);

/// `farm fetch ID -o OUTPUT` (waiting for the job), and the file's bytes.
fn fetch(farm: &TestFarm, id: u64, output: &Path) -> Vec<u8> {
    let output_arg = output.display().to_string();
    assert_success(&farm.farm(&["fetch", &id.to_string(), "-o", &output_arg]), "farm fetch");
    std::fs::read(output).unwrap_or_else(|error| panic!("reading {}: {error}", output.display()))
}

/// The quick scene's film at its 160 x 120 is 57,600 bytes as 8-bit PNG samples, 115,200 as 16-bit: a budget
/// of 60,000 holds one 8-bit film, so of two jobs running at once the second spills; the 16-bit one never fits.
#[test]
fn jobs_beyond_the_budget_spill_to_disk_and_render_farm_renders_bytes() {
    let spill = farm_tests::temp::TempDir::new("film-spill");
    let spill_arg = spill.path().display().to_string();
    let mut farm = TestFarm::start_with_args(
        "film-budget",
        10_000,
        &["--max-film-bytes", "60000", "--film-spill-dir", &spill_arg],
    );
    let (first, second) = (farm.dir.join("first.png"), farm.dir.join("second.png"));
    let one = farm.submit_detached(&first, &[]);
    let two = farm.submit_detached(&second, &[]);
    let deep = farm.dir.join("deep.png");
    let sixteen = farm.submit_detached(&deep, &["--png16"]);
    farm.add_worker(2);
    let reference = reference_png(Some(quick_scene()), &[]);
    assert!(fetch(&farm, one, &first) == reference, "job {one} differs from farm render's");
    assert!(fetch(&farm, two, &second) == reference, "job {two} differs from farm render's");
    let deep_reference = reference_png(Some(quick_scene()), &["--png16"]);
    assert!(fetch(&farm, sixteen, &deep) == deep_reference, "the 16-bit job differs from farm render's");
    let log = farm.coordinator_log();
    assert!(log.contains("go to disk"), "the 16-bit film spilled: {log}");
    // Spill files are unlinked as soon as they are made: nothing is left behind, even by a crash.
    let left = std::fs::read_dir(spill.path()).map(|entries| entries.count()).unwrap_or(0);
    assert_eq!(left, 0, "files left in the spill directory");

    // A cancelled job whose film is on disk still gives its finished tiles to `farm fetch --partial`.
    let partial = farm.dir.join("partial.png");
    let big = ["--width", "640", "--height", "480", "--spp", "16", "--tile", "16", "--png16"];
    let cancelled = farm.submit_detached(&partial, &big);
    farm.wait_for("a tenth of the tiles", JOB_TIMEOUT, |listing| {
        listing.jobs.iter().any(|job| job.job_id == cancelled && job.tiles_done * 10 >= job.tiles_total)
    });
    assert_success(&farm.farm(&["cancel", &cancelled.to_string()]), "farm cancel");
    let partial_arg = partial.display().to_string();
    assert_success(&farm.farm(&["fetch", &cancelled.to_string(), "--partial", "-o", &partial_arg]), "--partial");
    let bytes = std::fs::read(&partial).unwrap_or_else(|error| panic!("reading the partial image: {error}"));
    let image = image::load_from_memory(&bytes).unwrap_or_else(|error| panic!("decoding it: {error}")).to_rgb16();
    assert_eq!(image.dimensions(), (640, 480));
    assert!(image.pixels().any(|pixel| pixel.0 != [0, 0, 0]), "the finished tiles are in it");
}

/// A spill directory the coordinator cannot write fails the job whose film spills with one clear error, and the
/// farm goes on rendering jobs that fit.
#[test]
fn an_unwritable_spill_directory_fails_the_spilled_job_with_one_clear_error() {
    let mut farm = TestFarm::start_with_args(
        "film-unwritable",
        10_000,
        &["--max-film-bytes", "60000", "--film-spill-dir", "/dev/null/films"],
    );
    farm.add_worker(2);
    let deep = farm.dir.join("deep.png");
    let sixteen = farm.submit_detached(&deep, &["--png16"]);
    let listing = farm.wait_for("the 16-bit job failed", JOB_TIMEOUT, |listing| {
        listing.jobs.iter().any(|job| job.job_id == sixteen && job.state() == JobState::Failed)
    });
    let error = listing.jobs.iter().find(|job| job.job_id == sixteen).map(|job| job.error.clone());
    let error = error.unwrap_or_default();
    assert!(error.contains("--max-film-bytes") && error.contains("/dev/null/films"), "{error}");
    let first = farm.dir.join("first.png");
    let one = farm.submit_detached(&first, &[]);
    assert!(fetch(&farm, one, &first) == reference_png(Some(quick_scene()), &[]), "a job that fits still renders");
    assert!(!farm.coordinator_log().contains("panicked"), "no panic");
}

/// 4096 x 4096 as EXR floats is a film of 192 MiB. With a 16 MiB budget it goes to disk: while its tiles come
/// in the coordinator's peak RSS grows by far less than the film (in memory, half the tiles in had touched half
/// of it). Its encode reads the whole image back, and holds the EXR file it makes: that peak is printed, and
/// README "Limits and bad input" states it. The file is `farm render`'s byte for byte.
#[test]
fn a_film_far_beyond_the_budget_leaves_the_coordinators_memory_alone_while_it_renders() {
    let mut farm = TestFarm::start_with_args("film-rss", 10_000, &["--max-film-bytes", "16777216"]);
    let pid = farm.coordinator_pid();
    let output = farm.dir.join("big.exr");
    let size = ["--width", "4096", "--height", "4096", "--spp", "1"];
    let big = farm.submit_detached(&output, &size);
    let before = peak_resident_bytes(pid);
    farm.add_worker(1);
    let listing = farm.wait_for("half of the tiles", JOB_TIMEOUT, |listing| {
        listing.jobs.iter().any(|job| job.job_id == big && job.tiles_done * 2 >= job.tiles_total)
    });
    let rendering = peak_resident_bytes(pid);
    let job = listing.jobs.iter().find(|job| job.job_id == big).cloned().unwrap_or_default();
    let still_rendering = farm.list().jobs.iter().any(|job| job.job_id == big && job.tiles_done < job.tiles_total);
    assert!(still_rendering, "the job finished before its memory was read: {job:?}");
    let grown = rendering.saturating_sub(before);
    eprintln!(
        "coordinator VmHWM: {before} bytes after submit, {rendering} with {} of {} tiles in",
        job.tiles_done, job.tiles_total
    );
    assert!(grown < 48 << 20, "the peak grew by {grown} bytes while a spilled 192 MiB film was half rendered");

    let file = fetch(&farm, big, &output);
    eprintln!("coordinator VmHWM after the encode: {} bytes", peak_resident_bytes(pid));
    let reference = farm.dir.join("reference.exr");
    let rendered = Command::new(binary("farm"))
        .arg("render")
        .arg(quick_scene())
        .arg("-o")
        .arg(&reference)
        .args(size)
        .output()
        .unwrap_or_else(|error| panic!("running farm render: {error}"));
    assert_success(&rendered, "farm render");
    let reference = std::fs::read(&reference).unwrap_or_else(|error| panic!("reading farm render's EXR: {error}"));
    assert!(file == reference, "the spilled EXR differs from farm render's");
}
