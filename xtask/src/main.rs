//! `xtask`: the l2m orchestrator, invoked as `cargo xtask <command>`.
//!
//! It stays thin and std-only so that it compiles in seconds. Project
//! commands (`demo`, `scenes`, `episodes`, `train`, `eval`, ...) are
//! forwarded to the release build of the `l2m` binary of `l2m-cli`, so heavy
//! work always runs optimised; the rerun SDK is compiled in only for a
//! command that asks for a rerun recording or viewer (`--rrd`, `--connect`).
//! The `test` command sets the machine up (Mesa's software Vulkan driver for
//! the wgpu tests, the Python readers) and runs the whole test suite.

use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};

mod tidy;

const HELP: &str = "\
cargo xtask <command> [args...]

Orchestrator commands:
  test [cargo test args]   install what the tests need (Mesa lavapipe for wgpu,
                           the Python readers), then run the whole workspace
                           test suite, and the rerun tests with rerun built in
  lint                     rustfmt --check and clippy -D warnings
  help                     this text

Project commands (run by the release build of `l2m`, see `cargo xtask <command> --help`):
  demo        the main job on the embedded defaults
  scenes      generate a scene set (train | val)
  episodes    generate ObjectNav episodes for a split
  render      render observations and a top-down map for an episode
  replay      an episode recording (eval --record) to a rerun recording
              (replay FILE.mcap --rrd OUT.rrd) or figure strips (--png DIR)
  (and every other `l2m` subcommand)
";

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(cmd) = args.first().map(String::as_str) else {
        print!("{HELP}");
        return ExitCode::from(2);
    };
    let rest = &args[1..];
    let result = match cmd {
        "help" | "--help" | "-h" => {
            print!("{HELP}");
            Ok(())
        }
        "test" => test(rest),
        "lint" => lint(),
        _ => forward(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("xtask: {e}");
            ExitCode::FAILURE
        }
    }
}

fn cargo() -> Command {
    Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()))
}

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("xtask sits in the workspace root")
        .to_path_buf()
}

fn run(mut c: Command) -> Result<(), String> {
    let shown = format!("{c:?}");
    let status = c
        .status()
        .map_err(|e| format!("could not start {shown}: {e}"))?;
    if status.success() {
        Ok(())
    } else {
        Err(format!("{shown} failed with {status}"))
    }
}

/// True if the `l2m` command line `args` asks for a rerun recording or a
/// live viewer (`--rrd`, `--connect`), the only uses of the rerun SDK.
fn wants_rerun(args: &[String]) -> bool {
    args.iter().any(|a| {
        let flag = a.split_once('=').map_or(a.as_str(), |(f, _)| f);
        flag == "--rrd" || flag == "--connect"
    })
}

/// Runs `l2m <args>` from the release build, with the rerun SDK compiled
/// in only when the command asks for a recording (it is most of the build).
/// Cargo shows its progress while it builds.
fn forward(args: &[String]) -> Result<(), String> {
    let mut c = cargo();
    c.current_dir(root())
        .args(["run", "--release", "--package", "l2m-cli", "--bin", "l2m"]);
    if wants_rerun(args) {
        c.args(["--features", "rerun"]);
    }
    c.arg("--").args(args);
    run(c)
}

fn lint() -> Result<(), String> {
    let mut c = cargo();
    c.current_dir(root())
        .args(["fmt", "--all", "--", "--check"]);
    run(c)?;
    for features in [None, Some("l2m-viz/rerun,l2m-cli/rerun")] {
        let mut c = cargo();
        c.current_dir(root())
            .args(["clippy", "--workspace", "--all-targets"]);
        if let Some(f) = features {
            c.args(["--features", f]);
        }
        c.args(["--", "-D", "warnings"]);
        run(c)?;
    }
    Ok(())
}

