//! `farm render` as a user runs it: the built binary, the built-in scene, a temporary directory.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// A fresh directory for one test, removed when dropped.
struct TempDir(PathBuf);

impl TempDir {
    fn new(name: &str) -> TempDir {
        let path = std::env::temp_dir().join(format!("farm-render-cli-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&path);
        if let Err(error) = std::fs::create_dir_all(&path) {
            panic!("creating {}: {error}", path.display());
        }
        TempDir(path)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn farm(args: &[&str]) -> Output {
    match Command::new(env!("CARGO_BIN_EXE_farm")).args(args).output() {
        Ok(output) => output,
        Err(error) => panic!("running farm: {error}"),
    }
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// The width and height in a PNG's IHDR chunk, which always comes first.
fn png_size(path: &Path) -> (u32, u32) {
    let bytes = match std::fs::read(path) {
        Ok(bytes) => bytes,
        Err(error) => panic!("reading {}: {error}", path.display()),
    };
    assert!(bytes.len() > 24, "{} is too short for a PNG", path.display());
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "not a PNG signature");
    assert_eq!(&bytes[12..16], b"IHDR");
    let word = |at: usize| u32::from_be_bytes([bytes[at], bytes[at + 1], bytes[at + 2], bytes[at + 3]]);
    (word(16), word(20))
}

/// A failed run: non-zero exit, one line on stderr starting `farm: `, and no panic.
fn assert_one_clear_error(output: &Output, mentions: &str) {
    let stderr = text(&output.stderr);
    assert!(!output.status.success(), "exit status {:?}", output.status);
    assert_eq!(stderr.lines().count(), 1, "stderr: {stderr:?}");
    assert!(stderr.starts_with("farm: "), "stderr: {stderr:?}");
    assert!(stderr.contains(mentions), "stderr: {stderr:?}");
    assert!(!stderr.contains("panicked"), "stderr: {stderr:?}");
}

#[test]
fn renders_the_default_scene_at_a_small_size() {
    let dir = TempDir::new("default");
    let image = dir.0.join("small.png");
    let stats = dir.0.join("stats.json");
    let image_arg = image.display().to_string();
    let stats_arg = stats.display().to_string();
    let output = farm(&[
        "render",
        "-o",
        &image_arg,
        "--width",
        "64",
        "--height",
        "48",
        "--spp",
        "1",
        "--threads",
        "2",
        "--tile",
        "7",
        "--stats-json",
        &stats_arg,
    ]);
    assert!(output.status.success(), "stderr: {}", text(&output.stderr));
    assert_eq!(png_size(&image), (64, 48));
    let stdout = text(&output.stdout);
    assert_eq!(stdout.lines().count(), 1, "stdout: {stdout:?}");
    for word in ["triangles", "primary", "shadow", "reflected", "refracted", "Mrays/s"] {
        assert!(stdout.contains(word), "{word} missing from {stdout:?}");
    }
    let json: serde_json::Value = match std::fs::read_to_string(&stats) {
        Ok(json) => match serde_json::from_str(&json) {
            Ok(value) => value,
            Err(error) => panic!("stats JSON: {error}"),
        },
        Err(error) => panic!("reading the stats: {error}"),
    };
    assert_eq!(json["width"], 64);
    assert_eq!(json["rays"]["primary"], 64 * 48);
    assert!(json["rays"]["shadow"].as_u64().is_some_and(|n| n > 0));
}

#[test]
fn a_16_bit_png_and_an_exr_can_be_written() {
    let dir = TempDir::new("formats");
    let png = dir.0.join("deep.png").display().to_string();
    let output = farm(&["render", "-o", &png, "--width", "16", "--height", "12", "--png16"]);
    assert!(output.status.success(), "{}", text(&output.stderr));
    let bytes = std::fs::read(&png).unwrap_or_default();
    assert_eq!(bytes.get(24), Some(&16), "bit depth");
    let exr = dir.0.join("linear.exr").display().to_string();
    let output = farm(&["render", "-o", &exr, "--width", "16", "--height", "12"]);
    assert!(output.status.success(), "{}", text(&output.stderr));
    let bytes = std::fs::read(&exr).unwrap_or_default();
    assert_eq!(bytes.get(..4), Some(&[0x76, 0x2f, 0x31, 0x01][..]), "EXR magic");
}

#[test]
fn a_missing_scene_file_is_one_clear_error() {
    let dir = TempDir::new("missing");
    let scene = dir.0.join("nowhere.toml").display().to_string();
    let out = dir.0.join("out.png").display().to_string();
    let output = farm(&["render", &scene, "-o", &out]);
    assert_one_clear_error(&output, "nowhere.toml");
    assert!(!Path::new(&out).exists());
}

#[test]
fn a_malformed_scene_file_is_one_clear_error() {
    let dir = TempDir::new("malformed");
    let scene = dir.0.join("broken.toml");
    if let Err(error) = std::fs::write(&scene, "[camera]\neye = [0, 0\nfov_y = 40\n") {
        panic!("writing the scene: {error}");
    }
    let out = dir.0.join("out.png").display().to_string();
    let output = farm(&["render", &scene.display().to_string(), "-o", &out]);
    assert_one_clear_error(&output, "broken.toml");
    assert!(!Path::new(&out).exists());
}

#[test]
fn bad_settings_are_one_clear_error() {
    let dir = TempDir::new("settings");
    let out = dir.0.join("out.png").display().to_string();
    assert_one_clear_error(&farm(&["render", "-o", &out, "--spp", "3"]), "perfect square");
    let jpeg = dir.0.join("out.jpg").display().to_string();
    assert_one_clear_error(&farm(&["render", "-o", &jpeg]), "out.jpg");
    // Errors clap finds itself are one line too.
    assert_one_clear_error(&farm(&["render", "-o", &out, "--tile", "0"]), "--tile");
    assert_one_clear_error(&farm(&["render", "--no-such-flag"]), "--no-such-flag");
}

/// A scene file `scene.toml` in `dir` naming `mesh.obj`, with the given extra TOML.
fn scene_with(dir: &Path, obj: &str, extra_toml: &str) -> String {
    let toml = format!(
        "[camera]\neye = [0, 0, 5]\nlook_at = [0, 0, 0]\nfov_y = 40\n\n[[light]]\nposition = [0, 5, 5]\n\n\
         [[mesh]]\nobj = \"mesh.obj\"\n{extra_toml}"
    );
    let write = |name: &str, text: &str| {
        if let Err(error) = std::fs::write(dir.join(name), text) {
            panic!("writing {name}: {error}");
        }
    };
    write("scene.toml", &toml);
    write("mesh.obj", obj);
    dir.join("scene.toml").display().to_string()
}

#[test]
fn every_bad_scene_input_reaches_the_cli_as_one_clear_line() {
    let quad = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n";
    let cases = [
        ("unknown key", quad, "colour = 3\n", "colour"),
        ("nan", "v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n", "", "mesh.obj"),
        ("infinite", "v 0 0 0\nv 1e39 0 0\nv 0 1 0\nf 1 2 3\n", "", "mesh.obj"),
        ("out of range", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 7\n", "", "mesh.obj"),
        ("index zero", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", "", "mesh.obj"),
        ("empty", "v 0 0 0\n", "", "triangle"),
        ("unknown material", quad, "material = \"nowhere\"\n", "nowhere"),
    ];
    for (what, obj, extra, mentions) in cases {
        let dir = TempDir::new(&what.replace(' ', "-"));
        let scene = scene_with(&dir.0, obj, extra);
        let out = dir.0.join("out.png").display().to_string();
        let output = farm(&["render", &scene, "-o", &out, "--width", "8", "--height", "8"]);
        assert_one_clear_error(&output, mentions);
        assert!(!Path::new(&out).exists(), "{what}: no image is written");
    }
    // The real malformed files of ../shared/scenes/obj-edge-cases that the loader refuses.
    let edge_cases = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/scenes/obj-edge-cases");
    for name in ["invalid-face-definition.obj", "issue-140-zero-face-idx.obj", "test-nan.obj"] {
        let obj = std::fs::read_to_string(edge_cases.join(name)).unwrap_or_default();
        assert!(!obj.is_empty(), "{name} is missing");
        let dir = TempDir::new(name);
        let scene = scene_with(&dir.0, &obj, "");
        let output = farm(&["render", &scene, "-o", &dir.0.join("out.png").display().to_string()]);
        assert_one_clear_error(&output, "mesh.obj");
    }
}

#[test]
fn an_absolute_obj_path_is_refused_as_the_readme_says() {
    let dir = TempDir::new("absolute-obj");
    let scene = dir.0.join("scene.toml");
    let text_of_scene =
        "[camera]\neye = [0, 1, 5]\nlook_at = [0, 0, 0]\nfov_y = 40\n\n[[mesh]]\nobj = \"/data/spot.obj\"\n";
    if let Err(error) = std::fs::write(&scene, text_of_scene) {
        panic!("writing {}: {error}", scene.display());
    }
    let output = farm(&["render", &scene.display().to_string(), "-o", &dir.0.join("x.png").display().to_string()]);
    let message = "[[mesh]] #1 obj \"/data/spot.obj\": absolute paths are not allowed: write it relative to the file \
                   that names it";
    assert_one_clear_error(&output, message);
    let readme = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../README.md"))
        .unwrap_or_else(|error| panic!("reading the README: {error}"));
    // The README quotes the message (wrapped over two lines), so an operator knows the rule before meeting it.
    let readme = readme.split_whitespace().collect::<Vec<_>>().join(" ");
    assert!(readme.contains(&message.split_whitespace().collect::<Vec<_>>().join(" ")), "the README quotes it");
}

/// `farm render` with `TILEFARM_SIMD` set to `path`.
fn farm_on_simd_path(path: &str, args: &[&str]) -> Output {
    match Command::new(env!("CARGO_BIN_EXE_farm")).env("TILEFARM_SIMD", path).args(args).output() {
        Ok(output) => output,
        Err(error) => panic!("running farm: {error}"),
    }
}

#[test]
fn every_simd_path_renders_the_same_bytes() {
    let dir = TempDir::new("simd");
    let mut images = Vec::new();
    for path in farm_core::octree::SimdPath::available() {
        let image = dir.0.join(format!("{}.png", path.name()));
        let image_arg = image.display().to_string();
        let args = ["render", "-o", &image_arg, "--width", "96", "--height", "72", "--spp", "4", "--tile", "13"];
        let output = farm_on_simd_path(path.name(), &args);
        assert!(output.status.success(), "{}: {}", path.name(), text(&output.stderr));
        match std::fs::read(&image) {
            Ok(bytes) => images.push((path.name(), bytes)),
            Err(error) => panic!("reading {}: {error}", image.display()),
        }
    }
    let (first, reference) = &images[0];
    for (name, bytes) in &images[1..] {
        assert!(bytes == reference, "the {name} path's image differs from the {first} path's");
    }
}

#[test]
fn an_unknown_simd_path_is_one_clear_error() {
    let output = farm_on_simd_path("sse9", &["render", "--width", "8", "--height", "8"]);
    assert_eq!(output.status.code(), Some(2));
    assert_one_clear_error(&output, "TILEFARM_SIMD=\"sse9\" is not a SIMD path (expected auto, baseline or avx2)");
}

#[test]
fn adaptive_sampling_gives_the_same_bytes_and_map_on_every_simd_path_and_tiling() {
    let dir = TempDir::new("adaptive");
    let mut outputs = Vec::new();
    for path in farm_core::octree::SimdPath::available() {
        for tile in ["5", "16"] {
            let name = format!("{}-{tile}", path.name());
            let [image, map, stats] =
                [".png", "-map.png", ".json"].map(|end| dir.0.join(format!("{name}{end}")).display().to_string());
            let args = [
                "render",
                "-o",
                &image,
                "--width",
                "80",
                "--height",
                "60",
                "--sampling",
                "adaptive",
                "--max-level",
                "3",
                "--tile",
                tile,
                "--sampling-map",
                &map,
                "--stats-json",
                &stats,
            ];
            let output = farm_on_simd_path(path.name(), &args);
            assert!(output.status.success(), "{name}: {}", text(&output.stderr));
            let summary = text(&output.stdout) + &text(&output.stderr);
            assert!(summary.contains("rays a pixel; levels 0: "), "{summary}");
            let read = |file: &str| match std::fs::read(file) {
                Ok(bytes) => bytes,
                Err(error) => panic!("reading {file}: {error}"),
            };
            assert_eq!(png_size(Path::new(&map)), (80, 60));
            let report: serde_json::Value = match serde_json::from_slice(&read(&stats)) {
                Ok(report) => report,
                Err(error) => panic!("{stats}: {error}"),
            };
            let levels: Vec<u64> =
                report["levels"].as_array().into_iter().flatten().filter_map(|n| n.as_u64()).collect();
            assert_eq!(levels.iter().sum::<u64>(), 80 * 60, "{report}");
            assert_eq!(levels.len(), 4, "the default scene's edges reach level 3: {report}");
            assert!(report["rays_per_pixel"].as_f64().is_some_and(|rays| rays > 1.0 && rays < 81.0), "{report}");
            outputs.push((name, read(&image), read(&map)));
        }
    }
    for (name, image, map) in &outputs[1..] {
        assert!(*image == outputs[0].1, "{name}: the image differs from {}'s", outputs[0].0);
        assert!(*map == outputs[0].2, "{name}: the sampling map differs from {}'s", outputs[0].0);
    }
}

#[test]
fn a_sampling_map_of_a_grid_and_a_stray_knob_are_one_clear_error_each() {
    let dir = TempDir::new("sampling-errors");
    let map = dir.0.join("map.png").display().to_string();
    let image = dir.0.join("out.png").display().to_string();
    let output = farm(&["render", "-o", &image, "--width", "8", "--height", "8", "--sampling-map", &map]);
    assert_one_clear_error(&output, "--sampling-map draws the levels of adaptive sampling");
    assert!(!Path::new(&image).exists(), "refused before rendering");
    let output = farm(&["render", "-o", &image, "--width", "8", "--height", "8", "--threshold", "0.2"]);
    assert_one_clear_error(&output, "threshold: applies to adaptive sampling");
    let output = farm(&["render", "-o", &image, "--sampling", "adaptive", "--spp", "16"]);
    assert_one_clear_error(&output, "spp: applies to grid sampling");
    let output = farm(&["render", "-o", &image, "--sampling", "adaptive", "--max-level", "6"]);
    assert_one_clear_error(&output, "max_level: 6 is more than 5");
    let output = farm(&["render", "-o", &image, "--sampling", "random"]);
    assert!(!output.status.success() && text(&output.stderr).contains("use grid or adaptive"));
}

/// A glass ball over a floor, its caustic in the ball's shadow; `render` is put in its `[render]` table.
fn glass_ball(dir: &Path, name: &str, render: &str) -> String {
    let scene = dir.join(name);
    let text = format!(
        "[camera]\neye = [0, 2, 4]\nlook_at = [0, 0, 0]\nfov_y = 40\n\n[render]\nwidth = 48\nheight = 36\n{render}\n\n\
         [[light]]\nposition = [0, 3, 0]\nintensity = 1\n\n[[sphere]]\nmaterial = \"glass\"\nscale = 0.5\n\
         translate = [0, 0.8, 0]\nsubdivisions = 2\n\n[[plane]]\nscale = 4\n\n\
         [material.glass]\nkd = 0\nkt = 0.9\nior = 1.5\n"
    );
    if let Err(error) = std::fs::write(&scene, text) {
        panic!("writing the scene: {error}");
    }
    scene.display().to_string()
}

/// The image's bytes and the caustic triangles the pass made, rendering `scene` with `args`.
fn render_with(dir: &Path, scene: &str, args: &[&str]) -> (Vec<u8>, u64) {
    let (image, stats) = (dir.join("caustics.png"), dir.join("caustics.json"));
    let (image_arg, stats_arg) = (image.display().to_string(), stats.display().to_string());
    let mut all = vec!["render", scene, "-o", &image_arg, "--stats-json", &stats_arg];
    all.extend_from_slice(args);
    let output = farm(&all);
    assert!(output.status.success(), "{all:?}: {}", text(&output.stderr));
    let json: serde_json::Value = match std::fs::read_to_string(&stats).map(|json| serde_json::from_str(&json)) {
        Ok(Ok(value)) => value,
        other => panic!("the stats JSON: {other:?}"),
    };
    let triangles = json["caustic_triangles"].as_u64().unwrap_or_default();
    (std::fs::read(&image).unwrap_or_default(), triangles)
}

#[test]
fn caustic_quality_comes_from_the_scene_file_or_the_flag_alike() {
    let dir = TempDir::new("caustic-quality");
    let plain = glass_ball(&dir.0, "plain.toml", "");
    let high = glass_ball(&dir.0, "high.toml", "caustic_quality = \"high\"");
    let (medium_image, medium_triangles) = render_with(&dir.0, &plain, &[]);
    let (high_image, high_triangles) = render_with(&dir.0, &high, &[]);
    let (flag_image, flag_triangles) = render_with(&dir.0, &plain, &["--caustic-quality", "high"]);
    assert!(medium_triangles > 0, "the ball makes a caustic");
    assert!(high_triangles > medium_triangles, "{high_triangles} against {medium_triangles} caustic triangles");
    assert!(high_image != medium_image, "a finer caustic changes the image");
    assert_eq!(flag_triangles, high_triangles);
    assert!(flag_image == high_image, "--caustic-quality high renders what caustic_quality = \"high\" does");
    // The flag replaces the file's preset and keys; "3" is the same level as "high".
    let (level_image, _) = render_with(&dir.0, &high, &["--caustic-quality", "3", "--threads", "1", "--tile", "5"]);
    assert!(level_image == high_image, "the same quality gives the same bytes with other threads and tiles");
    let (back_image, _) = render_with(&dir.0, &high, &["--caustic-quality", "medium"]);
    assert!(back_image == medium_image, "--caustic-quality medium overrides the file's high");
}

#[test]
fn a_wrong_caustic_quality_is_a_clear_error() {
    let dir = TempDir::new("caustic-quality-wrong");
    let scene = glass_ball(&dir.0, "wrong.toml", "caustic_quality = 9");
    let out = dir.0.join("out.png").display().to_string();
    assert_one_clear_error(&farm(&["render", &scene, "-o", &out]), "caustic_quality");
    let plain = glass_ball(&dir.0, "plain.toml", "");
    let output = farm(&["render", &plain, "-o", &out, "--caustic-quality", "ultra"]);
    assert!(!output.status.success());
    let stderr = text(&output.stderr);
    assert!(stderr.contains("--caustic-quality") && stderr.contains("\"low\", \"medium\", \"high\""), "{stderr:?}");
    assert!(!Path::new(&out).exists());
}
