//! [`FarmCounters`]: what the coordinator counts since it started, for `farm jobs`, the metrics and the tests.

use std::sync::atomic::{AtomicU64, Ordering};

/// Counters updated without the farm's lock.
#[derive(Debug, Default)]
pub struct FarmCounters {
    /// Scenes loaded and prepared.
    pub scenes_prepared: AtomicU64,
    /// Submissions whose scene was prepared already.
    pub scene_cache_hits: AtomicU64,
    /// Scene downloads by workers that ran to the end.
    pub scene_fetches: AtomicU64,
    /// Bytes of prepared scenes sent to workers: what a second job on the same scene must not add to.
    pub scene_bytes_shipped: AtomicU64,
    /// Tiles accepted.
    pub tiles_done: AtomicU64,
    /// Leases taken back from silent or departed workers.
    pub leases_expired: AtomicU64,
    /// Results for tiles already done, byte-identical to the stored ones.
    pub duplicate_results: AtomicU64,
    /// Results for tiles already done that differed from the stored ones: a renderer bug or a broken worker.
    pub duplicate_mismatches: AtomicU64,
    /// Results refused: never-leased attempts, wrong sizes, jobs that are gone.
    pub results_rejected: AtomicU64,
    /// Results for jobs already finished that could no longer be compared (or were cancelled): acknowledged.
    pub late_results: AtomicU64,
    /// Tiles a worker reported it could not render.
    pub tile_failures: AtomicU64,
    /// Leases handed out, first attempts and later ones: with `tiles_done`, how much work was repeated.
    pub tiles_leased: AtomicU64,
    /// Leases a stopping worker gave back unrendered, handed out again at once.
    pub leases_released: AtomicU64,
    /// Rays traced for the accepted tiles, for the metrics' rays per second.
    pub rays: AtomicU64,
    /// Calls refused for a missing or wrong token: a misconfigured worker, or someone probing.
    pub calls_unauthenticated: AtomicU64,
    /// Uploads refused because the uploads in progress held the budget (`--upload-budget-bytes`).
    pub uploads_refused_budget: AtomicU64,
    /// Uploads dropped because they sent nothing for `--upload-idle-timeout-ms`: stalled clients.
    pub uploads_idle_dropped: AtomicU64,
    /// Leases taken back at `--max-lease-age-ms` from a worker that kept heartbeating: a hung render thread.
    pub leases_aged_out: AtomicU64,
    /// Worker calls refused for naming a worker id without its session: another connection in its name.
    pub calls_wrong_session: AtomicU64,
    /// Jobs failed because a worker found their prepared scene, as served, bad.
    pub bad_scenes: AtomicU64,
    /// Tile results a worker was told to keep and send again because the job store could not be written.
    pub results_held: AtomicU64,
}

impl FarmCounters {
    /// Adds one to a counter.
    pub fn bump(counter: &AtomicU64) {
        counter.fetch_add(1, Ordering::Relaxed);
    }

    /// Adds `amount` to a counter.
    pub fn add(counter: &AtomicU64, amount: u64) {
        counter.fetch_add(amount, Ordering::Relaxed);
    }

    /// A counter's value now.
    pub fn read(counter: &AtomicU64) -> u64 {
        counter.load(Ordering::Relaxed)
    }
}
