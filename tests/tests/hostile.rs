//! The hostile-input corpus: malformed and hostile requests sent with the generated gRPC clients straight to a
//! live coordinator, the way a broken or malicious program would send them. Each gets one clear status with
//! the right code and a message naming what was wrong; afterwards the coordinator still renders a normal job
//! byte for byte as `farm render` does, and its memory shows that nothing refused was buffered.

use std::path::{Path, PathBuf};
use std::time::Duration;

use farm_proto::pb::farm_client::FarmClient;
use farm_proto::pb::worker_client::WorkerClient;
use farm_proto::pb::{
    submit_request::Part, worker_event, CancelRequest, CompleteRequest, FetchRequest, FetchSceneRequest, FileChunk,
    FileEntry, JobSpec, JoinRequest, LeaseRequest, Sampling, SubmitRequest, SubmitResponse, TileResult, WatchRequest,
};
use farm_tests::farm::{assert_success, TestFarm};
use farm_tests::rpc::{assert_status, block_on, channel, list, wait_for};
use farm_tests::scenes::{quick_scene, reference_png};
use tokio_stream::StreamExt;
use tonic::codegen::Bytes;
use tonic::{Code, Status};

/// The limits of the coordinator most tests here talk to: low enough to cross with small requests.
const LOW_LIMITS: [&str; 10] = [
    "--max-upload-bytes",
    "16777216",
    "--max-triangles",
    "100000",
    "--max-pixels",
    "1000000",
    "--max-spp",
    "64",
    "--max-depth",
    "8",
];

/// A megabyte of zeros, shared by every chunk that sends it.
static ZEROS: [u8; 1 << 20] = [0; 1 << 20];

/// A scene file around one mesh, small and quick to render.
fn scene_toml(obj: &str, render: &str) -> String {
    format!(
        "[camera]\neye = [0, 0, 5]\nlook_at = [0, 0, 0]\nfov_y = 40\n[render]\nwidth = 32\nheight = 24\n{render}\n\
         [[light]]\nposition = [0, 5, 5]\n[[mesh]]\nobj = \"{obj}\"\n"
    )
}

/// A spec declaring `files` (name, size) with `scene` as the main file; no overrides.
fn spec(scene: &str, files: &[(&str, u64)]) -> JobSpec {
    JobSpec {
        scene_name: scene.to_owned(),
        files: files.iter().map(|(name, size)| FileEntry { name: (*name).to_owned(), size: *size }).collect(),
        ..JobSpec::default()
    }
}

/// The spec's message.
fn spec_message(spec: JobSpec) -> SubmitRequest {
    SubmitRequest { part: Some(Part::Spec(spec)) }
}

/// A chunk message.
fn chunk(file: u32, data: impl Into<Bytes>) -> SubmitRequest {
    SubmitRequest { part: Some(Part::Chunk(FileChunk { file, data: data.into() })) }
}

/// A whole, well-formed upload of `files` with `scene` the main file, one chunk per file.
fn upload(scene: &str, files: &[(&str, Vec<u8>)], overrides: impl FnOnce(&mut JobSpec)) -> Vec<SubmitRequest> {
    let declared: Vec<(&str, u64)> = files.iter().map(|(name, bytes)| (*name, bytes.len() as u64)).collect();
    let mut job = spec(scene, &declared);
    overrides(&mut job);
    let mut messages = vec![spec_message(job)];
    for (index, (_, bytes)) in files.iter().enumerate() {
        messages.push(chunk(index as u32, bytes.clone()));
    }
    messages
}

/// Sends `messages` as one Submit call.
fn submit(url: &str, messages: Vec<SubmitRequest>) -> Result<SubmitResponse, Status> {
    block_on(async {
        let mut client = FarmClient::new(channel(url).await);
        client.submit(tokio_stream::iter(messages)).await.map(tonic::Response::into_inner)
    })
}

/// The files of the quick scene as a bundle: (name, bytes), the scene file first.
fn quick_files() -> Vec<(&'static str, Vec<u8>)> {
    let dir = quick_scene().parent().map(Path::to_path_buf).unwrap_or_default();
    ["scene.toml", "room.obj", "room.mtl", "short_block.obj", "tall_block.obj", "glass_sphere.obj"]
        .into_iter()
        .map(|name| (name, std::fs::read(dir.join(name)).unwrap_or_else(|error| panic!("reading {name}: {error}"))))
        .collect()
}

