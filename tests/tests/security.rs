//! Security and operations end to end (issue 6): the shared token on both services, TLS, the health checks,
//! keepalive, the workers' graceful stop, the coordinator's SIGTERM and the Prometheus metrics. Real processes
//! on 127.0.0.1 ephemeral ports; every image must be `farm render`'s, byte for byte.

use std::collections::HashMap;
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use farm_proto::dial::{Dial, Token};
use farm_proto::pb::farm_client::FarmClient;
use farm_proto::pb::worker_client::WorkerClient;
use farm_proto::pb::{JoinRequest, LeaseRequest, ListJobsRequest};
use farm_tests::bins::binary;
use farm_tests::farm::{assert_success, Security, TestFarm};
use farm_tests::metrics::{get, scrape};
use farm_tests::process::Process;
use farm_tests::rpc::block_on;
use farm_tests::scenes::{quick_scene, reference_png};
use farm_tests::temp::TempDir;
use farm_tests::tls::make_certificates;
use tonic::Code;

/// Long enough for any of these jobs on a loaded two-core machine.
const JOB_TIMEOUT: Duration = Duration::from_secs(120);
/// The farm's token in these tests.
const TOKEN: &str = "farm-token-7f3a9c";
/// A wrong token, which must never show in a log.
const WRONG_TOKEN: &str = "intruder-token-51d2e8";
/// A job long enough to interrupt: 300 tiles of the quick scene at 16 samples per pixel.
const LONG_JOB: [&str; 8] = ["--width", "320", "--height", "240", "--spp", "16", "--tile", "16"];

fn with_token() -> Security {
    Security { token: Some(TOKEN.to_owned()), tls: None }
}

fn read(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|error| panic!("reading {}: {error}", path.display()))
}

/// Asserts two PNG files are the same bytes, without printing megabytes when they are not.
fn assert_same_png(farm_png: &[u8], reference: &[u8], what: &str) {
    assert!(!reference.is_empty(), "{what}: empty reference");
    assert!(farm_png == reference, "{what}: the farm's PNG ({} bytes) differs from farm render's", farm_png.len());
}

/// `submit SCENE -o OUT ARGS` as owned strings.
fn submit_args(scene: Option<&Path>, output: &Path, args: &[&str]) -> Vec<String> {
    let mut all = vec!["submit".to_owned()];
    all.extend(scene.map(|scene| scene.display().to_string()));
    all.extend(["-o".to_owned(), output.display().to_string()]);
    all.extend(args.iter().map(|arg| (*arg).to_owned()));
    all
}

fn strs(args: &[String]) -> Vec<&str> {
    args.iter().map(String::as_str).collect()
}

/// Job 1's tiles done and total.
fn progress(farm: &TestFarm) -> (u32, u32) {
    let listing = farm.list();
    listing.jobs.iter().find(|job| job.job_id == 1).map_or((0, 1), |job| (job.tiles_done, job.tiles_total))
}

/// A failed run: exit status 1 and exactly one line on stderr that starts with `prefix` and mentions `mention`.
fn assert_one_line_failure(output: &Output, prefix: &str, mention: &str) {
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(1), "stderr: {stderr}");
    assert_eq!(stderr.lines().count(), 1, "one line: {stderr:?}");
    assert!(stderr.starts_with(prefix), "{stderr:?}");
    assert!(stderr.contains(mention), "{stderr:?} should mention {mention:?}");
}

/// A metric's value (0 if absent).
fn metric(samples: &HashMap<String, f64>, name: &str) -> f64 {
    samples.get(name).copied().unwrap_or(0.0)
}

