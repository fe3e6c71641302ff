//! `glide-camera --list-devices`: what the V4L2 capture devices on this machine offer, asked
//! of the kernel directly (raw `VIDIOC_QUERYCAP`, `VIDIOC_ENUM_FMT`, `VIDIOC_ENUM_FRAMESIZES`
//! and `VIDIOC_ENUM_FRAMEINTERVALS` ioctls through `libc`), so a workcell can be configured
//! with a mode the camera really has: card, driver and bus of each capture node, and every
//! pixel format with its frame sizes and frame rates.
//!
//! The `#[repr(C)]` structs mirror `<linux/videodev2.h>` (sizes asserted at compile time); the
//! decoding of what the kernel returns is done by pure functions, unit-tested on hand-made
//! structs since a build machine usually has no camera.

use std::ffi::c_void;
use std::fmt::Write as _;
use std::fs::{File, OpenOptions};
use std::io;
use std::os::fd::AsRawFd;
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};

mod abi;

pub use abi::*;

// ---------------------------------------------------------------------------------------------
// Pure decoding.

/// A FourCC as its four characters (`0x47504a4d` → `"MJPG"`); bytes that are not printable
/// ASCII show as `.`, and the big-endian flag (bit 31) as a `-BE` suffix, as `v4l2-ctl` does.
pub fn fourcc_to_string(code: u32) -> String {
    let be = code & FOURCC_BE != 0;
    let bytes = (code & !FOURCC_BE).to_le_bytes();
    let mut s: String = bytes
        .iter()
        .map(|&b| {
            if (0x20..0x7f).contains(&b) {
                b as char
            } else {
                '.'
            }
        })
        .collect();
    if be {
        s.push_str("-BE");
    }
    s
}

/// The text of a fixed-size NUL-terminated C string field (lossy UTF-8, up to the first NUL or
/// the end of the field).
pub fn c_field(bytes: &[u8]) -> String {
    let end = bytes.iter().position(|&b| b == 0).unwrap_or(bytes.len());
    String::from_utf8_lossy(&bytes[..end]).trim().to_owned()
}

/// A frame interval `numerator/denominator` seconds as a rate in Hz; `None` for a zero term.
pub fn fraction_to_hz(numerator: u32, denominator: u32) -> Option<f64> {
    if numerator == 0 || denominator == 0 {
        None
    } else {
        Some(denominator as f64 / numerator as f64)
    }
}

/// The values `min, min + step, …` up to `max`, or `None` when there would be more than `cap`
/// of them (or the range is malformed: `min > max`, or a zero step with `min != max`).
pub fn expand_stepwise(min: u32, max: u32, step: u32, cap: usize) -> Option<Vec<u32>> {
    if min > max {
        return None;
    }
    if step == 0 {
        return if min == max { Some(vec![min]) } else { None };
    }
    let count = ((max - min) / step) as usize + 1;
    if count > cap {
        return None;
    }
    Some((0..count as u32).map(|k| min + k * step).collect())
}

/// A frame interval, seconds as a fraction.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Fraction {
    /// Numerator.
    pub num: u32,
    /// Denominator.
    pub den: u32,
}

impl Fraction {
    /// As a rate, Hz (`None` for a zero term).
    pub fn hz(self) -> Option<f64> {
        fraction_to_hz(self.num, self.den)
    }
}

/// The intervals `min, min + step, …` up to `max` (exact rational arithmetic), or `None` when
/// there would be more than `cap` of them or the range is malformed. The results are reduced
/// over the common denominator `min.den * step.den`.
pub fn expand_interval_stepwise(
    min: Fraction,
    max: Fraction,
    step: Fraction,
    cap: usize,
) -> Option<Vec<Fraction>> {
    if min.den == 0 || max.den == 0 || step.den == 0 {
        return None;
    }
    // Everything over D = min.den * step.den * max.den, in u128 (no overflow from u32 terms).
    let d = min.den as u128 * step.den as u128 * max.den as u128;
    let lo = min.num as u128 * (d / min.den as u128);
    let hi = max.num as u128 * (d / max.den as u128);
    let st = step.num as u128 * (d / step.den as u128);
    if lo > hi {
        return None;
    }
    if st == 0 {
        return if lo == hi { Some(vec![min]) } else { None };
    }
    let count = (hi - lo) / st + 1;
    if count > cap as u128 {
        return None;
    }
    let mut out = Vec::with_capacity(count as usize);
    let base = min.den as u128 * step.den as u128;
    for k in 0..count {
        // Over `base`: min.num * step.den + k * step.num * min.den.
        let num = min.num as u128 * step.den as u128 + k * step.num as u128 * min.den as u128;
        let g = gcd(num, base);
        let (n, b) = (num / g, base / g);
        out.push(Fraction {
            num: u32::try_from(n).ok()?,
            den: u32::try_from(b).ok()?,
        });
    }
    Some(out)
}

