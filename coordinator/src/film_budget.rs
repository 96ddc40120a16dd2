//! [`FilmBudget`]: the bytes of image buffers (films, and the whole images encoders take) that all jobs together
//! may hold in memory (`--max-film-bytes`), and where films that do not fit keep their finished tiles instead.
//!
//! A film reserves its whole image's bytes at its first tile, or spills to a file ([`crate::film`]) if the
//! budget has not that much left; the reservation goes when the film's samples do. An encode needs the whole
//! image in memory: a spilled film's image is read back only once the budget has room for it, or, when it has
//! not, once no other such encode runs: films held in memory (a cancelled job's, kept for its partial image)
//! never make an encode wait for ever, and at most one image goes beyond the budget at a time.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Condvar, Mutex, PoisonError};

/// The budget shared by every job's film.
#[derive(Debug)]
pub struct FilmBudget {
    /// The most bytes of image buffers held in memory at once (but see [`FilmBudget::reserve`]).
    limit: u64,
    /// What is reserved now.
    used: Mutex<Usage>,
    /// Woken when bytes are given back, for the encodes that wait for room.
    freed: Condvar,
    /// Where films that do not fit keep their finished tiles.
    spill_dir: PathBuf,
}

/// What a budget has handed out.
#[derive(Debug, Default)]
struct Usage {
    /// Bytes reserved, by films and encodes.
    bytes: u64,
    /// Encodes holding a reservation of their own ([`FilmBudget::reserve`]).
    encodes: usize,
}

/// Bytes of the budget held; given back when dropped.
#[derive(Debug)]
pub struct Reservation {
    /// The budget they are held from.
    budget: Arc<FilmBudget>,
    /// How many.
    bytes: u64,
    /// Whether an encode holds them ([`FilmBudget::reserve`]).
    encode: bool,
}

impl FilmBudget {
    /// A budget of `limit` bytes, spilling into `spill_dir`.
    pub fn new(limit: u64, spill_dir: PathBuf) -> Arc<FilmBudget> {
        Arc::new(FilmBudget { limit, used: Mutex::new(Usage::default()), freed: Condvar::new(), spill_dir })
    }

    /// Where spilled films go.
    pub fn spill_dir(&self) -> &Path {
        &self.spill_dir
    }

    /// The bytes reserved now.
    #[cfg(test)]
    pub fn used(&self) -> u64 {
        self.used.lock().unwrap_or_else(PoisonError::into_inner).bytes
    }

    /// `bytes` of the budget if it has them left, at once; `None` otherwise (the film spills).
    pub fn try_reserve(self: &Arc<Self>, bytes: u64) -> Option<Reservation> {
        let mut used = self.used.lock().unwrap_or_else(PoisonError::into_inner);
        if used.bytes.saturating_add(bytes) > self.limit {
            return None;
        }
        used.bytes += bytes;
        Some(Reservation { budget: Arc::clone(self), bytes, encode: false })
    }

    /// `bytes` of the budget for an encode, waiting (on a blocking thread) until it has them left, or until no
    /// other encode holds a reservation of its own: an image the budget has no room for is let through alone
    /// rather than never.
    pub fn reserve(self: &Arc<Self>, bytes: u64) -> Reservation {
        let mut used = self.used.lock().unwrap_or_else(PoisonError::into_inner);
        while used.encodes > 0 && used.bytes.saturating_add(bytes) > self.limit {
            used = self.freed.wait(used).unwrap_or_else(PoisonError::into_inner);
        }
        used.bytes = used.bytes.saturating_add(bytes);
        used.encodes += 1;
        Reservation { budget: Arc::clone(self), bytes, encode: true }
    }
}

impl Drop for Reservation {
    fn drop(&mut self) {
        let mut used = self.budget.used.lock().unwrap_or_else(PoisonError::into_inner);
        used.bytes = used.bytes.saturating_sub(self.bytes);
        used.encodes -= usize::from(self.encode);
        drop(used);
        self.budget.freed.notify_all();
    }
}

#[cfg(test)]
mod tests {
    use std::time::Duration;

    use super::FilmBudget;

    #[test]
    fn reservations_fit_the_limit_and_come_back_when_dropped() {
        let budget = FilmBudget::new(100, std::env::temp_dir());
        let first = budget.try_reserve(60);
        assert!(first.is_some());
        assert!(budget.try_reserve(50).is_none(), "60 + 50 is over 100");
        let second = budget.try_reserve(40);
        assert_eq!(budget.used(), 100);
        drop((first, second));
        assert_eq!(budget.used(), 0);
    }

    #[test]
    fn an_encode_without_room_waits_for_the_other_encodes_not_for_the_films() {
        let budget = FilmBudget::new(100, std::env::temp_dir());
        let film = budget.try_reserve(90);
        let encode = budget.reserve(50);
        assert_eq!(budget.used(), 140, "the first encode goes through beside a film that fills the budget");
        let waiting = std::thread::spawn({
            let budget = budget.clone();
            move || budget.reserve(500).bytes
        });
        std::thread::sleep(Duration::from_millis(100));
        assert!(!waiting.is_finished(), "it waits while another encode runs");
        drop(encode);
        assert_eq!(waiting.join().ok(), Some(500));
        drop(film);
        assert_eq!(budget.used(), 0);
    }
}
