//! Every embedded WGSL kernel parses and validates with naga (no GPU needed), and
//! every `.wgsl` file in `src/gpu/shaders/` is embedded.

use std::collections::BTreeSet;

#[test]
fn every_shader_parses_and_validates() {
    let sources = l2m_nn::gpu::shader_sources();
    assert!(
        sources.len() >= 20,
        "expected the full kernel set, got {}",
        sources.len()
    );
    let mut failures = Vec::new();
    for (name, src) in &sources {
        let module = match naga::front::wgsl::parse_str(src) {
            Ok(m) => m,
            Err(e) => {
                failures.push(format!("{name}: parse error:\n{}", e.emit_to_string(src)));
                continue;
            }
        };
        let mut validator = naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::default(),
        );
        if let Err(e) = validator.validate(&module) {
            failures.push(format!(
                "{name}: validation error:\n{}",
                e.emit_to_string(src)
            ));
            continue;
        }
        let entries: Vec<&str> = module
            .entry_points
            .iter()
            .map(|e| e.name.as_str())
            .collect();
        if entries != ["main"] {
            failures.push(format!(
                "{name}: expected one entry point `main`, got {entries:?}"
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
}

#[test]
fn every_wgsl_file_is_embedded() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("src/gpu/shaders");
    let on_disk: BTreeSet<String> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", dir.display()))
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".wgsl"))
        .collect();
    let embedded: BTreeSet<String> = l2m_nn::gpu::shader_sources()
        .iter()
        .map(|(n, _)| n.to_string())
        .collect();
    assert_eq!(
        on_disk, embedded,
        "shader files on disk and embedded differ"
    );
}

#[test]
fn device_choice_parses() {
    use l2m_nn::gpu::Device;
    assert_eq!("cpu".parse::<Device>(), Ok(Device::Cpu));
    assert_eq!("GPU".parse::<Device>(), Ok(Device::Gpu));
    assert_eq!(" auto ".parse::<Device>(), Ok(Device::Auto));
    let err = "cuda".parse::<Device>().unwrap_err();
    assert!(err.to_string().contains("cuda") && err.to_string().contains("cpu, gpu, auto"));
    for d in [Device::Cpu, Device::Gpu, Device::Auto] {
        assert_eq!(d.to_string().parse::<Device>(), Ok(d));
    }
    assert!(matches!(
        Device::Cpu.select(),
        Ok(l2m_nn::gpu::SelectedDevice::Cpu)
    ));
}

/// `auto` falls back to the CPU with a message naming why, and `gpu` errors, when no
/// adapter exists. The adapter is hidden by re-running this test in a child process
/// with `WGPU_BACKEND` naming a backend not compiled for this platform.
#[test]
fn auto_falls_back_to_cpu_without_adapter() {
    use l2m_nn::gpu::{Device, GpuError};
    if std::env::var("L2M_NN_AUTO_FALLBACK_CHILD").as_deref() == Ok("1") {
        let selected = Device::Auto.select().expect("auto never fails");
        assert!(
            !selected.is_gpu(),
            "no adapter should be visible in the child"
        );
        let err = Device::Gpu
            .select()
            .expect_err("gpu must fail without an adapter");
        assert!(matches!(err, GpuError::NoAdapter(_)), "{err}");
        eprintln!("child gpu error: {err}");
        return;
    }
    let backend = if cfg!(target_os = "macos") {
        "dx12"
    } else {
        "metal"
    };
    let out = std::process::Command::new(std::env::current_exe().expect("test binary path"))
        .args([
            "auto_falls_back_to_cpu_without_adapter",
            "--exact",
            "--nocapture",
            "--test-threads=1",
        ])
        .env("L2M_NN_AUTO_FALLBACK_CHILD", "1")
        .env("WGPU_BACKEND", backend)
        .output()
        .expect("run the child test");
    let stderr = String::from_utf8_lossy(&out.stderr);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "child failed:\n{stdout}\n{stderr}");
    assert!(
        stdout.contains("1 passed"),
        "child did not run the test:\n{stdout}"
    );
    assert!(
        stderr.contains("l2m-nn: device auto: no GPU adapter available")
            && stderr.contains("falling back to the CPU backend"),
        "missing fallback message:\n{stderr}"
    );
    assert!(
        stderr.contains("child gpu error: no GPU adapter available"),
        "{stderr}"
    );
}
