//! The simulated ArUcoGlide wearable: the firmware's behaviour ([`device::Device`], the Rust
//! twin of `firmware/src/glide_device.c`) on the master side of a pseudo-terminal, reachable
//! through a symlink the PC side opens like `/dev/rfcomm0`.

pub mod device;
pub mod pty;

use std::io::{ErrorKind, Read, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};

/// What to simulate.
#[derive(Debug, Clone)]
pub struct SimOptions {
    /// Where to put the symlink to the pty slave.
    pub link: PathBuf,
    /// The firmware version HELLO and STATE report.
    pub firmware_version: u32,
    /// Every this many seconds, a burst of random bytes goes out between frames.
    pub garbage_every_s: Option<f64>,
}

/// Output not taken by the PC beyond this is dropped (as a UART with nobody listening).
const MAX_PENDING_TX: usize = 4096;

/// Creates the symlink `link` → `target`, replacing a stale symlink; refuses to replace
/// anything that is not a symlink.
pub fn make_link(link: &Path, target: &Path) -> anyhow::Result<()> {
    if let Ok(meta) = std::fs::symlink_metadata(link) {
        if !meta.file_type().is_symlink() {
            bail!(
                "{} exists and is not a symlink; not replacing it",
                link.display()
            );
        }
        std::fs::remove_file(link)
            .with_context(|| format!("removing stale symlink {}", link.display()))?;
    }
    std::os::unix::fs::symlink(target, link).with_context(|| {
        format!(
            "creating symlink {} -> {}",
            link.display(),
            target.display()
        )
    })
}

/// Removes `link` if it still points at `target`.
pub fn remove_link(link: &Path, target: &Path) {
    if std::fs::read_link(link).is_ok_and(|t| t == target) {
        let _ = std::fs::remove_file(link);
    }
}

/// A small xorshift generator for the garbage bursts.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
}

/// Runs the device until `stop` is set; the symlink is removed on the way out.
pub fn run(opts: &SimOptions, stop: &AtomicBool) -> anyhow::Result<()> {
    let mut pty = pty::open().context("opening a pseudo-terminal")?;
    make_link(&opts.link, &pty.slave_path)?;
    eprintln!(
        "glide-wearable-sim: {} -> {} (firmware {:#010x})",
        opts.link.display(),
        pty.slave_path.display(),
        opts.firmware_version
    );
    let result = serve(&mut pty, opts, stop);
    remove_link(&opts.link, &pty.slave_path);
    result
}

fn serve(pty: &mut pty::Pty, opts: &SimOptions, stop: &AtomicBool) -> anyhow::Result<()> {
    let start = Instant::now();
    let now_ms = || start.elapsed().as_millis() as u32;
    let mut dev = device::Device::new(opts.firmware_version, now_ms());
    let mut rx = [0u8; 512];
    let mut tx: Vec<u8> = Vec::with_capacity(MAX_PENDING_TX);
    let seed = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0x1234_5678, |d| d.as_nanos() as u64)
        | 1;
    let mut rng = Rng(seed);
    let garbage_every = opts
        .garbage_every_s
        .filter(|s| s.is_finite() && *s > 0.0)
        .and_then(|s| Duration::try_from_secs_f64(s).ok());
    let mut next_garbage = garbage_every.and_then(|d| start.checked_add(d));
    while !stop.load(Ordering::Relaxed) {
        pty::wait_readable(&pty.master, 1);
        loop {
            match pty.master.read(&mut rx) {
                Ok(0) => break,
                Ok(n) => dev.on_bytes(&rx[..n.min(rx.len())], now_ms()),
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                // WouldBlock: nothing more; EIO: no one has the slave open. Neither ends the sim.
                Err(_) => break,
            }
        }
        dev.step(now_ms(), &mut tx);
        if let (Some(at), Some(every)) = (next_garbage, garbage_every)
            && Instant::now() >= at
        {
            let n = 16 + (rng.next() % 32) as usize;
            tx.extend((0..n).map(|_| (rng.next() >> 32) as u8));
            next_garbage = Instant::now().checked_add(every);
        }
        while !tx.is_empty() {
            match pty.master.write(&tx) {
                Ok(0) => break,
                Ok(n) => {
                    tx.drain(..n.min(tx.len()));
                }
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(_) => break,
            }
        }
        if tx.len() > MAX_PENDING_TX {
            // Nobody is reading: drop it, and start the next frame clean.
            tx.clear();
            tx.push(0);
        }
    }
    let _ = pty.master.flush();
    Ok(())
}