/// An OBJ of `triangles` triangles over three vertices.
fn obj_with_triangles(triangles: usize) -> Vec<u8> {
    let mut obj = b"v 0 0 0\nv 1 0 0\nv 0 1 0\n".to_vec();
    for _ in 0..triangles {
        obj.extend_from_slice(b"f 1 2 3\n");
    }
    obj
}

/// The resident memory of process `pid`, in bytes.
fn resident_bytes(pid: i32) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status"))
        .unwrap_or_else(|error| panic!("reading /proc/{pid}/status: {error}"));
    let line = status.lines().find(|line| line.starts_with("VmRSS:")).unwrap_or_else(|| panic!("no VmRSS"));
    let kilobytes: u64 = line.split_whitespace().nth(1).and_then(|field| field.parse().ok()).unwrap_or(0);
    kilobytes * 1024
}

#[test]
fn malformed_uploads_get_clear_statuses_and_the_coordinator_still_renders() {
    let mut farm = TestFarm::start_with_args("hostile-uploads", 10_000, &LOW_LIMITS);
    let url = farm.url.clone();
    let tri = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n".to_vec();
    let toml = scene_toml("tri.obj", "").into_bytes();
    let (toml_len, tri_len) = (toml.len() as u64, tri.len() as u64);
    let files = [("scene.toml", toml_len), ("tri.obj", tri_len)];

    // The stream's shape.
    assert_status(submit(&url, vec![]), Code::InvalidArgument, &["ended before the job spec"]);
    assert_status(submit(&url, vec![chunk(0, tri.clone())]), Code::InvalidArgument, &["first message must be"]);
    assert_status(submit(&url, vec![SubmitRequest { part: None }]), Code::InvalidArgument, &["empty message"]);
    let twice = vec![spec_message(spec("scene.toml", &files)), spec_message(spec("scene.toml", &files))];
    assert_status(submit(&url, twice), Code::InvalidArgument, &["second job spec"]);
    let truncated = vec![spec_message(spec("scene.toml", &files)), chunk(0, toml.clone()), chunk(1, tri[..5].to_vec())];
    assert_status(submit(&url, truncated), Code::InvalidArgument, &["tri.obj", "5 of 32 bytes", "cut short"]);
    let out_of_order = vec![spec_message(spec("scene.toml", &files)), chunk(1, tri.clone()), chunk(0, toml.clone())];
    assert_status(submit(&url, out_of_order), Code::InvalidArgument, &["tri.obj", "out of order"]);
    let back_again = vec![
        spec_message(spec("scene.toml", &files)),
        chunk(0, toml[..10].to_vec()),
        chunk(1, tri.clone()),
        chunk(0, toml[10..].to_vec()),
    ];
    assert_status(submit(&url, back_again), Code::InvalidArgument, &["out of order"]);
    let undeclared = vec![spec_message(spec("scene.toml", &files)), chunk(7, tri.clone())];
    assert_status(submit(&url, undeclared), Code::InvalidArgument, &["file #7", "only 2 declared"]);
    let longer = vec![
        spec_message(spec("scene.toml", &files)),
        chunk(0, toml.clone()),
        chunk(1, [&tri[..], &b"f 1 2 3\n"[..]].concat()),
    ];
    assert_status(submit(&url, longer), Code::InvalidArgument, &["tri.obj", "more bytes than the 32 declared"]);

    // Declarations no bundle may have, refused before any chunk (none is sent).
    let duplicate = spec("scene.toml", &[("scene.toml", 1), ("scene.toml", 1)]);
    assert_status(submit(&url, vec![spec_message(duplicate)]), Code::InvalidArgument, &["appears twice"]);
    for name in ["/etc/passwd", "a/../tri.obj", "./tri.obj", "C:/tri.obj", "meshes//tri.obj", ".."] {
        let bad = spec("scene.toml", &[("scene.toml", toml_len), (name, tri_len)]);
        assert_status(
            submit(&url, vec![spec_message(bad)]),
            Code::InvalidArgument,
            &["not a normalized relative path"],
        );
    }
    let no_main = spec("main.toml", &files);
    assert_status(submit(&url, vec![spec_message(no_main)]), Code::InvalidArgument, &["main.toml", "not among"]);
    let huge_file = spec("scene.toml", &[("scene.toml", u64::MAX)]);
    assert_status(submit(&url, vec![spec_message(huge_file)]), Code::ResourceExhausted, &["per-file limit"]);
    let many: Vec<(String, u64)> = (0..5000).map(|index| (format!("f{index}.obj"), 1)).collect();
    let many: Vec<(&str, u64)> = many.iter().map(|(name, size)| (name.as_str(), *size)).collect();
    assert_status(submit(&url, vec![spec_message(spec("f0.obj", &many))]), Code::ResourceExhausted, &["5000 files"]);
    let over = spec("scene.toml", &[("scene.toml", 8 << 20), ("tri.obj", (8 << 20) + 1)]);
    assert_status(
        submit(&url, vec![spec_message(over)]),
        Code::ResourceExhausted,
        &["scene upload exceeds the coordinator's --max-upload-bytes (16777216)", "16777217 bytes declared"],
    );

    // Scenes that reach outside their bundle: the coordinator never opens a path a client wrote.
    for (obj, mentions) in [
        ("missing.obj", &["missing.obj", "not in"][..]),
        ("../../../../../../etc/passwd", &["etc/passwd", "not in"][..]),
        ("/etc/passwd", &["absolute paths are not allowed"][..]),
    ] {
        let toml = scene_toml(obj, "").into_bytes();
        let result = submit(&url, upload("scene.toml", &[("scene.toml", toml), ("tri.obj", tri.clone())], |_| {}));
        assert_status(result, Code::InvalidArgument, mentions);
    }

    // Every limit, with its flag and value named.
    let big = obj_with_triangles(100_001);
    let result = submit(&url, upload("scene.toml", &[("scene.toml", toml.clone()), ("tri.obj", big)], |_| {}));
    assert_status(result, Code::ResourceExhausted, &["tri.obj", "the coordinator's --max-triangles (100000)"]);
    let twice_toml = format!("{}[[mesh]]\nobj = \"tri.obj\"\n", scene_toml("tri.obj", "")).into_bytes();
    let half = obj_with_triangles(60_000);
    let result = submit(&url, upload("scene.toml", &[("scene.toml", twice_toml), ("tri.obj", half)], |_| {}));
    assert_status(result, Code::ResourceExhausted, &["the coordinator's --max-triangles (100000)"]);
    // Overrides out of range are refused from the spec alone: no chunk follows it here.
    let refused_early = |overrides: fn(&mut JobSpec)| {
        let mut job = spec("scene.toml", &files);
        overrides(&mut job);
        submit(&url, vec![spec_message(job)])
    };
    let pixels = refused_early(|job| (job.width, job.height) = (Some(2000), Some(1000)));
    assert_status(pixels, Code::ResourceExhausted, &["2000x1000", "the coordinator's --max-pixels (1000000)"]);
    assert_status(
        refused_early(|job| job.spp = Some(81)),
        Code::InvalidArgument,
        &["spp: 81", "the coordinator's --max-spp (64)"],
    );
    let depth = refused_early(|job| job.max_depth = Some(9));
    assert_status(depth, Code::InvalidArgument, &["max_depth: 9", "the coordinator's --max-depth (8)"]);
    // Adaptive sampling's depth is its samples: (2^3 + 1)^2 = 81 a pixel at most, more than --max-spp allows.
    let deep = refused_early(|job| (job.sampling, job.max_level) = (Some(Sampling::Adaptive as i32), Some(3)));
    assert_status(
        deep,
        Code::InvalidArgument,
        &["max_level: 3 takes up to 81 samples", "the coordinator's --max-spp (64)"],
    );
    let unknown = refused_early(|job| job.sampling = Some(9));
    assert_status(unknown, Code::InvalidArgument, &["unknown sampling 9"]);
    let preset = refused_early(|job| job.caustic_quality = Some("ultra".into()));
    assert_status(preset, Code::InvalidArgument, &["caustic_quality", "\"ultra\" is not a preset", "\"high\""]);
    let quick = quick_files();
    let nan = submit(
        &url,
        upload("scene.toml", &quick, |job| {
            (job.sampling, job.threshold) = (Some(Sampling::Adaptive as i32), Some(f32::NAN));
        }),
    );
    assert_status(nan, Code::InvalidArgument, &["threshold: NaN is not a finite number >= 0"]);
    let wide = submit(&url, upload("scene.toml", &quick, |job| job.width = Some(10_000)));
    assert_status(wide, Code::ResourceExhausted, &["10000x120", "the coordinator's --max-pixels (1000000)"]);
    let from_file = scene_toml("tri.obj", "max_depth = 20").replace("width = 32", "width = 1000");
    let result =
        submit(&url, upload("scene.toml", &[("scene.toml", from_file.into_bytes()), ("tri.obj", tri.clone())], |_| {}));
    assert_status(result, Code::InvalidArgument, &["the coordinator's --max-depth (8)"]);
    let result = submit(&url, upload("scene.toml", &quick, |job| job.spp = Some(5)));
    assert_status(result, Code::InvalidArgument, &["perfect square"]);
    let result = submit(&url, upload("scene.toml", &quick, |job| job.tile_size = 100_000));
    assert_status(result, Code::InvalidArgument, &["tile size 100000"]);
    let result = submit(&url, upload("scene.toml", &quick, |job| job.format = 42));
    assert_status(result, Code::InvalidArgument, &["unknown output format 42"]);
    let oversized = vec![spec_message(spec("scene.toml", &[("scene.toml", 5 << 20)])), chunk(0, vec![b'#'; 5 << 20])];
    assert_status(
        submit(&url, oversized),
        Code::ResourceExhausted,
        &["the coordinator's --max-message-bytes (4194304)"],
    );

    // A 2 GiB declaration followed by as many bytes as the coordinator will take: refused at the spec, so the
    // coordinator's memory does not grow by anything like the upload (nor even by the upload limit).
    let before = resident_bytes(farm.coordinator_pid());
    let declared = spec("scene.toml", &[("scene.toml", (2 << 30) - 1), ("tri.obj", 1)]);
    let flood = tokio_stream::iter([spec_message(declared)])
        .chain(tokio_stream::iter((0..2048).map(|_| chunk(0, Bytes::from_static(&ZEROS)))));
    let result = block_on(async {
        let mut client = FarmClient::new(channel(&url).await);
        client.submit(flood).await
    });
    assert_status(
        result,
        Code::ResourceExhausted,
        &["the coordinator's --max-upload-bytes (16777216)", "2147483648 bytes declared"],
    );
    let grown = resident_bytes(farm.coordinator_pid()).saturating_sub(before);
    assert!(grown < 16 << 20, "a refused 2 GiB upload grew the coordinator by {grown} bytes");

    // A client that goes away in the middle of its upload leaves no job behind.
    let jobs_before = list(&url).jobs.len();
    block_on(async {
        let mut client = FarmClient::new(channel(&url).await);
        let stalled = tokio_stream::iter([spec_message(spec("scene.toml", &files)), chunk(0, toml.clone())])
            .chain(tokio_stream::pending());
        let cut = tokio::time::timeout(Duration::from_millis(300), client.submit(stalled)).await;
        assert!(cut.is_err(), "the coordinator waits for the rest of the upload: {cut:?}");
    });

    // Unknown job ids.
    block_on(async {
        let mut client = FarmClient::new(channel(&url).await);
        let watched = client.watch(WatchRequest { job_id: 999, coordinator_instance: 0 }).await;
        assert_status(watched.map(|_| ()), Code::NotFound, &["no job 999"]);
        let fetched = client.fetch(FetchRequest { job_id: 999, coordinator_instance: 0, partial: false }).await;
        assert_status(fetched.map(|_| ()), Code::NotFound, &["no job 999"]);
        let cancelled = client.cancel(CancelRequest { job_id: 999, coordinator_instance: 0 }).await;
        assert_status(cancelled, Code::NotFound, &["no job 999"]);
        let zero = client.watch(WatchRequest { job_id: 0, coordinator_instance: 0 }).await;
        assert_status(zero.map(|_| ()), Code::NotFound, &["no job 0"]);
    });
    assert_eq!(list(&url).jobs.len(), jobs_before, "no refused upload made a job");

    // The worker service, called by something that is not a worker, or a confused one.
    hostile_worker_calls(&url);

    // After all of it, a normal job renders to the end, byte for byte as `farm render` makes it (once the
    // fake worker's leaving is counted, so the harness counts the real one).
    wait_for(&url, "the fake worker to leave", Duration::from_secs(10), |listing| listing.workers.is_empty());
    farm.add_worker(2);
    let output = farm.dir.join("after.png");
    let submitted = farm.farm(&["submit", &quick_scene().display().to_string(), "-o", &output.display().to_string()]);
    assert_success(&submitted, "farm submit after the hostile corpus");
    let image = std::fs::read(&output).unwrap_or_else(|error| panic!("reading the image: {error}"));
    assert!(image == reference_png(Some(quick_scene()), &[]), "the image is farm render's, byte for byte");
    assert!(!farm.coordinator_log().contains("panicked"), "{}", farm.coordinator_log());
}

