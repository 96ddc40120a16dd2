//! The web monitor's JSON API and event stream against a real coordinator and real workers over TCP
//! (`farm-coordinator --web-listen`): the token check, pagination, unknown ids, pause, resume and priority (from
//! the API and from `farm`), the event stream naming every finished tile, the preview against the finished PNG,
//! the bounds, an adaptive job's sampling, rays a pixel, levels and time left, a worker lost mid-job, and a
//! restart seen by the stream. The page in a browser is
//! tests/web/run.py's.

use std::time::{Duration, Instant};

use farm_tests::farm::{assert_success, free_port, Security, TestFarm};
use farm_tests::web::{call, EventStream};
use serde_json::Value;

const TOKEN: &str = "web-monitor-test-token";
const LONG: Duration = Duration::from_secs(60);

/// A farm with a token and the web monitor on port 0.
fn monitored(name: &str, args: &[&str]) -> TestFarm {
    let security = Security { token: Some(TOKEN.into()), tls: None };
    let mut all = vec!["--web-listen", "127.0.0.1:0"];
    all.extend_from_slice(args);
    TestFarm::start_with(name, 2000, security, &all)
}

fn web(farm: &TestFarm) -> String {
    farm.web_url.clone().unwrap_or_else(|| panic!("started with --web-listen"))
}

/// `GET path` with the token, as JSON, asserting `status`.
fn get(farm: &TestFarm, path: &str, status: u16) -> Value {
    let answer = call(&web(farm), "GET", path, Some(TOKEN));
    assert_eq!(answer.status, status, "GET {path}: {}", String::from_utf8_lossy(&answer.body));
    answer.json()
}

/// `POST path` with the token, asserting `status`.
fn post(farm: &TestFarm, path: &str, status: u16) -> Value {
    let answer = call(&web(farm), "POST", path, Some(TOKEN));
    assert_eq!(answer.status, status, "POST {path}: {}", String::from_utf8_lossy(&answer.body));
    answer.json()
}

/// Polls job `id` until `condition` holds.
fn wait_job(farm: &TestFarm, id: u64, what: &str, condition: impl Fn(&Value) -> bool) -> Value {
    let deadline = Instant::now() + LONG;
    loop {
        let job = get(farm, &format!("/api/jobs/{id}"), 200);
        if condition(&job) {
            return job;
        }
        assert!(Instant::now() < deadline, "job {id} never {what}: {job}");
        std::thread::sleep(Duration::from_millis(100));
    }
}

#[test]
fn every_api_call_without_the_token_gets_401_and_nothing_else_while_the_page_is_served_with_a_csp() {
    let farm = monitored("web-401", &[]);
    let url = web(&farm);
    let calls = [
        ("GET", "/api/farm"),
        ("GET", "/api/jobs"),
        ("GET", "/api/jobs/1"),
        ("GET", "/api/jobs/1/tiles"),
        ("GET", "/api/jobs/1/preview"),
        ("GET", "/api/jobs/1/image"),
        ("POST", "/api/jobs/1/cancel"),
        ("POST", "/api/jobs/1/pause"),
        ("POST", "/api/jobs/1/resume"),
        ("POST", "/api/jobs/1/priority?value=3"),
        ("DELETE", "/api/jobs/1"),
        ("GET", "/api/workers"),
        ("GET", "/api/events"),
        ("GET", "/api/no-such-call"),
    ];
    for (method, path) in calls {
        for token in [None, Some("wrong"), Some("")] {
            let answer = call(&url, method, path, token);
            assert_eq!(answer.status, 401, "{method} {path} with {token:?}");
            assert!(answer.body.is_empty(), "{method} {path}: a refusal says nothing: {:?}", answer.body);
            assert_eq!(answer.header("www-authenticate"), None);
        }
    }
    let farm_info = get(&farm, "/api/farm", 200);
    assert_eq!(farm_info["jobs_survive_restart"], false);
    let page = call(&url, "GET", "/", None);
    assert_eq!(page.status, 200);
    assert!(String::from_utf8_lossy(&page.body).contains("<canvas id=\"preview\""));
    let csp = page.header("content-security-policy").unwrap_or_default();
    assert!(csp.contains("default-src 'none'") && csp.contains("script-src 'self'"), "restrictive CSP: {csp}");
    assert!(!String::from_utf8_lossy(&page.body).contains("http"), "the page loads nothing from elsewhere");
    for file in ["/app.js", "/style.css"] {
        assert_eq!(call(&url, "GET", file, None).status, 200, "{file}");
    }
}

