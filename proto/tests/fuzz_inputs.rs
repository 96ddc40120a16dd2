//! A deterministic mutation fuzzer for what a coordinator and a worker read from others: the scene parser (a
//! bundle's TOML, OBJ and MTL files, through `Scene::load_limited`, and preparing what loads) and the scene
//! decoder (`SceneBlob::decode`). It mutates real files: the default scene, every file of
//! `../shared/scenes/obj-edge-cases` and the small models of `../shared/scenes/models` as a scene's glass mesh, and
//! the default scene's blob (raw, and with the payload mutated behind a correct header and hash, so bincode
//! itself is reached). Every case must end without a panic, within a time bound (a watchdog thread), and the
//! process's peak memory must stay bounded.
//!
//! In the test suite it runs for two seconds per target. By hand, for minutes (the seed makes a run
//! reproducible; a failing case is written to `target/fuzz-failure.bin`):
//!
//! ```sh
//! FARM_FUZZ_SECONDS=300 FARM_FUZZ_SEED=7 cargo test --release -p farm-proto --test proto fuzz_inputs -- --nocapture
//! ```

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use farm_core::render::{default_scene_bundle, PreparedScene};
use farm_core::scene::{Scene, SceneBundle};
use farm_proto::blob::SceneBlob;

/// How long one case may take before the watchdog calls it a hang: parsing and preparing the largest seed
/// takes well under a second in a test build.
const CASE_TIMEOUT: Duration = Duration::from_secs(20);
/// The triangle limit the fuzzed scenes load with (the coordinator's default is far above what the seeds have).
const MAX_TRIANGLES: usize = 1 << 20;
/// Scenes up to this many triangles are also prepared (octree and caustics), as the coordinator does.
const PREPARE_TRIANGLES: usize = 2_000;
/// Scenes up to this many triangles are prepared with their caustic pass.
const CAUSTIC_TRIANGLES: usize = 200;
/// The peak resident memory the whole run may reach.
const MAX_PEAK_BYTES: u64 = 3 << 30;

/// SplitMix64: small, fast, and the same sequence everywhere for a seed.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// A number in `0..bound` (0 for an empty range).
    fn below(&mut self, bound: usize) -> usize {
        if bound == 0 {
            0
        } else {
            (self.next() % bound as u64) as usize
        }
    }
}

/// Text that parsers tend to get wrong: numbers at the edges of their types, indices at the edges of the
/// file, separators, paths out of the bundle, keys and statements of the formats.
const TOKENS: &[&str] = &[
    "0",
    "-0",
    "1",
    "-1",
    "2147483647",
    "-2147483648",
    "4294967296",
    "18446744073709551616",
    "1e38",
    "-1e38",
    "1e39",
    "3.4028236e38",
    "1e-45",
    "nan",
    "NaN",
    "inf",
    "-inf",
    "0x10",
    "1/2/3",
    "//",
    "/",
    "-1/-1/-1",
    "0/0/0",
    " ",
    "\t",
    "\n",
    "\r\n",
    "\\",
    "\"",
    "'",
    "#",
    "=",
    "[",
    "]",
    "[[mesh]]",
    "[render]",
    "[camera]",
    "[[light]]",
    "[material.x]",
    "obj = \"../../x.obj\"",
    "obj = \"/etc/passwd\"",
    "width = 65536",
    "spp = 4096",
    "max_depth = 64",
    "fov_y = 179.999",
    "scale = 0",
    "scale = 1e30",
    "rotate = [1e30, 0, 0]",
    "f ",
    "v ",
    "vn ",
    "vt ",
    "usemtl ",
    "mtllib ",
    "newmtl ",
    "illum 99",
    "Ns -1",
    "Ni 0",
    "d 2",
    "Tr -1",
    "Kd 1",
    "Tf 0 0",
    "f 1 2 3 4 5 6 7 8 9",
    "f -1 -2 -3",
    "f 0 0 0",
    "f 1",
    "v 1e39 0 0",
    "mtllib ../../../../etc/passwd",
    "\u{0}",
    "\u{feff}",
    "é",
    "\u{10ffff}",
];

