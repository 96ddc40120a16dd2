//! Which instruction set the traversal's 8-wide box test runs on: chosen once from what the CPU has, or forced
//! (for tests and measurements) with `TILEFARM_SIMD`.
//!
//! Every path runs the same IEEE operations in the same order on each lane (no fused multiply-add, no
//! reciprocal approximation), so every path returns the same hits, bit for bit: the paths differ in speed only,
//! and the tests check that on every path the machine has.

use std::sync::atomic::{AtomicU8, Ordering};

use thiserror::Error;

/// An instruction-set path of the traversal.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SimdPath {
    /// What every x86-64 (or other) CPU runs: the compiler's baseline (SSE2 on x86-64).
    Baseline,
    /// 256-bit AVX2: one instruction for a plane of all 8 children.
    Avx2,
}

/// The environment variable that forces a path: `baseline`, `avx2`, or `auto` (the default: the best the CPU has).
pub const SIMD_VARIABLE: &str = "TILEFARM_SIMD";

/// A path that cannot be used.
#[derive(Debug, Clone, Error, PartialEq, Eq)]
pub enum SimdError {
    #[error("{SIMD_VARIABLE}={0:?} is not a SIMD path (expected auto, baseline or avx2)")]
    Unknown(String),
    #[error("{SIMD_VARIABLE}={0} asks for a SIMD path this CPU does not have (it has: {1})")]
    Unavailable(&'static str, String),
}

/// The process's path: 0 until chosen, then a path's code.
static CHOSEN: AtomicU8 = AtomicU8::new(0);

impl SimdPath {
    /// Every path, fastest last.
    pub const ALL: [SimdPath; 2] = [SimdPath::Baseline, SimdPath::Avx2];

    pub fn name(self) -> &'static str {
        match self {
            SimdPath::Baseline => "baseline",
            SimdPath::Avx2 => "avx2",
        }
    }

    /// Whether this CPU can run the path.
    pub fn is_available(self) -> bool {
        match self {
            SimdPath::Baseline => true,
            #[cfg(target_arch = "x86_64")]
            SimdPath::Avx2 => std::arch::is_x86_feature_detected!("avx2"),
            #[cfg(not(target_arch = "x86_64"))]
            SimdPath::Avx2 => false,
        }
    }

    /// The paths this CPU can run.
    pub fn available() -> Vec<SimdPath> {
        SimdPath::ALL.into_iter().filter(|path| path.is_available()).collect()
    }

    /// The fastest path this CPU can run.
    pub fn best() -> SimdPath {
        SimdPath::ALL.into_iter().rev().find(|path| path.is_available()).unwrap_or(SimdPath::Baseline)
    }

    /// The path `TILEFARM_SIMD` names (the best when it is unset or `auto`), checked against the CPU.
    pub fn from_environment() -> Result<SimdPath, SimdError> {
        match std::env::var(SIMD_VARIABLE) {
            Err(_) => Ok(SimdPath::best()),
            Ok(value) => SimdPath::parse(&value),
        }
    }

    /// `auto`, `baseline` or `avx2`, checked against the CPU.
    pub fn parse(value: &str) -> Result<SimdPath, SimdError> {
        let path = match value {
            "auto" => return Ok(SimdPath::best()),
            "baseline" => SimdPath::Baseline,
            "avx2" => SimdPath::Avx2,
            other => return Err(SimdError::Unknown(other.to_string())),
        };
        if !path.is_available() {
            let names: Vec<&str> = SimdPath::available().into_iter().map(SimdPath::name).collect();
            return Err(SimdError::Unavailable(path.name(), names.join(", ")));
        }
        Ok(path)
    }

    /// Makes `path` the one new ray scratch uses in this process (binaries call it once at start-up with
    /// [`SimdPath::from_environment`]).
    pub fn choose(path: SimdPath) {
        CHOSEN.store(path.code(), Ordering::Relaxed);
    }

    /// The process's path: the chosen one, else the environment's if it is valid, else the best.
    pub fn current() -> SimdPath {
        match CHOSEN.load(Ordering::Relaxed) {
            1 => SimdPath::Baseline,
            2 => SimdPath::Avx2,
            _ => {
                let path = SimdPath::from_environment().unwrap_or(SimdPath::best());
                SimdPath::choose(path);
                path
            }
        }
    }

    fn code(self) -> u8 {
        match self {
            SimdPath::Baseline => 1,
            SimdPath::Avx2 => 2,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_back_and_unknown_ones_are_refused() {
        for path in SimdPath::available() {
            assert_eq!(SimdPath::parse(path.name()), Ok(path));
        }
        assert_eq!(SimdPath::parse("auto"), Ok(SimdPath::best()));
        assert!(matches!(SimdPath::parse("sse9"), Err(SimdError::Unknown(_))));
        assert!(SimdPath::available().contains(&SimdPath::Baseline));
    }
}
