//! Scenes within the upload limits that would make a coordinator spend without bound (issue 15): warnings
//! made per statement, one huge face, a caustic pass with no cap, a reply too large to deliver, and files
//! outside the scene's folder. Each is sent to a live coordinator, gets one clear refusal (or a bounded
//! answer), and the coordinator goes on serving other clients; where the current main needed gigabytes, the
//! coordinator runs under an address-space limit, as a container's would be.

use std::path::Path;
use std::time::{Duration, Instant};

use farm_proto::pb::farm_client::FarmClient;
use farm_proto::pb::{submit_request::Part, FileChunk, FileEntry, JobSpec, SubmitRequest, SubmitResponse};
use farm_proto::CHUNK_BYTES;
use farm_tests::farm::{assert_success, TestFarm};
use farm_tests::rpc::{assert_status, block_on, channel, list, wait_for};
use farm_tests::scenes::quick_scene;
use farm_tests::temp::TempDir;
use tonic::{Code, Status};

/// The three corners every test mesh uses.
const VERTICES: &str = "v 0 0 0\nv 1 0 0\nv 0 1 0\n";

/// A scene file around `tri.obj`, 32 x 24, with `extra` appended (more lights, shapes, materials).
fn scene_toml(extra: &str) -> String {
    format!(
        "[camera]\neye = [0, 0, 5]\nlook_at = [0, 0, 0]\nfov_y = 40\n[render]\nwidth = 32\nheight = 24\n\
         [[light]]\nposition = [0, 5, 5]\n[[mesh]]\nobj = \"tri.obj\"\n{extra}"
    )
}

/// A glass ball of 20 x 4^`subdivisions` triangles over a floor, lit by `lights` lights: the caustic pass
/// traces every light against every glass triangle.
fn glass_scene(lights: usize, subdivisions: u32) -> String {
    let mut toml = String::from(
        "[camera]\neye = [0, 2, 6]\nlook_at = [0, 0, 0]\nfov_y = 40\n[render]\nwidth = 32\nheight = 24\n\
         max_depth = 5\n[material.glass]\nkd = 0\nks = 0.5\nns = 200\nkr = 1\nkt = 1\nior = 1.5\nfresnel = true\n\
         [material.floor]\nkd = 0.8\n[[plane]]\nmaterial = \"floor\"\nscale = 20\ntranslate = [0, -1, 0]\n",
    );
    toml.push_str(&format!("[[sphere]]\nmaterial = \"glass\"\nsubdivisions = {subdivisions}\n"));
    for index in 0..lights {
        let x = index as f32 * 0.25 - 4.0;
        toml.push_str(&format!("[[light]]\nposition = [{x}, 6, 2]\nintensity = 0.05\n"));
    }
    toml
}

/// A whole upload of `files` with `scene` the main file, in chunks of [`CHUNK_BYTES`]; `label` names the job.
fn upload(scene: &str, files: &[(&str, Vec<u8>)], label: &str) -> Vec<SubmitRequest> {
    let spec = JobSpec {
        scene_name: scene.to_owned(),
        files: files
            .iter()
            .map(|(name, bytes)| FileEntry { name: (*name).to_owned(), size: bytes.len() as u64 })
            .collect(),
        label: label.to_owned(),
        ..JobSpec::default()
    };
    let mut messages = vec![SubmitRequest { part: Some(Part::Spec(spec)) }];
    for (index, (_, bytes)) in files.iter().enumerate() {
        for chunk in bytes.chunks(CHUNK_BYTES) {
            let chunk = FileChunk { file: index as u32, data: chunk.to_vec().into() };
            messages.push(SubmitRequest { part: Some(Part::Chunk(chunk)) });
        }
    }
    messages
}

/// The upload of a scene file (`scene.toml`) and its mesh (`tri.obj`).
fn scene_upload(toml: &str, obj: Vec<u8>) -> Vec<SubmitRequest> {
    upload("scene.toml", &[("scene.toml", toml.as_bytes().to_vec()), ("tri.obj", obj)], "")
}

/// Sends `messages` as one Submit call.
fn submit(url: &str, messages: Vec<SubmitRequest>) -> Result<SubmitResponse, Status> {
    block_on(async {
        let mut client = FarmClient::new(channel(url).await);
        client.submit(tokio_stream::iter(messages)).await.map(tonic::Response::into_inner)
    })
}