/// Mutates `bytes` in place with 1 to 8 random edits.
fn mutate(rng: &mut Rng, bytes: &mut Vec<u8>) {
    for _ in 0..1 + rng.below(8) {
        let at = rng.below(bytes.len() + 1);
        match rng.below(7) {
            0 if at < bytes.len() => bytes[at] ^= 1 << rng.below(8),
            1 if at < bytes.len() => bytes[at] = rng.next() as u8,
            2 => {
                let end = (at + 1 + rng.below(64)).min(bytes.len());
                bytes.drain(at.min(end)..end);
            }
            3 => {
                let end = (at + 1 + rng.below(256)).min(bytes.len());
                let copy = bytes[at.min(end)..end].to_vec();
                let to = rng.below(bytes.len() + 1);
                bytes.splice(to..to, copy);
            }
            4 => bytes.truncate(at),
            5 if at + 8 <= bytes.len() => {
                // An integer at its edges, where a binary format keeps its lengths.
                let value: u64 = [0, 1, u64::MAX, 1 << 60, 1 << 32, u32::MAX as u64, 0x8000_0000][rng.below(7)];
                bytes[at..at + 8].copy_from_slice(&value.to_le_bytes());
            }
            _ => {
                let token = TOKENS[rng.below(TOKENS.len())].as_bytes();
                bytes.splice(at..at, token.iter().copied());
            }
        }
    }
}

/// The shared scenes directory beside the project.
fn shared_scenes() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..").join("..").join("shared").join("scenes")
}

/// The seed bundles: the default scene, and a small scene around each edge-case file and small model.
fn seed_bundles() -> Vec<SceneBundle> {
    let mut seeds = vec![default_scene_bundle().unwrap_or_else(|error| panic!("the default scene: {error}"))];
    let mut meshes: Vec<PathBuf> = Vec::new();
    let mut libraries: Vec<(String, Vec<u8>)> = Vec::new();
    let edge_cases = shared_scenes().join("obj-edge-cases");
    for entry in std::fs::read_dir(&edge_cases).unwrap_or_else(|error| panic!("{}: {error}", edge_cases.display())) {
        let path = entry.unwrap_or_else(|error| panic!("listing the edge cases: {error}")).path();
        match path.extension().and_then(|extension| extension.to_str()) {
            Some("mtl") => libraries.push((file_name(&path), read(&path))),
            _ => meshes.push(path),
        }
    }
    for model in ["suzanne.obj", "cow.obj", "teapot.obj"] {
        meshes.push(shared_scenes().join("models").join(model));
    }
    meshes.sort();
    for mesh in meshes {
        let name = file_name(&mesh);
        let toml = format!(
            "[camera]\neye = [0, 0, 5]\nlook_at = [0, 0, 0]\nfov_y = 40\n[render]\nwidth = 8\nheight = 8\n\
             [[light]]\nposition = [0, 5, 5]\n[[mesh]]\nobj = \"{name}\"\nmaterial = \"glass\"\n\
             [material.glass]\nkt = 0.9\nkr = 0.1\nfresnel = true\n"
        );
        let mut files = vec![("scene.toml".to_owned(), toml.into_bytes()), (name.clone(), read(&mesh))];
        files.extend(libraries.iter().filter(|(library, _)| *library != name).cloned());
        seeds.push(SceneBundle::from_memory("scene.toml", files).unwrap_or_else(|error| panic!("{name}: {error}")));
    }
    seeds
}

fn file_name(path: &std::path::Path) -> String {
    path.file_name().and_then(|name| name.to_str()).unwrap_or_else(|| panic!("{path:?}")).to_owned()
}

fn read(path: &std::path::Path) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|error| panic!("reading {}: {error}", path.display()))
}

/// The process's peak resident memory so far (VmHWM), in bytes.
fn peak_resident_bytes() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let line = status.lines().find(|line| line.starts_with("VmHWM:")).unwrap_or("VmHWM: 0 kB");
    line.split_whitespace().nth(1).and_then(|field| field.parse::<u64>().ok()).unwrap_or(0) * 1024
}

/// How long each target runs: `FARM_FUZZ_SECONDS`, or two seconds.
fn budget() -> Duration {
    let seconds = std::env::var("FARM_FUZZ_SECONDS").ok().and_then(|value| value.parse().ok()).unwrap_or(2.0);
    Duration::from_secs_f64(seconds)
}

/// The run's seed: `FARM_FUZZ_SEED`, or 1.
fn seed() -> u64 {
    std::env::var("FARM_FUZZ_SEED").ok().and_then(|value| value.parse().ok()).unwrap_or(1)
}