#[test]
fn jobs_come_in_pages_unknown_ids_are_404_and_bad_numbers_400() {
    let farm = monitored("web-pages", &[]);
    let output = farm.dir.join("out.png");
    let mut ids = Vec::new();
    for index in 0..5 {
        let submitter = format!("user{index}@host");
        ids.push(farm.submit_detached(&output, &["--width", "16", "--height", "16", "--submitter", &submitter]));
    }
    let mut seen = Vec::new();
    let mut after = 0;
    loop {
        let page = get(&farm, &format!("/api/jobs?after={after}&limit=2"), 200);
        let jobs = page["jobs"].as_array().cloned().unwrap_or_default();
        assert!(jobs.len() <= 2, "a page holds at most its limit");
        seen.extend(jobs.iter().map(|job| job["id"].as_u64().unwrap_or(0)));
        match page["next_after"].as_u64() {
            Some(next) => after = next,
            None => break,
        }
    }
    assert_eq!(seen, ids, "every job once, by id, across the pages");
    let clamped = get(&farm, "/api/jobs?limit=100000", 200);
    assert_eq!(clamped["limit"], 100, "the page size is bounded");
    let first = get(&farm, &format!("/api/jobs/{}", ids[0]), 200);
    assert_eq!(first["submitter"], "user0@host", "the submitter the client declared");
    assert_eq!(first["state"], "queued");
    for path in
        ["/api/jobs/999", "/api/jobs/abc", "/api/jobs/999/tiles", "/api/jobs/999/preview", "/api/jobs/999/image"]
    {
        assert_eq!(call(&web(&farm), "GET", path, Some(TOKEN)).status, 404, "{path}");
    }
    for path in
        ["/api/jobs/999/cancel", "/api/jobs/999/pause", "/api/jobs/999/resume", "/api/jobs/999/priority?value=1"]
    {
        assert_eq!(call(&web(&farm), "POST", path, Some(TOKEN)).status, 404, "{path}");
    }
    assert_eq!(call(&web(&farm), "DELETE", "/api/jobs/999", Some(TOKEN)).status, 404);
    for path in ["/api/jobs?after=x", "/api/jobs?limit=-1", "/api/events?job=x"] {
        assert_eq!(call(&web(&farm), "GET", path, Some(TOKEN)).status, 400, "{path}");
    }
    let id = ids[0];
    assert_eq!(call(&web(&farm), "POST", &format!("/api/jobs/{id}/priority"), Some(TOKEN)).status, 400);
    assert_eq!(call(&web(&farm), "POST", &format!("/api/jobs/{id}/priority?value=1.5"), Some(TOKEN)).status, 400);
    assert_eq!(call(&web(&farm), "DELETE", &format!("/api/jobs/{id}"), Some(TOKEN)).status, 409, "unfinished");
    assert_eq!(call(&web(&farm), "GET", &format!("/api/jobs/{id}/image"), Some(TOKEN)).status, 409, "not done");
}