#[test]
fn calls_without_or_with_a_wrong_token_are_unauthenticated_on_both_services() {
    let farm = TestFarm::start_with("auth", 10_000, with_token(), &["--metrics", "127.0.0.1:0"]);
    for token in [None, Some(WRONG_TOKEN)] {
        let dial = Dial { url: farm.url.clone(), token: token.map(|text| Token::new(text).unwrap()), tls_ca: None };
        let (farm_call, worker_join, worker_lease) = block_on(async {
            let channel = dial.connect().await.unwrap_or_else(|error| panic!("{error}"));
            let farm_call = FarmClient::new(channel.clone()).list_jobs(ListJobsRequest::default()).await.map(|_| ());
            let mut worker = WorkerClient::new(channel);
            let join = JoinRequest { name: "intruder".into(), ..JoinRequest::default() };
            let worker_join = worker.join(join).await.map(|_| ());
            let worker_lease =
                worker.lease(LeaseRequest { worker_id: 1, want: 1, ..LeaseRequest::default() }).await.map(|_| ());
            (farm_call, worker_join, worker_lease)
        });
        for (call, outcome) in
            [("Farm.ListJobs", farm_call), ("Worker.Join", worker_join), ("Worker.Lease", worker_lease)]
        {
            let status = outcome.err().unwrap_or_else(|| panic!("{call} with token {token:?} was let in"));
            assert_eq!(status.code(), Code::Unauthenticated, "{call} with token {token:?}: {status:?}");
        }
    }
    // The right token is let in; the health service needs none (a container's health check has no token).
    assert!(farm.list().workers.is_empty());
    let healthy = Command::new(binary("farm-coordinator")).args(["healthcheck", &farm.url]).output();
    let healthy = healthy.unwrap_or_else(|error| panic!("running healthcheck: {error}"));
    assert_success(&healthy, "farm-coordinator healthcheck");
    let samples = scrape(farm.metrics_url.as_deref().unwrap_or_default());
    assert_eq!(metric(&samples, "tilefarm_calls_unauthenticated_total"), 6.0, "six calls refused");
    let log = farm.coordinator_log();
    assert!(log.contains("call refused: unauthenticated"), "the refusals are logged: {log}");
    // Six refusals within the rate limit's interval make one line, with the first one's reason.
    assert_eq!(log.matches("call refused: unauthenticated").count(), 1, "one line for six refusals: {log}");
    assert!(log.contains("no token"), "with its reason: {log}");
    assert!(!log.contains(WRONG_TOKEN), "the wrong token is in the log: {log}");
    assert!(!log.contains(TOKEN), "the token is in the log: {log}");
}

#[test]
fn a_worker_with_a_wrong_token_exits_at_once_with_one_clear_line() {
    let farm = TestFarm::start_with("worker-token", 10_000, with_token(), &[]);
    let mut command = Command::new(binary("farm-worker"));
    command.args(["--coordinator", &farm.url, "--token", WRONG_TOKEN, "--threads", "1"]).env("RUST_LOG", "info");
    command.env_remove("FARM_TOKEN").stdout(Stdio::null());
    let started = Instant::now();
    let mut worker = Process::spawn("farm-worker", command, &farm.dir.join("worker.log"));
    let status = worker.wait_timeout(Duration::from_secs(20)).unwrap_or_else(|| panic!("the worker kept trying"));
    let took = started.elapsed();
    assert_eq!(status.code(), Some(1), "exit status: {status:?}");
    assert!(took < Duration::from_secs(10), "it took {took:?} to give up");
    let log = worker.log();
    let last = log.lines().last().unwrap_or_default();
    assert!(last.starts_with("farm-worker: ") && last.contains("token"), "the last line says why: {log}");
    assert!(!log.contains("reconnecting"), "a refused token is not retried: {log}");
    // A missing token is refused the same way.
    let mut command = Command::new(binary("farm-worker"));
    command.args(["--coordinator", &farm.url, "--threads", "1"]).env_remove("FARM_TOKEN").stdout(Stdio::null());
    let mut worker = Process::spawn("farm-worker-no-token", command, &farm.dir.join("worker-no-token.log"));
    let status = worker.wait_timeout(Duration::from_secs(20)).unwrap_or_else(|| panic!("the worker kept trying"));
    assert_eq!(status.code(), Some(1), "{}", worker.log());
    assert!(worker.log().contains("FARM_TOKEN"), "it says how to give one: {}", worker.log());
}