/// Runs `case` on fresh inputs from `make` until the budget is spent, on a thread watched for hangs; a panic
/// or a hang writes the input to `target/fuzz-failure.bin` and fails the test. Returns the cases run.
fn fuzz(target: &str, make: impl Fn(&mut Rng) -> Vec<u8> + Send + 'static, case: fn(&[u8]) -> Outcome) -> u64 {
    let done = Arc::new(AtomicU64::new(0));
    let current: Arc<Mutex<Vec<u8>>> = Arc::default();
    let (runner_done, runner_current) = (Arc::clone(&done), Arc::clone(&current));
    let budget = budget();
    let mut rng = Rng(seed() ^ target.len() as u64);
    let runner = std::thread::spawn(move || {
        let started = Instant::now();
        let mut outcomes = [0_u64; 3];
        while started.elapsed() < budget {
            let input = make(&mut rng);
            *runner_current.lock().unwrap_or_else(std::sync::PoisonError::into_inner) = input.clone();
            match catch_unwind(AssertUnwindSafe(|| case(&input))) {
                Ok(outcome) => outcomes[outcome as usize] += 1,
                Err(_) => return Err(input),
            }
            runner_done.fetch_add(1, Ordering::Relaxed);
        }
        Ok(outcomes)
    });
    let mut last = (0, Instant::now());
    while !runner.is_finished() {
        std::thread::sleep(Duration::from_millis(50));
        let count = done.load(Ordering::Relaxed);
        if count != last.0 {
            last = (count, Instant::now());
        } else if last.1.elapsed() > CASE_TIMEOUT {
            let input = current.lock().unwrap_or_else(std::sync::PoisonError::into_inner).clone();
            save_failure(&input);
            panic!("{target}: case {count} ran for more than {CASE_TIMEOUT:?} (saved to target/fuzz-failure.bin)");
        }
    }
    match runner.join() {
        Ok(Ok([refused, accepted, prepared])) => {
            let count = done.load(Ordering::Relaxed);
            println!("{target}: {count} cases, {refused} refused, {accepted} accepted, {prepared} prepared");
            count
        }
        Ok(Err(input)) => {
            save_failure(&input);
            panic!("{target}: a case panicked (saved to target/fuzz-failure.bin)")
        }
        Err(_) => panic!("{target}: the fuzzing thread died"),
    }
}

/// What a case did with its input.
#[derive(Clone, Copy)]
enum Outcome {
    /// A clear error.
    Refused = 0,
    /// Loaded or decoded.
    Accepted = 1,
    /// Loaded and prepared.
    Prepared = 2,
}

fn save_failure(input: &[u8]) {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..").join("target").join("fuzz-failure.bin");
    let _ = std::fs::write(path, input);
}

/// A bundle as bytes, so a failing case can be saved and replayed: the names and contents, length-prefixed.
fn pack(bundle: &SceneBundle) -> Vec<u8> {
    let mut bytes = Vec::new();
    let mut field = |data: &[u8]| {
        bytes.extend_from_slice(&(data.len() as u64).to_le_bytes());
        bytes.extend_from_slice(data);
    };
    field(bundle.scene_name.as_bytes());
    for (name, data) in &bundle.files {
        field(name.as_bytes());
        field(data);
    }
    bytes
}

/// [`pack`]'s inverse.
fn unpack(mut bytes: &[u8]) -> SceneBundle {
    let mut fields = Vec::new();
    while bytes.len() >= 8 {
        let (len, rest) = bytes.split_at(8);
        let len = u64::from_le_bytes(len.try_into().unwrap_or([0; 8])) as usize;
        let (field, rest) = rest.split_at(len.min(rest.len()));
        fields.push(field.to_vec());
        bytes = rest;
    }
    let mut fields = fields.into_iter();
    let scene_name = String::from_utf8_lossy(&fields.next().unwrap_or_default()).into_owned();
    let mut files = std::collections::BTreeMap::new();
    while let (Some(name), Some(data)) = (fields.next(), fields.next()) {
        files.insert(String::from_utf8_lossy(&name).into_owned(), data);
    }
    SceneBundle { scene_name, files }
}

