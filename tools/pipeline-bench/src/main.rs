//! `pipeline-bench`: the whole pipeline measured from outside, as a user runs it (see the
//! crate docs of `glide_pipeline_bench`).
//!
//!   cargo build --release --workspace --bins
//!   target/release/pipeline-bench --json bench-results/pipeline.json --markdown bench-results/pipeline.md
//!   target/release/pipeline-bench --max-rate --json bench-results/max-rate.json --markdown bench-results/max-rate.md
//!   target/release/pipeline-bench --soak-s 600 --json bench-results/soak.json --markdown bench-results/soak.md

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    match glide_pipeline_bench::run(glide_pipeline_bench::Args::parse()) {
        Ok(code) => ExitCode::from(code as u8),
        Err(e) => {
            eprintln!("pipeline-bench: {e:#}");
            ExitCode::from(1)
        }
    }
}