#[test]
fn farm_commands_with_a_wrong_or_missing_token_fail_at_once_with_one_line() {
    let farm = TestFarm::start_with("client-token", 10_000, with_token(), &[]);
    let output_path = farm.dir.join("never.png");
    let mut submit = Command::new(binary("farm"));
    submit.args(strs(&submit_args(Some(quick_scene()), &output_path, &[])));
    submit.args(["--coordinator", &farm.url, "--token", WRONG_TOKEN]).env_remove("FARM_TOKEN");
    let started = Instant::now();
    let output = submit.output().unwrap_or_else(|error| panic!("running farm submit: {error}"));
    assert!(started.elapsed() < Duration::from_secs(10), "farm submit took {:?}", started.elapsed());
    assert_one_line_failure(&output, "farm: ", "token");
    assert!(!String::from_utf8_lossy(&output.stderr).contains(WRONG_TOKEN), "the token is not echoed");
    assert!(!output_path.exists());
    // Without a token the message says how to give one; FARM_TOKEN from the environment is used.
    let mut jobs = Command::new(binary("farm"));
    jobs.args(["jobs", "--coordinator", &farm.url]).env_remove("FARM_TOKEN");
    let output = jobs.output().unwrap_or_else(|error| panic!("running farm jobs: {error}"));
    assert_one_line_failure(&output, "farm: ", "FARM_TOKEN");
    let mut jobs = Command::new(binary("farm"));
    jobs.args(["jobs", "--coordinator", &farm.url]).env("FARM_TOKEN", TOKEN);
    assert_success(&jobs.output().unwrap_or_else(|error| panic!("running farm jobs: {error}")), "FARM_TOKEN");
    // And from a file, trailing newline and all.
    let token_file = farm.dir.join("token");
    std::fs::write(&token_file, format!("{TOKEN}\n")).unwrap_or_else(|error| panic!("{error}"));
    let mut jobs = Command::new(binary("farm"));
    jobs.args(["jobs", "--coordinator", &farm.url, "--token-file"]).arg(&token_file).env_remove("FARM_TOKEN");
    assert_success(&jobs.output().unwrap_or_else(|error| panic!("running farm jobs: {error}")), "--token-file");
}

#[test]
fn a_non_loopback_listen_needs_a_token_or_insecure() {
    let refused = Command::new(binary("farm-coordinator"))
        .args(["--listen", "0.0.0.0:0"])
        .env_remove("FARM_TOKEN")
        .output()
        .unwrap_or_else(|error| panic!("running farm-coordinator: {error}"));
    assert_one_line_failure(&refused, "farm-coordinator: ", "without a token");
    assert!(refused.stdout.is_empty(), "it never said it listens");
    for extra in [["--insecure", ""], ["--token", TOKEN]] {
        let dir = TempDir::new(&format!("listen{}", extra[0]));
        let mut command = Command::new(binary("farm-coordinator"));
        command.args(["--listen", "0.0.0.0:0"]).args(extra.iter().filter(|arg| !arg.is_empty()));
        command.env_remove("FARM_TOKEN").stdout(Stdio::piped());
        let mut coordinator = Process::spawn("farm-coordinator", command, &dir.join("coordinator.log"));
        let stdout = coordinator.child_mut().stdout.take().unwrap_or_else(|| panic!("no stdout"));
        let mut line = String::new();
        let _ = std::io::BufRead::read_line(&mut std::io::BufReader::new(stdout), &mut line);
        assert!(
            line.starts_with("farm-coordinator listening on 0.0.0.0:"),
            "{extra:?}: {line:?} {}",
            coordinator.log()
        );
    }
}