/// Loads a packed bundle, and prepares it if it is small.
fn load_case(packed: &[u8]) -> Outcome {
    let bundle = unpack(packed);
    match Scene::load_limited(&bundle, MAX_TRIANGLES) {
        Err(error) => {
            let message = error.to_string();
            assert!(!message.is_empty() && !message.contains('\n'), "one line: {message:?}");
            Outcome::Refused
        }
        Ok(mut scene) if scene.triangles.len() <= PREPARE_TRIANGLES => {
            // The caustic pass takes seconds on the default scene; it runs on the small scenes only.
            if scene.triangles.len() > CAUSTIC_TRIANGLES {
                scene.render.caustics = farm_core::scene::CausticsMode::Off;
            }
            let prepared = PreparedScene::prepare_with(
                scene,
                &farm_core::caustics::CausticParams { threads: 1, ..Default::default() },
            );
            let blob = SceneBlob::encode(&prepared).unwrap_or_else(|error| panic!("encoding: {error}"));
            assert!(SceneBlob::decode(blob.bytes(), blob.hash()).is_ok(), "a fresh blob decodes");
            Outcome::Prepared
        }
        Ok(_) => Outcome::Accepted,
    }
}

/// Decodes a blob, checked against the hash its own header claims (what a worker checks when the job names
/// that hash).
fn decode_case(bytes: &[u8]) -> Outcome {
    let mut claimed = [0; 32];
    if let Some(hash) = bytes.get(12..44) {
        claimed.copy_from_slice(hash);
    }
    match SceneBlob::decode(bytes, &claimed) {
        Ok(_) => Outcome::Accepted,
        Err(error) => {
            assert!(!error.to_string().is_empty());
            Outcome::Refused
        }
    }
}

/// The default scene's blob, prepared once.
fn default_blob() -> SceneBlob {
    let bundle = default_scene_bundle().unwrap_or_else(|error| panic!("the default scene: {error}"));
    let scene = Scene::load(&bundle).unwrap_or_else(|error| panic!("the default scene: {error}"));
    SceneBlob::encode(&PreparedScene::prepare(scene)).unwrap_or_else(|error| panic!("encoding: {error}"))
}

/// The blob's header length (its version string's length is in the header).
fn header_len(blob: &[u8]) -> usize {
    54 + usize::from(u16::from_le_bytes([blob[52], blob[53]]))
}

#[test]
fn fuzz_the_scene_parser() {
    let seeds = seed_bundles();
    let cases = fuzz(
        "scene parser",
        move |rng| {
            let mut bundle = seeds[rng.below(seeds.len())].clone();
            let names: Vec<String> = bundle.files.keys().cloned().collect();
            // The scene file most often, since it decides what else is read.
            let name =
                if rng.below(3) == 0 { bundle.scene_name.clone() } else { names[rng.below(names.len())].clone() };
            if let Some(bytes) = bundle.files.get_mut(&name) {
                mutate(rng, bytes);
            }
            pack(&bundle)
        },
        load_case,
    );
    assert!(cases > 0);
    assert!(peak_resident_bytes() < MAX_PEAK_BYTES, "peak memory {} bytes", peak_resident_bytes());
}

#[test]
fn fuzz_the_scene_decoder() {
    let blob = default_blob().bytes().to_vec();
    let cases = fuzz(
        "scene decoder",
        move |rng| {
            let mut bytes = blob.clone();
            if rng.below(4) == 0 {
                // The raw blob: the header and hash checks.
                mutate(rng, &mut bytes);
                return bytes;
            }
            // The payload behind a correct header and hash, as a buggy or hostile coordinator could send it.
            let header = header_len(&bytes);
            let mut payload = bytes.split_off(header);
            mutate(rng, &mut payload);
            let hash = blake3::hash(&payload);
            bytes[12..44].copy_from_slice(hash.as_bytes());
            bytes[44..52].copy_from_slice(&(payload.len() as u64).to_le_bytes());
            bytes.extend_from_slice(&payload);
            bytes
        },
        decode_case,
    );
    assert!(cases > 0);
    assert!(peak_resident_bytes() < MAX_PEAK_BYTES, "peak memory {} bytes", peak_resident_bytes());
}

/// Replays `target/fuzz-failure.bin` (`FARM_FUZZ_REPLAY=parser` or `=decoder`), to debug a failure.
#[test]
fn replay_a_saved_failure() {
    let Ok(target) = std::env::var("FARM_FUZZ_REPLAY") else { return };
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..").join("target").join("fuzz-failure.bin");
    let input = read(&path);
    match target.as_str() {
        "parser" => {
            load_case(&input);
        }
        _ => {
            decode_case(&input);
        }
    }
}
