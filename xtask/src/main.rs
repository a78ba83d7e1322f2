//! `xtask`: the l2m orchestrator, invoked as `cargo xtask <command>`.
//!
//! It stays thin and std-only so that it compiles in seconds. Project
//! commands (`scenes`, `episodes`, `render`, `demo`, and later `train`,
//! `finetune`, `eval`, ...) are forwarded to the release build of the
//! `l2m` binary of `l2m-cli`, so heavy work always runs optimised. The
//! `test` command sets the machine up (Mesa's software Vulkan driver for the
//! wgpu tests) and runs the whole test suite.

use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};

mod tidy;

const HELP: &str = "\
cargo xtask <command> [args...]

Orchestrator commands:
  test [cargo test args]   install what the tests need (Mesa lavapipe for wgpu),
                           then run the whole workspace test suite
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

/// Runs `l2m <args>` from the release build.
fn forward(args: &[String]) -> Result<(), String> {
    let mut c = cargo();
    c.current_dir(root())
        .args([
            "run",
            "--quiet",
            "--release",
            "--package",
            "l2m-cli",
            "--bin",
            "l2m",
            "--",
        ])
        .args(args);
    run(c)
}

fn lint() -> Result<(), String> {
    let mut c = cargo();
    c.current_dir(root())
        .args(["fmt", "--all", "--", "--check"]);
    run(c)?;
    let mut c = cargo();
    c.current_dir(root()).args([
        "clippy",
        "--workspace",
        "--all-targets",
        "--",
        "-D",
        "warnings",
    ]);
    run(c)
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

fn ensure_system_packages() -> Result<(), String> {
    if vulkan_icd_present() {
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
            "xtask: no Vulkan driver found; wgpu tests will fall back or fail. \
             Install Mesa's software Vulkan driver (Debian: `apt-get install mesa-vulkan-drivers`)."
        );
        return Ok(());
    }
    eprintln!("xtask: installing mesa-vulkan-drivers (software Vulkan for the wgpu tests)");
    let mut up = Command::new("apt-get");
    up.args(["-qq", "update"]);
    run(up)?;
    let mut inst = Command::new("apt-get");
    inst.args([
        "-qq",
        "install",
        "-y",
        "--no-install-recommends",
        "mesa-vulkan-drivers",
    ])
    .env("DEBIAN_FRONTEND", "noninteractive");
    run(inst)
}

/// True if `python3 -c "import mcap"` succeeds.
fn python_mcap_present() -> bool {
    Command::new("python3")
        .args(["-c", "import mcap"])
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

fn pip_install(what: &str, why: &str) {
    eprintln!("xtask: installing {why} (python3 -m pip install {what})");
    let mut c = Command::new("python3");
    c.args([
        "-m",
        "pip",
        "install",
        "--quiet",
        "--disable-pip-version-check",
        what,
    ]);
    if let Err(e) = run(c) {
        eprintln!("xtask: could not install {why}: {e}");
    }
}

/// Installs the reference Python readers (PyPI) that the format tests open
/// our files with: `mcap`, and the rerun SDK of our rerun version.
fn ensure_python_packages() -> Result<(), String> {
    if !python_mcap_present() {
        pip_install("mcap", "the Python `mcap` reader");
    }
    if !python_rerun_present() {
        pip_install(PYTHON_RERUN, "the Python rerun SDK (the .rrd reader)");
    }
    Ok(())
}

fn test(rest: &[String]) -> Result<(), String> {
    ensure_system_packages()?;
    ensure_python_packages()?;
    let mut c = cargo();
    c.current_dir(root())
        .args(["test", "--workspace"])
        .args(rest);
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
    if python_mcap_present() {
        // The reader is installed, so the cross-reader tests must run.
        c.env("L2M_REQUIRE_PYTHON_MCAP", "1");
    }
    if python_rerun_present() {
        // Likewise for the rerun SDK that reads our .rrd files.
        c.env("L2M_REQUIRE_PYTHON_RERUN", "1");
    }
    run(c)
}
