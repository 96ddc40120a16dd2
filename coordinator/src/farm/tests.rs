//! The lease and result rules of [`dispatch`](super::dispatch), on a real [`Farm`] without the network: duplicates are
//! compared and never overwrite, unknown attempts, other workers' leases and wrong sizes are refused without
//! losing the good results of the same batch, expired and departed workers' tiles go to others, a late result
//! of an earlier attempt still counts, the retry limits, result retention, and a restart from the store.

use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};

use farm_core::render::{ImageFormat, RenderOverrides};
use farm_core::scene::{SamplingKind, SamplingKnobs, SceneBundle};
use tokio::sync::mpsc;
use tonic::{Code, Status};

use super::dispatch::{Grant, TileReport};
use super::leases::{LeaseId, TileKey};
use super::submit::{JobOrder, Submitted};
use super::workers::Notice;
use super::Farm;
use crate::config::CoordinatorConfig;
use crate::cost::{Cost, Reported};
use crate::error::FarmError;
use crate::film::Comparison;
use crate::ids::{JobId, JobState, WorkerId};
use crate::jobs::Job;

/// A worker's event stream, kept open for as long as the test runs.
type Events = mpsc::Receiver<Notice>;

/// A one-triangle scene.
fn bundle() -> SceneBundle {
    let toml = "[camera]\neye = [0, 0, 5]\nlook_at = [0, 0, 0]\nfov_y = 40\n[render]\ncaustics = \"off\"\n\
                [[light]]\nposition = [0, 5, 5]\n[[mesh]]\nobj = \"tri.obj\"\n";
    let files = [
        ("scene.toml".to_owned(), toml.as_bytes().to_vec()),
        ("tri.obj".to_owned(), b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n".to_vec()),
    ];
    SceneBundle::from_memory("scene.toml", files).unwrap_or_else(|error| panic!("bundle: {error}"))
}

/// The job every test submits: four 4x4 tiles (8-bit samples: 48 bytes a tile).
fn order() -> JobOrder {
    JobOrder {
        label: String::new(),
        priority: 0,
        overrides: RenderOverrides {
            width: Some(8),
            height: Some(8),
            spp: Some(1),
            max_depth: None,
            ..Default::default()
        },
        tile_size: Some(4),
        format: ImageFormat::Png8,
        submitter: "tester@here".into(),
    }
}

/// Submits [`order`] on [`bundle`], as the client service does.
async fn submit(farm: &Arc<Farm>) -> Submitted {
    let admission = farm.admit().unwrap_or_else(|error| panic!("admit: {error}"));
    farm.submit(admission, order(), bundle(), |submitted| Ok(submitted.clone()))
        .await
        .unwrap_or_else(|error| panic!("submit: {error}"))
}

/// Looks at job `id`.
fn job<R>(farm: &Farm, id: JobId, look: impl FnOnce(&Job) -> R) -> R {
    let state = farm.lock();
    look(state.jobs.get(id).unwrap_or_else(|| panic!("no job {id}")))
}

/// A farm with `config`, one job, and `N` workers.
async fn farm_with<const N: usize>(config: CoordinatorConfig) -> (Arc<Farm>, [WorkerId; N], Vec<Events>) {
    let farm = Farm::new(config);
    let submitted = submit(&farm).await;
    assert_eq!(submitted.id, 1);
    let (ids, receivers) = join::<N>(&farm);
    (farm, ids, receivers)
}

/// `N` workers joined to `farm`.
fn join<const N: usize>(farm: &Arc<Farm>) -> ([WorkerId; N], Vec<Events>) {
    let mut receivers = Vec::new();
    let mut ids = [0; N];
    for (index, id) in ids.iter_mut().enumerate() {
        let (sender, receiver) = mpsc::channel(16);
        *id = farm.join(format!("w{index}"), String::new(), 1, sender);
        receivers.push(receiver);
    }
    (ids, receivers)
}

/// A farm with one job and two workers.
async fn farm(lease_timeout: Duration) -> (Arc<Farm>, [WorkerId; 2], Vec<Events>) {
    farm_with(CoordinatorConfig::with_lease_timeout(lease_timeout)).await
}

/// What a grid tile of [`order`] costs: one primary ray a pixel.
fn grid_cost() -> Reported {
    Reported { rays: 16, primary_rays: 16, levels: Vec::new() }
}

fn result_of(job: JobId, tile: u32, attempt: u32, fill: u8) -> TileReport {
    let samples = Ok(vec![fill; 48].into());
    TileReport { lease: LeaseId { job, tile, attempt }, cost: grid_cost(), samples, bad_scene: false }
}

fn result(tile: u32, attempt: u32, fill: u8) -> TileReport {
    result_of(1, tile, attempt, fill)
}

fn failure(tile: u32, attempt: u32, reason: &str) -> TileReport {
    let samples = Err(reason.to_owned());
    TileReport { lease: LeaseId { job: 1, tile, attempt }, cost: Reported::default(), samples, bad_scene: false }
}

async fn complete(farm: &Arc<Farm>, worker: WorkerId, results: Vec<TileReport>) {
    farm.complete(worker, results, 0).await.unwrap_or_else(|error| panic!("complete: {error}"));
}

/// A call that must be refused with FAILED_PRECONDITION; returns the message.
async fn refused(farm: &Arc<Farm>, worker: WorkerId, results: Vec<TileReport>) -> String {
    match farm.complete(worker, results, 4).await {
        Ok(grant) => panic!("accepted, granting {grant:?}"),
        Err(error) => {
            let message = error.to_string();
            let status = Status::from(error);
            assert_eq!(status.code(), Code::FailedPrecondition, "{message}");
            message
        }
    }
}

fn lease(farm: &Arc<Farm>, worker: WorkerId, want: u32) -> Grant {
    farm.lease(worker, want).unwrap_or_else(|error| panic!("lease: {error}"))
}

/// Waits until job `id` reaches a finished state.
async fn finished(farm: &Arc<Farm>, id: u64) {
    let deadline = Instant::now() + Duration::from_secs(10);
    while !farm.lock().jobs.get(id).is_some_and(|job| job.state().is_finished()) {
        assert!(Instant::now() < deadline, "job {id} never finished");
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}

#[tokio::test]
async fn duplicates_are_compared_and_never_overwrite() {
    let (farm, [a, _], _events) = farm(Duration::from_secs(10)).await;
    let grant = farm.lease(a, 8).unwrap_or_else(|error| panic!("{error}"));
    assert_eq!(grant.leases.len(), 4, "four tiles");
    assert_eq!(grant.jobs.len(), 1);
    assert!(grant.leases.iter().all(|lease| lease.attempt == 1));
    let first = grant.leases[0].tile;
    complete(&farm, a, vec![result(first, 1, 7)]).await;
    complete(&farm, a, vec![result(first, 1, 7)]).await;
    complete(&farm, a, vec![result(first, 1, 8)]).await;
    let counters = &farm.counters;
    assert_eq!(counters.duplicate_results.load(Ordering::Relaxed), 1);
    assert_eq!(counters.duplicate_mismatches.load(Ordering::Relaxed), 1);
    job(&farm, 1, |job| {
        let tile = job.tile(first).unwrap_or_else(|| panic!("no tile {first}"));
        assert_eq!(job.film().compare(&tile, &[7; 48]).ok(), Some(Comparison::Same), "the first result stays");
        assert_eq!(job.tiles_done(), 1);
    });
}

#[tokio::test]
async fn results_for_attempts_never_handed_out_or_of_the_wrong_size_are_refused() {
    let (farm, [a, _], _events) = farm(Duration::from_secs(10)).await;
    let grant = lease(&farm, a, 1);
    let tile = grant.leases[0].tile;
    let message = refused(&farm, a, vec![result(tile, 2, 1), result(tile + 1, 1, 1)]).await;
    assert!(message.contains("2 of 2 tile results refused"), "{message}");
    assert!(message.contains("never handed out"), "{message}");
    let mut short = result(tile, 1, 1);
    short.samples = Ok(vec![1; 47].into());
    assert!(refused(&farm, a, vec![short]).await.contains("47 bytes of samples"));
    let unknown_job = result_of(9, tile, 1, 1);
    assert!(refused(&farm, a, vec![unknown_job]).await.contains("there is no job 9"));
    assert_eq!(farm.counters.results_rejected.load(Ordering::Relaxed), 4);
    assert_eq!(job(&farm, 1, Job::tiles_done), 0);
    assert!(farm.lease(99, 1).is_err(), "an unknown worker is refused");
}

#[tokio::test]
async fn a_refused_result_loses_none_of_the_good_ones_in_its_batch() {
    let (farm, [a, b], _events) = farm(Duration::from_secs(10)).await;
    let mine = lease(&farm, a, 2);
    let theirs = lease(&farm, b, 1);
    let (good, other) = (mine.leases[0].tile, theirs.leases[0].tile);
    // b's lease is not a's to return: refused, while a's own result in the same call is taken.
    let message = refused(&farm, a, vec![result(good, 1, 3), result(other, 1, 3)]).await;
    assert!(message.contains("1 of 2 tile results refused (the other 1 were taken)"), "{message}");
    assert!(message.contains("does not hold"), "{message}");
    job(&farm, 1, |job| {
        assert_eq!(job.tiles_done(), 1);
        let tile = job.tile(good).unwrap_or_else(|| panic!("no tile {good}"));
        assert_eq!(job.film().compare(&tile, &[3; 48]).ok(), Some(Comparison::Same));
    });
    assert!(farm.lock().leases.holds(b, &TileKey { job: 1, tile: other }, 1), "b keeps its lease");
    assert_eq!(farm.counters.results_rejected.load(Ordering::Relaxed), 1);
    assert_eq!(farm.counters.tiles_done.load(Ordering::Relaxed), 1);
}

#[tokio::test]
async fn a_tile_that_fails_on_three_workers_fails_its_job_with_their_reasons() {
    let (farm, workers, _events) = farm_with::<3>(CoordinatorConfig::default()).await;
    let first = lease(&farm, workers[0], 1).leases[0].tile;
    for (n, &worker) in workers.iter().enumerate() {
        let grant = lease(&farm, worker, 1);
        let (tile, attempt) = if n == 0 { (first, 1) } else { (grant.leases[0].tile, grant.leases[0].attempt) };
        assert_eq!(tile, first, "the failed tile goes to a worker it has not failed on first");
        assert_eq!(attempt, n as u32 + 1);
        complete(&farm, worker, vec![failure(tile, attempt, &format!("out of memory {n}"))]).await;
        let state = job(&farm, 1, Job::state);
        assert_eq!(state == JobState::Failed, n == 2, "after {} failures: {state:?}", n + 1);
    }
    let status = farm.status(1).unwrap_or_else(|error| panic!("{error}"));
    let error = status.error.unwrap_or_default();
    assert!(error.contains("failed on 3 workers"), "{error}");
    for n in 0..3 {
        assert!(error.contains(&format!("out of memory {n}")), "{error}");
    }
    assert_eq!(farm.counters.tile_failures.load(Ordering::Relaxed), 3);
    assert!(lease(&farm, workers[1], 4).leases.is_empty(), "a failed job hands out nothing");
}

#[tokio::test]
async fn a_worker_that_fails_three_tiles_of_a_job_gets_no_more_of_it() {
    let (farm, [a, b], _events) = farm(Duration::from_secs(10)).await;
    let grant = lease(&farm, a, 3);
    complete(&farm, a, grant.leases.iter().map(|lease| failure(lease.tile, lease.attempt, "no GPU")).collect()).await;
    assert!(lease(&farm, a, 4).leases.is_empty(), "a failed three tiles of job 1");
    assert_eq!(job(&farm, 1, Job::state), JobState::Running, "no tile failed on three workers");
    let retried = lease(&farm, b, 4);
    assert_eq!(retried.leases.len(), 4, "b gets the failed tiles and the last one");
    complete(&farm, b, retried.leases.iter().map(|lease| result(lease.tile, lease.attempt, 1)).collect()).await;
    finished(&farm, 1).await;
    assert_eq!(job(&farm, 1, Job::state), JobState::Done);
}

#[tokio::test]
async fn expired_leases_go_to_another_worker_and_a_late_result_still_counts() {
    let (farm, [a, b], _events) = farm(Duration::from_millis(50)).await;
    let first = farm.lease(a, 4).unwrap_or_else(|error| panic!("{error}"));
    assert!(farm.lease(b, 4).unwrap_or_else(|error| panic!("{error}")).leases.is_empty(), "all four are a's");
    farm.expire(Instant::now() + Duration::from_millis(100));
    assert_eq!(farm.counters.leases_expired.load(Ordering::Relaxed), 4);
    let second = farm.lease(b, 4).unwrap_or_else(|error| panic!("{error}"));
    assert_eq!(second.leases.len(), 4);
    assert!(second.leases.iter().all(|lease| lease.attempt == 2), "{second:?}");
    let tile = first.leases[0].tile;
    // a wakes up: its result for attempt 1 is as good as any.
    complete(&farm, a, vec![result(tile, 1, 5)]).await;
    assert_eq!(job(&farm, 1, Job::tiles_done), 1);
    let held = vec![LeaseId { job: 1, tile, attempt: 2 }];
    let lost = farm.heartbeat(b, held.clone()).unwrap_or_else(|error| panic!("{error}"));
    assert_eq!(lost, held, "b is told its lease of the finished tile is gone");
    complete(&farm, b, vec![result(tile, 2, 5)]).await;
    assert_eq!(farm.counters.duplicate_results.load(Ordering::Relaxed), 1);
}

#[tokio::test]
async fn an_adaptive_jobs_levels_and_primary_rays_add_up_and_levels_that_do_not_fit_are_refused() {
    let farm = Farm::new(CoordinatorConfig::default());
    let knobs = SamplingKnobs { kind: Some(SamplingKind::Adaptive), max_level: Some(2), ..SamplingKnobs::default() };
    let adaptive =
        JobOrder { overrides: RenderOverrides { spp: None, sampling: knobs, ..order().overrides }, ..order() };
    let admission = farm.admit().unwrap_or_else(|error| panic!("admit: {error}"));
    let submitted = farm
        .submit(admission, adaptive, bundle(), |submitted| Ok(submitted.clone()))
        .await
        .unwrap_or_else(|error| panic!("submit: {error}"));
    let ([a], _events) = join::<1>(&farm);
    let grant = lease(&farm, a, 4);
    let with = |tile, levels: Vec<u64>| TileReport {
        cost: Reported { rays: 100, primary_rays: 40, levels },
        ..result_of(submitted.id, tile, 1, 2)
    };
    let tiles: Vec<u32> = grant.leases.iter().map(|lease| lease.tile).collect();
    assert!(refused(&farm, a, vec![with(tiles[0], vec![16, 0, 0, 0])]).await.contains("4 levels"));
    assert!(refused(&farm, a, vec![with(tiles[0], vec![15])]).await.contains("15 pixels by level"));
    assert!(refused(&farm, a, vec![with(tiles[0], Vec::new())]).await.contains("0 pixels by level"));
    complete(&farm, a, vec![with(tiles[0], vec![12, 4]), with(tiles[1], vec![10, 2, 4])]).await;
    let status = farm.status(submitted.id).unwrap_or_else(|error| panic!("{error}"));
    assert_eq!(status.cost.levels.counts(), [22, 6, 4]);
    assert_eq!((status.cost.primary_rays, status.cost.pixels, status.cost.rays_per_pixel()), (80, 32, Some(2.5)));
    assert!(status.eta_s.is_some_and(|eta| eta > 0.0), "half the tiles left: {:?}", status.eta_s);
    assert_eq!(farm.counters.results_rejected.load(Ordering::Relaxed), 3);
}

#[tokio::test]
async fn a_departed_workers_tiles_are_handed_out_again_at_once() {
    let (farm, [a, b], _events) = farm(Duration::from_secs(10)).await;
    assert_eq!(farm.lease(a, 3).unwrap_or_else(|error| panic!("{error}")).leases.len(), 3);
    farm.leave(a);
    let grant = farm.lease(b, 4).unwrap_or_else(|error| panic!("{error}"));
    assert_eq!(grant.leases.len(), 4);
    assert!(farm.lease(a, 1).is_err(), "a is gone");
}

#[tokio::test]
async fn the_last_tile_encodes_the_image_and_cancel_stops_a_job() {
    let (farm, [a, _], _events) = farm(Duration::from_secs(10)).await;
    let grant = farm.lease(a, 4).unwrap_or_else(|error| panic!("{error}"));
    complete(&farm, a, grant.leases.iter().map(|lease| result(lease.tile, 1, 200)).collect()).await;
    finished(&farm, 1).await;
    let (file, _) = farm.result(1).unwrap_or_else(|error| panic!("{error}"));
    assert_eq!(&file[..8], b"\x89PNG\r\n\x1a\n");
    let status = farm.status(1).unwrap_or_else(|error| panic!("{error}"));
    assert_eq!((status.cost.rays, status.cost.primary_rays, status.cost.pixels), (64, 64, 64));
    assert_eq!((status.cost.rays_per_pixel(), status.eta_s), (Some(1.0), None), "a done job has no time left");
    assert_eq!(farm.cancel(1).ok(), Some(JobState::Done), "a done job stays done");
    assert!(farm.cancel(2).is_err(), "no job 2");
}

#[tokio::test]
async fn a_late_result_for_a_done_job_is_acknowledged_and_counted() {
    let (farm, [a, _], _events) = farm(Duration::from_secs(10)).await;
    let grant = lease(&farm, a, 4);
    complete(&farm, a, grant.leases.iter().map(|lease| result(lease.tile, 1, 9)).collect()).await;
    finished(&farm, 1).await;
    complete(&farm, a, vec![result(grant.leases[0].tile, 1, 9)]).await;
    assert_eq!(farm.counters.late_results.load(Ordering::Relaxed), 1, "no store to compare with: counted");
    assert_eq!(job(&farm, 1, Job::state), JobState::Done);
    assert!(farm.result(1).is_ok());
}

#[tokio::test]
async fn only_the_last_results_stay_in_memory_and_older_ones_expire_without_a_store() {
    let config = CoordinatorConfig { keep_results: 1, ..CoordinatorConfig::default() };
    let (farm, [a, _], _events) = farm_with::<2>(config).await;
    let second = submit(&farm).await.id;
    let grant = lease(&farm, a, 8);
    assert_eq!(grant.leases.len(), 8);
    let results = grant.leases.iter().map(|lease| result_of(lease.job, lease.tile, 1, 4));
    complete(&farm, a, results.collect()).await;
    finished(&farm, 1).await;
    finished(&farm, second).await;
    let retained: Vec<u64> = farm.lock().retained.iter().copied().collect();
    assert_eq!(retained.len(), 1, "one result kept: {retained:?}");
    let (newer, older) = if retained[0] == 1 { (1, second) } else { (second, 1) };
    assert!(farm.result(newer).is_ok());
    match farm.result(older) {
        Err(error @ FarmError::Expired(_)) => {
            assert!(error.to_string().contains("--keep-results"), "{error}");
            assert_eq!(Status::from(error).code(), Code::NotFound);
        }
        other => panic!("the older result should have expired: {other:?}"),
    }
}

/// Up to 8 leases for `worker`, waiting until a resumed job has its scene prepared again and is runnable.
async fn leases_once_runnable(farm: &Arc<Farm>, worker: WorkerId) -> Grant {
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let grant = lease(farm, worker, 8);
        if !grant.leases.is_empty() {
            return grant;
        }
        assert!(Instant::now() < deadline, "the resumed job never became runnable");
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}

/// A fresh directory for a store.
fn data_dir(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("farm-dispatch-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

#[tokio::test]
async fn a_restarted_farm_resumes_its_job_with_only_the_missing_tiles_and_serves_old_results() {
    let dir = data_dir("restart");
    let config = CoordinatorConfig { data_dir: Some(dir.clone()), keep_results: 1, ..CoordinatorConfig::default() };
    let open = || Farm::open(config.clone()).unwrap_or_else(|error| panic!("opening the store: {error}"));
    let (done_tile, first_file) = {
        let farm = open();
        farm.resume();
        let first = submit(&farm).await.id;
        let ([a], _events) = join::<1>(&farm);
        let grant = lease(&farm, a, 4);
        complete(&farm, a, grant.leases.iter().map(|lease| result(lease.tile, 1, 6)).collect()).await;
        finished(&farm, first).await;
        let (file, _) = farm.result(first).unwrap_or_else(|error| panic!("{error}"));
        let second = submit(&farm).await.id;
        assert_eq!(second, 2);
        let grant = lease(&farm, a, 2);
        complete(&farm, a, vec![result_of(2, grant.leases[0].tile, 1, 6)]).await;
        // Crash: nothing is closed; the second lease is still out.
        std::mem::forget(farm);
        (grant.leases[0].tile, file)
    };
    let farm = open();
    assert_eq!(job(&farm, 1, Job::state), JobState::Done);
    assert_eq!(job(&farm, 2, Job::tiles_done), 1, "the acknowledged tile was committed");
    let done = farm.status(1).unwrap_or_else(|error| panic!("{error}"));
    assert_eq!((done.cost.rays, done.cost.primary_rays, done.cost.pixels), (64, 64, 64), "kept with the image");
    assert_eq!(job(&farm, 2, |job| *job.cost()), Cost { rays: 16, primary_rays: 16, pixels: 16, ..Cost::default() });
    let (file, _) = farm.result(1).unwrap_or_else(|error| panic!("job 1 from the store: {error}"));
    assert!(file == first_file, "the stored file is the one served before");
    farm.resume();
    let ([a], _events) = join::<1>(&farm);
    let grant = leases_once_runnable(&farm, a).await;
    assert_eq!(grant.leases.len(), 3, "only the missing tiles: {grant:?}");
    assert!(grant.leases.iter().all(|lease| lease.tile != done_tile && lease.job == 2));
    let results = grant.leases.iter().map(|lease| result_of(2, lease.tile, 1, 6)).collect();
    complete(&farm, a, results).await;
    finished(&farm, 2).await;
    let (resumed, _) = farm.result(2).unwrap_or_else(|error| panic!("{error}"));
    assert!(resumed == first_file, "the same samples make the same file, across the restart");
    assert_eq!(farm.counters.tiles_done.load(Ordering::Relaxed), 3);
    let third = submit(&farm).await.id;
    assert_eq!(third, 3, "ids go on from the stored ones");
    farm.close();
    let _ = std::fs::remove_dir_all(&dir);
}

#[tokio::test]
async fn a_job_another_renderer_began_starts_over_and_one_whose_settings_it_cannot_read_fails_with_the_reason() {
    let dir = data_dir("renderer");
    let config = CoordinatorConfig { data_dir: Some(dir.clone()), ..CoordinatorConfig::default() };
    let open = || Farm::open(config.clone()).unwrap_or_else(|error| panic!("opening the store: {error}"));
    {
        let farm = open();
        farm.resume();
        for expected in [1, 2] {
            assert_eq!(submit(&farm).await.id, expected);
        }
        let ([a], _events) = join::<1>(&farm);
        let grant = lease(&farm, a, 2);
        assert!(grant.leases.iter().all(|lease| lease.job == 1));
        complete(&farm, a, grant.leases.iter().map(|lease| result(lease.tile, 1, 6)).collect()).await;
        std::mem::forget(farm);
    }
    // As if renderer 0.1.0 had begun both jobs; job 2's settings are in a layout this renderer does not read.
    let database = rusqlite::Connection::open(dir.join(crate::store::sqlite::DATABASE_FILE))
        .unwrap_or_else(|error| panic!("{error}"));
    let edit = |sql: &str| database.execute(sql, []).unwrap_or_else(|error| panic!("{sql}: {error}"));
    edit("UPDATE jobs SET renderer = '0.1.0'");
    edit("UPDATE jobs SET settings = x'ff' WHERE id = 2");
    drop(database);

    let farm = open();
    {
        let state = farm.lock();
        let first = state.jobs.get(1).unwrap_or_else(|| panic!("job 1 is restored"));
        assert_eq!(first.tiles_done(), 0, "the other renderer's two tiles are not used");
        let second = state.jobs.get(2).unwrap_or_else(|| panic!("job 2 is restored, to be seen and deleted"));
        assert_eq!(second.state(), JobState::Failed, "job 2 cannot be laid out again");
    }
    // The failure is committed in the background.
    let reread = crate::store::SqliteStore::open(&dir).unwrap_or_else(|error| panic!("{error}"));
    let stored = || crate::store::JobStore::jobs(&reread).unwrap_or_else(|error| panic!("{error}"));
    let deadline = Instant::now() + Duration::from_secs(10);
    while stored()[1].record.state != JobState::Failed {
        assert!(Instant::now() < deadline, "job 2 was never marked failed in the store");
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    let reason = stored()[1].record.error.clone().unwrap_or_default();
    for words in ["started by renderer 0.1.0", farm_proto::version::RENDERER_VERSION, "submit it again"] {
        assert!(reason.contains(words), "{reason:?} should say {words:?}");
    }
    farm.resume();
    let ([a], _events) = join::<1>(&farm);
    let grant = leases_once_runnable(&farm, a).await;
    assert_eq!(grant.leases.len(), 4, "every tile again: {grant:?}");
    complete(&farm, a, grant.leases.iter().map(|lease| result(lease.tile, 1, 6)).collect()).await;
    finished(&farm, 1).await;
    assert!(farm.result(1).is_ok());
    farm.close();
    assert_eq!(stored()[0].record.renderer, farm_proto::version::RENDERER_VERSION, "restarted by this renderer");
    let _ = std::fs::remove_dir_all(&dir);
}

#[tokio::test]
async fn a_spilled_film_that_cannot_be_written_fails_its_job_once_and_the_farm_goes_on() {
    let config = CoordinatorConfig {
        max_film_bytes: 0,
        film_spill_dir: Some("/dev/null/films".into()),
        ..CoordinatorConfig::with_lease_timeout(Duration::from_secs(10))
    };
    let (farm, [a], _events) = farm_with::<1>(config).await;
    let grant = lease(&farm, a, 4);
    complete(&farm, a, vec![result(grant.leases[0].tile, 1, 7)]).await;
    let (state, error) = job(&farm, 1, |job| (job.state(), job.error().map(str::to_owned)));
    assert_eq!(state, JobState::Failed);
    let error = error.unwrap_or_default();
    assert!(error.contains("--max-film-bytes") && error.contains("/dev/null/films"), "{error}");
    // The other leases' results are late now, and the farm takes the next job.
    complete(&farm, a, vec![result(grant.leases[1].tile, 1, 7)]).await;
    let second = submit(&farm).await;
    assert_eq!(job(&farm, second.id, Job::state), JobState::Queued);
}

#[tokio::test]
async fn a_job_whose_film_spills_makes_the_same_file_as_one_in_memory() {
    let mut files = Vec::new();
    for max_film_bytes in [u64::MAX, 0] {
        let config =
            CoordinatorConfig { max_film_bytes, ..CoordinatorConfig::with_lease_timeout(Duration::from_secs(10)) };
        let (farm, [a], _events) = farm_with::<1>(config).await;
        let grant = lease(&farm, a, 4);
        let results = grant.leases.iter().map(|lease| result(lease.tile, 1, lease.tile as u8 * 40)).collect();
        complete(&farm, a, results).await;
        finished(&farm, 1).await;
        assert_eq!(job(&farm, 1, Job::state), JobState::Done);
        files.push(farm.result(1).map(|(file, _)| file).unwrap_or_else(|error| panic!("{error}")));
    }
    assert!(files[0] == files[1], "the spilled job's PNG differs from the one in memory");
}
