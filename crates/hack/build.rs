//! Empty: the build-dependencies of this crate unify host-side features (Cargo.toml).
fn main() {}
