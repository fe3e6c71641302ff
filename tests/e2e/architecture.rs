//! The layering ARCHITECTURE.md states, checked on the workspace's real dependency graph
//! (`cargo metadata`): a stage's logic crate and the libraries below it never depend on the
//! stage runtime (`glide-runtime`) or on iceoryx2 directly, and nothing below the tools
//! depends on a simulator; the stage runtime reaches no logic crate and no workcell file.

use std::collections::{BTreeMap, BTreeSet};
use std::process::Command;

/// The host's target triple (`rustc -vV`'s `host:` line), the platform this test runs on.
fn host_triple() -> String {
    let rustc = std::env::var("RUSTC").unwrap_or_else(|_| "rustc".into());
    let out = Command::new(&rustc)
        .arg("-vV")
        .output()
        .unwrap_or_else(|e| panic!("{rustc} -vV: {e}"));
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .find_map(|l| l.strip_prefix("host: "))
        .unwrap_or_else(|| panic!("no `host:` line in {rustc} -vV"))
        .trim()
        .to_owned()
}

/// Package name → the names of its normal (not dev, not build) dependencies in the workspace
/// graph, and the names of the workspace's own packages.
fn graph() -> (BTreeMap<String, BTreeSet<String>>, BTreeSet<String>) {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    // The host platform's graph only: the whole lock file's would need the manifest of every
    // package for every platform, which a machine whose cache holds only what its own build
    // fetched does not have (and the layering is the same on every platform).
    let out = Command::new(cargo)
        .args([
            "metadata",
            "--format-version",
            "1",
            "--offline",
            "--filter-platform",
        ])
        .arg(host_triple())
        .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
        .output()
        .expect("cargo metadata runs");
    assert!(
        out.status.success(),
        "cargo metadata: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let meta: serde_json::Value =
        serde_json::from_slice(&out.stdout).expect("cargo metadata's JSON");
    let name_of: BTreeMap<&str, &str> = meta["packages"]
        .as_array()
        .expect("packages")
        .iter()
        .map(|p| {
            (
                p["id"].as_str().expect("id"),
                p["name"].as_str().expect("name"),
            )
        })
        .collect();
    let members: BTreeSet<String> = meta["workspace_members"]
        .as_array()
        .expect("members")
        .iter()
        .map(|id| name_of[id.as_str().expect("id")].to_owned())
        .collect();
    let mut deps = BTreeMap::new();
    for node in meta["resolve"]["nodes"].as_array().expect("resolve") {
        let name = name_of[node["id"].as_str().expect("id")].to_owned();
        let normal: BTreeSet<String> = node["deps"]
            .as_array()
            .expect("deps")
            .iter()
            .filter(|d| {
                d["dep_kinds"]
                    .as_array()
                    .is_some_and(|kinds| kinds.iter().any(|k| k["kind"].is_null()))
            })
            .map(|d| name_of[d["pkg"].as_str().expect("pkg")].to_owned())
            .collect();
        deps.insert(name, normal);
    }
    (deps, members)
}

/// Every package `name` depends on, directly or not.
fn closure(deps: &BTreeMap<String, BTreeSet<String>>, name: &str) -> BTreeSet<String> {
    let mut seen = BTreeSet::new();
    let mut todo = vec![name.to_owned()];
    while let Some(n) = todo.pop() {
        for d in deps.get(&n).into_iter().flatten() {
            if seen.insert(d.clone()) {
                todo.push(d.clone());
            }
        }
    }
    seen
}

/// The crates that hold logic or a library below the stages: plain Rust on their parameters
/// and `ipc-types`.
const LOGIC: [&str; 11] = [
    "glide-camera",
    "glide-device-io",
    "glide-watchdog",
    "glide-ur10",
    "glide-separation",
    "glide-supervisor",
    "glide-control",
    "glide-detector",
    "glide-vision",
    "glide-rtde",
    "glide-wearable-link",
];

/// Everything that stands in for the world (`tools/sim/`).
const SIMULATORS: [&str; 3] = ["glide-sim-workcell", "glide-ur-sim", "glide-wearable-sim"];

#[test]
fn logic_crates_never_reach_the_stage_runtime_or_iceoryx2() {
    let (deps, members) = graph();
    for krate in LOGIC {
        assert!(
            members.contains(krate),
            "{krate} is not a workspace member any more: update this list and ARCHITECTURE.md"
        );
        let all = closure(&deps, krate);
        assert!(
            !all.contains("glide-runtime"),
            "{krate} depends on glide-runtime: logic takes its parameters and ipc-types, never the stage runtime"
        );
        assert!(
            !deps[krate].contains("iceoryx2"),
            "{krate} uses iceoryx2 directly: only the stage runtime and the stages' loops do"
        );
        for sim in SIMULATORS {
            assert!(!all.contains(sim), "{krate} depends on the simulator {sim}");
        }
    }
}

#[test]
fn the_runtime_is_only_the_runtime_and_the_config_only_the_config() {
    let (deps, _) = graph();
    let runtime = closure(&deps, "glide-runtime");
    for krate in LOGIC.iter().copied().chain(["glide-config"]) {
        assert!(
            !runtime.contains(krate),
            "glide-runtime depends on {krate}: the stage runtime knows no stage's logic and no workcell file (glide-config composes those)"
        );
    }
    assert!(
        !deps["glide-config"].contains("iceoryx2"),
        "glide-config uses iceoryx2: the config is only the config"
    );
}
