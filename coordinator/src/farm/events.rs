//! [`FarmEvents`]: what the web monitor's event streams hear from the farm as it happens: each tile taken, and
//! that something else changed (a job's state, a worker joining or leaving), for the pages to look again.
//!
//! Tiles, the many events, are not sent to anyone: while a listener is registered ([`FarmEvents::listen_tiles`],
//! the web monitor's fan-out, which exists only while an event stream of a job is open) the farm appends each
//! [`Farm::complete`](super::Farm::complete) call's taken tiles to a bounded buffer, after the farm's lock is let
//! go, under one short lock of its own, and wakes nobody: the listener takes the whole buffer on its own clock
//! ([`FarmEvents::take_tiles`]). While none is registered (the usual case, and the capacity benchmark's
//! baseline) a tile costs the farm one counter read. Changes are rare and go on a broadcast channel; a listener
//! that falls more than [`CAPACITY`] changes behind, or a buffer that fills before it is taken, is told it
//! lagged and looks at the farm afresh instead of replaying; the farm never waits for a listener.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{SystemTime, UNIX_EPOCH};

use tokio::sync::broadcast;

use crate::ids::{JobId, WorkerId};

/// The changes a listener may fall behind by before it is told it lagged.
pub const CAPACITY: usize = 256;
/// The most taken tiles buffered for the tile listener between two takes (about 1.5 MiB; a second of the
/// fastest farm measured here, 54,000 tiles/s, while the listener takes them every 100 ms): beyond it tiles are
/// counted as skipped, not kept.
pub const MAX_PENDING_TILES: usize = 65_536;

/// One thing that happened, other than a tile.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FarmEvent {
    /// A job changed state, or was changed (priority, pause), or a worker joined or left: look again.
    Changed,
}

/// A tile's samples were taken (its first result).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TileTaken {
    /// Its job.
    pub job: JobId,
    /// Its index in the job's grid.
    pub tile: u32,
    /// The worker that rendered it.
    pub worker: WorkerId,
    /// When it was taken as Unix time in milliseconds, for a client on the same clock to measure the latency
    /// from arrival to the page.
    pub unix_ms: f64,
}

/// The tiles taken since the listener last looked.
#[derive(Debug, Default)]
struct PendingTiles {
    /// In the order they were taken, at most [`MAX_PENDING_TILES`].
    tiles: Vec<TileTaken>,
    /// Tiles that did not fit, so the listener can say its streams skipped some.
    skipped: u64,
}

/// The farm's side of the events.
#[derive(Debug)]
pub struct FarmEvents {
    /// The sender of changes every listener subscribes to.
    sender: broadcast::Sender<FarmEvent>,
    /// Registered tile listeners ([`TileListener`]s alive): 0 means tiles are not buffered at all.
    tile_listeners: AtomicUsize,
    /// Tiles taken and not yet taken by the listener. A plain mutex: held for a push of a few tiles or a swap.
    pending: Mutex<PendingTiles>,
}

impl Default for FarmEvents {
    fn default() -> FarmEvents {
        FarmEvents {
            sender: broadcast::channel(CAPACITY).0,
            tile_listeners: AtomicUsize::new(0),
            pending: Mutex::new(PendingTiles::default()),
        }
    }
}

/// A registration for the farm's tiles: while one is alive, taken tiles are buffered for
/// [`FarmEvents::take_tiles`].
#[derive(Debug)]
pub struct TileListener {
    /// The events it registered with, to unregister from when dropped.
    events: Arc<FarmEvents>,
}

impl Drop for TileListener {
    fn drop(&mut self) {
        if self.events.tile_listeners.fetch_sub(1, Ordering::AcqRel) == 1 {
            // The last one: what was buffered for it would only be stale for the next.
            *self.events.lock_pending() = PendingTiles::default();
        }
    }
}

impl FarmEvents {
    /// A new listener of changes, hearing every change from now on.
    pub fn subscribe(&self) -> broadcast::Receiver<FarmEvent> {
        self.sender.subscribe()
    }

    /// Registers a tile listener: tiles are buffered from now on, until it is dropped.
    pub fn listen_tiles(self: &Arc<Self>) -> TileListener {
        self.tile_listeners.fetch_add(1, Ordering::AcqRel);
        TileListener { events: Arc::clone(self) }
    }

    /// Whether anyone listens for tiles: the one thing the farm reads per tile while no one does.
    pub fn tiles_wanted(&self) -> bool {
        self.tile_listeners.load(Ordering::Relaxed) > 0
    }

    /// Tells the tile listener, if any, that these tiles (job, tile, worker) were taken, now. Called with the
    /// farm's lock let go, once per call of a worker.
    pub fn tiles(&self, taken: &[(JobId, u32, WorkerId)]) {
        if taken.is_empty() || !self.tiles_wanted() {
            return;
        }
        let unix_ms = SystemTime::now().duration_since(UNIX_EPOCH).map_or(0.0, |since| since.as_secs_f64() * 1e3);
        let mut pending = self.lock_pending();
        let room = MAX_PENDING_TILES.saturating_sub(pending.tiles.len());
        let kept = taken.len().min(room);
        pending.tiles.extend(taken[..kept].iter().map(|&(job, tile, worker)| TileTaken { job, tile, worker, unix_ms }));
        pending.skipped += (taken.len() - kept) as u64;
    }

    /// Moves the tiles taken since the last call into `into` (emptied first, its allocation swapped with the
    /// buffer's so neither side allocates in the steady state); returns how many were skipped since.
    pub fn take_tiles(&self, into: &mut Vec<TileTaken>) -> u64 {
        into.clear();
        let mut pending = self.lock_pending();
        std::mem::swap(&mut pending.tiles, into);
        std::mem::take(&mut pending.skipped)
    }

    /// Tells the listeners, if any, to look again.
    pub fn changed(&self) {
        if self.sender.receiver_count() > 0 {
            let _ = self.sender.send(FarmEvent::Changed);
        }
    }

    /// The buffer; a panic while it was held left nothing half-done worth refusing the lock for.
    fn lock_pending(&self) -> std::sync::MutexGuard<'_, PendingTiles> {
        self.pending.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use super::{FarmEvents, MAX_PENDING_TILES};

    #[test]
    fn tiles_are_buffered_only_while_listened_for_and_bounded() {
        let events = Arc::new(FarmEvents::default());
        let mut taken = Vec::new();
        events.tiles(&[(1, 0, 7)]);
        assert!(!events.tiles_wanted());
        let listener = events.listen_tiles();
        assert_eq!(events.take_tiles(&mut taken), 0);
        assert!(taken.is_empty(), "nothing was buffered before the listener");
        events.tiles(&[(1, 1, 7), (2, 5, 8)]);
        assert_eq!(events.take_tiles(&mut taken), 0);
        assert_eq!(
            taken.iter().map(|tile| (tile.job, tile.tile, tile.worker)).collect::<Vec<_>>(),
            [(1, 1, 7), (2, 5, 8)]
        );
        let many: Vec<_> = (0..MAX_PENDING_TILES as u32 + 10).map(|tile| (1, tile, 7)).collect();
        events.tiles(&many);
        assert_eq!(events.take_tiles(&mut taken), 10);
        assert_eq!(taken.len(), MAX_PENDING_TILES);
        events.tiles(&[(1, 1, 7)]);
        drop(listener);
        assert!(!events.tiles_wanted());
        let _again = events.listen_tiles();
        assert_eq!(events.take_tiles(&mut taken), 0);
        assert!(taken.is_empty(), "the last listener's tiles went with it");
    }
}