#[test]
fn pause_resume_and_priority_work_from_the_api_and_from_farm() {
    let mut farm = monitored("web-controls", &[]);
    let output = farm.dir.join("out.png");
    let id = farm.submit_detached(&output, &["--width", "64", "--height", "48", "--tile", "8"]);
    let paused = post(&farm, &format!("/api/jobs/{id}/pause"), 200);
    assert_eq!(paused["paused"], true);
    farm.add_worker(2);
    std::thread::sleep(Duration::from_secs(2));
    let held = get(&farm, &format!("/api/jobs/{id}"), 200);
    assert_eq!(held["tiles_done"], 0, "a paused job hands out nothing: {held}");
    let jobs = farm.farm(&["jobs"]);
    assert!(String::from_utf8_lossy(&jobs.stdout).contains("paused"), "farm jobs shows it paused");
    let reprioritised = farm.farm(&["priority", &id.to_string(), "7"]);
    assert_success(&reprioritised, "farm priority");
    assert_eq!(get(&farm, &format!("/api/jobs/{id}"), 200)["priority"], 7);
    assert_eq!(post(&farm, &format!("/api/jobs/{id}/priority?value=-3"), 200)["priority"], -3);
    assert_success(&farm.farm(&["resume", &id.to_string()]), "farm resume");
    let done = wait_job(&farm, id, "finished", |job| job["state"] == "done");
    assert_eq!(done["tiles_done"], done["tiles_total"]);
    assert_eq!(done["priority"], -3, "the priority set through the API");
    for control in ["pause", "resume", "cancel"] {
        let path = format!("/api/jobs/{id}/{control}");
        let expected = if control == "cancel" { 200 } else { 409 };
        assert_eq!(call(&web(&farm), "POST", &path, Some(TOKEN)).status, expected, "{control} of a done job");
    }
    let refused = farm.farm(&["pause", &id.to_string()]);
    assert!(!refused.status.success(), "farm pause of a done job fails");
    // Pausing a running job takes its leases back: a second job paused mid-way stops where it is.
    let second = farm.submit_detached(&output, &["--width", "320", "--height", "240", "--tile", "8", "--spp", "4"]);
    wait_job(&farm, second, "started", |job| job["tiles_done"].as_u64() > Some(0));
    assert_success(&farm.farm(&["pause", &second.to_string()]), "farm pause");
    std::thread::sleep(Duration::from_millis(500));
    let at_pause = get(&farm, &format!("/api/jobs/{second}"), 200)["tiles_done"].as_u64();
    std::thread::sleep(Duration::from_secs(2));
    let later = get(&farm, &format!("/api/jobs/{second}"), 200);
    assert_eq!(later["tiles_done"].as_u64(), at_pause, "nothing more is rendered while paused: {later}");
    assert_eq!(later["workers_active"], 0, "its leases were taken back");
    assert!(later["eta_s"].is_null(), "no time left is claimed while paused: {later}");
    let cancelled = post(&farm, &format!("/api/jobs/{second}/cancel"), 200);
    assert_eq!(cancelled["state"], "cancelled");
    assert_eq!(call(&web(&farm), "DELETE", &format!("/api/jobs/{second}"), Some(TOKEN)).status, 200);
    assert_eq!(call(&web(&farm), "GET", &format!("/api/jobs/{second}"), Some(TOKEN)).status, 404, "deleted");
}

#[test]
fn an_adaptive_jobs_sampling_rays_a_pixel_levels_and_time_left_are_in_the_api() {
    let mut farm = monitored("web-adaptive", &[]);
    farm.add_worker(1);
    let output = farm.dir.join("out.png");
    // Split wherever corners differ at all: seconds on one thread, so it is seen running.
    let knobs = ["--sampling", "adaptive", "--threshold", "0", "--max-level", "3"];
    let id =
        farm.submit_detached(&output, &[&["--width", "320", "--height", "240", "--tile", "16"][..], &knobs].concat());
    let levels = |job: &Value| -> Vec<u64> {
        job["levels"].as_array().into_iter().flatten().filter_map(Value::as_u64).collect()
    };
    let running = wait_job(&farm, id, "started", |job| job["tiles_done"].as_u64() > Some(0));
    assert_eq!(running["sampling"], "adaptive (threshold 0, max level 3)", "{running}");
    assert_eq!(Some(levels(&running).iter().sum::<u64>()), running["pixels_done"].as_u64(), "{running}");
    let (primary, pixels) = (running["primary_rays"].as_f64(), running["pixels_done"].as_f64());
    let per_pixel = running["rays_per_pixel"].as_f64().unwrap_or_default();
    assert!((per_pixel - primary.unwrap_or_default() / pixels.unwrap_or(1.0)).abs() < 1e-9, "{running}");
    if running["state"] == "running" {
        assert!(running["eta_s"].as_f64().is_some_and(|eta| eta > 0.0), "the coordinator's time left: {running}");
    }
    let done = wait_job(&farm, id, "finished", |job| job["state"] == "done");
    assert!(done["eta_s"].is_null(), "nothing left: {done}");
    assert_eq!(done["pixels_done"], 320 * 240);
    let status = farm.list().jobs.into_iter().find(|job| job.job_id == id).unwrap_or_default();
    assert_eq!(done["primary_rays"].as_u64(), Some(status.primary_rays), "the API and farm jobs agree");
    assert_eq!(levels(&done), status.levels);
    let grid = farm.submit_detached(&output, &["--width", "32", "--height", "32", "--spp", "4"]);
    let grid = wait_job(&farm, grid, "finished", |job| job["state"] == "done");
    assert_eq!((grid["sampling"].as_str(), grid["rays_per_pixel"].as_f64()), (Some("spp 4"), Some(4.0)), "{grid}");
    assert_eq!(levels(&grid), Vec::<u64>::new(), "no levels on the grid");
}

