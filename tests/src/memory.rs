//! A started process's memory, read from `/proc`, and an address-space limit put on it afterwards, as a
//! container's memory limit would be.

use std::process::Command;

/// A `/proc/PID/status` field in bytes (`VmRSS`, `VmHWM`: reported in kB).
fn status_bytes(pid: i32, field: &str) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status"))
        .unwrap_or_else(|error| panic!("reading /proc/{pid}/status: {error}"));
    let line = status
        .lines()
        .find_map(|line| line.strip_prefix(field)?.strip_prefix(':'))
        .unwrap_or_else(|| panic!("no {field} in /proc/{pid}/status"));
    let kilobytes: u64 = line.trim().trim_end_matches("kB").trim().parse().unwrap_or_else(|error| {
        panic!("{field} of {pid} is {line:?}: {error}");
    });
    kilobytes * 1024
}

/// The process's resident memory now (`VmRSS`).
pub fn resident_bytes(pid: i32) -> u64 {
    status_bytes(pid, "VmRSS")
}

/// The process's peak resident memory so far (`VmHWM`).
pub fn peak_resident_bytes(pid: i32) -> u64 {
    status_bytes(pid, "VmHWM")
}

/// Limits the running process's address space to `bytes` (`prlimit --as`): an allocation beyond it fails, which
/// Rust turns into an abort, so a process that survives one stayed below it.
pub fn limit_address_space(pid: i32, bytes: u64) {
    let limit = format!("--as={bytes}");
    let output = Command::new("prlimit")
        .args(["--pid", &pid.to_string(), &limit])
        .output()
        .unwrap_or_else(|error| panic!("running prlimit: {error}"));
    assert!(output.status.success(), "prlimit {limit} failed: {}", String::from_utf8_lossy(&output.stderr));
}
