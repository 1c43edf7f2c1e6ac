//! Feature unification for the workspace (cargo-hakari); no code. See `Cargo.toml`.