/// True if a Vulkan ICD for Mesa's lavapipe (or any ICD) is installed.
fn vulkan_icd_present() -> bool {
    ["/usr/share/vulkan/icd.d", "/etc/vulkan/icd.d"]
        .iter()
        .any(|d| {
            std::fs::read_dir(d)
                .map(|mut it| it.any(|e| e.is_ok()))
                .unwrap_or(false)
        })
}

/// True if Slurm's controller, node daemon and `sbatch`, and munge, are
/// installed (the single-node Slurm of the cluster-recipe test).
fn slurm_present() -> bool {
    [
        "/usr/sbin/slurmctld",
        "/usr/sbin/slurmd",
        "/usr/bin/sbatch",
        "/usr/sbin/munged",
    ]
    .iter()
    .all(|p| Path::new(p).exists())
}

/// Installs what the tests need from Debian when it is missing and we may:
/// Mesa's software Vulkan driver (the wgpu tests) and Slurm with munge (the
/// job-array test of `deploy/slurm`).
fn ensure_system_packages() -> Result<(), String> {
    let mut missing = Vec::new();
    if !vulkan_icd_present() {
        missing.push("mesa-vulkan-drivers");
    }
    if !slurm_present() {
        missing.extend(["slurm-wlm", "munge"]);
    }
    if missing.is_empty() {
        return Ok(());
    }
    let is_root = Command::new("id")
        .arg("-u")
        .output()
        .map(|o| o.stdout.starts_with(b"0"))
        .unwrap_or(false);
    let has_apt = Path::new("/usr/bin/apt-get").exists();
    if !(is_root && has_apt) {
        eprintln!(
            "xtask: {} not installed; the wgpu tests fall back or fail and the Slurm test is skipped. \
             Debian: `apt-get install {}`.",
            missing.join(", "),
            missing.join(" ")
        );
        return Ok(());
    }
    eprintln!(
        "xtask: installing {} (software Vulkan for the wgpu tests, a single-node Slurm for the cluster test)",
        missing.join(", ")
    );
    let mut up = Command::new("apt-get");
    up.args(["-qq", "update"]);
    run(up)?;
    let mut inst = Command::new("apt-get");
    inst.args(["-qq", "install", "-y", "--no-install-recommends"])
        .args(&missing)
        .env("DEBIAN_FRONTEND", "noninteractive");
    run(inst)
}

