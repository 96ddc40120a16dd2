//! [`TestFarm`]: a coordinator on an ephemeral loopback port, the workers a test adds, and the `farm` client
//! pointed at it, optionally with a token and TLS ([`Security`]). Everything it started dies with it.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, ExitStatus, Output, Stdio};
use std::sync::mpsc;
use std::time::Duration;

use farm_proto::dial::{Dial, Token};
use farm_proto::pb::ListJobsResponse;

use crate::bins::binary;
use crate::process::Process;
use crate::rpc::{list_with, wait_for_with};
use crate::scenes::quick_scene;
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
    /// Its URL, `http://127.0.0.1:PORT` (`https://` with TLS).
    pub url: String,
    /// The token and TLS it was started with, which the workers and clients of the farm use too.
    pub security: Security,
    /// The metrics URL, `http://127.0.0.1:PORT/metrics`, when started with `--metrics`.
    pub metrics_url: Option<String>,
    /// The web monitor's URL, `http://127.0.0.1:PORT/` (`https://` with TLS), when started with `--web-listen`.
    pub web_url: Option<String>,
    /// The coordinator's arguments, to restart it the same way.
    coordinator_args: Vec<String>,
    /// Coordinators started so far, to give each its own log.
    coordinators_started: usize,
    /// Logs and images (declared last: removed after the processes are gone).
    pub dir: TempDir,
}

/// How a test farm is secured; the default is neither token nor TLS.
#[derive(Debug, Clone, Default)]
pub struct Security {
    /// The shared token the coordinator requires, given to its workers and clients.
    pub token: Option<String>,
    /// The coordinator's TLS certificate and key, and the CA its workers and clients trust.
    pub tls: Option<TlsFiles>,
}

/// PEM files for a TLS coordinator.
#[derive(Debug, Clone)]
pub struct TlsFiles {
    /// The coordinator's certificate chain.
    pub cert: PathBuf,
    /// Its private key.
    pub key: PathBuf,
    /// The CA that signed it.
    pub ca: PathBuf,
}

/// A TCP port on 127.0.0.1 that was free a moment ago, for a coordinator that must come back on the same
/// address after a restart.
pub fn free_port() -> u16 {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap_or_else(|error| panic!("binding: {error}"));
    listener.local_addr().unwrap_or_else(|error| panic!("reading the address: {error}")).port()
}

/// A started coordinator, its address, and its metrics and web monitor URLs when asked for.
type Spawned = (Process, String, Option<String>, Option<String>);

/// Starts `farm-coordinator ARGS`, logging to `log`; returns it with the address from its first line of stdout
/// and, when `ARGS` has `--metrics`, the metrics URL from its second, and with `--web-listen` the web monitor's
/// URL from the next.
fn spawn_coordinator(args: &[String], log: &std::path::Path) -> Spawned {
    let mut command = Command::new(binary("farm-coordinator"));
    command
        .args(args)
        .env("RUST_LOG", "info")
        .env_remove("FARM_TOKEN")
        .env_remove("FARM_TLS_CA")
        .stdout(Stdio::piped());
    let mut coordinator = Process::spawn("farm-coordinator", command, log);
    let stdout = coordinator.child_mut().stdout.take().unwrap_or_else(|| panic!("no stdout pipe"));
    let (sender, receiver) = mpsc::channel();
    // Every line is passed on, and the pipe read to its end, so a late line never meets a closed pipe.
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines() {
            let Ok(line) = line else { return };
            let _ = sender.send(line);
        }
    });
    let next_line = |what: &str| {
        receiver
            .recv_timeout(START_TIMEOUT)
            .unwrap_or_else(|_| panic!("the coordinator printed no {what}: {}", coordinator.log()))
    };
    let line = next_line("address");
    let address = line
        .trim()
        .strip_prefix("farm-coordinator listening on ")
        .unwrap_or_else(|| panic!("unexpected first line {line:?}"))
        .to_owned();
    let metrics_url = args.iter().any(|arg| arg == "--metrics").then(|| {
        let line = next_line("metrics address");
        line.trim()
            .strip_prefix("farm-coordinator metrics on ")
            .unwrap_or_else(|| panic!("unexpected second line {line:?}"))
            .to_owned()
    });
    let web_url = args.iter().any(|arg| arg == "--web-listen").then(|| {
        let line = next_line("web monitor address");
        line.trim()
            .strip_prefix("farm-coordinator web monitor on ")
            .unwrap_or_else(|| panic!("unexpected web monitor line {line:?}"))
            .to_owned()
    });
    (coordinator, address, metrics_url, web_url)
}