#[test]
fn a_job_with_the_right_token_renders_the_same_bytes_and_the_metrics_move() {
    let mut farm = TestFarm::start_with("token-job", 10_000, with_token(), &["--metrics", "127.0.0.1:0"]);
    let metrics_url = farm.metrics_url.clone().unwrap_or_default();
    let before = scrape(&metrics_url);
    assert_eq!(metric(&before, "tilefarm_tiles_done_total"), 0.0);
    assert_eq!(metric(&before, "tilefarm_jobs{state=\"done\"}"), 0.0);
    farm.add_worker(1);
    farm.add_worker(1);
    assert_eq!(metric(&scrape(&metrics_url), "tilefarm_workers_connected"), 2.0);
    let output = farm.dir.join("token.png");
    // Four times the long job's samples, so the scrape below falls well inside it.
    let job = ["--width", "320", "--height", "240", "--spp", "64", "--tile", "16"];
    let mut submit = farm.spawn_farm("submit", &strs(&submit_args(Some(quick_scene()), &output, &job)));
    farm.wait_for("a tenth of the tiles", JOB_TIMEOUT, |listing| {
        listing.jobs.first().is_some_and(|job| job.tiles_done * 10 >= job.tiles_total)
    });
    // The ray counter is sampled every second: wait for a sample taken inside the job.
    std::thread::sleep(Duration::from_millis(1_100));
    let during = scrape(&metrics_url);
    let status = submit.wait_timeout(JOB_TIMEOUT).unwrap_or_else(|| panic!("farm submit did not finish"));
    assert!(status.success(), "farm submit: {status:?}\n{}", submit.log());
    assert_same_png(&read(&output), &reference_png(Some(quick_scene()), &job), "with the token");
    let after = scrape(&metrics_url);
    let tiles = f64::from(progress(&farm).1);
    assert!(metric(&during, "tilefarm_jobs{state=\"running\"}") == 1.0, "{during:?}");
    assert!(metric(&during, "tilefarm_tiles_done_total") > 0.0, "{during:?}");
    assert!(metric(&during, "tilefarm_tiles_done_total") < tiles, "{during:?}");
    assert!(metric(&during, "tilefarm_leases_active") > 0.0, "{during:?}");
    assert!(metric(&during, "tilefarm_rays_per_second") > 0.0, "{during:?}");
    assert_eq!(metric(&after, "tilefarm_jobs{state=\"done\"}"), 1.0, "{after:?}");
    assert_eq!(metric(&after, "tilefarm_jobs{state=\"running\"}"), 0.0, "{after:?}");
    assert_eq!(metric(&after, "tilefarm_tiles_done_total"), tiles);
    assert!(metric(&after, "tilefarm_tiles_leased_total") >= tiles, "{after:?}");
    assert!(metric(&after, "tilefarm_rays_total") > metric(&during, "tilefarm_rays_total"), "{after:?}");
    assert!(metric(&after, "tilefarm_scene_bytes_shipped_total") > 0.0, "{after:?}");
    assert_eq!(metric(&after, "tilefarm_scene_fetches_total"), 2.0, "{after:?}");
    assert_eq!(metric(&after, "tilefarm_scenes_prepared_total"), 1.0, "{after:?}");
    assert_eq!(metric(&after, "tilefarm_leases_active"), 0.0, "{after:?}");
    assert_eq!(metric(&after, "tilefarm_calls_unauthenticated_total"), 0.0, "{after:?}");
    // A second job on the same scene is a cache hit and ships nothing.
    let second = farm.dir.join("second.png");
    assert_success(&farm.farm(&strs(&submit_args(Some(quick_scene()), &second, &[]))), "second submit");
    let last = scrape(&metrics_url);
    assert_eq!(metric(&last, "tilefarm_scene_cache_hits_total"), 1.0, "{last:?}");
    let shipped = |samples: &HashMap<String, f64>| metric(samples, "tilefarm_scene_bytes_shipped_total");
    assert_eq!(shipped(&last), shipped(&after));
    // Other paths and methods get a plain error, not the metrics.
    assert!(get(&metrics_url.replace("/metrics", "/other")).0.starts_with("HTTP/1.1 404"));
}

#[test]
fn the_default_scene_over_tls_with_two_workers_is_farm_renders_png() {
    let certificates = TempDir::new("tls-certificates");
    let tls = make_certificates(certificates.path());
    let security = Security { token: Some(TOKEN.to_owned()), tls: Some(tls.clone()) };
    let mut farm = TestFarm::start_with("tls", 10_000, security, &[]);
    assert!(farm.url.starts_with("https://127.0.0.1:"), "{}", farm.url);
    farm.add_worker(1);
    farm.add_worker(1);
    let output = farm.dir.join("default.png");
    let size = ["--width", "160", "--height", "120"];
    let run = farm.farm(&strs(&submit_args(None, &output, &size)));
    assert_success(&run, "farm submit over TLS");
    assert_same_png(&read(&output), &reference_png(None, &size), "the default scene over TLS");
    // Without the CA the coordinator's certificate is not trusted; plain text is not spoken on a TLS port.
    let mut untrusted = Command::new(binary("farm"));
    untrusted.args(["jobs", "--coordinator", &farm.url, "--token", TOKEN]).env_remove("FARM_TOKEN");
    let output = untrusted.output().unwrap_or_else(|error| panic!("running farm jobs: {error}"));
    assert_one_line_failure(&output, "farm: ", "pass --tls-ca CA.pem (or set FARM_TLS_CA)");
    let plain = farm.url.replace("https://", "http://");
    let mut plain_jobs = Command::new(binary("farm"));
    plain_jobs.args(["jobs", "--coordinator", &plain, "--token", TOKEN]).env_remove("FARM_TOKEN");
    let output = plain_jobs.output().unwrap_or_else(|error| panic!("running farm jobs: {error}"));
    assert_eq!(output.status.code(), Some(1), "plain text against TLS: {output:?}");
    // The health check speaks TLS too.
    let health = Command::new(binary("farm-coordinator"))
        .args(["healthcheck", &farm.url, "--tls-ca"])
        .arg(&tls.ca)
        .output()
        .unwrap_or_else(|error| panic!("running healthcheck: {error}"));
    assert_success(&health, "healthcheck over TLS");
}