/// True if `python3` imports the `mcap` reader, its protobuf decoder and
/// the ROS 2 writer (`mcap-ros2-support`, the robot-bag tests).
fn python_mcap_present() -> bool {
    Command::new("python3")
        .args(["-c", "import mcap, mcap_protobuf.decoder, mcap_ros2.writer"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false)
}

/// The Python rerun SDK of the version `l2m-viz` depends on (`re_sdk` 0.36):
/// the `.rrd` reader of the visualisation tests.
const PYTHON_RERUN: &str = "rerun-sdk==0.36.3";

/// True if `python3` imports `rerun` of the version in [`PYTHON_RERUN`].
fn python_rerun_present() -> bool {
    let want = PYTHON_RERUN.rsplit("==").next().unwrap_or_default();
    Command::new("python3")
        .args(["-c", "import rerun; print(rerun.__version__)"])
        .output()
        .map(|o| o.status.success() && String::from_utf8_lossy(&o.stdout).trim() == want)
        .unwrap_or(false)
}

/// `python3 -m pip install --quiet ARGS`, saying what and why; a failure
/// is reported, and the tests that need the package then say so.
fn pip_install(args: &[&std::ffi::OsStr], why: &str) {
    let shown: Vec<String> = args
        .iter()
        .map(|a| a.to_string_lossy().into_owned())
        .collect();
    eprintln!(
        "xtask: installing {why} (python3 -m pip install {})",
        shown.join(" ")
    );
    let mut c = Command::new("python3");
    c.args([
        "-m",
        "pip",
        "install",
        "--quiet",
        "--disable-pip-version-check",
    ])
    .args(args);
    if let Err(e) = run(c) {
        eprintln!("xtask: could not install {why}: {e}");
    }
}

/// habitat-lab from PyPI and the config packages its dataset code imports,
/// installed without their dependencies (numpy 1.x, OpenCV, numba, ...)
/// into [`habitat_lab_dir`]: the episode-loader test runs only the loader.
const HABITAT_LAB: [&str; 5] = [
    "habitat-lab==0.3.320250127",
    "omegaconf==2.3.1",
    "hydra-core==1.3.8",
    "antlr4-python3-runtime==4.9.3",
    "packaging==24.2",
];

/// Where `cargo xtask test` installs habitat-lab (`target/python-habitat-lab`).
fn habitat_lab_dir() -> PathBuf {
    root().join("target").join("python-habitat-lab")
}

fn habitat_lab_present() -> bool {
    habitat_lab_dir()
        .join("habitat/datasets/object_nav/object_nav_dataset.py")
        .is_file()
}

/// Installs the reference Python readers (PyPI) that the format tests open
/// our files with: `mcap` with its protobuf decoder (the Foxglove channels),
/// the rerun SDK of our rerun version (the `.rrd` reader and `rerun mcap
/// convert`), and habitat-lab's ObjectNav dataset loader.
fn ensure_python_packages() -> Result<(), String> {
    if !python_mcap_present() {
        pip_install(
            &[
                "mcap".as_ref(),
                "mcap-protobuf-support".as_ref(),
                "mcap-ros2-support".as_ref(),
            ],
            "the Python `mcap` reader, its protobuf decoder and the ROS 2 bag writer",
        );
    }
    if !python_rerun_present() {
        pip_install(
            &[PYTHON_RERUN.as_ref()],
            "the Python rerun SDK (the .rrd reader)",
        );
    }
    if !habitat_lab_present() {
        let dir = habitat_lab_dir();
        let mut args: Vec<&std::ffi::OsStr> =
            vec!["--no-deps".as_ref(), "--target".as_ref(), dir.as_os_str()];
        args.extend(HABITAT_LAB.iter().map(|s| std::ffi::OsStr::new(*s)));
        pip_install(&args, "habitat-lab's ObjectNav dataset loader");
    }
    Ok(())
}

/// The largest crates that only the rerun SDK brings into the build (by
/// source size), compiled without optimisation in the rerun test run.
const RERUN_ONLY_HEAVY: &[&str] = &[
    "re_sdk_types",
    "re_types_core",
    "re_chunk",
    "re_log_types",
    "re_log_encoding",
    "re_protos",
    "re_sorbet",
    "re_video",
    "re_sdk",
    "re_grpc_client",
    "re_mcap",
    "re_ros_msg",
    "re_mp4",
    "cros-codecs",
    "pxfm",
    "jiff",
    "rustls",
    "arrow",
    "arrow-arith",
    "arrow-array",
    "arrow-buffer",
    "arrow-cast",
    "arrow-data",
    "arrow-ipc",
    "arrow-json",
    "arrow-ord",
    "arrow-row",
    "arrow-schema",
    "arrow-select",
    "arrow-string",
    "moxcms",
    "fixed",
    "image",
    "chrono",
    "ndarray",
    "hyper",
    "hyper-util",
    "prost-reflect",
    "h2",
    "tonic",
    "tower",
    "tokio-util",
    "zerovec",
    "icu_properties",
    "tiff",
    "zune-jpeg",
];

/// The test runs of `cargo xtask test`: the workspace without rerun, then
/// the test targets that need it (`required-features = ["rerun"]`), which
/// the first run skips. Arguments for the test binaries (after `--`) go to
/// both; cargo arguments before `--` (a package, a filter) make it one run
/// of the workspace with them, as `cargo test --workspace ARGS` would.
fn test_runs(rest: &[String]) -> Vec<Vec<String>> {
    let own = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    let mut runs = vec![own(&["test", "--workspace"])];
    if rest.first().is_some_and(|a| a != "--") {
        runs[0].extend(rest.iter().cloned());
        return runs;
    }
    // `--workspace` again, so that the dependencies' features are those of
    // the first run plus rerun's. Rerun's features on the crates both builds
    // share still rebuild most of the graph, so the largest crates only
    // rerun brings in compile unoptimised here: the tests write small
    // recordings, and this build is most of a CI run's time.
    let mut rerun = own(&[
        "test",
        "--workspace",
        "--features",
        "l2m-viz/rerun,l2m-cli/rerun",
        "--test",
        "viz",
        "--test",
        "python",
    ]);
    for krate in RERUN_ONLY_HEAVY {
        rerun.push("--config".into());
        rerun.push(format!("profile.dev.package.{krate}.opt-level=0"));
    }
    runs.push(rerun);
    for r in &mut runs {
        r.extend(rest.iter().cloned());
    }
    runs
}

fn test(rest: &[String]) -> Result<(), String> {
    ensure_system_packages()?;
    ensure_python_packages()?;
    for args in test_runs(rest) {
        run(test_command(&args))?;
    }
    Ok(())
}

fn test_command(args: &[String]) -> Command {
    let mut c = cargo();
    c.current_dir(root()).args(args);
    if vulkan_icd_present() {
        // A driver is installed, so the wgpu tests must find an adapter.
        c.env("L2M_REQUIRE_GPU_ADAPTER", "1");
    }
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        // Mesa's Vulkan loader complains on every adapter probe without it.
        let dir = std::env::temp_dir().join("l2m-xdg-runtime");
        if std::fs::create_dir_all(&dir).is_ok() {
            use std::os::unix::fs::PermissionsExt;
            let _ = std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o700));
            c.env("XDG_RUNTIME_DIR", &dir);
        }
    }
    if slurm_present() {
        // Slurm is installed, so the job-array test must run.
        c.env("L2M_REQUIRE_SLURM", "1");
    }
    if python_mcap_present() {
        // The reader is installed, so the cross-reader tests must run.
        c.env("L2M_REQUIRE_PYTHON_MCAP", "1");
    }
    if python_rerun_present() {
        // Likewise for the rerun SDK that reads our .rrd files.
        c.env("L2M_REQUIRE_PYTHON_RERUN", "1");
    }
    if habitat_lab_present() {
        // And for habitat-lab's episode loader.
        c.env("L2M_HABITAT_LAB_DIR", habitat_lab_dir());
        c.env("L2M_REQUIRE_HABITAT_LAB", "1");
    }
    c
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(a: &[&str]) -> Vec<String> {
        a.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn rerun_is_built_only_when_a_recording_is_asked_for() {
        assert!(!wants_rerun(&v(&["demo"])));
        assert!(!wants_rerun(&v(&["eval", "--record", "out/rec"])));
        assert!(wants_rerun(&v(&["eval", "--rrd", "out/ep.rrd"])));
        assert!(wants_rerun(&v(&["eval", "--rrd=out/ep.rrd"])));
        assert!(wants_rerun(&v(&["collect", "--connect"])));
        assert!(wants_rerun(&v(&["replay", "x.mcap", "--rrd", "y.rrd"])));
        assert!(!wants_rerun(&v(&["replay", "x.mcap", "--png", "strips"])));
    }

    #[test]
    fn test_runs_add_the_rerun_targets_unless_cargo_args_narrow_the_run() {
        let runs = test_runs(&[]);
        assert_eq!(runs.len(), 2);
        assert_eq!(runs[0], v(&["test", "--workspace"]));
        assert!(runs[1].contains(&"l2m-viz/rerun,l2m-cli/rerun".to_string()));
        let runs = test_runs(&v(&["--", "--nocapture"]));
        assert!(runs.iter().all(|r| r.ends_with(&v(&["--", "--nocapture"]))));
        let runs = test_runs(&v(&["-p", "l2m-nn"]));
        assert_eq!(runs, vec![v(&["test", "--workspace", "-p", "l2m-nn"])]);
    }
}