impl TestFarm {
    /// Starts a coordinator on 127.0.0.1 port 0 with the given lease timeout, and reads the bound address from
    /// its first line of stdout.
    pub fn start(name: &str, lease_timeout_ms: u64) -> TestFarm {
        TestFarm::start_with(name, lease_timeout_ms, Security::default(), &[])
    }

    /// [`TestFarm::start`] with a token and TLS, and more coordinator arguments; `--metrics 127.0.0.1:0`
    /// among them fills [`TestFarm::metrics_url`].
    pub fn start_with(name: &str, lease_timeout_ms: u64, security: Security, args: &[&str]) -> TestFarm {
        TestFarm::start_on(name, lease_timeout_ms, "127.0.0.1:0", security, args)
    }

    /// [`TestFarm::start`] with more `farm-coordinator` flags, e.g. lowered `--max-*` limits.
    pub fn start_with_args(name: &str, lease_timeout_ms: u64, args: &[&str]) -> TestFarm {
        TestFarm::start_with(name, lease_timeout_ms, Security::default(), args)
    }

    /// A coordinator with its job store in `data` (`--data-dir`), on a fixed free port so that
    /// [`TestFarm::restart_coordinator`] brings it back on the same address, and two one-thread workers: the
    /// set-up of every crash-safety test.
    pub fn start_durable(name: &str, data: &Path) -> TestFarm {
        let listen = format!("127.0.0.1:{}", free_port());
        let data_dir = data.display().to_string();
        let mut farm = TestFarm::start_on(name, 10_000, &listen, Security::default(), &["--data-dir", &data_dir]);
        farm.add_worker(1);
        farm.add_worker(1);
        farm
    }

    /// [`TestFarm::start_with`] listening on `listen`: a fixed port for a coordinator that must come back on the
    /// same address after a restart (with `--data-dir` among `args`).
    pub fn start_on(name: &str, lease_timeout_ms: u64, listen: &str, security: Security, args: &[&str]) -> TestFarm {
        let dir = TempDir::new(name);
        let mut coordinator_args: Vec<String> =
            ["--listen", listen, "--lease-timeout-ms", &lease_timeout_ms.to_string()].map(str::to_owned).into();
        coordinator_args.extend(args.iter().map(|arg| (*arg).to_owned()));
        if let Some(token) = &security.token {
            coordinator_args.extend(["--token".to_owned(), token.clone()]);
        }
        if let Some(tls) = &security.tls {
            coordinator_args.extend(["--tls-cert".to_owned(), tls.cert.display().to_string()]);
            coordinator_args.extend(["--tls-key".to_owned(), tls.key.display().to_string()]);
        }
        let (coordinator, address, metrics_url, web_url) =
            spawn_coordinator(&coordinator_args, &dir.join("coordinator.log"));
        let scheme = if security.tls.is_some() { "https" } else { "http" };
        let url = format!("{scheme}://{address}");
        TestFarm {
            workers: Vec::new(),
            coordinator,
            url,
            security,
            metrics_url,
            web_url,
            coordinator_args,
            coordinators_started: 1,
            dir,
        }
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
        let (coordinator, address, _, web_url) = spawn_coordinator(&self.coordinator_args, &log);
        self.web_url = web_url;
        let scheme = if self.security.tls.is_some() { "https" } else { "http" };
        assert_eq!(
            format!("{scheme}://{address}"),
            self.url,
            "the restarted coordinator listens where the first one did"
        );
        self.coordinator = coordinator;
    }

    /// How a client reaches this farm's coordinator: its URL, token and CA.
    pub fn dial(&self) -> Dial {
        let token = self
            .security
            .token
            .as_deref()
            .map(|token| Token::new(token).unwrap_or_else(|error| panic!("the test's token: {error}")));
        let tls_ca =
            self.security.tls.as_ref().map(|tls| {
                std::fs::read(&tls.ca).unwrap_or_else(|error| panic!("reading {}: {error}", tls.ca.display()))
            });
        Dial { url: self.url.clone(), token, tls_ca }
    }

    /// The coordinator's jobs, workers and counters.
    pub fn list(&self) -> ListJobsResponse {
        list_with(&self.dial())
    }