fn gcd(mut a: u128, mut b: u128) -> u128 {
    while b != 0 {
        (a, b) = (b, a % b);
    }
    a.max(1)
}

/// What `VIDIOC_QUERYCAP` says about a node.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeInfo {
    /// The card (device) name.
    pub card: String,
    /// The driver.
    pub driver: String,
    /// The bus location.
    pub bus: String,
    /// This node's capabilities (`device_caps` when the driver fills it in, else the whole
    /// device's).
    pub caps: u32,
}

impl NodeInfo {
    /// Decodes a `v4l2_capability`.
    pub fn decode(cap: &V4l2Capability) -> Self {
        let caps = if cap.capabilities & CAP_DEVICE_CAPS != 0 {
            cap.device_caps
        } else {
            cap.capabilities
        };
        Self {
            card: c_field(&cap.card),
            driver: c_field(&cap.driver),
            bus: c_field(&cap.bus_info),
            caps,
        }
    }

    /// True for a node that captures video (not a metadata-only or output node).
    pub fn is_video_capture(&self) -> bool {
        self.caps & CAP_VIDEO_CAPTURE != 0
    }
}

/// One pixel format of a node.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FormatInfo {
    /// The FourCC.
    pub fourcc: u32,
    /// The driver's description.
    pub description: String,
    /// `V4L2_FMT_FLAG_*`.
    pub flags: u32,
}

impl FormatInfo {
    /// Decodes a `v4l2_fmtdesc`.
    pub fn decode(f: &V4l2Fmtdesc) -> Self {
        Self {
            fourcc: f.pixelformat,
            description: c_field(&f.description),
            flags: f.flags,
        }
    }
}

/// The frame sizes of a format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameSize {
    /// One size.
    Discrete {
        /// Width, px.
        width: u32,
        /// Height, px.
        height: u32,
    },
    /// A range (`step` 1 for a continuous one).
    Stepwise {
        /// Smallest width.
        min_width: u32,
        /// Largest width.
        max_width: u32,
        /// Width step.
        step_width: u32,
        /// Smallest height.
        min_height: u32,
        /// Largest height.
        max_height: u32,
        /// Height step.
        step_height: u32,
        /// True for `V4L2_FRMSIZE_TYPE_CONTINUOUS`.
        continuous: bool,
    },
}

impl FrameSize {
    /// Decodes a `v4l2_frmsizeenum` (`None` for an unknown type).
    pub fn decode(s: &V4l2Frmsizeenum) -> Option<Self> {
        let u = s.u;
        match s.type_ {
            TYPE_DISCRETE => Some(Self::Discrete {
                width: u[0],
                height: u[1],
            }),
            TYPE_CONTINUOUS | TYPE_STEPWISE => Some(Self::Stepwise {
                min_width: u[0],
                max_width: u[1],
                step_width: u[2],
                min_height: u[3],
                max_height: u[4],
                step_height: u[5],
                continuous: s.type_ == TYPE_CONTINUOUS,
            }),
            _ => None,
        }
    }

    /// The sizes to ask frame intervals for: the discrete size, or the smallest and the largest
    /// of a range.
    pub fn probe_sizes(&self) -> Vec<(u32, u32)> {
        match *self {
            Self::Discrete { width, height } => vec![(width, height)],
            Self::Stepwise {
                min_width,
                max_width,
                min_height,
                max_height,
                ..
            } => {
                if (min_width, min_height) == (max_width, max_height) {
                    vec![(min_width, min_height)]
                } else {
                    vec![(min_width, min_height), (max_width, max_height)]
                }
            }
        }
    }
}

