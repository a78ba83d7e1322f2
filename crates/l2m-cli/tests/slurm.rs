//! The Slurm recipe of `deploy/slurm` on a real single-node Slurm: the test
//! starts munge, `slurmctld` and `slurmd` for this machine (a scratch
//! `slurm.conf`, `proctrack/linuxproc`, ports of its own), submits a 2-task
//! job array of a small `eval` and its dependent merge with
//! `deploy/slurm/submit-eval.sh`, and checks the merged records against the
//! unsharded run; then the same for `tables` (`submit-tables.sh`: a 2-task
//! array and the dependent step that makes the tables).
//!
//! It needs root and Debian's `slurm-wlm` and `munge` (`cargo xtask test`
//! installs them and sets `L2M_REQUIRE_SLURM=1`; without that variable a
//! machine without Slurm skips the test with a message).

#![allow(clippy::unwrap_used)]

use std::ffi::{OsStr, OsString};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .canonicalize()
        .unwrap()
}

fn have(path: &str) -> bool {
    Path::new(path).exists()
}

fn sh(cmd: &str, conf: &Path) -> std::process::Output {
    Command::new("bash")
        .arg("-c")
        .arg(cmd)
        .env("SLURM_CONF", conf)
        .output()
        .unwrap()
}

/// The daemons of one test, stopped (by their pid files) when dropped.
struct Cluster {
    dir: PathBuf,
    conf: PathBuf,
    started_munge: bool,
}

impl Drop for Cluster {
    fn drop(&mut self) {
        let _ = sh("scancel --user=root 2>/dev/null", &self.conf);
        for pid in ["slurmd.pid", "slurmctld.pid"] {
            if let Ok(p) = std::fs::read_to_string(self.dir.join(pid)) {
                let _ = Command::new("kill").arg(p.trim()).status();
            }
        }
        if self.started_munge
            && let Ok(p) = std::fs::read_to_string("/run/munge/munged.pid")
        {
            let _ = Command::new("kill").arg(p.trim()).status();
        }
    }
}

