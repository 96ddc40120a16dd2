//! `farm trace-rays` as a user runs it: the real binary, raykit's file formats, one JSON line last, and one
//! clear line for bad input.

use std::path::PathBuf;
use std::process::Command;

use farm_core::geometry::Ray;
use glam::Vec3;

fn farm() -> Command {
    Command::new(env!("CARGO_BIN_EXE_farm"))
}

fn scratch_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("farm-trace-rays-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn traces_raykit_files_and_reports_json() {
    let dir = scratch_dir("ok");
    let obj = dir.join("quad.obj");
    // One quad, split as a fan into triangles 0 and 1.
    std::fs::write(&obj, "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n").unwrap();
    let rays = [
        Ray::new(Vec3::new(0.75, 0.25, 1.0), Vec3::new(0.0, 0.0, -1.0)), // triangle 0, t = 1
        Ray::new(Vec3::new(0.25, 0.75, -2.0), Vec3::new(0.0, 0.0, 1.0)), // triangle 1 from behind, t = 2
        Ray::new(Vec3::new(2.0, 2.0, 1.0), Vec3::new(0.0, 0.0, -1.0)),   // a miss
    ];
    farm_core::rays::write_rays(&dir.join("in.rays"), &rays).unwrap();
    let out = farm()
        .args(["trace-rays", obj.to_str().unwrap(), dir.join("in.rays").to_str().unwrap()])
        .arg(dir.join("out.hits"))
        .args(["--threads", "2"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8_lossy(&out.stdout);
    let report: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    for key in ["build_s", "trace_s", "mrays_per_s", "threads", "triangles"] {
        assert!(report.get(key).is_some(), "{key} missing from {report}");
    }
    assert_eq!(report["triangles"], 2);
    assert_eq!(report["threads"], 2);
    let hits = std::fs::read(dir.join("out.hits")).unwrap();
    let hit = |i: usize| {
        let b = &hits[8 * i..8 * i + 8];
        (i32::from_le_bytes([b[0], b[1], b[2], b[3]]), f32::from_le_bytes([b[4], b[5], b[6], b[7]]))
    };
    assert_eq!(hits.len(), 24);
    assert_eq!(hit(0), (0, 1.0));
    assert_eq!(hit(1), (1, 2.0));
    assert_eq!(hit(2), (-1, f32::INFINITY));
}

#[test]
fn bad_input_is_one_clear_line() {
    let dir = scratch_dir("bad");
    let obj = dir.join("tri.obj");
    std::fs::write(&obj, "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
    std::fs::write(dir.join("short.rays"), [0u8; 30]).unwrap();
    std::fs::write(dir.join("bad.obj"), "v 0 0 0\nv 1 0 0\nf 1 2 9\n").unwrap();
    std::fs::write(dir.join("one.rays"), [0.2f32, 0.2, 1.0, 0.0, 0.0, -1.0].map(f32::to_le_bytes).concat()).unwrap();
    let packets_alone = [obj.display().to_string(), dir.join("one.rays").display().to_string()];
    let packets_alone = [&packets_alone[..], &["--packets".into(), "--traversal".into(), "seed".into()]].concat();
    let cases: [(Vec<String>, &str); 5] = [
        (vec![dir.join("missing.obj").display().to_string(), "x.rays".into()], "missing.obj"),
        (vec![obj.display().to_string(), dir.join("short.rays").display().to_string()], "24-byte"),
        (vec![dir.join("bad.obj").display().to_string(), dir.join("short.rays").display().to_string()], "line 3"),
        (vec![obj.display().to_string(), dir.join("nope.rays").display().to_string()], "nope.rays"),
        (packets_alone, "--packets needs the robust traversal"),
    ];
    for (args, expected) in cases {
        let out = farm().arg("trace-rays").args(&args).arg(dir.join("o.hits")).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} should fail");
        assert_eq!(stderr.trim().lines().count(), 1, "one line: {stderr}");
        assert!(stderr.contains(expected), "{args:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{stderr}");
    }
}

#[test]
fn every_simd_path_with_and_without_packets_writes_the_same_hits_and_names_itself() {
    let dir = scratch_dir("simd");
    let obj = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/scenes/models/suzanne.obj");
    // Rays from a shell around the model towards points near its vertices: hits, misses and grazing rays.
    let vertices: Vec<Vec3> = std::fs::read_to_string(&obj)
        .unwrap()
        .lines()
        .filter_map(|line| line.strip_prefix("v "))
        .map(|xyz| {
            let c: Vec<f32> = xyz.split_whitespace().map(|n| n.parse().unwrap()).collect();
            Vec3::new(c[0], c[1], c[2])
        })
        .collect();
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut unit = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0
    };
    let mut rays: Vec<Ray> = (0..20_000)
        .map(|i| {
            let origin = Vec3::new(unit(), unit(), unit()).normalize_or(Vec3::X) * 4.0;
            let target = vertices[i * 7919 % vertices.len()] + Vec3::new(unit(), unit(), unit()) * 0.05;
            Ray::new(origin, target - origin)
        })
        .collect();
    // And coherent rays, a camera's rows, which `--packets` traces 8 at a time.
    let eye = Vec3::new(0.3, 0.2, 4.0);
    rays.extend((0..20_000).map(|i| {
        let (x, y) = ((i % 200) as f32 / 200.0 - 0.5, (i / 200) as f32 / 100.0 - 0.5);
        Ray::new(eye, Vec3::new(x * 1.5, y * 1.5, -4.0))
    }));
    farm_core::rays::write_rays(&dir.join("in.rays"), &rays).unwrap();
    let mut outputs = Vec::new();
    for path in farm_core::octree::SimdPath::available() {
        for packets in [false, true] {
            let name = format!("{}{}", path.name(), if packets { " --packets" } else { "" });
            let hits = dir.join(format!("{}-{packets}.hits", path.name()));
            let out = farm()
                .env("TILEFARM_SIMD", path.name())
                .args(["trace-rays", obj.to_str().unwrap(), dir.join("in.rays").to_str().unwrap()])
                .arg(&hits)
                .args(packets.then_some("--packets"))
                .output()
                .unwrap();
            assert!(out.status.success(), "{name}: {}", String::from_utf8_lossy(&out.stderr));
            let stdout = String::from_utf8_lossy(&out.stdout);
            let report: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
            assert_eq!(report["simd"], path.name());
            assert_eq!(report["packets"], packets);
            assert!(report["hits"].as_u64().unwrap() > 15_000, "{report}");
            outputs.push((name, std::fs::read(&hits).unwrap()));
        }
    }
    for (name, bytes) in &outputs[1..] {
        assert!(*bytes == outputs[0].1, "the hits of {name} differ from those of {}", outputs[0].0);
    }
}
