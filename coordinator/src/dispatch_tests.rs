//! The lease and result rules of [`dispatch`](super), on a real [`Farm`] without the network: duplicates are
//! compared and never overwrite, unknown attempts and wrong sizes are refused, expired and departed workers'
//! tiles go to others, and a late result of an earlier attempt still counts.

use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};

use farm_core::scene::SceneBundle;
use farm_proto::pb::{JobSpec, LeaseRef, TileResult, WorkerEvent};
use tokio::sync::mpsc;
use tonic::Status;

use crate::config::CoordinatorConfig;
use crate::farm::Farm;
use crate::jobs::JobState;
use crate::tile_store::Comparison;
use crate::workers::WorkerId;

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

/// A farm with one job of four 4x4 tiles (8-bit samples: 48 bytes a tile) and two workers.
async fn farm(lease_timeout: Duration) -> (Arc<Farm>, [WorkerId; 2], Vec<mpsc::Receiver<Result<WorkerEvent, Status>>>) {
    let farm = Farm::new(CoordinatorConfig::with_lease_timeout(lease_timeout));
    let spec = JobSpec { width: Some(8), height: Some(8), spp: Some(1), tile_size: 4, ..JobSpec::default() };
    let submitted = farm.submit(spec, bundle()).await.unwrap_or_else(|error| panic!("submit: {error}"));
    assert_eq!(submitted.job_id, 1);
    let mut receivers = Vec::new();
    let mut ids = [0; 2];
    for (index, id) in ids.iter_mut().enumerate() {
        let (sender, receiver) = mpsc::channel(16);
        *id = farm.join(format!("w{index}"), 1, sender);
        receivers.push(receiver);
    }
    (farm, ids, receivers)
}

fn result(tile: u32, attempt: u32, fill: u8) -> TileResult {
    TileResult { job_id: 1, tile, attempt, samples: vec![fill; 48].into(), rays: 16, ..TileResult::default() }
}

fn complete(farm: &Arc<Farm>, worker: WorkerId, results: Vec<TileResult>) {
    farm.complete(worker, results, 0).unwrap_or_else(|error| panic!("complete: {error}"));
}

#[tokio::test]
async fn duplicates_are_compared_and_never_overwrite() {
    let (farm, [a, _], _events) = farm(Duration::from_secs(10)).await;
    let grant = farm.lease(a, 8).unwrap_or_else(|error| panic!("{error}"));
    assert_eq!(grant.leases.len(), 4, "four tiles");
    assert_eq!(grant.jobs.len(), 1);
    assert!(grant.leases.iter().all(|lease| lease.attempt == 1));
    let first = grant.leases[0].tile;
    complete(&farm, a, vec![result(first, 1, 7)]);
    complete(&farm, a, vec![result(first, 1, 7)]);
    complete(&farm, a, vec![result(first, 1, 8)]);
    let counters = &farm.counters;
    assert_eq!(counters.duplicate_results.load(Ordering::Relaxed), 1);
    assert_eq!(counters.duplicate_mismatches.load(Ordering::Relaxed), 1);
    let state = farm.lock();
    let job = &state.jobs[&1];
    let tile = job.tiles[first as usize];
    assert_eq!(job.store.compare(&tile, &[7; 48]), Comparison::Same, "the first result stays");
    assert_eq!(job.done, 1);
}

#[tokio::test]
async fn results_for_attempts_never_handed_out_or_of_the_wrong_size_are_refused() {
    let (farm, [a, _], _events) = farm(Duration::from_secs(10)).await;
    let grant = farm.lease(a, 1).unwrap_or_else(|error| panic!("{error}"));
    let tile = grant.leases[0].tile;
    complete(&farm, a, vec![result(tile, 2, 1), result(tile + 1, 1, 1)]);
    let mut short = result(tile, 1, 1);
    short.samples = vec![1; 47].into();
    complete(&farm, a, vec![short]);
    let unknown_job = TileResult { job_id: 9, ..result(tile, 1, 1) };
    complete(&farm, a, vec![unknown_job]);
    assert_eq!(farm.counters.results_rejected.load(Ordering::Relaxed), 4);
    assert_eq!(farm.lock().jobs[&1].done, 0);
    assert!(farm.lease(99, 1).is_err(), "an unknown worker is refused");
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
    complete(&farm, a, vec![result(tile, 1, 5)]);
    assert_eq!(farm.lock().jobs[&1].done, 1);
    let held = vec![LeaseRef { job_id: 1, tile, attempt: 2 }];
    let lost = farm.heartbeat(b, held.clone()).unwrap_or_else(|error| panic!("{error}"));
    assert_eq!(lost, held, "b is told its lease of the finished tile is gone");
    complete(&farm, b, vec![result(tile, 2, 5)]);
    assert_eq!(farm.counters.duplicate_results.load(Ordering::Relaxed), 1);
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
    complete(&farm, a, grant.leases.iter().map(|lease| result(lease.tile, 1, 200)).collect());
    let deadline = Instant::now() + Duration::from_secs(10);
    while farm.status(1).map(|status| status.state()).ok() != Some(farm_proto::pb::JobState::Done) {
        assert!(Instant::now() < deadline, "the job never finished encoding");
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    let (file, _) = farm.result(1).unwrap_or_else(|error| panic!("{error}"));
    assert_eq!(&file[..8], b"\x89PNG\r\n\x1a\n");
    assert_eq!(farm.status(1).map(|status| status.rays).ok(), Some(64));
    assert_eq!(farm.cancel(1).ok(), Some(JobState::Done), "a done job stays done");
    assert!(farm.cancel(2).is_err(), "no job 2");
}