/// The frame intervals of a format at one size.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameInterval {
    /// One interval.
    Discrete(Fraction),
    /// A range (a continuous one has step 1/… as the driver gives it).
    Stepwise {
        /// Shortest interval (highest rate).
        min: Fraction,
        /// Longest interval (lowest rate).
        max: Fraction,
        /// Step.
        step: Fraction,
        /// True for `V4L2_FRMIVAL_TYPE_CONTINUOUS`.
        continuous: bool,
    },
}

impl FrameInterval {
    /// Decodes a `v4l2_frmivalenum` (`None` for an unknown type).
    pub fn decode(i: &V4l2Frmivalenum) -> Option<Self> {
        let u = i.u;
        let f = |k: usize| Fraction {
            num: u[2 * k],
            den: u[2 * k + 1],
        };
        match i.type_ {
            TYPE_DISCRETE => Some(Self::Discrete(f(0))),
            TYPE_CONTINUOUS | TYPE_STEPWISE => Some(Self::Stepwise {
                min: f(0),
                max: f(1),
                step: f(2),
                continuous: i.type_ == TYPE_CONTINUOUS,
            }),
            _ => None,
        }
    }
}

/// How many values a stepwise range is expanded to before it is shown as a range.
const EXPAND_CAP: usize = 12;

/// A rate for display: `30.0`, `7.5`, `29.97`; `?` for a zero term.
pub fn format_hz(f: Fraction) -> String {
    match f.hz() {
        None => "?".into(),
        Some(hz) => {
            let one = format!("{hz:.1}");
            if (one.parse::<f64>().unwrap_or(hz) - hz).abs() < 1e-6 {
                one
            } else {
                format!("{hz:.2}")
            }
        }
    }
}

/// One size for display: `1280x720`, or a range with its steps (and its members when few).
pub fn format_size(size: &FrameSize) -> String {
    match *size {
        FrameSize::Discrete { width, height } => format!("{width}x{height}"),
        FrameSize::Stepwise {
            min_width,
            max_width,
            step_width,
            min_height,
            max_height,
            step_height,
            continuous,
        } => {
            let kind = if continuous { "continuous" } else { "stepwise" };
            let mut s = format!(
                "{min_width}x{min_height} to {max_width}x{max_height} ({kind}, steps {step_width}x{step_height})"
            );
            if let (Some(w), Some(h)) = (
                expand_stepwise(min_width, max_width, step_width, EXPAND_CAP),
                expand_stepwise(min_height, max_height, step_height, EXPAND_CAP),
            ) {
                // A few widths and heights that step together (same count) are listed as pairs.
                if w.len() == h.len() && w.len() > 1 {
                    let pairs: Vec<String> =
                        w.iter().zip(&h).map(|(w, h)| format!("{w}x{h}")).collect();
                    let _ = write!(s, ": {}", pairs.join(" "));
                }
            }
            s
        }
    }
}

/// Frame intervals for display, as rates: `30.0 24.0 15.0 Hz`, or a range.
pub fn format_intervals(intervals: &[FrameInterval]) -> String {
    let mut rates: Vec<String> = Vec::new();
    for i in intervals {
        match *i {
            FrameInterval::Discrete(f) => rates.push(format_hz(f)),
            FrameInterval::Stepwise {
                min,
                max,
                step,
                continuous,
            } => {
                match (
                    continuous,
                    expand_interval_stepwise(min, max, step, EXPAND_CAP),
                ) {
                    (false, Some(list)) => rates.extend(list.into_iter().map(format_hz)),
                    _ => {
                        let kind = if continuous { "continuous" } else { "stepwise" };
                        rates.push(format!(
                            "{} down to {} ({kind}, interval step {}/{} s)",
                            format_hz(min),
                            format_hz(max),
                            step.num,
                            step.den
                        ));
                    }
                }
            }
        }
    }
    if rates.is_empty() {
        "no frame rates reported".into()
    } else {
        format!("{} Hz", rates.join(" "))
    }
}

/// The frame intervals a format has at one `(width, height)`.
pub type ProbedIntervals = ((u32, u32), Vec<FrameInterval>);

/// Everything listed for one format.
#[derive(Debug, Clone, PartialEq)]
pub struct FormatReport {
    /// The format.
    pub format: FormatInfo,
    /// Its sizes, each with the intervals at each probed size.
    pub sizes: Vec<(FrameSize, Vec<ProbedIntervals>)>,
    /// An enumeration that failed part-way (the OS error).
    pub error: Option<String>,
}

