//! The Markdown of the repository holds together: every relative link names a file or folder
//! that exists, and every `#anchor` (in the same page or another) names a heading of that page,
//! slugged as GitHub slugs headings. Links to the web and code spans are not followed.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The repository's root.
fn root() -> PathBuf {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/..")).to_path_buf()
}

/// Folders that hold no documentation of ours (build output, raw benchmark files, caches).
const SKIPPED: &[&str] = &[
    "target",
    "bench-results",
    ".git",
    "fuzz/target",
    "fuzz/corpus",
];

/// Every Markdown file under `dir`, skipping [`SKIPPED`].
fn markdown_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let entries = std::fs::read_dir(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    for entry in entries {
        let path = entry.expect("a folder entry").path();
        let relative = path
            .strip_prefix(root())
            .unwrap_or(&path)
            .to_string_lossy()
            .to_string();
        if SKIPPED.iter().any(|s| relative == *s) {
            continue;
        }
        if path.is_dir() {
            markdown_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "md") {
            out.push(path);
        }
    }
}

/// `text` without its fenced code blocks and inline code spans (links there are examples).
fn prose(text: &str) -> String {
    let mut out = String::new();
    let mut fenced = false;
    for line in text.lines() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
            out.push('\n');
            continue;
        }
        if fenced {
            out.push('\n');
            continue;
        }
        let mut in_code = false;
        for c in line.chars() {
            if c == '`' {
                in_code = !in_code;
            } else if !in_code {
                out.push(c);
            }
        }
        out.push('\n');
    }
    out
}

/// GitHub's slug of a heading: lower case, every character but letters, digits, spaces,
/// hyphens and underscores dropped, spaces turned into hyphens.
fn slug(heading: &str) -> String {
    heading
        .trim()
        .to_lowercase()
        .chars()
        .filter(|c| c.is_alphanumeric() || *c == ' ' || *c == '-' || *c == '_')
        .map(|c| if c == ' ' { '-' } else { c })
        .collect()
}

/// The anchors of a page's headings, with GitHub's `-1`, `-2`, … for repeated slugs.
fn anchors(text: &str) -> BTreeSet<String> {
    let mut seen: BTreeMap<String, usize> = BTreeMap::new();
    let mut out = BTreeSet::new();
    let mut fenced = false;
    for line in text.lines() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
            continue;
        }
        if fenced || !line.starts_with('#') {
            continue;
        }
        let heading = line.trim_start_matches('#');
        if !heading.starts_with(' ') {
            continue;
        }
        // Code spans and emphasis in a heading keep their text in the slug.
        let base = slug(&heading.replace(['`', '*'], ""));
        let n = seen.entry(base.clone()).or_insert(0);
        out.insert(if *n == 0 {
            base.clone()
        } else {
            format!("{base}-{n}")
        });
        *n += 1;
    }
    out
}

/// The targets of the inline links `[text](target)` in `text`.
fn link_targets(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let bytes = text.as_bytes();
    let mut i = 0;
    while let Some(at) = text[i..].find("](") {
        let start = i + at + 2;
        let mut depth = 1;
        let mut end = start;
        while end < bytes.len() && depth > 0 {
            match bytes[end] {
                b'(' => depth += 1,
                b')' => depth -= 1,
                b'\n' => break,
                _ => {}
            }
            if depth > 0 {
                end += 1;
            }
        }
        if depth == 0 {
            // `<…>` may hold spaces; otherwise a title after the target (`[a](b "title")`) is
            // not part of it.
            let inner = text[start..end].trim();
            let target = match inner.strip_prefix('<').and_then(|t| t.split_once('>')) {
                Some((target, _)) => target,
                None => inner.split_whitespace().next().unwrap_or(""),
            };
            out.push(target.to_owned());
        }
        i = end.max(start);
    }
    out
}

/// What is wrong with each link of `page` (relative to the repository), one line per fault.
fn faults_of(page: &Path, cache: &mut BTreeMap<PathBuf, BTreeSet<String>>) -> Vec<String> {
    let text = std::fs::read_to_string(page).unwrap_or_else(|e| panic!("{}: {e}", page.display()));
    let name = page
        .strip_prefix(root())
        .unwrap_or(page)
        .display()
        .to_string();
    let mut faults = Vec::new();
    for target in link_targets(&prose(&text)) {
        if target.is_empty()
            || target.contains("://")
            || target.starts_with("mailto:")
            || target.starts_with("tel:")
        {
            continue;
        }
        let (file, anchor) = match target.split_once('#') {
            Some((file, anchor)) => (file, Some(anchor)),
            None => (target.as_str(), None),
        };
        let path = if file.is_empty() {
            page.to_path_buf()
        } else {
            page.parent().expect("a page's folder").join(file)
        };
        let Ok(path) = path.canonicalize() else {
            faults.push(format!("{name}: link `{target}`: {file} does not exist"));
            continue;
        };
        if !path.starts_with(root().canonicalize().expect("the root")) {
            faults.push(format!(
                "{name}: link `{target}` leaves the repository (write it as code text instead)"
            ));
            continue;
        }
        let Some(anchor) = anchor else { continue };
        if path.extension().is_none_or(|e| e != "md") {
            continue;
        }
        let headings = cache
            .entry(path.clone())
            .or_insert_with(|| anchors(&std::fs::read_to_string(&path).expect("a linked page")));
        if !headings.contains(anchor) {
            faults.push(format!(
                "{name}: link `{target}`: no heading with the anchor #{anchor} in {}",
                path.strip_prefix(root().canonicalize().expect("the root"))
                    .unwrap_or(&path)
                    .display()
            ));
        }
    }
    faults
}

#[test]
fn every_relative_link_and_anchor_in_the_markdown_resolves() {
    let mut pages = Vec::new();
    markdown_files(&root(), &mut pages);
    assert!(
        pages.iter().any(|p| p.ends_with("README.md")),
        "no README.md found under {}",
        root().display()
    );
    let mut cache = BTreeMap::new();
    let faults: Vec<String> = pages
        .iter()
        .flat_map(|p| faults_of(p, &mut cache))
        .collect();
    assert!(
        faults.is_empty(),
        "{} broken links:\n{}",
        faults.len(),
        faults.join("\n")
    );
}

#[test]
fn the_checker_finds_what_it_must() {
    assert_eq!(
        slug("Recording, replay and the live view"),
        "recording-replay-and-the-live-view"
    );
    assert_eq!(
        slug("The `S_p` threshold (ISO/TS 15066)"),
        "the-s_p-threshold-isots-15066"
    );
    let page = "# A\n## Run it\n```\n# not a heading\n```\n## Run it\n";
    assert_eq!(
        anchors(page),
        BTreeSet::from(["a".to_owned(), "run-it".to_owned(), "run-it-1".to_owned()])
    );
    let text = "see [a](docs/a.md#x) and [b](<b c.md>) and `[c](not.md)` [d](e.md \"t\")";
    assert_eq!(
        link_targets(&prose(text)),
        ["docs/a.md#x", "b c.md", "e.md"]
    );
    // A missing file, a missing anchor and a link out of the repository are each caught.
    std::fs::create_dir_all(root().join("target")).expect("target/");
    let dir = tempfile::tempdir_in(root().join("target")).expect("a folder under target/");
    let page = dir.path().join("page.md");
    std::fs::write(
        &page,
        "# Top\n[ok](#top) [gone](nothing.md) [bad](#nowhere) [out](../../../../x.md)\n",
    )
    .expect("write");
    let faults = faults_of(&page, &mut BTreeMap::new());
    assert_eq!(faults.len(), 3, "{faults:?}");
}