#[test]
fn health_checks_exit_0_when_serving_and_1_with_one_line_otherwise() {
    let mut farm = TestFarm::start("health-checks", 10_000);
    let coordinator_ok = Command::new(binary("farm-coordinator")).args(["healthcheck", &farm.url]).output();
    assert_success(&coordinator_ok.unwrap_or_else(|error| panic!("{error}")), "coordinator healthcheck");
    // A free port for the worker's health service.
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|listener| listener.local_addr())
        .map(|address| address.port())
        .unwrap_or_else(|error| panic!("finding a free port: {error}"));
    let health_url = format!("http://127.0.0.1:{port}");
    let command = farm.worker_command(&["--threads", "1", "--health-listen", &format!("127.0.0.1:{port}")]);
    let _worker = Process::spawn("worker", command, &farm.dir.join("worker.log"));
    farm.joined_workers_at_least(1);
    let worker_check = || {
        Command::new(binary("farm-worker"))
            .args(["healthcheck", &health_url])
            .output()
            .unwrap_or_else(|error| panic!("running farm-worker healthcheck: {error}"))
    };
    assert_success(&worker_check(), "worker healthcheck while joined");
    // The coordinator goes away: the worker reconnects, and says NOT_SERVING meanwhile.
    farm.coordinator_process().kill();
    let coordinator_down = Command::new(binary("farm-coordinator")).args(["healthcheck", &farm.url]).output();
    assert_one_line_failure(
        &coordinator_down.unwrap_or_else(|error| panic!("{error}")),
        "farm-coordinator healthcheck: ",
        "",
    );
    let deadline = Instant::now() + Duration::from_secs(20);
    let output = loop {
        let output = worker_check();
        if !output.status.success() || Instant::now() > deadline {
            break output;
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    assert_one_line_failure(&output, "farm-worker healthcheck: ", "NOT_SERVING");
}

#[test]
fn sigterm_stops_a_worker_gracefully_and_the_job_is_unchanged() {
    let mut farm = TestFarm::start_with("sigterm", 10_000, Security::default(), &["--metrics", "127.0.0.1:0"]);
    farm.add_worker(1);
    farm.add_worker(1);
    let output = farm.dir.join("sigterm.png");
    let mut submit = farm.spawn_farm("submit", &strs(&submit_args(Some(quick_scene()), &output, &LONG_JOB)));
    farm.wait_for("a fifth of the tiles", JOB_TIMEOUT, |listing| {
        listing.jobs.first().is_some_and(|job| job.tiles_done * 5 >= job.tiles_total)
    });
    let signalled = Instant::now();
    farm.worker(0).signal(libc::SIGTERM);
    let status = farm.worker(0).wait_timeout(Duration::from_secs(10)).unwrap_or_else(|| panic!("the worker kept on"));
    let stopped_in = signalled.elapsed();
    assert_eq!(status.code(), Some(0), "exit status: {status:?}\n{}", farm.worker(0).log());
    assert!(stopped_in < Duration::from_secs(5), "it took {stopped_in:?} to stop");
    let log = farm.worker(0).log();
    assert!(log.contains("stopping: giving back the leases not started") && log.contains("stopped"), "{log}");
    let status = submit.wait_timeout(JOB_TIMEOUT).unwrap_or_else(|| panic!("farm submit did not finish"));
    assert!(status.success(), "farm submit: {status:?}\n{}", submit.log());
    assert_same_png(&read(&output), &reference_png(Some(quick_scene()), &LONG_JOB), "after SIGTERM");
    let samples = scrape(farm.metrics_url.as_deref().unwrap_or_default());
    assert!(metric(&samples, "tilefarm_leases_released_total") >= 1.0, "leases given back: {samples:?}");
    assert_eq!(metric(&samples, "tilefarm_leases_expired_total"), 0.0, "none waited for expiry: {samples:?}");
    assert_eq!(metric(&samples, "tilefarm_results_rejected_total"), 0.0, "{samples:?}");
    eprintln!("the worker exited {stopped_in:?} after SIGTERM");
}

#[test]
fn sigterm_and_sigint_stop_the_coordinator_with_exit_0_while_workers_and_watchers_are_connected() {
    for signal in [libc::SIGTERM, libc::SIGINT] {
        let mut farm = TestFarm::start("coordinator-stop", 10_000);
        farm.add_worker(1);
        let scene = quick_scene().display().to_string();
        let detached = farm.farm(&["submit", &scene, "--detach", "--width", "640", "--height", "480", "--spp", "64"]);
        assert_success(&detached, "farm submit --detach");
        let _watch = farm.spawn_farm("watch", &["watch", "1"]);
        farm.wait_for("the job to start", JOB_TIMEOUT, |listing| {
            listing.jobs.first().is_some_and(|job| job.tiles_done > 0)
        });
        let signalled = Instant::now();
        farm.coordinator_process().signal(signal);
        let status = farm
            .coordinator_process()
            .wait_timeout(Duration::from_secs(15))
            .unwrap_or_else(|| panic!("the coordinator did not stop on signal {signal}"));
        assert_eq!(status.code(), Some(0), "signal {signal}: {status:?}\n{}", farm.coordinator_log());
        eprintln!("the coordinator exited {:?} after signal {signal}", signalled.elapsed());
    }
}

#[test]
fn a_frozen_worker_is_dropped_by_keepalive_before_its_leases_expire() {
    // A lease timeout of a minute: the frozen worker's tiles must come back because HTTP/2 keepalive closed
    // its connection (3 s + 3 s), not because its leases expired.
    let mut farm = TestFarm::start("keepalive", 60_000);
    farm.add_worker(1);
    farm.add_worker(1);
    let output = farm.dir.join("keepalive.png");
    let mut submit = farm.spawn_farm("submit", &strs(&submit_args(Some(quick_scene()), &output, &LONG_JOB)));
    farm.wait_for("a fifth of the tiles", JOB_TIMEOUT, |listing| {
        listing.jobs.first().is_some_and(|job| job.tiles_done * 5 >= job.tiles_total)
    });
    farm.worker(0).stop();
    let frozen = Instant::now();
    farm.wait_for("the frozen worker to be dropped", Duration::from_secs(30), |listing| listing.workers.len() == 1);
    let detected = frozen.elapsed();
    let status = submit.wait_timeout(JOB_TIMEOUT);
    farm.worker(0).resume();
    let status = status.unwrap_or_else(|| panic!("farm submit did not finish"));
    assert!(status.success(), "farm submit: {status:?}\n{}", submit.log());
    assert_same_png(&read(&output), &reference_png(Some(quick_scene()), &LONG_JOB), "after a freeze");
    assert_eq!(farm.list().stats.unwrap_or_default().leases_expired, 0, "no lease had to expire");
    assert!(detected < Duration::from_secs(10), "the frozen worker was dropped after {detected:?}");
    eprintln!("a frozen worker was dropped {detected:?} after SIGSTOP");
}

#[test]
fn tls_mistakes_name_their_cause_and_fix_and_a_worker_stops_on_them() {
    let certificates = TempDir::new("tls-mistakes-certificates");
    let tls = make_certificates(certificates.path());
    let farm = TestFarm::start_with("tls-mistakes", 10_000, Security { token: None, tls: Some(tls.clone()) }, &[]);
    let plain_farm = TestFarm::start("tls-mistakes-plain", 10_000);
    let jobs = |url: &str, ca: Option<&Path>, ca_env: Option<&Path>| {
        let mut command = Command::new(binary("farm"));
        command.args(["jobs", "--coordinator", url]).env_remove("FARM_TOKEN").env_remove("FARM_TLS_CA");
        if let Some(ca) = ca {
            command.arg("--tls-ca").arg(ca);
        }
        if let Some(ca) = ca_env {
            command.env("FARM_TLS_CA", ca);
        }
        command.output().unwrap_or_else(|error| panic!("running farm jobs: {error}"))
    };
    let http_to_tls = farm.url.replace("https://", "http://");
    let output = jobs(&http_to_tls, None, None);
    assert_one_line_failure(&output, "farm: ", &format!("speaks TLS: use {}", farm.url));
    let https_to_plain = plain_farm.url.replace("http://", "https://");
    let output = jobs(&https_to_plain, Some(&tls.ca), None);
    assert_one_line_failure(
        &output,
        "farm: ",
        &format!("does not speak TLS (it answered the TLS handshake in plain text): use {}", plain_farm.url),
    );
    let output = jobs(&farm.url, None, None);
    assert_one_line_failure(&output, "farm: ", "UnknownIssuer");
    assert_one_line_failure(&output, "farm: ", "pass --tls-ca CA.pem (or set FARM_TLS_CA)");
    // FARM_TLS_CA does what --tls-ca does, so the hints the CLI prints work as printed on a TLS farm.
    assert_success(&jobs(&farm.url, None, Some(&tls.ca)), "farm jobs with FARM_TLS_CA");
    // A worker stops at once on each of these (retrying cannot fix them), saying why.
    for (url, ca, why) in [
        (http_to_tls.as_str(), None, "speaks TLS"),
        (farm.url.as_str(), None, "UnknownIssuer"),
        (https_to_plain.as_str(), Some(tls.ca.as_path()), "does not speak TLS"),
    ] {
        let mut command = Command::new(binary("farm-worker"));
        command.args(["--coordinator", url, "--threads", "1"]).env_remove("FARM_TOKEN").env_remove("FARM_TLS_CA");
        if let Some(ca) = ca {
            command.arg("--tls-ca").arg(ca);
        }
        let log = farm.dir.join(&format!("worker-{}.log", why.replace(" ", "-")));
        let mut worker = Process::spawn("worker", command, &log);
        let status = worker.wait_timeout(Duration::from_secs(30));
        let status = status.unwrap_or_else(|| panic!("{url}: the worker kept retrying: {}", worker.log()));
        assert!(!status.success(), "{url}: {status:?}");
        assert!(worker.log().contains(why), "{url}: the worker says {why:?}: {}", worker.log());
    }
}

#[test]
fn the_coordinator_says_it_listens_only_once_tls_the_store_and_the_port_are_ready() {
    let certificates = TempDir::new("start-up-certificates");
    let tls = make_certificates(certificates.path());
    let not_a_dir = certificates.path().join("plain-file");
    std::fs::write(&not_a_dir, b"x").unwrap_or_else(|error| panic!("{error}"));
    let data_dir = not_a_dir.join("data");
    let (cert, key) = (tls.cert.display().to_string(), tls.key.display().to_string());
    let cases: [(&[&str], &str); 4] = [
        (&["--tls-cert", &key, "--tls-key", &cert], "--tls-key"),
        (&["--tls-cert", &cert], "--tls-key"),
        (&["--tls-key", &key], "--tls-cert"),
        (&["--data-dir", &data_dir.display().to_string()], "data"),
    ];
    for (args, mention) in cases {
        let output = Command::new(binary("farm-coordinator"))
            .args(["--listen", "127.0.0.1:0"])
            .args(args)
            .env_remove("FARM_TOKEN")
            .env_remove("FARM_DATA_DIR")
            .stdin(Stdio::null())
            .output()
            .unwrap_or_else(|error| panic!("running farm-coordinator: {error}"));
        let (stdout, stderr) = (String::from_utf8_lossy(&output.stdout), String::from_utf8_lossy(&output.stderr));
        assert!(!output.status.success(), "{args:?} must fail: {stderr}");
        assert!(!stdout.contains("listening"), "{args:?}: no listening line before it is ready: {stdout}");
        assert!(!stderr.contains("coordinator started"), "{args:?}: {stderr}");
        let last = stderr.lines().last().unwrap_or_default();
        assert!(last.contains(mention), "{args:?}: the error names {mention:?}: {stderr}");
    }
}