    /// Polls the coordinator's listing until `condition` holds; panics with `what` after `timeout`.
    pub fn wait_for(
        &self,
        what: &str,
        timeout: Duration,
        condition: impl Fn(&ListJobsResponse) -> bool,
    ) -> ListJobsResponse {
        wait_for_with(&self.dial(), what, timeout, condition)
    }

    /// The arguments that give a worker or a `farm` farm command this farm's token and CA.
    fn security_args(&self) -> Vec<String> {
        let mut args = Vec::new();
        if let Some(token) = &self.security.token {
            args.extend(["--token".to_owned(), token.clone()]);
        }
        if let Some(tls) = &self.security.tls {
            args.extend(["--tls-ca".to_owned(), tls.ca.display().to_string()]);
        }
        args
    }

    /// Starts a worker with `threads` threads and waits until the coordinator counts it; returns its index.
    pub fn add_worker(&mut self, threads: u32) -> usize {
        let index = self.workers.len();
        let joined = self.joined_workers() + 1;
        let name = format!("worker-{index}");
        let command = self.worker_command(&["--threads", &threads.to_string(), "--name", &name]);
        self.workers.push(Process::spawn(&name, command, &self.dir.join(&format!("{name}.log"))));
        let _ = self.joined_workers_at_least(joined);
        index
    }

    /// A `farm-worker` command for this farm (its URL, token and CA) with `args`, not started.
    pub fn worker_command(&self, args: &[&str]) -> Command {
        let mut command = Command::new(binary("farm-worker"));
        command
            .args(["--coordinator", &self.url])
            .args(self.security_args())
            .args(args)
            .env("RUST_LOG", "info")
            .env_remove("FARM_TOKEN")
            .env_remove("FARM_TLS_CA")
            .stdout(Stdio::null());
        command
    }

    /// The workers joined now.
    fn joined_workers(&self) -> usize {
        self.list().workers.len()
    }

    /// Waits until at least `count` workers are joined.
    pub fn joined_workers_at_least(&self, count: usize) -> usize {
        self.wait_for(&format!("{count} workers to join"), START_TIMEOUT, |listing| listing.workers.len() >= count)
            .workers
            .len()
    }

    /// A worker the test added.
    pub fn worker(&mut self, index: usize) -> &mut Process {
        &mut self.workers[index]
    }

    /// The coordinator's process, e.g. to signal it.
    pub fn coordinator_process(&mut self) -> &mut Process {
        &mut self.coordinator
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
        let mut command = self.farm_command(args);
        command.stdin(Stdio::null());
        command.output().unwrap_or_else(|error| panic!("running farm {args:?}: {error}"))
    }

    /// A `farm ARGS` command against this coordinator, not started: `FARM_COORDINATOR` set, and for a farm
    /// command (`submit`, `jobs`, ...) this farm's token and CA after `ARGS`.
    pub fn farm_command(&self, args: &[&str]) -> Command {
        let mut command = Command::new(binary("farm"));
        command.args(args).env("FARM_COORDINATOR", &self.url).env_remove("FARM_TOKEN").env_remove("FARM_TLS_CA");
        let farm_commands = ["submit", "jobs", "watch", "fetch", "cancel", "delete", "priority", "pause", "resume"];
        if args.first().is_some_and(|command| farm_commands.contains(command)) {
            command.args(self.security_args());
        }
        command
    }

    /// `farm submit` of the quick scene with `--detach -o OUTPUT ARGS`: the job's id.
    pub fn submit_detached(&self, output: &Path, args: &[&str]) -> u64 {
        let scene = quick_scene().display().to_string();
        let output = output.display().to_string();
        let mut submit = vec!["submit", scene.as_str(), "--detach", "-o", output.as_str()];
        submit.extend_from_slice(args);
        let submitted = self.farm(&submit);
        assert_success(&submitted, "farm submit --detach");
        let reference = String::from_utf8_lossy(&submitted.stdout).trim().to_owned();
        let id = reference.split('@').next().unwrap_or_default();
        id.parse().unwrap_or_else(|error| panic!("farm submit printed {reference:?}: {error}"))
    }

    /// `farm ARGS` against this coordinator, in the background, stdout to `NAME.stdout` in the directory.
    pub fn spawn_farm(&self, name: &str, args: &[&str]) -> Process {
        let stdout = std::fs::File::create(self.dir.join(&format!("{name}.stdout")))
            .unwrap_or_else(|error| panic!("creating {name}.stdout: {error}"));
        let mut command = self.farm_command(args);
        command.stdout(Stdio::from(stdout));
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
