//! A job's caustic quality (`farm submit --caustic-quality`, issue 18) through two real workers: the coordinator
//! prepares the scene again for a quality it has not prepared the files with, reuses the preparation for one it
//! has, renders `farm render --caustic-quality`'s bytes, and resumes such a job after a crash with the quality it
//! was submitted with.

use std::path::Path;
use std::time::Duration;

use farm_proto::pb::{FarmStats, JobState};
use farm_tests::farm::{assert_success, TestFarm};
use farm_tests::rpc::{list, wait_for};
use farm_tests::scenes::reference_png;
use farm_tests::temp::TempDir;

/// A glass ball over a floor, its caustic in the ball's shadow.
const SCENE: &str =
    "[camera]\neye = [0, 2, 4]\nlook_at = [0, 0, 0]\nfov_y = 40\n\n[render]\nwidth = 64\nheight = 48\n\n\
                     [[light]]\nposition = [0, 3, 0]\nintensity = 1\n\n[[sphere]]\nmaterial = \"glass\"\nscale = 0.5\n\
                     translate = [0, 0.8, 0]\nsubdivisions = 2\n\n[[plane]]\nscale = 4\n\n\
                     [material.glass]\nkd = 0\nkt = 0.9\nior = 1.5\n";

/// Long enough for any of these jobs on a loaded two-core machine.
const JOB_TIMEOUT: Duration = Duration::from_secs(180);

fn read(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|error| panic!("reading {}: {error}", path.display()))
}

fn stats(farm: &TestFarm) -> FarmStats {
    farm.list().stats.unwrap_or_default()
}

#[test]
fn a_jobs_caustic_quality_prepares_the_scene_again_once_and_renders_farm_renders_bytes() {
    let files = TempDir::new("caustic-quality-files");
    let scene = files.join("scene.toml");
    if let Err(error) = std::fs::write(&scene, SCENE) {
        panic!("writing the scene: {error}");
    }
    let medium = reference_png(Some(&scene), &[]);
    let high = reference_png(Some(&scene), &["--caustic-quality", "high"]);
    assert!(medium != high, "the quality changes the image");

    let mut farm = TestFarm::start("caustic-quality", 10_000);
    farm.add_worker(1);
    farm.add_worker(1);
    let scene_arg = scene.display().to_string();
    let submit = |name: &str, args: &[&str]| {
        let output = farm.dir.join(name);
        let mut all = vec!["submit", &scene_arg, "-o"];
        let output_arg = output.display().to_string();
        all.push(&output_arg);
        all.extend_from_slice(args);
        assert_success(&farm.farm(&all), &format!("farm submit {args:?}"));
        read(&output)
    };
    assert!(submit("medium.png", &[]) == medium, "the file's quality: farm render's bytes");
    assert_eq!((stats(&farm).scenes_prepared, stats(&farm).scene_cache_hits), (1, 0));
    assert!(submit("high.png", &["--caustic-quality", "high"]) == high, "high: farm render's bytes");
    assert_eq!((stats(&farm).scenes_prepared, stats(&farm).scene_cache_hits), (2, 0), "a new quality prepares");
    assert!(submit("three.png", &["--caustic-quality", "3", "--tile", "8"]) == high, "level 3 is high");
    assert_eq!((stats(&farm).scenes_prepared, stats(&farm).scene_cache_hits), (2, 1), "the same quality reuses it");
    assert!(submit("again.png", &[]) == medium, "the file's quality again");
    assert_eq!((stats(&farm).scenes_prepared, stats(&farm).scene_cache_hits), (2, 2));
    // Each worker downloads each of the two prepared scenes at most once.
    assert!(stats(&farm).scene_fetches <= 4, "{:?}", stats(&farm));
}

#[test]
fn a_job_with_its_own_caustic_quality_resumes_with_it_after_a_crash() {
    // The default scene (a mirror and a glass ball), long enough to kill the coordinator in
    // the middle: 1200 tiles.
    const JOB: [&str; 10] =
        ["--width", "640", "--height", "480", "--spp", "16", "--tile", "16", "--caustic-quality", "high"];
    let data = TempDir::new("caustic-quality-restart-data");
    let mut farm = TestFarm::start_durable("caustic-quality-restart", data.path());
    let output = farm.dir.join("resumed.png");
    let mut args = vec!["submit".to_owned(), "-o".to_owned(), output.display().to_string()];
    args.extend(JOB.iter().map(|arg| (*arg).to_owned()));
    let mut submit = farm.spawn_farm("submit", &args.iter().map(String::as_str).collect::<Vec<_>>());
    wait_for(&farm.url, "a tenth of the tiles", JOB_TIMEOUT, |listing| {
        listing.jobs.iter().any(|job| job.tiles_done * 10 >= job.tiles_total && job.tiles_total > 0)
    });
    farm.kill_coordinator();
    farm.restart_coordinator();
    let after = list(&farm.url);
    let job = after.jobs.first().unwrap_or_else(|| panic!("the job was not resumed: {after:?}"));
    assert!(job.tiles_done < job.tiles_total, "the job was resumed mid-way: {job:?}");
    let status = submit.wait_timeout(JOB_TIMEOUT).unwrap_or_else(|| panic!("farm submit did not finish"));
    assert!(status.success(), "farm submit across the restart: {status:?}\n{}", submit.log());
    wait_for(&farm.url, "the job to be done", JOB_TIMEOUT, |listing| {
        listing.jobs.first().is_some_and(|job| job.state() == JobState::Done)
    });
    // Tiles rendered before and after the crash all have the high preset's caustics.
    assert!(read(&output) == reference_png(None, &JOB), "the resumed job's PNG differs from farm render's");
    assert!(read(&output) != reference_png(None, &JOB[..8]), "the quality reached the image");
}