/// A field of `/proc/PID/status` in bytes (`VmHWM`: the peak resident memory; `VmSize`: the address space).
fn proc_status_bytes(pid: i32, field: &str) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status"))
        .unwrap_or_else(|error| panic!("reading /proc/{pid}/status: {error}"));
    let line = status.lines().find(|line| line.starts_with(field)).unwrap_or_else(|| panic!("no {field}"));
    let kilobytes: u64 = line.split_whitespace().nth(1).and_then(|value| value.parse().ok()).unwrap_or(0);
    kilobytes * 1024
}

/// Limits the address space of process `pid` to what it has now plus `headroom` bytes (`prlimit --as`, the
/// limit a container's memory cap puts on it): an allocation beyond it fails, and Rust aborts the process.
fn limit_address_space(pid: i32, headroom: u64) {
    let limit = proc_status_bytes(pid, "VmSize:") + headroom;
    let status = std::process::Command::new("prlimit")
        .args([format!("--pid={pid}"), format!("--as={limit}:{limit}")])
        .status()
        .unwrap_or_else(|error| panic!("running prlimit: {error}"));
    assert!(status.success(), "prlimit --pid {pid} --as={limit} failed: {status}");
}

/// A normal one-triangle job is still taken: the farm serves other clients after what came before.
#[track_caller]
fn still_serves(url: &str) -> SubmitResponse {
    let obj = format!("{VERTICES}f 1 2 3\n").into_bytes();
    let toml = scene_toml(&format!("# {:?}\n", Instant::now()));
    submit(url, scene_upload(&toml, obj)).unwrap_or_else(|status| panic!("a normal submission after: {status}"))
}

#[test]
fn warnings_are_counted_once_and_capped_so_the_reply_and_the_blob_stay_small() {
    let farm = TestFarm::start("bounds-warnings", 10_000);
    let pid = farm.coordinator_pid();
    // The current main peaked at 2.9 GB on this upload: under the limit it aborts.
    limit_address_space(pid, 1 << 30);
    // 8 MiB of unusable library names, four million warnings on the current main, and 70 distinct ones.
    let mut obj = format!("{VERTICES}f 1 2 3\nmtllib").into_bytes();
    while obj.len() < 8 << 20 {
        obj.extend_from_slice(b" /");
    }
    obj.push(b'\n');
    let names = (obj.len() - 100) / 2;
    for index in 0..70 {
        obj.extend_from_slice(format!("mtllib missing-{index}.mtl\n").as_bytes());
    }
    let response = submit(&farm.url, scene_upload(&scene_toml(""), obj)).unwrap_or_else(|status| panic!("{status}"));
    let warnings = &response.warnings;
    assert!(warnings.len() <= 65, "{} warnings", warnings.len());
    let repeated = warnings.iter().find(|warning| warning.contains("\"/\" cannot be used")).unwrap_or_else(|| {
        panic!("no warning about \"/\": {warnings:?}");
    });
    let count: usize = repeated
        .rsplit_once(" (")
        .and_then(|(_, count)| count.strip_suffix(" times)"))
        .and_then(|count| count.parse().ok())
        .unwrap_or_else(|| panic!("no count in {repeated:?}"));
    assert!(count >= names, "{count} of about {names} repeats counted");
    let last = warnings.last().map(String::as_str).unwrap_or_default();
    assert!(last.starts_with("and ") && last.contains("more warnings not shown"), "{last}");
    let total: usize = warnings.iter().map(String::len).sum();
    assert!(total < 64 << 10, "the warnings are {total} bytes");
    // The job exists and is listed, and the farm takes the next client.
    assert_eq!(list(&farm.url).jobs.len(), 1);
    still_serves(&farm.url);
    let peak = proc_status_bytes(pid, "VmHWM:");
    eprintln!("coordinator peak resident memory: {} MB", peak >> 20);
    assert!(peak < 400 << 20, "the coordinator peaked at {} MB", peak >> 20);
}

