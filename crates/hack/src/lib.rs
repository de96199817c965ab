//! No code: this crate only unifies the features of lbdem's dependencies between the
//! Rust build and the Python extension's (see its Cargo.toml).
