//! The Kubernetes Indexed Job of `deploy/k8s` runs a command `l2m` accepts:
//! the Job's `command` and `args` lines are run through `run-shard.sh` as
//! pod 3 of 8 would run them (with a stand-in binary that records its
//! arguments), and the recorded `l2m` arguments must parse (`l2m ...
//! --help` succeeds only when every argument before `--help` parsed) and
//! carry the shard and its folder.

#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::Command;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The JSON-style list on the line `key: [...]` of the Job.
fn list(yaml: &str, key: &str) -> Vec<String> {
    let line = yaml
        .lines()
        .map(str::trim)
        .find(|l| l.starts_with(&format!("{key}:")))
        .unwrap_or_else(|| panic!("no `{key}:` line"));
    serde_json::from_str(line[key.len() + 1..].trim()).unwrap()
}

#[test]
fn the_indexed_job_runs_an_eval_shard_that_parses() {
    let yaml = std::fs::read_to_string(repo().join("deploy/k8s/eval-indexed-job.yaml")).unwrap();
    assert!(yaml.contains("completionMode: Indexed"));
    let completions: String = yaml
        .lines()
        .map(str::trim)
        .find_map(|l| l.strip_prefix("completions:"))
        .unwrap()
        .trim()
        .to_string();
    assert!(
        yaml.contains(&format!("value: \"{completions}\"")),
        "L2M_SHARDS must equal completions ({completions})"
    );
    let command = list(&yaml, "command");
    let args = list(&yaml, "args");
    // The image's script path is the repository's deploy folder.
    let script = repo().join(command[0].trim_start_matches("/opt/l2m/"));
    assert!(
        script.is_file(),
        "{} is not in the repository",
        script.display()
    );

    let dir = std::env::temp_dir().join(format!("l2m-k8s-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let argv_file = dir.join("argv");
    let fake = dir.join("l2m");
    std::fs::write(
        &fake,
        format!(
            "#!/bin/bash\nprintf '%s\\n' \"$@\" > {}\n",
            argv_file.display()
        ),
    )
    .unwrap();
    Command::new("chmod").arg("+x").arg(&fake).status().unwrap();
    let o = Command::new("bash")
        .arg(&script)
        .args(&command[1..])
        .args(&args)
        .env("JOB_COMPLETION_INDEX", "3")
        .env("L2M_SHARDS", &completions)
        .env("L2M_BIN", &fake)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let argv: Vec<String> = std::fs::read_to_string(&argv_file)
        .unwrap()
        .lines()
        .map(String::from)
        .collect();
    assert_eq!(argv[0], "eval");
    let joined = argv.join(" ");
    assert!(
        joined.contains(&format!("--shard 3/{completions}")),
        "{joined}"
    );
    assert!(
        joined.contains(&format!("--out {}/shard-3", command[1])),
        "{joined}"
    );
    let o = Command::new(env!("CARGO_BIN_EXE_l2m"))
        .args(&argv)
        .arg("--help")
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "`l2m {joined}` does not parse: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    // And a wrong argument does not: the check can fail.
    let o = Command::new(env!("CARGO_BIN_EXE_l2m"))
        .args(&argv)
        .args(["--no-such-option", "--help"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    std::fs::remove_dir_all(&dir).unwrap();
}