/// A reply too large to deliver would leave a job its client never heard of (on main at 1354c87, 8 MiB of
/// warnings did). The bounds now make every reply small: at most 64 warnings of 512 bytes and a label of at
/// most `--max-label-bytes` (64 KiB at most), far below the smallest `--max-message-bytes` (3.06 MiB); the
/// coordinator still measures each reply before it queues the job. The largest reply they allow is delivered,
/// and its job is the one listed.
#[test]
fn the_largest_reply_the_bounds_allow_is_delivered_and_its_job_is_the_one_listed() {
    let farm = TestFarm::start_with_args("bounds-reply", 10_000, &["--max-label-bytes", "65536"]);
    // 64 distinct warnings of about 450 bytes (and more, not shown), and the longest label allowed.
    let mut obj = format!("{VERTICES}f 1 2 3\n").into_bytes();
    for index in 0..80 {
        obj.extend_from_slice(format!("mtllib missing-{index}-{}.mtl\n", "x".repeat(400)).as_bytes());
    }
    let label = "l".repeat(65536);
    let files = [("scene.toml", scene_toml("").into_bytes()), ("tri.obj", obj)];
    let response = submit(&farm.url, upload("scene.toml", &files, &label))
        .unwrap_or_else(|status| panic!("the largest reply the bounds allow was not delivered: {status:?}"));
    let last = response.warnings.last().map(String::as_str).unwrap_or_default();
    assert!(response.warnings.len() <= 65 && last.contains("more warnings not shown"), "{:?}", response.warnings);
    let jobs = list(&farm.url).jobs;
    assert_eq!(jobs.iter().map(|job| job.job_id).collect::<Vec<_>>(), [response.job_id]);
    let longer = submit(&farm.url, upload("scene.toml", &files, &"l".repeat(65537)));
    assert_status(longer, Code::ResourceExhausted, &["--max-label-bytes (65536)"]);
    assert_eq!(list(&farm.url).jobs.len(), 1, "the refused submission queued nothing");
    still_serves(&farm.url);
}

#[test]
fn one_huge_face_is_refused_at_the_triangle_limit_with_bounded_memory() {
    let farm = TestFarm::start_with_args("bounds-face", 10_000, &["--max-triangles", "100000"]);
    let pid = farm.coordinator_pid();
    let before = proc_status_bytes(pid, "VmHWM:");
    // One face line of 32 MiB: 16 million corners, which the current main stored (437 MB) before counting.
    let mut obj = format!("{VERTICES}f").into_bytes();
    while obj.len() < 32 << 20 {
        obj.extend_from_slice(b" 1");
    }
    obj.push(b'\n');
    let result = submit(&farm.url, scene_upload(&scene_toml(""), obj));
    assert_status(result, Code::ResourceExhausted, &["tri.obj", "--max-triangles (100000)"]);
    let grown = proc_status_bytes(pid, "VmHWM:").saturating_sub(before);
    eprintln!("coordinator peak grew by {} MB", grown >> 20);
    // The upload itself is 32 MiB, held as it arrives and as the bundle; 16 million corners were 384 MB more.
    assert!(grown < 160 << 20, "the peak grew by {} MB", grown >> 20);
    assert!(list(&farm.url).jobs.is_empty());
    still_serves(&farm.url);
}

