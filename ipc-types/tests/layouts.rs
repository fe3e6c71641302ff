//! The contract's versions are real: every message type's iceoryx2 type name carries its own
//! version (`glide::HandObservation/v2`), and [`ipc_types::CONTRACT_VERSION`] is the version of
//! the whole set. This test reads the message structs from the crate's source (field names and
//! types, in order) with each type's size, and compares them with `tests/layouts.golden`:
//!
//! - a type whose fields or size changed while its type name did not fails ("bump its version");
//! - type versions that changed while `CONTRACT_VERSION` did not fail ("bump the contract");
//! - a change made with both bumps still fails until it is recorded:
//!   `GLIDE_BLESS_LAYOUTS=1 cargo test -p ipc-types --test layouts` rewrites the golden file.

use std::collections::BTreeMap;
use std::path::Path;

use ipc_types::*;

/// The sources holding the message structs.
const SOURCES: [&str; 2] = [
    include_str!("../src/messages.rs"),
    include_str!("../src/stamp.rs"),
];

/// Each message type's size, by Rust name. A struct with a `type_name` that is not here fails
/// the test, so a new type cannot be left out.
fn sizes() -> BTreeMap<&'static str, usize> {
    macro_rules! sizes {
        ($($t:ident),* $(,)?) => { BTreeMap::from([$((stringify!($t), core::mem::size_of::<$t>())),*]) };
    }
    sizes!(
        Stamp,
        FrameHeader,
        HandObservation,
        GroundTruth,
        SafetyState,
        RobotCommand,
        RobotState,
        WearableCommand,
        RobotLink,
        WearableState,
        Override,
        Heartbeat,
        StageStatus,
        PipelineStatus
    )
}

/// `type name → "size=N fields=a:T,b:U"` for every `#[type_name("...")] pub struct X { ... }`.
fn current_layouts() -> BTreeMap<String, String> {
    let sizes = sizes();
    let mut layouts = BTreeMap::new();
    for source in SOURCES {
        let mut rest = source;
        while let Some(at) = rest.find("#[type_name(\"") {
            rest = &rest[at + "#[type_name(\"".len()..];
            let name_end = rest
                .find('"')
                .expect("a closing quote after #[type_name(\"");
            let type_name = rest[..name_end].to_owned();
            let open = rest
                .find("pub struct ")
                .expect("a struct after #[type_name]");
            let header = &rest[open + "pub struct ".len()..];
            let rust_name: String = header
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect();
            let body_start = header.find('{').expect("a struct body");
            let body_end = header.find("\n}").expect("the struct's closing brace");
            let fields: Vec<String> = header[body_start + 1..body_end]
                .lines()
                .map(str::trim)
                .filter_map(|l| l.strip_prefix("pub "))
                .map(|l| {
                    l.trim_end_matches(',')
                        .split_whitespace()
                        .collect::<String>()
                })
                .collect();
            let size = sizes.get(rust_name.as_str()).unwrap_or_else(|| {
                panic!("{rust_name} ({type_name}) is not in this test's sizes!() list; add it")
            });
            layouts.insert(
                type_name,
                format!("size={size} fields={}", fields.join(",")),
            );
            rest = &header[body_end..];
        }
    }
    assert_eq!(
        layouts.len(),
        sizes.len(),
        "every type in sizes!() has a #[type_name] struct in the sources"
    );
    layouts
}

fn render(contract: u32, layouts: &BTreeMap<String, String>) -> String {
    let mut text = format!(
        "# The message layouts of contract version {contract} (written by ipc-types/tests/layouts.rs; do not edit)\ncontract_version {contract}\n"
    );
    for (name, layout) in layouts {
        text.push_str(&format!("{name} {layout}\n"));
    }
    text
}