fn start_cluster(dir: &Path) -> Cluster {
    std::fs::create_dir_all(dir.join("state")).unwrap();
    std::fs::create_dir_all(dir.join("spool")).unwrap();
    let host = String::from_utf8(Command::new("hostname").arg("-s").output().unwrap().stdout)
        .unwrap()
        .trim()
        .to_string();
    // Ports of our own, so that another Slurm on the machine is not disturbed.
    let port = 20000 + (std::process::id() % 20000) as u16;
    let d = dir.display();
    let conf = dir.join("slurm.conf");
    std::fs::write(
        &conf,
        format!(
            "ClusterName=l2mtest\nSlurmctldHost={host}\nSlurmUser=root\nSlurmdUser=root\n\
             SlurmctldPort={port}\nSlurmdPort={}\nAuthType=auth/munge\n\
             ProctrackType=proctrack/linuxproc\nTaskPlugin=task/none\n\
             SelectType=select/cons_tres\nSelectTypeParameters=CR_Core\n\
             StateSaveLocation={d}/state\nSlurmdSpoolDir={d}/spool\n\
             SlurmctldPidFile={d}/slurmctld.pid\nSlurmdPidFile={d}/slurmd.pid\n\
             SlurmctldLogFile={d}/slurmctld.log\nSlurmdLogFile={d}/slurmd.log\n\
             ReturnToService=2\nMpiDefault=none\n\
             NodeName={host} CPUs=2 RealMemory=1000 State=UNKNOWN\n\
             PartitionName=debug Nodes={host} Default=YES MaxTime=INFINITE State=UP\n",
            port + 1
        ),
    )
    .unwrap();
    let mut started_munge = false;
    if !sh("pgrep -x munged >/dev/null", &conf).status.success() {
        let o = sh(
            "mkdir -p /run/munge && chown munge:munge /run/munge 2>/dev/null; munged --force",
            &conf,
        );
        assert!(
            o.status.success(),
            "munged: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        started_munge = true;
    }
    let cluster = Cluster {
        dir: dir.to_path_buf(),
        conf: conf.clone(),
        started_munge,
    };
    for daemon in ["slurmctld", "slurmd"] {
        let o = sh(daemon, &conf);
        assert!(
            o.status.success(),
            "{daemon}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
    let t0 = Instant::now();
    loop {
        let o = sh("sinfo -h -o %T", &conf);
        let state = String::from_utf8_lossy(&o.stdout).trim().to_string();
        if state == "idle" {
            break;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "the node did not come up (sinfo: `{state}`); slurmctld log: {}",
            std::fs::read_to_string(dir.join("slurmctld.log")).unwrap_or_default()
        );
        std::thread::sleep(Duration::from_millis(250));
    }
    cluster
}

fn strings(a: &[&str]) -> Vec<OsString> {
    a.iter().map(OsString::from).collect()
}

/// Submits `deploy/slurm/SCRIPT 2 OUT ARGS` to `cluster`, with this build's
/// `l2m`; panics with its output if the submission fails.
fn submit<A: AsRef<OsStr>>(
    cluster: &Cluster,
    script: &str,
    out: &Path,
    args: impl IntoIterator<Item = A>,
) {
    let o = Command::new("bash")
        .current_dir(repo())
        .arg(Path::new("deploy/slurm").join(script))
        .arg("2")
        .arg(out)
        .args(args)
        .env("SLURM_CONF", &cluster.conf)
        .env("L2M_BIN", env!("CARGO_BIN_EXE_l2m"))
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{script}: {}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

/// Runs `l2m ARGS` from the repository, unsharded; panics with its stderr
/// if it fails.
fn l2m_ok(args: &[OsString]) {
    let o = Command::new(env!("CARGO_BIN_EXE_l2m"))
        .current_dir(repo())
        .args(args)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// Waits until the jobs have made `file`, failing with the queue and the
/// job logs in `logs` after 10 minutes or once every job is gone without it.
fn wait_for(file: &Path, logs: &Path, cluster: &Cluster) {
    let t0 = Instant::now();
    while !file.is_file() {
        let queue = sh("squeue -h", &cluster.conf);
        let logs: Vec<String> = std::fs::read_dir(logs)
            .unwrap()
            .filter_map(|e| e.ok())
            .filter(|e| e.path().extension().is_some_and(|x| x == "log"))
            .map(|e| std::fs::read_to_string(e.path()).unwrap_or_default())
            .collect();
        assert!(
            t0.elapsed() < Duration::from_secs(600),
            "no {} after 10 min; queue: {}; logs: {logs:?}",
            file.display(),
            String::from_utf8_lossy(&queue.stdout)
        );
        if queue.stdout.is_empty() && t0.elapsed() > Duration::from_secs(5) && !file.is_file() {
            // Every job is gone: give the last one a moment to rename its file.
            std::thread::sleep(Duration::from_secs(1));
            assert!(
                file.is_file(),
                "the jobs ended without {}; logs: {logs:?}",
                file.display()
            );
        }
        std::thread::sleep(Duration::from_millis(500));
    }
}

#[test]
fn a_slurm_job_array_merges_to_the_unsharded_run() {
    let ready = [
        "/usr/sbin/slurmctld",
        "/usr/sbin/slurmd",
        "/usr/bin/sbatch",
        "/usr/sbin/munged",
    ]
    .iter()
    .all(|p| have(p));
    if !ready {
        assert!(
            std::env::var_os("L2M_REQUIRE_SLURM").is_none(),
            "L2M_REQUIRE_SLURM is set but Slurm or munge is not installed"
        );
        eprintln!("skipped: no slurm-wlm/munge on this machine (cargo xtask test installs them)");
        return;
    }
    let dir = std::env::temp_dir().join(format!("l2m-slurm-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let cluster = start_cluster(&dir.join("cluster"));
    let args = ["--policy", "frontier", "--map", "sensor", "--limit", "4"];

    let out = dir.join("sharded");
    submit(&cluster, "submit-eval.sh", &out, args);
    let merged = out.join("episodes.jsonl");
    wait_for(&merged, &out, &cluster);
    assert!(out.join("shard-0/episodes.jsonl").is_file());
    assert!(out.join("shard-1/episodes.jsonl").is_file());

    let whole = dir.join("whole");
    let mut eval: Vec<OsString> = strings(&["eval"]);
    eval.extend(strings(&args));
    eval.extend(strings(&["--threads", "2", "--out"]));
    eval.push(whole.clone().into());
    l2m_ok(&eval);
    let want = std::fs::read_to_string(whole.join("episodes.jsonl")).unwrap();
    assert_eq!(want.lines().count(), 4);
    assert_eq!(std::fs::read_to_string(&merged).unwrap(), want);

    // The tables as a 2-task array and its dependent merge give the
    // unsharded tables.
    let targs = [
        "--runs",
        "random",
        "--limit",
        "2",
        "--hard-limit",
        "1",
        "--no-map",
        "--committed",
    ];
    let tout = dir.join("tables");
    let mut sharded = strings(&targs);
    sharded.push(dir.join("committed-sharded").into());
    sharded.push("--out".into());
    sharded.push(dir.join("sharded.md").into());
    submit(&cluster, "submit-tables.sh", &tout, sharded);
    wait_for(&dir.join("sharded.md"), &tout, &cluster);
    let mut whole_tables = strings(&["tables"]);
    whole_tables.extend(strings(&targs));
    for a in [
        dir.join("committed-whole"),
        "--out".into(),
        dir.join("whole.md"),
        "--work".into(),
        dir.join("tables-whole"),
    ] {
        whole_tables.push(a.into());
    }
    l2m_ok(&whole_tables);
    let rows = |f: &str| std::fs::read(dir.join(f)).unwrap();
    assert_eq!(
        std::fs::read(tout.join("work/random/episodes.jsonl")).unwrap(),
        std::fs::read(dir.join("tables-whole/random/episodes.jsonl")).unwrap()
    );
    // The results files differ only in the work folder they name.
    let text = |f: &str| {
        String::from_utf8(rows(f))
            .unwrap()
            .replace(&tout.join("work").display().to_string(), "WORK")
            .replace(&dir.join("tables-whole").display().to_string(), "WORK")
    };
    assert_eq!(text("sharded.md"), text("whole.md"));
    drop(cluster);
    let _ = std::fs::remove_dir_all(&dir);
}