/// Everything listed for one capture node.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeReport {
    /// The node.
    pub path: PathBuf,
    /// Stable names (`/dev/v4l/by-id/…`, `/dev/v4l/by-path/…`) that point at it.
    pub aliases: Vec<PathBuf>,
    /// What QUERYCAP said.
    pub info: NodeInfo,
    /// Its formats.
    pub formats: Vec<FormatReport>,
    /// A format enumeration that failed (the OS error).
    pub error: Option<String>,
}

/// A node's listing as text lines.
pub fn format_node(node: &NodeReport) -> Vec<String> {
    let mut lines = vec![format!(
        "{}: {} (driver {}, bus {})",
        node.path.display(),
        node.info.card,
        node.info.driver,
        node.info.bus
    )];
    for a in &node.aliases {
        lines.push(format!("  also {}", a.display()));
    }
    if node.formats.is_empty() && node.error.is_none() {
        lines.push("  no pixel formats reported".into());
    }
    for f in &node.formats {
        let mut notes = Vec::new();
        if f.format.flags & FMT_FLAG_COMPRESSED != 0 {
            notes.push("compressed");
        }
        if f.format.flags & FMT_FLAG_EMULATED != 0 {
            notes.push("emulated by libv4l");
        }
        let notes = if notes.is_empty() {
            String::new()
        } else {
            format!(", {}", notes.join(", "))
        };
        lines.push(format!(
            "  {} ({}{notes})",
            fourcc_to_string(f.format.fourcc),
            f.format.description
        ));
        if f.sizes.is_empty() && f.error.is_none() {
            lines.push("    no frame sizes reported".into());
        }
        for (size, per_probe) in &f.sizes {
            match per_probe.as_slice() {
                [(_, intervals)] => lines.push(format!(
                    "    {}: {}",
                    format_size(size),
                    format_intervals(intervals)
                )),
                _ => {
                    lines.push(format!("    {}", format_size(size)));
                    for ((w, h), intervals) in per_probe {
                        lines.push(format!("      at {w}x{h}: {}", format_intervals(intervals)));
                    }
                }
            }
        }
        if let Some(e) = &f.error {
            lines.push(format!("    (enumeration stopped: {e})"));
        }
    }
    if let Some(e) = &node.error {
        lines.push(format!("  (format enumeration stopped: {e})"));
    }
    lines
}

/// The `videoN` nodes of `dir`, in number order.
pub fn video_nodes(names: impl IntoIterator<Item = String>) -> Vec<(u32, String)> {
    let mut nodes: Vec<(u32, String)> = names
        .into_iter()
        .filter_map(|n| {
            let digits = n.strip_prefix("video")?;
            if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
                return None;
            }
            Some((digits.parse().ok()?, n))
        })
        .collect();
    nodes.sort();
    nodes
}

// ---------------------------------------------------------------------------------------------
// The ioctls.

/// An ioctl on `file` with `arg`, retried on EINTR.
fn ioctl<T>(file: &File, request: u32, arg: &mut T) -> io::Result<()> {
    loop {
        // SAFETY: `arg` is a live, exclusively borrowed `#[repr(C)]` struct whose size is the
        // one encoded in `request` (asserted above); the kernel reads and writes only those bytes.
        let r = unsafe {
            libc::ioctl(
                file.as_raw_fd(),
                request as _,
                (arg as *mut T).cast::<c_void>(),
            )
        };
        if r != -1 {
            return Ok(());
        }
        let e = io::Error::last_os_error();
        if e.kind() != io::ErrorKind::Interrupted {
            return Err(e);
        }
    }
}

/// Enumeration ends with EINVAL at the first index past the last.
fn is_end(e: &io::Error) -> bool {
    e.raw_os_error() == Some(libc::EINVAL)
}

/// At most this many entries per enumeration (a driver that never says EINVAL cannot loop us).
const MAX_ENTRIES: u32 = 256;