fn parse(text: &str) -> (u32, BTreeMap<String, String>) {
    let mut contract = 0;
    let mut layouts = BTreeMap::new();
    for line in text
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
    {
        let (key, value) = line.split_once(' ').unwrap_or((line, ""));
        if key == "contract_version" {
            contract = value.trim().parse().expect("a contract version number");
        } else {
            layouts.insert(key.to_owned(), value.to_owned());
        }
    }
    (contract, layouts)
}

/// Why the recorded and the current contract differ, or `None` when they do not.
fn verdict(
    golden: (u32, &BTreeMap<String, String>),
    now: (u32, &BTreeMap<String, String>),
) -> Option<String> {
    let changed_in_place: Vec<&String> = now
        .1
        .iter()
        .filter(|(name, layout)| golden.1.get(*name).is_some_and(|g| g != *layout))
        .map(|(n, _)| n)
        .collect();
    if !changed_in_place.is_empty() {
        return Some(format!(
            "the layout of {changed_in_place:?} changed but the type name did not: bump its /vN in #[type_name] and CONTRACT_VERSION"
        ));
    }
    if golden.1 == now.1 && golden.0 == now.0 {
        return None;
    }
    let renamed: Vec<&String> = now
        .1
        .keys()
        .filter(|n| !golden.1.contains_key(*n))
        .collect();
    if !renamed.is_empty() && golden.0 == now.0 {
        return Some(format!(
            "type versions changed ({renamed:?}) but CONTRACT_VERSION is still {}: bump it",
            now.0
        ));
    }
    Some("the contract changed with its versions bumped; record it: GLIDE_BLESS_LAYOUTS=1 cargo test -p ipc-types --test layouts".to_owned())
}

#[test]
fn a_layout_change_needs_a_version_bump() {
    let golden_path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/layouts.golden");
    let now = current_layouts();
    if std::env::var_os("GLIDE_BLESS_LAYOUTS").is_some() {
        std::fs::write(&golden_path, render(CONTRACT_VERSION, &now))
            .expect("write tests/layouts.golden");
        return;
    }
    let text = std::fs::read_to_string(&golden_path)
        .unwrap_or_else(|e| panic!("{}: {e}", golden_path.display()));
    let (contract, golden) = parse(&text);
    if let Some(why) = verdict((contract, &golden), (CONTRACT_VERSION, &now)) {
        panic!("{why}\nnow:\n{}", render(CONTRACT_VERSION, &now));
    }
}

#[test]
fn the_verdicts_name_what_to_bump() {
    let layouts = |v: &[(&str, &str)]| {
        v.iter()
            .map(|(a, b)| ((*a).to_owned(), (*b).to_owned()))
            .collect::<BTreeMap<_, _>>()
    };
    let before = layouts(&[
        ("glide::A/v1", "size=8 fields=x:f64"),
        ("glide::B/v1", "size=4 fields=y:u32"),
    ]);
    assert_eq!(verdict((3, &before), (3, &before)), None);
    // A field added without a bump.
    let grown = layouts(&[
        ("glide::A/v1", "size=16 fields=x:f64,z:f64"),
        ("glide::B/v1", "size=4 fields=y:u32"),
    ]);
    assert!(
        verdict((3, &before), (3, &grown))
            .is_some_and(|w| w.contains("glide::A/v1") && w.contains("bump its /vN"))
    );
    // The type's version bumped, the contract's not.
    let bumped = layouts(&[
        ("glide::A/v2", "size=16 fields=x:f64,z:f64"),
        ("glide::B/v1", "size=4 fields=y:u32"),
    ]);
    assert!(
        verdict((3, &before), (3, &bumped))
            .is_some_and(|w| w.contains("CONTRACT_VERSION is still 3"))
    );
    // Both bumped: to be recorded.
    assert!(verdict((3, &before), (4, &bumped)).is_some_and(|w| w.contains("GLIDE_BLESS_LAYOUTS")));
    // The parser reads what render writes.
    assert_eq!(parse(&render(4, &bumped)), (4, bumped));
}