/// Worker calls with wrong ids, wrong hashes and an oversized message.
fn hostile_worker_calls(url: &str) {
    block_on(async {
        let mut client = WorkerClient::new(channel(url).await);
        let short_hash = FetchSceneRequest { worker_id: 1, scene_hash: vec![1, 2, 3].into(), offset: 0 };
        assert_status(client.fetch_scene(short_hash).await.map(|_| ()), Code::InvalidArgument, &["32 bytes"]);
        let unknown = FetchSceneRequest { worker_id: 1, scene_hash: vec![7; 32].into(), offset: 0 };
        assert_status(client.fetch_scene(unknown).await.map(|_| ()), Code::NotFound, &["no scene 070707070707"]);
        assert_status(
            client.lease(LeaseRequest { worker_id: 4242, want: 8, ..LeaseRequest::default() }).await,
            Code::NotFound,
            &["4242"],
        );
        let complete = CompleteRequest { worker_id: 4242, results: vec![], want: 1, ..CompleteRequest::default() };
        assert_status(client.complete(complete).await, Code::NotFound, &["unknown worker 4242"]);
        let join = JoinRequest {
            renderer_version: "someone else's renderer".into(),
            blob_format: farm_proto::blob::BLOB_FORMAT,
            name: "impostor".into(),
            threads: 1,
            ..JoinRequest::default()
        };
        assert_status(client.join(join).await.map(|_| ()), Code::FailedPrecondition, &["renderer version"]);
        // A joined worker sending one result of 5 MiB: tonic refuses it from its length prefix.
        let join = JoinRequest {
            renderer_version: farm_proto::version::RENDERER_VERSION.into(),
            blob_format: farm_proto::blob::BLOB_FORMAT,
            name: "oversized".into(),
            threads: 1,
            ..JoinRequest::default()
        };
        let mut events = client.join(join).await.unwrap_or_else(|status| panic!("join: {status}")).into_inner();
        let worker_id = match events.message().await {
            Ok(Some(event)) => match event.event {
                Some(worker_event::Event::Welcome(welcome)) => welcome.worker_id,
                other => panic!("the first event is not a welcome: {other:?}"),
            },
            other => panic!("no welcome: {other:?}"),
        };
        let result =
            TileResult { job_id: 1, tile: 0, attempt: 1, samples: vec![0; 5 << 20].into(), ..TileResult::default() };
        let oversized = CompleteRequest { worker_id, results: vec![result], want: 0, ..CompleteRequest::default() };
        assert_status(client.complete(oversized).await, Code::OutOfRange, &["too large"]);
    });
}