#[test]
fn each_cost_of_preparing_a_scene_is_refused_by_its_flag() {
    let farm = TestFarm::start_with_args(
        "bounds-caustics",
        10_000,
        &["--max-caustic-beams", "20000", "--max-caustic-triangles", "4000000", "--max-scene-blob-bytes", "2000000"],
    );
    let url = &farm.url;
    let obj = format!("{VERTICES}f 1 2 3\n").into_bytes();
    let lights = "[[light]]\nposition = [1, 5, 5]\n".repeat(16);
    assert_status(
        submit(url, scene_upload(&scene_toml(&lights), obj.clone())),
        Code::ResourceExhausted,
        &["scene.toml", "17 lights", "--max-lights (16)"],
    );
    let glass = |lights, subdivisions| {
        upload("scene.toml", &[("scene.toml", glass_scene(lights, subdivisions).into_bytes())], "")
    };
    assert_status(submit(url, glass(4, 3)), Code::ResourceExhausted, &["scene.toml", "--max-caustic-beams (20000)"]);
    // A 20,480-triangle ball: its triangles and octree are more than the blob may be.
    let big = "[[sphere]]\nsubdivisions = 5\ntranslate = [3, 0, 0]\n";
    assert_status(
        submit(url, scene_upload(&scene_toml(big), obj.clone())),
        Code::ResourceExhausted,
        &["scene.toml", "--max-scene-blob-bytes (2000000)"],
    );
    let few_triangles =
        TestFarm::start_with_args("bounds-caustic-triangles", 10_000, &["--max-caustic-triangles", "100"]);
    assert_status(
        submit(&few_triangles.url, glass(1, 2)),
        Code::ResourceExhausted,
        &["scene.toml", "--max-caustic-triangles (100)"],
    );
    let quick = TestFarm::start_with_args(
        "bounds-prepare-time",
        10_000,
        &["--max-prepare-seconds", "1", "--max-lights", "100"],
    );
    let started = Instant::now();
    assert_status(
        submit(&quick.url, glass(65, 5)),
        Code::ResourceExhausted,
        &["scene.toml", "--max-prepare-seconds (1)"],
    );
    assert!(started.elapsed() < Duration::from_secs(5), "refused after {:?}", started.elapsed());
    for url in [url, &few_triangles.url, &quick.url] {
        assert!(list(url).jobs.is_empty(), "a refused scene made a job");
        still_serves(url);
    }
}

/// The tiles job `id` has done.
fn tiles_done(url: &str, id: u64) -> u32 {
    list(url).jobs.iter().find(|job| job.job_id == id).map_or(0, |job| job.tiles_done)
}

/// How long a one-triangle submission took while another scene was being prepared.
fn small_submission_time(url: &str) -> Duration {
    let started = Instant::now();
    still_serves(url);
    started.elapsed()
}

#[test]
fn preparing_one_scene_blocks_no_other_submission_nor_a_running_job() {
    let mut farm = TestFarm::start_with_args("bounds-preparing", 10_000, &["--max-lights", "100"]);
    let url = farm.url.clone();
    farm.add_worker(1);
    // A job already running, long enough to be running still when the heavy scene's preparation begins.
    let obj = format!("{VERTICES}f 1 2 3\n").into_bytes();
    let mut long_job = scene_upload(&scene_toml(""), obj);
    if let Some(SubmitRequest { part: Some(Part::Spec(spec)) }) = long_job.first_mut() {
        (spec.width, spec.height, spec.spp, spec.tile_size) = (Some(1024), Some(768), Some(256), 16);
    }
    let running = submit(&url, long_job).unwrap_or_else(|status| panic!("the long job: {status}")).job_id;
    wait_for(&url, "the long job to run", Duration::from_secs(30), |listing| {
        listing.jobs.iter().any(|job| job.job_id == running && job.state == 2)
    });
    let heavy = glass_scene(65, 5).into_bytes();
    let heavy_upload = || upload("scene.toml", &[("scene.toml", heavy.clone())], "heavy");
    let (first, second) = (heavy_upload(), heavy_upload());
    let heavy_url = url.clone();
    let first = std::thread::spawn(move || submit(&heavy_url, first));
    let heavy_url = url.clone();
    // The same bundle again: it waits for the first one's preparation instead of preparing it twice.
    let second = std::thread::spawn(move || submit(&heavy_url, second));
    std::thread::sleep(Duration::from_millis(500));
    let done_before = tiles_done(&url, running);
    let waited = small_submission_time(&url);
    eprintln!("a one-triangle submission took {waited:?} while a 65-light scene was being prepared");
    assert!(waited < Duration::from_secs(5), "the small submission waited {waited:?}");
    // The running job's tiles kept coming in during the preparation.
    assert!(!first.is_finished(), "the heavy scene was prepared too soon for this test to show anything");
    std::thread::sleep(Duration::from_secs(1));
    assert!(tiles_done(&url, running) > done_before, "the running job made no progress");
    let first = first.join().unwrap_or_else(|_| panic!("the first heavy submission panicked"));
    let second = second.join().unwrap_or_else(|_| panic!("the second heavy submission panicked"));
    let (first, second) = (
        first.unwrap_or_else(|status| panic!("the heavy scene: {status}")),
        second.unwrap_or_else(|status| panic!("the heavy scene again: {status}")),
    );
    assert!(first.scene_cached != second.scene_cached, "one of the two prepared it, the other waited");
    let counters = list(&url).stats.unwrap_or_default();
    assert_eq!(counters.scenes_prepared, 3, "the two small scenes once each, the heavy one once: {counters:?}");

    // With one preparation at a time, a new scene while another is prepared is refused at once, by name.
    let one = TestFarm::start_with_args(
        "bounds-one-preparation",
        10_000,
        &["--max-lights", "100", "--max-preparations", "1"],
    );
    let heavy_url = one.url.clone();
    let third = heavy_upload();
    let heavy = std::thread::spawn(move || submit(&heavy_url, third));
    std::thread::sleep(Duration::from_millis(500));
    let obj = format!("{VERTICES}f 1 2 3\n").into_bytes();
    let started = Instant::now();
    assert_status(
        submit(&one.url, scene_upload(&scene_toml(""), obj)),
        Code::ResourceExhausted,
        &["--max-preparations (1)", "try again later"],
    );
    assert!(started.elapsed() < Duration::from_secs(1), "refused after {:?}", started.elapsed());
    heavy
        .join()
        .unwrap_or_else(|_| panic!("the heavy submission panicked"))
        .unwrap_or_else(|status| panic!("{status}"));
    still_serves(&one.url);
}