/// `png`'s pixels reduced by `factor` with the box filter the monitor documents (Pillow's `reduce`).
fn box_reduce(png: &image::RgbImage, factor: u32) -> Vec<u8> {
    let (width, height) = (png.width().div_ceil(factor), png.height().div_ceil(factor));
    let mut out = Vec::new();
    for by in 0..height {
        for bx in 0..width {
            let (mut sums, mut count) = ([0_u32; 3], 0_u32);
            for y in by * factor..((by + 1) * factor).min(png.height()) {
                for x in bx * factor..((bx + 1) * factor).min(png.width()) {
                    let pixel = png.get_pixel(x, y);
                    for channel in 0..3 {
                        sums[channel] += u32::from(pixel[channel]);
                    }
                    count += 1;
                }
            }
            out.extend(sums.map(|sum| ((sum + count / 2) / count) as u8));
            out.push(255);
        }
    }
    out
}

#[test]
fn the_event_stream_names_every_finished_tile_and_the_preview_is_the_png_reduced() {
    let mut farm = monitored("web-events", &[]);
    let output = farm.dir.join("out.png");
    // 1030 wide: a preview factor of 3, its last column of blocks cut by the image.
    let id = farm.submit_detached(&output, &["--width", "1030", "--height", "40", "--tile", "32", "--spp", "1"]);
    let job = get(&farm, &format!("/api/jobs/{id}"), 200);
    assert_eq!((job["preview"]["factor"].as_u64(), job["preview"]["width"].as_u64()), (Some(3), Some(344)));
    let total = job["tiles_total"].as_u64().unwrap_or(0);
    let mut stream = EventStream::open(&web(&farm), &format!("job={id}"), Some(TOKEN));
    let (hello, data) = stream.next(LONG).unwrap_or_else(|| panic!("a hello"));
    assert_eq!(hello, "hello");
    let instance = data["instance"].as_str().unwrap_or_default().to_owned();
    farm.add_worker(2);
    let mut tiles = std::collections::BTreeSet::new();
    let deadline = Instant::now() + LONG;
    while (tiles.len() as u64) < total && Instant::now() < deadline {
        let Some((name, data)) = stream.next(Duration::from_secs(5)) else { continue };
        if name == "tiles" {
            assert_eq!(data["job"], id);
            for tile in data["tiles"].as_array().cloned().unwrap_or_default() {
                let index = tile[0].as_u64().unwrap_or(u64::MAX);
                assert!(index < total, "a tile of the job: {tile}");
                assert!(tiles.insert(index), "each tile named once: {index}");
            }
        }
    }
    assert_eq!(tiles.len() as u64, total, "every tile was named");
    wait_job(&farm, id, "done", |job| job["state"] == "done");
    let file = call(&web(&farm), "GET", &format!("/api/jobs/{id}/image"), Some(TOKEN));
    assert_eq!((file.status, file.header("content-type")), (200, Some("image/png")));
    let png = image::load_from_memory(&file.body).unwrap_or_else(|error| panic!("{error}")).to_rgb8();
    let preview = call(&web(&farm), "GET", &format!("/api/jobs/{id}/preview"), Some(TOKEN));
    assert_eq!(preview.status, 200);
    assert_eq!((preview.header("x-preview-width"), preview.header("x-preview-height")), (Some("344"), Some("14")));
    assert!(preview.body == box_reduce(&png, 3), "the preview is the finished PNG reduced by the box filter");
    let region = call(&web(&farm), "GET", &format!("/api/jobs/{id}/preview?x=340&y=10&w=100&h=100"), Some(TOKEN));
    assert_eq!(
        (region.header("x-preview-width"), region.header("x-preview-height")),
        (Some("4"), Some("4")),
        "clipped"
    );
    // The stream is bounded: 16 at once, the 17th is refused.
    let mut streams: Vec<EventStream> = (1..16).map(|_| EventStream::open(&web(&farm), "", Some(TOKEN))).collect();
    assert_eq!(call(&web(&farm), "GET", "/api/events", Some(TOKEN)).status, 503, "the 17th stream");
    streams.clear();
    drop(stream);
    let _ = instance;
}

