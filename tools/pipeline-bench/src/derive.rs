//! The derived workcell configuration of one benchmark run: `config/workcell.toml` edited as
//! text (its comments and layout kept), with every relative path made absolute (the derived
//! file lives in the run folder, far from `config/`), the camera's size, rate and intrinsics,
//! the camera's heartbeat period (its frame period) and the instance name set; then parsed back
//! and checked against the rules of `services/config/src/lib.rs` that depend on what was
//! changed, so a bad step fails here with the field named rather than at start-up.

use std::path::{Path, PathBuf};

/// Why the config could not be derived.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum DeriveError {
    /// The section is not in the file.
    #[error("the workcell config has no [{0}] section")]
    NoSection(String),
    /// The key is not in its section.
    #[error("the workcell config has no `{key}` in [{section}]")]
    NoKey {
        /// Section ("" for the top level).
        section: String,
        /// Key.
        key: String,
    },
    /// The edited text is not TOML any more.
    #[error("the derived config does not parse as TOML: {0}")]
    Parse(String),
    /// A value the pipeline would refuse.
    #[error("the derived config would be refused: {0}")]
    Invalid(String),
}

/// Keys whose values are paths relative to the config file's folder (as the runtime resolves
/// them: `WorkcellConfig::resolve_paths`).
pub const PATH_KEYS: [&str; 4] = [
    "intrinsics_file",
    "extrinsics_file",
    "scenarios_dir",
    "path",
];

/// What a run changes in the shipped config.
#[derive(Debug, Clone, PartialEq)]
pub struct Changes {
    /// Image width, px.
    pub width_px: u32,
    /// Image height, px.
    pub height_px: u32,
    /// Camera rate, Hz.
    pub fps_hz: f64,
    /// The intrinsics file for this size (absolute).
    pub intrinsics_file: PathBuf,
    /// The instance name.
    pub instance: String,
    /// A pre-rendered folder of frames to play (looped, at `fps_hz`) instead of the simulated
    /// workcell's renderer.
    pub video: Option<PathBuf>,
}

/// A TOML basic string holding `s`.
pub fn toml_string(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 2);
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\t' => out.push_str("\\t"),
            c if c.is_control() => out.push_str(&format!("\\u{:04X}", c as u32)),
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

/// The section a header line opens (`[a.b]` → `a.b`), if it is one.
fn header(line: &str) -> Option<&str> {
    let t = line.trim();
    if t.starts_with("[[") {
        return None;
    }
    let inner = t.strip_prefix('[')?;
    let end = inner.find(']')?;
    Some(inner[..end].trim())
}

