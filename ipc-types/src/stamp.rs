//! The stamp every message carries, and the monotonic clock it is read from.

use iceoryx2::prelude::ZeroCopySend;

/// Where a message comes from and when it was made, so every consumer can judge staleness and
/// `latency-probe` can follow one camera frame through every stage.
///
/// All times are `CLOCK_MONOTONIC` in nanoseconds (see [`monotonic_now_ns`]); wall-clock time
/// is never used for deadlines. A time of 0 means "not set".
#[repr(C)]
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, bytemuck::Pod, bytemuck::Zeroable,
)]
#[type_name("glide::Stamp/v1")]
pub struct Stamp {
    /// This publisher's own sequence number, starting at 1 and increasing by one per message;
    /// a gap means lost or overwritten samples.
    pub seq: u64,
    /// Sequence number of the camera frame this message derives from (0: none, e.g. a robot
    /// state that no frame caused).
    pub origin_seq: u64,
    /// Capture time of that camera frame, ns.
    pub origin_capture_ns: u64,
    /// Publish time of the input message that triggered this one, ns (0: none).
    pub input_publish_ns: u64,
    /// When this stage received that input, ns (0: none).
    pub input_received_ns: u64,
    /// When this message was published, ns.
    pub publish_ns: u64,
}

impl Stamp {
    /// Age of this message's origin frame at `now_ns`, in seconds; `None` when the message has no
    /// origin frame or the origin lies in the future (a clock that is not ours).
    pub fn origin_age_s(&self, now_ns: u64) -> Option<f64> {
        if self.origin_capture_ns == 0 || now_ns < self.origin_capture_ns {
            return None;
        }
        Some((now_ns - self.origin_capture_ns) as f64 * 1e-9)
    }
}

/// `CLOCK_MONOTONIC` now, in nanoseconds. Shared by every process on the machine (unlike
/// `std::time::Instant`, whose origin is private to the process).
pub fn monotonic_now_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    if rc != 0 {
        // Cannot happen on Linux for CLOCK_MONOTONIC; 0 reads as "not set" to every consumer,
        // which treats the message as stale rather than fresh.
        return 0;
    }
    (ts.tv_sec as u64) * 1_000_000_000 + ts.tv_nsec as u64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn monotonic_clock_advances() {
        let a = monotonic_now_ns();
        std::thread::sleep(std::time::Duration::from_millis(2));
        let b = monotonic_now_ns();
        assert!(a > 0);
        assert!(b >= a + 2_000_000, "{a} -> {b}");
    }

    #[test]
    fn origin_age() {
        let stamp = Stamp {
            origin_capture_ns: 1_000_000_000,
            ..Stamp::default()
        };
        assert_eq!(stamp.origin_age_s(1_500_000_000), Some(0.5));
        assert_eq!(stamp.origin_age_s(999), None);
        assert_eq!(Stamp::default().origin_age_s(5), None);
    }
}
