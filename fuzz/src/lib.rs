//! Shared fuzz harnesses for the workcell's binary parsers. The libFuzzer entry points in
//! `fuzz_targets/` are one-liners over [`rtde::run`] and [`wearable::run`], so the same
//! property checks also run under plain `cargo test` (over the seeds in `seeds/`), and
//! [`seeds`] builds those seed files from real packets.

pub mod rtde;
pub mod seeds;
pub mod wearable;
