//! [`TestFarm`]: a coordinator on an ephemeral loopback port, the workers a test adds, and the `farm` client
//! pointed at it. Everything it started dies with it.

use std::io::{BufRead, BufReader};
use std::process::{Command, Output, Stdio};
use std::sync::mpsc;
use std::time::Duration;

use crate::bins::binary;
use crate::process::Process;
use crate::rpc::wait_for;
use crate::temp::TempDir;

/// How long a process may take to start listening or joining on a loaded two-core machine.
const START_TIMEOUT: Duration = Duration::from_secs(30);

/// A coordinator, its workers, and a directory for logs and images.
#[derive(Debug)]
pub struct TestFarm {
    /// The workers, in the order they were added (dropped, and so killed, first).
    workers: Vec<Process>,
    /// The coordinator.
    coordinator: Process,
    /// Its URL, `http://127.0.0.1:PORT`.
    pub url: String,
    /// Logs and images (declared last: removed after the processes are gone).
    pub dir: TempDir,
}

impl TestFarm {
    /// Starts a coordinator on 127.0.0.1 port 0 with the given lease timeout, and reads the bound address from
    /// its first line of stdout.
    pub fn start(name: &str, lease_timeout_ms: u64) -> TestFarm {
        TestFarm::start_with_args(name, lease_timeout_ms, &[])
    }

    /// [`TestFarm::start`] with more `farm-coordinator` flags, e.g. lowered `--max-*` limits.
    pub fn start_with_args(name: &str, lease_timeout_ms: u64, args: &[&str]) -> TestFarm {
        let dir = TempDir::new(name);
        let mut command = Command::new(binary("farm-coordinator"));
        command
            .args(["--listen", "127.0.0.1:0", "--lease-timeout-ms", &lease_timeout_ms.to_string()])
            .args(args)
            .env("RUST_LOG", "info")
            .stdout(Stdio::piped());
        let mut coordinator = Process::spawn("farm-coordinator", command, &dir.join("coordinator.log"));
        let stdout = coordinator.child_mut().stdout.take().unwrap_or_else(|| panic!("no stdout pipe"));
        let (sender, receiver) = mpsc::channel();
        std::thread::spawn(move || {
            let mut line = String::new();
            let _ = BufReader::new(stdout).read_line(&mut line);
            let _ = sender.send(line);
        });
        let line = receiver
            .recv_timeout(START_TIMEOUT)
            .unwrap_or_else(|_| panic!("the coordinator printed no address: {}", coordinator.log()));
        let address = line
            .trim()
            .strip_prefix("farm-coordinator listening on ")
            .unwrap_or_else(|| panic!("unexpected first line {line:?}; log: {}", coordinator.log()))
            .to_owned();
        TestFarm { workers: Vec::new(), coordinator, url: format!("http://{address}"), dir }
    }

    /// Starts a worker with `threads` threads and waits until the coordinator counts it; returns its index.
    pub fn add_worker(&mut self, threads: u32) -> usize {
        let index = self.workers.len();
        let joined = self.joined_workers() + 1;
        let name = format!("worker-{index}");
        let mut command = Command::new(binary("farm-worker"));
        command
            .args(["--coordinator", &self.url, "--threads", &threads.to_string(), "--name", &name])
            .env("RUST_LOG", "info")
            .stdout(Stdio::null());
        self.workers.push(Process::spawn(&name, command, &self.dir.join(&format!("{name}.log"))));
        let _ = self.joined_workers_at_least(joined);
        index
    }

    /// The workers joined now.
    fn joined_workers(&self) -> usize {
        crate::rpc::list(&self.url).workers.len()
    }

    /// Waits until at least `count` workers are joined.
    pub fn joined_workers_at_least(&self, count: usize) -> usize {
        wait_for(&self.url, &format!("{count} workers to join"), START_TIMEOUT, |listing| {
            listing.workers.len() >= count
        })
        .workers
        .len()
    }

    /// A worker the test added.
    pub fn worker(&mut self, index: usize) -> &mut Process {
        &mut self.workers[index]
    }

    /// The coordinator's process id, e.g. to read its memory from /proc.
    pub fn coordinator_pid(&self) -> i32 {
        self.coordinator.pid()
    }

    /// The coordinator's log so far.
    pub fn coordinator_log(&self) -> String {
        self.coordinator.log()
    }

    /// `farm ARGS` against this coordinator, to completion.
    pub fn farm(&self, args: &[&str]) -> Output {
        let mut command = Command::new(binary("farm"));
        command.args(args).env("FARM_COORDINATOR", &self.url).stdin(Stdio::null());
        command.output().unwrap_or_else(|error| panic!("running farm {args:?}: {error}"))
    }

    /// `farm ARGS` against this coordinator, in the background, stdout to `NAME.stdout` in the directory.
    pub fn spawn_farm(&self, name: &str, args: &[&str]) -> Process {
        let stdout = std::fs::File::create(self.dir.join(&format!("{name}.stdout")))
            .unwrap_or_else(|error| panic!("creating {name}.stdout: {error}"));
        let mut command = Command::new(binary("farm"));
        command.args(args).env("FARM_COORDINATOR", &self.url).stdout(Stdio::from(stdout));
        Process::spawn(name, command, &self.dir.join(&format!("{name}.log")))
    }
}

/// Asserts that a `farm` run succeeded, showing its output if not.
pub fn assert_success(output: &Output, what: &str) {
    assert!(
        output.status.success(),
        "{what} failed ({:?})\nstdout: {}\nstderr: {}",
        output.status,
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
}
