//! Feature unification for the workspace's binaries; no code. See `Cargo.toml`.
