//! latency-probe on a running pipeline: it attributes a known delay to the hop where it was
//! injected, says clearly when there is no pipeline, and reads every stage's allocation count.

use std::process::Command;
use std::time::Duration;

use glide_harness::pipeline::Pipeline;
use glide_harness::{bin, serial, unique_instance};
use latency_probe::{MeasureReport, ProbeReport};

fn probe(instance: &str, seconds: &str) -> ProbeReport {
    let out = Command::new(bin("latency-probe"))
        .args(["--instance", instance, "--duration", seconds, "--json"])
        .output()
        .expect("latency-probe");
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "latency-probe --json: {e}: {}",
            String::from_utf8_lossy(&out.stdout)
        )
    })
}

fn p50(m: &MeasureReport) -> f64 {
    m.p50_ms.unwrap_or(f64::NAN)
}

#[test]
fn the_probe_attributes_a_known_delay_to_its_hop() {
    let _serial = serial();
    let instance = unique_instance("probe-delay");
    // The supervisor takes 15 ms longer over every input.
    let env = vec![(
        "GLIDE_FAULT_SUPERVISOR".to_owned(),
        "delay-s=0.015".to_owned(),
    )];
    let mut p = Pipeline::start("no-person", &instance, None, &env);
    p.watch_for(Duration::from_secs(1));
    let report = probe(&instance, "5");
    let hops = &report.hops;
    assert_eq!(hops.len(), 4, "{hops:?}");
    let names: Vec<&str> = hops.iter().map(|h| h.name.as_str()).collect();
    assert_eq!(names[1], "hop detector -> supervisor out");
    let (detector, supervisor, control, device_io) =
        (p50(&hops[0]), p50(&hops[1]), p50(&hops[2]), p50(&hops[3]));
    println!(
        "hops p50: detector {detector:.2} ms, supervisor {supervisor:.2} ms, control {control:.2} ms, device-io {device_io:.2} ms"
    );
    assert!(
        (15.0..60.0).contains(&supervisor),
        "the 15 ms delay is not in the supervisor's hop: {supervisor} ms"
    );
    assert!(
        control < 10.0 && device_io < 10.0,
        "the delay leaked into later hops: control {control} ms, device-io {device_io} ms"
    );
    assert!(detector < supervisor, "detector hop {detector} ms");
    let end_to_end = &report.end_to_end;
    assert!(end_to_end.count > 60, "{end_to_end:?}");
    assert!(
        p50(end_to_end) >= supervisor + control + device_io,
        "{end_to_end:?}"
    );
    let run = p.stop();
    assert_eq!(run.code, Some(0), "{}", run.output);
}

#[test]
fn the_probe_says_when_no_pipeline_runs() {
    let instance = unique_instance("probe-none");
    let out = Command::new(bin("latency-probe"))
        .args([
            "--instance",
            &instance,
            "--wait-s",
            "0.5",
            "--duration",
            "1",
        ])
        .output()
        .expect("latency-probe");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains(&format!("no pipeline of instance '{instance}' is running")),
        "{stderr}"
    );
    let out = Command::new(bin("latency-probe"))
        .args(["--instance", "bad name"])
        .output()
        .expect("latency-probe");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("'bad name'"));
}

/// The probe's report over 6 s of a warmed-up no-person pipeline, and the finished run.
fn allocations_in_steady_state(name: &str) -> (ProbeReport, glide_harness::pipeline::Finished) {
    let instance = unique_instance(name);
    let mut p = Pipeline::start("no-person", &instance, None, &[]);
    p.watch_for(Duration::from_secs(3));
    let report = probe(&instance, "6");
    let run = p.stop();
    assert_eq!(run.code, Some(0), "{}", run.output);
    (report, run)
}

/// Allocations a journal line may cost (building its fields and the JSON line): a journal
/// event is a state change, not a message, and the only thing a stage's own code may allocate
/// for once warmed up.
const ALLOCATIONS_PER_JOURNAL_EVENT: u64 = 40;

#[test]
fn no_stage_allocates_per_message_once_warmed_up() {
    let _serial = serial();
    let (report, run) = allocations_in_steady_state("probe-alloc");
    let rates = &report.allocations_per_s;
    assert_eq!(rates.len(), 6, "every stage and the watchdog: {rates:?}");
    let mut allocating = Vec::new();
    for r in rates {
        let stage = r.stage.as_str();
        let all = r
            .per_s
            .unwrap_or_else(|| panic!("no allocation count from {stage}: {r:?}"));
        let own = r
            .own_count
            .unwrap_or_else(|| panic!("no own allocation count from {stage}: {r:?}"));
        let (from, to) = (r.from_ns.unwrap_or(0), r.to_ns.unwrap_or(0));
        assert!(
            to > from + 4_000_000_000,
            "{stage}: a window of at least 4 s expected: {r:?}"
        );
        let journaled = run
            .events_of(stage)
            .filter(|e| e.t_ns > from && e.t_ns <= to)
            .count() as u64;
        println!(
            "{stage}: {all:.1} allocations/s, own {own} in {:.1} s, {journaled} journal events meanwhile",
            (to - from) as f64 / 1e9
        );
        if own > journaled * ALLOCATIONS_PER_JOURNAL_EVENT {
            allocating.push(format!(
                "{stage}: {own} own allocations in {:.1} s with {journaled} journal events",
                (to - from) as f64 / 1e9
            ));
        }
    }
    assert!(
        allocating.is_empty(),
        "allocating in steady state beyond iceoryx2's one per loan and the journal: {allocating:?}"
    );
}

#[test]
#[ignore = "issue 5, open: iceoryx2 0.10 allocates once per loaned sample (eclipse-iceoryx/iceoryx2#101), so every publishing stage allocates per message; this test is the target"]
fn every_stage_allocates_nothing_once_warmed_up() {
    let _serial = serial();
    let (report, _) = allocations_in_steady_state("probe-alloc-all");
    let mut allocating = Vec::new();
    for r in &report.allocations_per_s {
        let stage = r.stage.as_str();
        let per_s = r
            .per_s
            .unwrap_or_else(|| panic!("no allocation count from {stage}: {r:?}"));
        println!("{stage}: {per_s:.1} allocations/s");
        if per_s > 0.0 {
            allocating.push(format!("{stage} {per_s:.1}/s"));
        }
    }
    assert!(
        allocating.is_empty(),
        "allocating in steady state: {allocating:?}"
    );
}