fn enum_intervals(
    file: &File,
    fourcc: u32,
    width: u32,
    height: u32,
) -> io::Result<Vec<FrameInterval>> {
    let mut out = Vec::new();
    for index in 0..MAX_ENTRIES {
        let mut q = V4l2Frmivalenum {
            index,
            pixel_format: fourcc,
            width,
            height,
            ..V4l2Frmivalenum::zeroed()
        };
        match ioctl(file, VIDIOC_ENUM_FRAMEINTERVALS, &mut q) {
            Ok(()) => {}
            Err(e) if is_end(&e) => break,
            // Some drivers do not implement it at all.
            Err(e) if e.raw_os_error() == Some(libc::ENOTTY) && index == 0 => break,
            Err(e) => return Err(e),
        }
        let Some(i) = FrameInterval::decode(&q) else {
            continue;
        };
        let stepwise = matches!(i, FrameInterval::Stepwise { .. });
        out.push(i);
        if stepwise {
            break; // only index 0 is valid for a range
        }
    }
    Ok(out)
}

fn enum_format(file: &File, format: FormatInfo) -> FormatReport {
    let mut report = FormatReport {
        format,
        sizes: Vec::new(),
        error: None,
    };
    for index in 0..MAX_ENTRIES {
        let mut q = V4l2Frmsizeenum {
            index,
            pixel_format: report.format.fourcc,
            ..V4l2Frmsizeenum::zeroed()
        };
        match ioctl(file, VIDIOC_ENUM_FRAMESIZES, &mut q) {
            Ok(()) => {}
            Err(e) if is_end(&e) => break,
            Err(e) if e.raw_os_error() == Some(libc::ENOTTY) && index == 0 => break,
            Err(e) => {
                report.error = Some(format!("VIDIOC_ENUM_FRAMESIZES: {e}"));
                break;
            }
        }
        let Some(size) = FrameSize::decode(&q) else {
            continue;
        };
        let mut per_probe = Vec::new();
        for (w, h) in size.probe_sizes() {
            match enum_intervals(file, report.format.fourcc, w, h) {
                Ok(i) => per_probe.push(((w, h), i)),
                Err(e) => {
                    report.error = Some(format!("VIDIOC_ENUM_FRAMEINTERVALS at {w}x{h}: {e}"));
                    per_probe.push(((w, h), Vec::new()));
                }
            }
        }
        let stepwise = matches!(size, FrameSize::Stepwise { .. });
        report.sizes.push((size, per_probe));
        if stepwise {
            break;
        }
    }
    report
}

/// What became of one node.
#[derive(Debug)]
pub enum Probe {
    /// A capture node and its modes.
    Capture(NodeReport),
    /// A node that is not for video capture (metadata, output, …).
    NotCapture(PathBuf, NodeInfo),
    /// A node that cannot be opened or queried.
    Failed(PathBuf, String),
}

/// Queries one node.
pub fn probe(path: &Path) -> Probe {
    let file = match OpenOptions::new()
        .read(true)
        .write(true)
        .custom_flags(libc::O_NONBLOCK | libc::O_CLOEXEC)
        .open(path)
    {
        Ok(f) => f,
        Err(e) => return Probe::Failed(path.to_owned(), format!("cannot open: {e}")),
    };
    let mut cap = V4l2Capability::zeroed();
    if let Err(e) = ioctl(&file, VIDIOC_QUERYCAP, &mut cap) {
        return Probe::Failed(
            path.to_owned(),
            format!("VIDIOC_QUERYCAP failed (not a V4L2 device?): {e}"),
        );
    }
    let info = NodeInfo::decode(&cap);
    if !info.is_video_capture() {
        return Probe::NotCapture(path.to_owned(), info);
    }
    let mut node = NodeReport {
        path: path.to_owned(),
        aliases: Vec::new(),
        info,
        formats: Vec::new(),
        error: None,
    };
    for index in 0..MAX_ENTRIES {
        let mut q = V4l2Fmtdesc {
            index,
            type_: BUF_TYPE_VIDEO_CAPTURE,
            ..V4l2Fmtdesc::zeroed()
        };
        match ioctl(&file, VIDIOC_ENUM_FMT, &mut q) {
            Ok(()) => {}
            Err(e) if is_end(&e) => break,
            Err(e) => {
                node.error = Some(format!("VIDIOC_ENUM_FMT: {e}"));
                break;
            }
        }
        node.formats
            .push(enum_format(&file, FormatInfo::decode(&q)));
    }
    Probe::Capture(node)
}