/// One file of `../shared/scenes/obj-edge-cases` as a scene's mesh: uploaded to the coordinator, and rendered
/// with `farm render` for comparison.
fn edge_case_outcomes(farm: &TestFarm, path: &Path, libraries: &[(String, Vec<u8>)]) {
    let name = path.file_name().and_then(|name| name.to_str()).unwrap_or_else(|| panic!("{path:?}"));
    let mesh = std::fs::read(path).unwrap_or_else(|error| panic!("reading {name}: {error}"));
    let toml = scene_toml(name, "spp = 1").into_bytes();
    let mut files: Vec<(&str, Vec<u8>)> = vec![("scene.toml", toml.clone()), (name, mesh)];
    files.extend(libraries.iter().filter(|(library, _)| library != name).map(|(n, b)| (n.as_str(), b.clone())));
    let submitted = submit(&farm.url, upload("scene.toml", &files, |_| {}));

    let dir = farm.dir.join(&format!("edge-{name}"));
    std::fs::create_dir_all(&dir).unwrap_or_else(|error| panic!("creating {}: {error}", dir.display()));
    for (file, bytes) in &files {
        std::fs::write(dir.join(file), bytes).unwrap_or_else(|error| panic!("writing {file}: {error}"));
    }
    let local = std::process::Command::new(farm_tests::bins::binary("farm"))
        .arg("render")
        .arg(dir.join("scene.toml"))
        .arg("-o")
        .arg(dir.join("local.png"))
        .output()
        .unwrap_or_else(|error| panic!("running farm render: {error}"));
    let local_error =
        String::from_utf8_lossy(&local.stderr).lines().find(|line| line.starts_with("farm: ")).map(str::to_owned);
    match submitted {
        Ok(response) => {
            assert!(local.status.success(), "{name}: the farm took it, farm render refused it: {local_error:?}");
            block_on(async {
                let mut client = FarmClient::new(channel(&farm.url).await);
                let cancelled = client
                    .cancel(CancelRequest {
                        job_id: response.job_id,
                        coordinator_instance: response.coordinator_instance,
                    })
                    .await;
                assert!(cancelled.is_ok(), "{name}: {cancelled:?}");
            });
        }
        Err(status) => {
            assert_eq!(status.code(), Code::InvalidArgument, "{name}: {}", status.message());
            let names_a_file = status.message().contains(name) || status.message().starts_with("scene.toml: ");
            assert!(names_a_file, "{name}: the message names the file: {}", status.message());
            let local_error = local_error.unwrap_or_else(|| panic!("{name}: farm render took what the farm refused"));
            assert!(local_error.contains(status.message()), "{name}: {local_error:?} vs {:?}", status.message());
        }
    }
}

