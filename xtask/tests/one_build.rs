//! README's two commands, `cargo xtask reproduce` and `cargo test --workspace`, `cargo run -p
//! energymap-cli`, and every member's examples and benches (`cargo run -p CRATE --example
//! NAME`, `cargo bench --profile dev -p CRATE`) must share one build of the dependencies.
//! Cargo rebuilds a dependency whenever
//! the features it is compiled with differ between two commands, and everything above it with it
//! (burn and polars sit above `log` and `either`), so this test compares, crate by crate, the
//! feature sets each command resolves. A failure names the crate: add the missing features to
//! `crates/workspace-hack/Cargo.toml`.

use std::collections::{BTreeMap, BTreeSet};
use std::process::Command;

/// Packages with the feature lists they are built with, from `cargo tree` over `args`.
fn resolved_features(args: &[&str]) -> BTreeMap<String, BTreeSet<String>> {
    let root = manifest_dir().join("..");
    let output = Command::new(env!("CARGO"))
        .current_dir(&root)
        .args(["tree", "--offline", "--prefix", "none", "-f", "{p} [{f}]"])
        .args(args)
        .output()
        .expect("cargo runs");
    assert!(
        output.status.success(),
        "cargo tree {args:?} failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    let mut packages: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for line in String::from_utf8_lossy(&output.stdout).lines() {
        let line = line.trim_end_matches(" (*)");
        if let Some((package, features)) = line.rsplit_once(" [") {
            packages
                .entry(package.to_string())
                .or_default()
                .insert(features.trim_end_matches(']').to_string());
        }
    }
    packages
}

#[test]
fn binaries_and_tests_build_dependencies_with_the_same_features() {
    let workspace = resolved_features(&["--workspace", "-e", "normal,build,dev"]);
    assert!(
        workspace.keys().any(|p| p.starts_with("burn ")),
        "cargo tree listed no burn: {workspace:?}"
    );
    let mut drift = Vec::new();
    // The binaries; and every member with its dev-dependencies, as `cargo run -p CRATE
    // --example NAME`, `cargo bench -p CRATE` and `cargo test -p CRATE` build it.
    let mut commands: Vec<(String, &str)> = vec![
        ("xtask".into(), "normal,build"),
        ("energymap-cli".into(), "normal,build"),
    ];
    commands.extend(members().into_iter().map(|m| (m, "normal,build,dev")));
    for (binary, edges) in &commands {
        let (binary, edges) = (binary.as_str(), *edges);
        for (package, feature_sets) in resolved_features(&["-p", binary, "-e", edges]) {
            let in_tests = workspace.get(&package).cloned().unwrap_or_default();
            for features in feature_sets.difference(&in_tests) {
                drift.push(format!(
                    "{binary} builds {package} with [{features}], the tests with {in_tests:?}"
                ));
            }
        }
    }
    assert!(
        drift.is_empty(),
        "feature sets drift apart:\n{}",
        drift.join("\n")
    );
}

/// The workspace's members, from `cargo metadata`.
fn members() -> Vec<String> {
    let output = Command::new(env!("CARGO"))
        .current_dir(manifest_dir().join(".."))
        .args([
            "metadata",
            "--offline",
            "--no-deps",
            "--format-version",
            "1",
        ])
        .output()
        .expect("cargo runs");
    assert!(output.status.success(), "cargo metadata failed");
    let meta: serde_json::Value = serde_json::from_slice(&output.stdout).expect("JSON");
    let names: Vec<String> = meta["packages"]
        .as_array()
        .expect("packages")
        .iter()
        .filter_map(|p| p["name"].as_str().map(String::from))
        .collect();
    assert!(names.len() > 10, "cargo metadata listed {names:?}");
    names
}

// The package's directory as cargo gives it at run time (a test binary built in one checkout
// and reused by a target folder shared with another must read this checkout's files), else
// where it was built.
fn manifest_dir() -> std::path::PathBuf {
    std::env::var_os("CARGO_MANIFEST_DIR")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")))
}