#[test]
fn a_huge_image_has_a_bounded_preview_asked_for_in_bands() {
    let farm = monitored("web-huge", &["--max-pixels", "67108864"]);
    let output = farm.dir.join("out.png");
    let id = farm.submit_detached(&output, &["--width", "8192", "--height", "8192"]);
    let job = get(&farm, &format!("/api/jobs/{id}"), 200);
    assert_eq!((job["preview"]["width"].as_u64(), job["preview"]["factor"].as_u64()), (Some(512), Some(16)));
    let whole = call(&web(&farm), "GET", &format!("/api/jobs/{id}/preview"), Some(TOKEN));
    assert_eq!(whole.status, 400, "a region over the read bound is refused: {}", String::from_utf8_lossy(&whole.body));
    let band = call(&web(&farm), "GET", &format!("/api/jobs/{id}/preview?x=0&y=0&w=512&h=16"), Some(TOKEN));
    assert_eq!(band.status, 200);
    assert_eq!(band.body.len(), 512 * 16 * 4, "RGBA of the band, black before any tile");
    assert!(band.body.chunks(4).all(|pixel| pixel == [0, 0, 0, 255]));
    let tiles = get(&farm, &format!("/api/jobs/{id}/tiles"), 200);
    assert!(tiles["done"].is_string(), "{} tiles are few enough for the grid", tiles["columns"]);
}

#[test]
fn a_worker_killed_mid_job_is_shown_lost_and_a_restart_is_seen_by_the_stream() {
    let port = free_port().to_string();
    let web_port = free_port().to_string();
    let listen = format!("127.0.0.1:{port}");
    let web_listen = format!("127.0.0.1:{web_port}");
    let security = Security { token: Some(TOKEN.into()), tls: None };
    let mut farm = TestFarm::start_on("web-lost", 2000, &listen, security, &["--web-listen", &web_listen]);
    let output = farm.dir.join("out.png");
    let id = farm.submit_detached(&output, &["--width", "320", "--height", "240", "--tile", "8", "--spp", "9"]);
    let killed = farm.add_worker(1);
    farm.add_worker(1);
    wait_job(&farm, id, "started", |job| job["tiles_done"].as_u64() > Some(0));
    farm.worker(killed).kill();
    let deadline = Instant::now() + LONG;
    loop {
        let workers = get(&farm, "/api/workers", 200)["workers"].as_array().cloned().unwrap_or_default();
        let states: Vec<&str> = workers.iter().map(|worker| worker["state"].as_str().unwrap_or("")).collect();
        if states.contains(&"lost") {
            let lost = workers.iter().find(|worker| worker["state"] == "lost").cloned().unwrap_or_default();
            assert_eq!(lost["name"], "worker-0");
            assert!(lost["address"].as_str().is_some_and(|address| address.starts_with("127.0.0.1:")));
            break;
        }
        assert!(Instant::now() < deadline, "the killed worker never shown lost: {states:?}");
        std::thread::sleep(Duration::from_millis(100));
    }
    let mut stream = EventStream::open(&web(&farm), "", Some(TOKEN));
    let first = stream.next(LONG).map(|(_, data)| data["instance"].clone()).unwrap_or_default();
    farm.kill_coordinator();
    assert!(stream.next(Duration::from_secs(10)).is_none(), "the stream ends with the coordinator");
    farm.restart_coordinator();
    let mut again = EventStream::open(&web(&farm), "", Some(TOKEN));
    let (name, data) = again.next(LONG).unwrap_or_else(|| panic!("a hello after the restart"));
    assert_eq!(name, "hello");
    assert_ne!(data["instance"], first, "without a store the restarted coordinator is another instance");
}
