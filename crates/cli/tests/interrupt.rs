//! Ctrl-C (SIGINT) and SIGTERM during `train` and `finetune`: the current step finishes, a
//! checkpoint is written, the message names --resume, and the run resumes from it.
#![cfg(unix)]

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn bin() -> Command {
    Command::new(assert_cmd::cargo::cargo_bin("energymap"))
}

fn run_ok(cmd: &mut Command) -> serde_json::Value {
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap_or(serde_json::Value::Null)
}

/// Starts `cmd`, waits for `file` (the first metrics row: a step was taken), then sends
/// `signal`; returns the exit code and stderr.
fn interrupt_when(mut cmd: Command, file: &Path, signal: &str) -> (Option<i32>, String) {
    let child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while !file.is_file() {
        assert!(
            start.elapsed() < Duration::from_secs(300),
            "{} never appeared",
            file.display()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let kill = Command::new("kill")
        .args([signal, &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let out = child.wait_with_output().unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn step_of(run: &Path) -> u64 {
    let meta = energymap_model::read_meta(&run.join("model.bpk")).unwrap();
    meta.step
}

#[test]
fn a_signal_checkpoints_the_run_and_resume_continues_it() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    run_ok(
        bin()
            .args([
                "-q",
                "dataset",
                "--size",
                "64",
                "--counts",
                "2,1,1,3,1",
                "--out",
            ])
            .arg(&data),
    );
    let train = |out: &Path, steps: &str| {
        let mut c = bin();
        c.args([
            "-q", "train", "--robot", "rover", "--width", "4", "--depth", "2",
        ])
        .args([
            "--size",
            "64",
            "--steps-per-epoch",
            "1",
            "--checkpoint-every",
            "0",
        ])
        .args(["--lr", "1e-3", "--json", "--steps", steps, "--data"])
        .arg(data.join("cornfield-train"))
        .arg("--out")
        .arg(out);
        c
    };

    // SIGINT during train.
    let run = dir.path().join("run");
    let (code, stderr) = interrupt_when(train(&run, "100000"), &run.join("metrics.csv"), "-INT");
    assert_eq!(code, Some(1), "{stderr}");
    assert!(
        stderr.contains("interrupted at step") && stderr.contains("--resume"),
        "{stderr}"
    );
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    let stopped = step_of(&run);
    assert!(
        (1..100_000).contains(&stopped),
        "checkpoint at step {stopped}"
    );
    let resumed = run_ok(train(&run, &(stopped + 2).to_string()).arg("--resume"));
    assert_eq!(resumed["steps"], stopped + 2);

    // SIGTERM during finetune, then --resume.
    let tuned = dir.path().join("tuned");
    let finetune = |steps: &str| {
        let mut c = bin();
        c.args([
            "-q", "finetune", "--robot", "husky", "--size", "64", "--images", "2",
        ])
        .args([
            "--steps-per-epoch",
            "1",
            "--checkpoint-every",
            "0",
            "--folds",
            "0",
            "--json",
        ])
        .args(["--steps", steps, "--model"])
        .arg(&run)
        .arg("--data")
        .arg(data.join("garden-train"))
        .arg("--out")
        .arg(&tuned);
        c
    };
    let (code, stderr) = interrupt_when(finetune("100000"), &tuned.join("metrics.csv"), "-TERM");
    assert_eq!(code, Some(1), "{stderr}");
    assert!(stderr.contains("--resume"), "{stderr}");
    let stopped = step_of(&tuned);
    assert!(stopped >= 1, "fine-tuning checkpoint at step {stopped}");
    let done = run_ok(finetune(&(stopped + 1).to_string()).arg("--resume"));
    assert_eq!(done["steps"], stopped + 1);
}
