//! Empty: it makes the [build-dependencies] count, so host crates (proc macros) unify too.
fn main() {}
