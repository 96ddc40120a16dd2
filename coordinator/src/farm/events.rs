//! [`FarmEvents`]: what the web monitor's event streams hear from the farm as it happens: each tile taken, and
//! that something else changed (a job's state, a worker joining or leaving), for the pages to look again.
//!
//! A broadcast channel of small copyable events: a send costs one short lock while a stream listens, and
//! nothing but a counter read while none does (the usual case, and the one the capacity benchmark measures
//! against). A listener that falls more than [`CAPACITY`] events behind is told it lagged, and looks at the
//! farm afresh instead of replaying; the farm never waits for a listener.

use std::time::{Instant, SystemTime, UNIX_EPOCH};

use tokio::sync::broadcast;

use crate::ids::{JobId, WorkerId};

/// The events a listener may fall behind by before it is told it lagged.
pub const CAPACITY: usize = 4096;

/// One thing that happened.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FarmEvent {
    /// A tile's samples were taken (its first result).
    Tile {
        /// Its job.
        job: JobId,
        /// Its index in the job's grid.
        tile: u32,
        /// The worker that rendered it.
        worker: WorkerId,
        /// When it was taken, for the latency from arrival to the page.
        at: Instant,
        /// The same moment as Unix time in milliseconds, for a client on the same clock to measure the latency.
        unix_ms: f64,
    },
    /// A job changed state, or was changed (priority, pause), or a worker joined or left: look again.
    Changed,
}

/// The farm's side of the channel.
#[derive(Debug)]
pub struct FarmEvents {
    /// The sender every listener subscribes to.
    sender: broadcast::Sender<FarmEvent>,
}

impl Default for FarmEvents {
    fn default() -> FarmEvents {
        FarmEvents { sender: broadcast::channel(CAPACITY).0 }
    }
}

impl FarmEvents {
    /// A new listener, hearing every event from now on.
    pub fn subscribe(&self) -> broadcast::Receiver<FarmEvent> {
        self.sender.subscribe()
    }

    /// Tells the listeners, if any, that `worker`'s result for tile `tile` of job `job` was taken.
    pub fn tile(&self, job: JobId, tile: u32, worker: WorkerId) {
        if self.sender.receiver_count() == 0 {
            return;
        }
        let unix_ms = SystemTime::now().duration_since(UNIX_EPOCH).map_or(0.0, |since| since.as_secs_f64() * 1e3);
        let _ = self.sender.send(FarmEvent::Tile { job, tile, worker, at: Instant::now(), unix_ms });
    }

    /// Tells the listeners, if any, to look again.
    pub fn changed(&self) {
        if self.sender.receiver_count() > 0 {
            let _ = self.sender.send(FarmEvent::Changed);
        }
    }
}
