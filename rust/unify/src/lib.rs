//! No code. This crate exists for its `Cargo.toml`: it turns on, in every build, the features
//! of shared dependencies that the workspace's tests (proptest) and the Python extension
//! (numpy) would otherwise turn on in their builds only. Cargo compiles a dependency once per
//! set of features, so without it the CLI, the tests and the extension would each compile
//! nalgebra, zenoh and everything above them again. The front ends (`platoon-cli`,
//! `platoon-py`) depend on it; `tools/check-builds.sh` checks that no build step recompiles
//! what another one built.