/// The stable names under `/dev/v4l/by-id` and `/dev/v4l/by-path` that resolve to `node`.
fn aliases_of(node: &Path) -> Vec<PathBuf> {
    let Ok(target) = std::fs::canonicalize(node) else {
        return Vec::new();
    };
    let mut out = Vec::new();
    for dir in ["/dev/v4l/by-id", "/dev/v4l/by-path"] {
        let Ok(entries) = std::fs::read_dir(dir) else {
            continue;
        };
        let mut found: Vec<PathBuf> = entries
            .flatten()
            .map(|e| e.path())
            .filter(|p| std::fs::canonicalize(p).is_ok_and(|t| t == target))
            .collect();
        found.sort();
        out.extend(found);
    }
    out
}

/// Lists the capture devices among `dir`'s `video*` nodes as text lines (one line per node
/// that cannot be opened, nothing for non-capture nodes but a note).
pub fn list_devices_in(dir: &Path) -> Vec<String> {
    let names: Vec<String> = match std::fs::read_dir(dir) {
        Ok(entries) => entries
            .flatten()
            .filter_map(|e| e.file_name().into_string().ok())
            .collect(),
        Err(e) => {
            return vec![
                format!("glide-camera: cannot read {}: {e}", dir.display()),
                format!(
                    "glide-camera: no V4L2 capture devices (looked at {}/video*)",
                    dir.display()
                ),
            ];
        }
    };
    let mut lines = Vec::new();
    let mut captures = 0;
    for (_, name) in video_nodes(names) {
        let path = dir.join(&name);
        match probe(&path) {
            Probe::Capture(mut node) => {
                captures += 1;
                node.aliases = aliases_of(&path);
                lines.extend(format_node(&node));
            }
            Probe::NotCapture(path, info) => {
                lines.push(format!(
                    "{}: {} (driver {}): not a video capture node (metadata or output), skipped",
                    path.display(),
                    info.card,
                    info.driver
                ));
            }
            Probe::Failed(path, why) => lines.push(format!("{}: {why}", path.display())),
        }
    }
    if captures == 0 {
        lines.push(format!(
            "glide-camera: no V4L2 capture devices (looked at {}/video*)",
            dir.display()
        ));
    }
    lines
}