/// The key a `key = value` line sets, if it is one.
fn key_of(line: &str) -> Option<&str> {
    let t = line.trim_start();
    if t.starts_with('#') || t.starts_with('[') {
        return None;
    }
    let eq = t.find('=')?;
    let k = t[..eq].trim();
    (!k.is_empty()
        && k.chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-'))
    .then_some(k)
}

/// Sets `key` in `[section]` ("" for the top level) to the TOML text `value`, replacing its
/// first line (a trailing comment on it goes too). The key must already be there: the
/// runtime refuses unknown keys, so a key added by mistake must not slip through.
pub fn set_key(text: &str, section: &str, key: &str, value: &str) -> Result<String, DeriveError> {
    let mut out = String::with_capacity(text.len() + value.len());
    let mut current = "";
    let mut seen_section = section.is_empty();
    let mut done = false;
    for line in text.split_inclusive('\n') {
        if let Some(h) = header(line) {
            current = h;
            seen_section |= h == section;
        } else if !done && current == section && key_of(line) == Some(key) {
            let indent = &line[..line.len() - line.trim_start().len()];
            let newline = if line.ends_with('\n') { "\n" } else { "" };
            out.push_str(&format!("{indent}{key} = {value}{newline}"));
            done = true;
            continue;
        }
        out.push_str(line);
    }
    if !seen_section {
        return Err(DeriveError::NoSection(section.to_owned()));
    }
    if !done {
        return Err(DeriveError::NoKey {
            section: section.to_owned(),
            key: key.to_owned(),
        });
    }
    Ok(out)
}

/// Makes every relative path value (keys in [`PATH_KEYS`]) absolute against `dir`, the shipped
/// config's folder.
pub fn absolutize_paths(text: &str, dir: &Path) -> String {
    let mut out = String::with_capacity(text.len() + 256);
    for line in text.split_inclusive('\n') {
        let rewritten = key_of(line)
            .filter(|k| PATH_KEYS.contains(k))
            .and_then(|k| {
                let t = line.trim();
                let value = t[t.find('=')? + 1..].trim();
                let inner = value.strip_prefix('"')?;
                let end = inner.find('"')?;
                let path = &inner[..end];
                if path.contains('\\') || Path::new(path).is_absolute() {
                    return None;
                }
                let newline = if line.ends_with('\n') { "\n" } else { "" };
                let indent = &line[..line.len() - line.trim_start().len()];
                Some(format!(
                    "{indent}{k} = {}{newline}",
                    toml_string(&dir.join(path).to_string_lossy())
                ))
            });
        out.push_str(rewritten.as_deref().unwrap_or(line));
    }
    out
}

/// The camera's heartbeat period for a rate: one frame period, as the shipped config (0.0333 s
/// at 30 Hz).
pub fn frame_period_text(fps_hz: f64) -> String {
    format!("{:.4}", 1.0 / fps_hz)
}

fn float(table: &toml::Table, path: &[&str]) -> Option<f64> {
    let mut v = table.get(path[0])?;
    for p in &path[1..] {
        v = v.get(p)?;
    }
    v.as_float().or_else(|| v.as_integer().map(|i| i as f64))
}

/// The derived config text from the shipped one (`base`, read from `base_dir`).
pub fn derive(base: &str, base_dir: &Path, c: &Changes) -> Result<String, DeriveError> {
    if !(c.fps_hz.is_finite() && c.fps_hz > 0.0 && c.fps_hz <= 240.0) {
        return Err(DeriveError::Invalid(format!(
            "camera.fps_hz {}: expected more than 0 and at most 240 Hz",
            c.fps_hz
        )));
    }
    let mut text = absolutize_paths(base, base_dir);
    text = set_key(&text, "", "instance", &toml_string(&c.instance))?;
    text = set_key(&text, "camera", "width_px", &c.width_px.to_string())?;
    text = set_key(&text, "camera", "height_px", &c.height_px.to_string())?;
    text = set_key(&text, "camera", "fps_hz", &format!("{:.3}", c.fps_hz))?;
    text = set_key(
        &text,
        "camera",
        "intrinsics_file",
        &toml_string(&c.intrinsics_file.to_string_lossy()),
    )?;
    text = set_key(
        &text,
        "stages.camera",
        "heartbeat_period_s",
        &frame_period_text(c.fps_hz),
    )?;
    if let Some(video) = &c.video {
        text = set_key(&text, "camera", "source", "\"file\"")?;
        text = set_key(
            &text,
            "camera.file",
            "path",
            &toml_string(&video.to_string_lossy()),
        )?;
        text = set_key(&text, "camera.file", "pace", "\"native\"")?;
        text = set_key(&text, "camera.file", "loop_playback", "true")?;
    }
    check(&text, c)?;
    Ok(text)
}

/// The runtime's rules that involve the camera's rate, checked on the derived text.
fn check(text: &str, c: &Changes) -> Result<(), DeriveError> {
    let table: toml::Table = toml::from_str(text).map_err(|e| DeriveError::Parse(e.to_string()))?;
    let period = 1.0 / c.fps_hz;
    let get = |p: &[&str]| {
        float(&table, p)
            .ok_or_else(|| DeriveError::Invalid(format!("{} missing or not a number", p.join("."))))
    };
    let heartbeat = get(&["stages", "camera", "heartbeat_period_s"])?;
    let deadline = get(&["stages", "camera", "deadline_s"])?;
    let hand_age = get(&["safety", "max_hand_age_s"])?;
    if !(0.0005..=5.0).contains(&heartbeat) {
        return Err(DeriveError::Invalid(format!(
            "stages.camera.heartbeat_period_s {heartbeat}: expected 0.0005 to 5 s"
        )));
    }
    if deadline <= heartbeat || deadline <= period {
        return Err(DeriveError::Invalid(format!(
            "stages.camera.deadline_s {deadline}: must exceed the frame period ({period:.4} s)"
        )));
    }
    if hand_age < period {
        return Err(DeriveError::Invalid(format!(
            "safety.max_hand_age_s {hand_age}: must be at least one frame ({period:.4} s)"
        )));
    }
    let w = float(&table, &["camera", "width_px"]);
    let h = float(&table, &["camera", "height_px"]);
    if w != Some(c.width_px as f64) || h != Some(c.height_px as f64) {
        return Err(DeriveError::Invalid(format!(
            "camera size reads back as {w:?} x {h:?}"
        )));
    }
    Ok(())
}

/// The simulated camera's intrinsics for a size: the 720p model's f = 730 px scaled to the
/// image height, principal point at the centre, no distortion (OpenCV YAML, as
/// `config/camera-sim-720p.yaml`).
pub fn intrinsics_yaml(width: u32, height: u32) -> String {
    let f = 730.0 * height as f64 / 720.0;
    let (cx, cy) = (width as f64 / 2.0, height as f64 / 2.0);
    format!(
        "%YAML:1.0\n---\n# The simulated camera at {width}x{height}, written by pipeline-bench: f = 730 px at 720 rows scaled\n# to {height} rows, principal point at the centre, no distortion.\nimage_width: {width}\nimage_height: {height}\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ {f:.3}, 0., {cx:.1}, 0., {f:.3}, {cy:.1}, 0., 0., 1. ]\ndistortion_coefficients: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ 0., 0., 0., 0., 0. ]\n"
    )
}

/// True when an intrinsics file's text is for exactly this size.
pub fn intrinsics_match(yaml: &str, width: u32, height: u32) -> bool {
    let field = |name: &str| {
        yaml.lines().find_map(|l| {
            l.trim()
                .strip_prefix(name)
                .map(|v| v.trim_start_matches(':').trim().to_owned())
        })
    };
    field("image_width").as_deref() == Some(&width.to_string())
        && field("image_height").as_deref() == Some(&height.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    const BASE: &str = "# top\ninstance = \"workcell\"\n\n[camera]\nsource = \"sim\"\nwidth_px = 1280\nheight_px = 720\nfps_hz = 30.0\nintrinsics_file = \"camera-sim-720p.yaml\"\n\n[camera.file]\npath = \"../recordings/session.mp4\"\npace = \"native\"\nloop_playback = false\n\n[camera.sim]\nscenarios_dir = \"scenarios\"\n\n[calibration]\nextrinsics_file = \"/abs/extrinsics.toml\"\n\n[stages.camera]\nheartbeat_period_s = 0.0333\ndeadline_s = 0.2\n\n[stages.detector]\nheartbeat_period_s = 0.05\ndeadline_s = 0.2\n\n[safety]\nmax_hand_age_s = 0.2\n";

    fn changes(fps: f64) -> Changes {
        Changes {
            width_px: 1920,
            height_px: 1080,
            fps_hz: fps,
            intrinsics_file: PathBuf::from("/cfg/camera-sim-1080p.yaml"),
            instance: "pb-1".into(),
            video: None,
        }
    }

    #[test]
    fn the_derived_config_changes_only_what_it_must() {
        let text = derive(BASE, Path::new("/cfg"), &changes(120.0)).expect("derived");
        assert!(text.contains("instance = \"pb-1\"\n"), "{text}");
        assert!(
            text.contains("width_px = 1920\nheight_px = 1080\nfps_hz = 120.000\n"),
            "{text}"
        );
        assert!(
            text.contains("intrinsics_file = \"/cfg/camera-sim-1080p.yaml\""),
            "{text}"
        );
        assert!(
            text.contains("path = \"/cfg/../recordings/session.mp4\""),
            "{text}"
        );
        assert!(
            text.contains("scenarios_dir = \"/cfg/scenarios\""),
            "{text}"
        );
        assert!(
            text.contains("extrinsics_file = \"/abs/extrinsics.toml\""),
            "absolute path kept: {text}"
        );
        // The camera's heartbeat follows the rate; the detector's (same key, other section) not.
        assert!(
            text.contains("[stages.camera]\nheartbeat_period_s = 0.0083\n"),
            "{text}"
        );
        assert!(
            text.contains("[stages.detector]\nheartbeat_period_s = 0.05\n"),
            "{text}"
        );
        assert!(text.starts_with("# top\n"), "comments kept");
        assert_eq!(text.lines().count(), BASE.lines().count());
    }

    #[test]
    fn a_pre_rendered_video_replaces_the_renderer() {
        let c = Changes {
            video: Some(PathBuf::from("/runs/720p/video")),
            ..changes(60.0)
        };
        let text = derive(BASE, Path::new("/cfg"), &c).expect("derived");
        assert!(text.contains("[camera]\nsource = \"file\"\n"), "{text}");
        assert!(text.contains("[camera.file]\npath = \"/runs/720p/video\"\npace = \"native\"\nloop_playback = true\n"), "{text}");
        assert_eq!(text.lines().count(), BASE.lines().count());
    }

    #[test]
    fn a_missing_key_or_section_and_a_refused_rate_are_errors() {
        assert_eq!(
            set_key(BASE, "camera", "fsp_hz", "1"),
            Err(DeriveError::NoKey {
                section: "camera".into(),
                key: "fsp_hz".into()
            })
        );
        assert_eq!(
            set_key(BASE, "nope", "x", "1"),
            Err(DeriveError::NoSection("nope".into()))
        );
        // At 4 Hz a frame (0.25 s) outlasts the camera's 0.2 s deadline and the hand's 0.2 s age.
        assert!(matches!(
            derive(BASE, Path::new("/cfg"), &changes(4.0)),
            Err(DeriveError::Invalid(_))
        ));
        assert!(matches!(
            derive(BASE, Path::new("/cfg"), &changes(0.0)),
            Err(DeriveError::Invalid(_))
        ));
    }

    #[test]
    fn generated_intrinsics_match_the_shipped_files() {
        let y = intrinsics_yaml(640, 480);
        assert!(
            y.contains("data: [ 486.667, 0., 320.0, 0., 486.667, 240.0, 0., 0., 1. ]"),
            "{y}"
        );
        assert!(intrinsics_match(&y, 640, 480));
        assert!(!intrinsics_match(&y, 1280, 720));
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config");
        for (w, h, name) in [
            (640, 480, "camera-sim-480p.yaml"),
            (1280, 720, "camera-sim-720p.yaml"),
            (1920, 1080, "camera-sim-1080p.yaml"),
        ] {
            let text = std::fs::read_to_string(root.join(name)).expect("shipped intrinsics");
            assert!(intrinsics_match(&text, w, h), "{name}");
        }
    }
}