#[test]
fn every_obj_edge_case_as_a_mesh_loads_or_fails_as_farm_render_says() {
    let farm = TestFarm::start("hostile-obj-edge-cases", 10_000);
    let dir = farm_tests::shared_dir().join("scenes").join("obj-edge-cases");
    let mut paths: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|error| panic!("reading {}: {error}", dir.display()))
        .filter_map(|entry| entry.ok().map(|entry| entry.path()))
        .collect();
    paths.sort();
    assert!(paths.len() >= 10, "the edge cases are there: {paths:?}");
    let libraries: Vec<(String, Vec<u8>)> = paths
        .iter()
        .filter(|path| path.extension().is_some_and(|extension| extension == "mtl"))
        .filter_map(|path| Some((path.file_name()?.to_str()?.to_owned(), std::fs::read(path).ok()?)))
        .collect();
    for path in &paths {
        edge_case_outcomes(&farm, path, &libraries);
    }
    assert!(!farm.coordinator_log().contains("panicked"), "{}", farm.coordinator_log());
    assert!(list(&farm.url).jobs.iter().all(|job| job.state != farm_proto::pb::JobState::Queued as i32));
}

#[test]
fn a_full_queue_refuses_jobs_until_one_is_finished() {
    let farm = TestFarm::start_with_args("hostile-queue", 10_000, &["--max-queued-jobs", "2"]);
    let quick = quick_files();
    // No worker: jobs stay queued.
    let first = submit(&farm.url, upload("scene.toml", &quick, |_| {})).unwrap_or_else(|status| panic!("{status}"));
    assert!(submit(&farm.url, upload("scene.toml", &quick, |_| {})).is_ok());
    let refused = submit(&farm.url, upload("scene.toml", &quick, |_| {}));
    assert_status(refused, Code::ResourceExhausted, &["queue is full", "the coordinator's --max-queued-jobs (2)"]);
    let output = farm.dir.join("refused.png");
    let cli = farm.farm(&["submit", &quick_scene().display().to_string(), "-o", &output.display().to_string()]);
    let stderr = String::from_utf8_lossy(&cli.stderr);
    assert_eq!(cli.status.code(), Some(1), "{stderr}");
    assert!(stderr.starts_with("farm: ") && stderr.contains("the coordinator's --max-queued-jobs (2)"), "{stderr}");
    block_on(async {
        let mut client = FarmClient::new(channel(&farm.url).await);
        let cancelled = client
            .cancel(CancelRequest { job_id: first.job_id, coordinator_instance: first.coordinator_instance })
            .await;
        assert!(cancelled.is_ok(), "{cancelled:?}");
    });
    assert!(submit(&farm.url, upload("scene.toml", &quick, |_| {})).is_ok(), "a finished job frees its place");
    assert_eq!(list(&farm.url).jobs.len(), 3);
}