/// Lists `/dev/video*`.
pub fn list_devices() -> Vec<String> {
    list_devices_in(Path::new("/dev"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn put(dst: &mut [u8], s: &str) {
        dst[..s.len()].copy_from_slice(s.as_bytes());
    }

    #[test]
    fn ioctl_numbers_match_the_kernel_headers() {
        assert_eq!(VIDIOC_QUERYCAP, 0x8068_5600);
        assert_eq!(VIDIOC_ENUM_FMT, 0xc040_5602);
        assert_eq!(VIDIOC_ENUM_FRAMESIZES, 0xc02c_564a);
        assert_eq!(VIDIOC_ENUM_FRAMEINTERVALS, 0xc034_564b);
    }

    #[test]
    fn fourcc_round_trips_common_formats() {
        assert_eq!(fourcc_to_string(u32::from_le_bytes(*b"MJPG")), "MJPG");
        assert_eq!(fourcc_to_string(0x5659_5559), "YUYV");
        assert_eq!(fourcc_to_string(u32::from_le_bytes(*b"Y10 ")), "Y10 ");
        assert_eq!(fourcc_to_string(0), "....");
        assert_eq!(
            fourcc_to_string(u32::from_le_bytes(*b"RGBR") | (1 << 31)),
            "RGBR-BE"
        );
    }

    #[test]
    fn c_fields_stop_at_nul_and_survive_a_full_field() {
        let mut card = [0u8; 32];
        put(&mut card, "Logitech Webcam C930e");
        assert_eq!(c_field(&card), "Logitech Webcam C930e");
        assert_eq!(c_field(&[b'x'; 16]), "x".repeat(16));
        assert_eq!(c_field(&[0xff, 0xfe, 0]), "\u{fffd}\u{fffd}");
        assert_eq!(c_field(&[]), "");
    }

    #[test]
    fn fractions_become_rates() {
        assert_eq!(fraction_to_hz(1, 30), Some(30.0));
        assert_eq!(fraction_to_hz(2, 15), Some(7.5));
        assert_eq!(fraction_to_hz(0, 30), None);
        assert_eq!(fraction_to_hz(1, 0), None);
        assert_eq!(
            format_hz(Fraction {
                num: 1001,
                den: 30000
            }),
            "29.97"
        );
        assert_eq!(format_hz(Fraction { num: 1, den: 30 }), "30.0");
        assert_eq!(format_hz(Fraction { num: 0, den: 0 }), "?");
    }

    #[test]
    fn stepwise_ranges_expand_or_refuse() {
        assert_eq!(
            expand_stepwise(640, 1280, 320, 12),
            Some(vec![640, 960, 1280])
        );
        assert_eq!(
            expand_stepwise(640, 1300, 320, 12),
            Some(vec![640, 960, 1280])
        );
        assert_eq!(expand_stepwise(5, 5, 0, 12), Some(vec![5]));
        assert_eq!(expand_stepwise(5, 6, 0, 12), None);
        assert_eq!(expand_stepwise(16, 4096, 1, 12), None);
        assert_eq!(expand_stepwise(10, 5, 1, 12), None);
        assert_eq!(
            expand_stepwise(0, u32::MAX, u32::MAX, 12),
            Some(vec![0, u32::MAX])
        );
    }

    #[test]
    fn stepwise_intervals_expand_exactly() {
        let f = |num, den| Fraction { num, den };
        // 1/30 s to 1/10 s in steps of 1/30 s: 1/30, 2/30, 3/30.
        let got = expand_interval_stepwise(f(1, 30), f(1, 10), f(1, 30), 12);
        assert_eq!(got, Some(vec![f(1, 30), f(1, 15), f(1, 10)]));
        let rates: Vec<f64> = got
            .unwrap_or_default()
            .iter()
            .filter_map(|x| x.hz())
            .collect();
        assert_eq!(rates, vec![30.0, 15.0, 10.0]);
        // Continuous-style ranges are far too many to list.
        assert_eq!(
            expand_interval_stepwise(f(1, 60), f(1, 1), f(1, 10_000_000), 12),
            None
        );
        assert_eq!(
            expand_interval_stepwise(f(1, 0), f(1, 1), f(1, 30), 12),
            None
        );
        assert_eq!(
            expand_interval_stepwise(f(1, 10), f(1, 30), f(1, 30), 12),
            None
        );
        assert_eq!(
            expand_interval_stepwise(f(1, 30), f(1, 30), f(0, 1), 12),
            Some(vec![f(1, 30)])
        );
    }

    #[test]
    fn capability_decoding_prefers_device_caps_and_skips_metadata_nodes() {
        let mut cap = V4l2Capability::zeroed();
        put(&mut cap.driver, "uvcvideo");
        put(&mut cap.card, "Logitech Webcam C930e");
        put(&mut cap.bus_info, "usb-0000:00:14.0-1");
        cap.capabilities = CAP_DEVICE_CAPS | CAP_VIDEO_CAPTURE | CAP_META_CAPTURE;
        cap.device_caps = CAP_VIDEO_CAPTURE;
        let info = NodeInfo::decode(&cap);
        assert_eq!(info.card, "Logitech Webcam C930e");
        assert_eq!(info.driver, "uvcvideo");
        assert_eq!(info.bus, "usb-0000:00:14.0-1");
        assert!(info.is_video_capture());
        // The metadata node of the same camera: the device has capture, the node does not.
        cap.device_caps = CAP_META_CAPTURE;
        assert!(!NodeInfo::decode(&cap).is_video_capture());
        // An old driver without device_caps: the device's capabilities count.
        cap.capabilities = CAP_VIDEO_CAPTURE;
        cap.device_caps = 0;
        assert!(NodeInfo::decode(&cap).is_video_capture());
    }

    #[test]
    fn sizes_and_intervals_decode_from_the_unions() {
        let mut s = V4l2Frmsizeenum::zeroed();
        s.type_ = TYPE_DISCRETE;
        s.u[..2].copy_from_slice(&[1280, 720]);
        assert_eq!(
            FrameSize::decode(&s),
            Some(FrameSize::Discrete {
                width: 1280,
                height: 720
            })
        );
        s.type_ = TYPE_STEPWISE;
        s.u = [320, 1280, 320, 240, 960, 240];
        let step = FrameSize::decode(&s);
        assert_eq!(
            step,
            Some(FrameSize::Stepwise {
                min_width: 320,
                max_width: 1280,
                step_width: 320,
                min_height: 240,
                max_height: 960,
                step_height: 240,
                continuous: false
            })
        );
        let step = step.unwrap_or(FrameSize::Discrete {
            width: 0,
            height: 0,
        });
        assert_eq!(step.probe_sizes(), vec![(320, 240), (1280, 960)]);
        assert_eq!(
            format_size(&step),
            "320x240 to 1280x960 (stepwise, steps 320x240): 320x240 640x480 960x720 1280x960"
        );
        s.type_ = 99;
        assert_eq!(FrameSize::decode(&s), None);

        let mut i = V4l2Frmivalenum::zeroed();
        i.type_ = TYPE_DISCRETE;
        i.u[..2].copy_from_slice(&[1, 30]);
        assert_eq!(
            FrameInterval::decode(&i),
            Some(FrameInterval::Discrete(Fraction { num: 1, den: 30 }))
        );
        i.type_ = TYPE_CONTINUOUS;
        i.u = [1, 60, 1, 1, 1, 10_000_000];
        let cont = FrameInterval::decode(&i);
        assert!(matches!(
            cont,
            Some(FrameInterval::Stepwise {
                continuous: true,
                ..
            })
        ));
        assert_eq!(
            format_intervals(&cont.into_iter().collect::<Vec<_>>()),
            "60.0 down to 1.0 (continuous, interval step 1/10000000 s) Hz"
        );
        assert_eq!(format_intervals(&[]), "no frame rates reported");
    }

    #[test]
    fn a_node_listing_reads_like_v4l2_ctl() {
        let mut fmt = V4l2Fmtdesc::zeroed();
        fmt.pixelformat = u32::from_le_bytes(*b"MJPG");
        fmt.flags = FMT_FLAG_COMPRESSED;
        put(&mut fmt.description, "Motion-JPEG");
        let fr = |d| FrameInterval::Discrete(Fraction { num: 1, den: d });
        let node = NodeReport {
            path: "/dev/video0".into(),
            aliases: vec!["/dev/v4l/by-id/usb-046d_C930e-video-index0".into()],
            info: NodeInfo {
                card: "C930e".into(),
                driver: "uvcvideo".into(),
                bus: "usb-1".into(),
                caps: CAP_VIDEO_CAPTURE,
            },
            formats: vec![FormatReport {
                format: FormatInfo::decode(&fmt),
                sizes: vec![(
                    FrameSize::Discrete {
                        width: 1280,
                        height: 720,
                    },
                    vec![((1280, 720), vec![fr(30), fr(24), fr(15)])],
                )],
                error: None,
            }],
            error: None,
        };
        assert_eq!(
            format_node(&node),
            vec![
                "/dev/video0: C930e (driver uvcvideo, bus usb-1)",
                "  also /dev/v4l/by-id/usb-046d_C930e-video-index0",
                "  MJPG (Motion-JPEG, compressed)",
                "    1280x720: 30.0 24.0 15.0 Hz",
            ]
        );
    }

    #[test]
    fn only_numbered_video_nodes_count() {
        let names = [
            "video10", "video2", "video", "videox", "video0", "vbi0", "video1a",
        ]
        .map(String::from);
        assert_eq!(
            video_nodes(names),
            vec![
                (0, "video0".into()),
                (2, "video2".into()),
                (10, "video10".into())
            ]
        );
    }

    #[test]
    fn an_empty_or_missing_directory_says_so() {
        let dir = tempfile::tempdir().expect("tempdir");
        let lines = list_devices_in(dir.path());
        assert_eq!(lines.len(), 1);
        assert!(lines[0].contains("no V4L2 capture devices"), "{lines:?}");
        let missing = list_devices_in(&dir.path().join("nope"));
        assert!(
            missing
                .iter()
                .any(|l| l.contains("no V4L2 capture devices")),
            "{missing:?}"
        );
    }

    #[test]
    fn a_node_that_is_not_v4l2_is_reported_not_fatal() {
        // A regular file named like a node: opens, but QUERYCAP says ENOTTY.
        let dir = tempfile::tempdir().expect("tempdir");
        std::fs::write(dir.path().join("video0"), b"").expect("write");
        let lines = list_devices_in(dir.path());
        assert!(
            lines[0].starts_with(&format!(
                "{}: VIDIOC_QUERYCAP failed",
                dir.path().join("video0").display()
            )),
            "{lines:?}"
        );
        assert!(
            lines
                .last()
                .is_some_and(|l| l.contains("no V4L2 capture devices")),
            "{lines:?}"
        );
    }
}
