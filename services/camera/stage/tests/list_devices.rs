//! Runs the real `glide-camera --list-devices`: it needs no config, exits 0, and either lists
//! capture devices or says there are none (build machines usually have no camera).

use std::process::Command;

#[test]
fn list_devices_exits_zero_and_lists_or_says_none() {
    let out = Command::new(env!("CARGO_BIN_EXE_glide-camera"))
        .arg("--list-devices")
        // Run from a directory without config/workcell.toml: the listing must not need one.
        .current_dir(std::env::temp_dir())
        .output()
        .expect("glide-camera runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(
        out.status.code(),
        Some(0),
        "stdout:\n{stdout}\nstderr:\n{stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
    let says_none = stdout
        .lines()
        .any(|l| l == "glide-camera: no V4L2 capture devices (looked at /dev/video*)");
    // A listed device: a `/dev/videoN: card (driver …, bus …)` line followed by its formats.
    let lists_one = stdout
        .lines()
        .any(|l| l.starts_with("/dev/video") && l.contains(" (driver ") && l.contains(", bus "));
    assert!(
        says_none != lists_one,
        "either devices or 'no V4L2 capture devices', got:\n{stdout}"
    );
    if !std::path::Path::new("/dev").read_dir().is_ok_and(|mut d| {
        d.any(|e| e.is_ok_and(|e| e.file_name().to_string_lossy().starts_with("video")))
    }) {
        assert!(
            says_none,
            "no /dev/video* here, so the listing must say so:\n{stdout}"
        );
    }
}
