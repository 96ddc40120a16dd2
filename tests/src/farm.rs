//! [`TestFarm`]: a coordinator on an ephemeral loopback port, the workers a test adds, and the `farm` client
//! pointed at it. Everything it started dies with it.

use std::io::{BufRead, BufReader};
use std::process::{Command, ExitStatus, Output, Stdio};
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
    /// The coordinator's arguments, to restart it the same way.
    coordinator_args: Vec<String>,
    /// Coordinators started so far, to give each its own log.
    coordinators_started: usize,
    /// Logs and images (declared last: removed after the processes are gone).
    pub dir: TempDir,
}

/// A TCP port on 127.0.0.1 that was free a moment ago, for a coordinator that must come back on the same
/// address after a restart.
pub fn free_port() -> u16 {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap_or_else(|error| panic!("binding: {error}"));
    listener.local_addr().unwrap_or_else(|error| panic!("reading the address: {error}")).port()
}

/// Starts `farm-coordinator ARGS`, logging to `log`, and reads the bound address from its first line of stdout.
fn spawn_coordinator(args: &[String], log: &std::path::Path) -> (Process, String) {
    let mut command = Command::new(binary("farm-coordinator"));
    command.args(args).env("RUST_LOG", "info").stdout(Stdio::piped());
    let mut coordinator = Process::spawn("farm-coordinator", command, log);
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
    (coordinator, format!("http://{address}"))
}

impl TestFarm {
    /// Starts a coordinator on 127.0.0.1 port 0 with the given lease timeout, and reads the bound address from
    /// its first line of stdout.
    pub fn start(name: &str, lease_timeout_ms: u64) -> TestFarm {
        TestFarm::start_with(name, lease_timeout_ms, "127.0.0.1:0", &[])
    }

    /// Starts a coordinator listening on `listen` with the given lease timeout and `extra` arguments (such as
    /// `--data-dir`).
    pub fn start_with(name: &str, lease_timeout_ms: u64, listen: &str, extra: &[String]) -> TestFarm {
        let dir = TempDir::new(name);
        let mut args: Vec<String> =
            ["--listen", listen, "--lease-timeout-ms", &lease_timeout_ms.to_string()].map(str::to_owned).into();
        args.extend_from_slice(extra);
        let (coordinator, url) = spawn_coordinator(&args, &dir.join("coordinator.log"));
        TestFarm { workers: Vec::new(), coordinator, url, coordinator_args: args, coordinators_started: 1, dir }
    }

    /// SIGKILL to the coordinator, and waits for it to be gone.
    pub fn kill_coordinator(&mut self) {
        self.coordinator.kill();
    }

    /// SIGTERM to the coordinator; its exit status if it exits within `timeout`.
    pub fn terminate_coordinator(&mut self, timeout: Duration) -> Option<ExitStatus> {
        self.coordinator.signal(libc::SIGTERM);
        self.coordinator.wait_timeout(timeout)
    }

    /// Starts the coordinator again with the same arguments (after it was killed or stopped); it must come
    /// back on the same address, which needs a fixed `listen` port.
    pub fn restart_coordinator(&mut self) {
        self.coordinators_started += 1;
        let log = self.dir.join(&format!("coordinator-{}.log", self.coordinators_started));
        let (coordinator, url) = spawn_coordinator(&self.coordinator_args, &log);
        assert_eq!(url, self.url, "the restarted coordinator listens where the first one did");
        self.coordinator = coordinator;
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