#[test]
fn farm_submit_uploads_only_files_under_its_root() {
    let mut farm = TestFarm::start("bounds-root", 10_000);
    let dir = TempDir::new("bounds-root-files");
    let scenes = dir.join("scenes");
    let private = dir.join("private");
    for folder in [&scenes, &private] {
        std::fs::create_dir_all(folder).unwrap_or_else(|error| panic!("creating {}: {error}", folder.display()));
    }
    let write = |path: &Path, text: &str| {
        std::fs::write(path, text).unwrap_or_else(|error| panic!("writing {}: {error}", path.display()));
    };
    let mesh = format!("{VERTICES}f 1 2 3\n");
    write(&scenes.join("tri.obj"), &mesh);
    write(&private.join("secret.obj"), &mesh);
    let link = scenes.join("link.obj");
    std::os::unix::fs::symlink(private.join("secret.obj"), &link)
        .unwrap_or_else(|error| panic!("linking {}: {error}", link.display()));
    let scene_with = |name: &str, obj: &str| {
        let path = scenes.join(name);
        write(&path, &format!("{}[[mesh]]\nobj = \"{obj}\"\n", scene_toml("")));
        path.display().to_string()
    };
    let outside = scene_with("outside.toml", "../private/secret.obj");
    let linked = scene_with("linked.toml", "link.obj");
    let inside = scene_with("inside.toml", "tri.obj");
    for (scene, name) in [(&outside, "../private/secret.obj"), (&linked, "link.obj")] {
        let run = farm.farm(&["submit", scene, "--detach"]);
        assert!(!run.status.success(), "{scene} was submitted");
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert!(stderr.contains(name) && stderr.contains("outside the upload root"), "{stderr}");
        let dry = farm.farm(&["submit", scene, "--dry-run"]);
        assert!(!dry.status.success(), "{scene}: the dry run passed the file outside the root");
    }
    assert!(list(&farm.url).jobs.is_empty(), "a refused scene was uploaded");
    // --root with a folder that holds both lets it through; --dry-run lists it and sends nothing.
    let root = dir.path().display().to_string();
    let dry = farm.farm(&["submit", &outside, "--root", &root, "--dry-run"]);
    assert_success(&dry, "farm submit --dry-run");
    let listing = String::from_utf8_lossy(&dry.stdout);
    assert!(listing.contains("../private/secret.obj") && listing.contains("3 files"), "{listing}");
    assert!(list(&farm.url).jobs.is_empty(), "--dry-run submitted");
    assert_success(&farm.farm(&["submit", &outside, "--root", &root, "--detach"]), "farm submit --root");
    assert_success(&farm.farm(&["submit", &inside, "--detach"]), "farm submit of a scene inside its folder");
    assert_eq!(list(&farm.url).jobs.len(), 2);
    // The farm still renders.
    farm.add_worker(1);
    let output = farm.dir.join("quick.png");
    let run = farm.farm(&["submit", &quick_scene().display().to_string(), "-o", &output.display().to_string()]);
    assert_success(&run, "farm submit of the quick scene");
}
