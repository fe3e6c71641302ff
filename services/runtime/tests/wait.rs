//! The stage runtime's wait: it wakes on a notification, on a readable device descriptor, and
//! at its timeout, and says which.

use std::io::Write;
use std::os::fd::AsRawFd;
use std::time::{Duration, Instant};

use glide_runtime::Ipc;
use glide_runtime::stage::open_wakeup_service;
use glide_runtime::wait::{Woken, wait};

#[test]
fn wakes_on_notification_device_or_timeout() {
    glide_runtime::stage::quiet_iceoryx2_logs();
    let name = format!("glide-wait-test-{}", std::process::id());
    let node = glide_runtime::stage::node_builder()
        .create::<Ipc>()
        .expect("node");
    let a = open_wakeup_service(&node, &format!("{name}/a")).expect("service a");
    let b = open_wakeup_service(&node, &format!("{name}/b")).expect("service b");
    let (listen_a, listen_b) = (
        a.listener_builder().create().expect("listener a"),
        b.listener_builder().create().expect("listener b"),
    );
    let (mut device_tx, device_rx) = std::os::unix::net::UnixStream::pair().expect("socket pair");

    // Nothing: the timeout, with nothing reported.
    let t0 = Instant::now();
    let woken = wait(
        &[&listen_a, &listen_b],
        &[device_rx.as_raw_fd()],
        Duration::from_millis(50),
    )
    .expect("wait");
    assert_eq!(woken, Woken::default());
    assert!(
        t0.elapsed() >= Duration::from_millis(45),
        "returned after {:?}, before its timeout",
        t0.elapsed()
    );

    // A notification on the second listener, from another thread (its own node, as another
    // process would have) while waiting.
    let b_name = format!("{name}/b");
    let notifier = std::thread::spawn(move || {
        let node = glide_runtime::stage::node_builder()
            .create::<Ipc>()
            .expect("node");
        let notify_b = open_wakeup_service(&node, &b_name)
            .expect("service b")
            .notifier_builder()
            .create()
            .expect("notifier");
        std::thread::sleep(Duration::from_millis(30));
        notify_b.notify().expect("notify");
    });
    let woken = wait(
        &[&listen_a, &listen_b],
        &[device_rx.as_raw_fd()],
        Duration::from_secs(20),
    )
    .expect("wait");
    assert!(
        woken.by_listener(1) && !woken.by_listener(0) && woken.fds == 0,
        "{woken:?}"
    );
    notifier.join().expect("notifier thread");
    // Drained: the next wait blocks again.
    let woken = wait(&[&listen_a, &listen_b], &[], Duration::from_millis(10)).expect("wait");
    assert_eq!(woken, Woken::default());

    // The device turning readable.
    device_tx.write_all(b"x").expect("write");
    let woken = wait(
        &[&listen_a, &listen_b],
        &[device_rx.as_raw_fd()],
        Duration::from_secs(20),
    )
    .expect("wait");
    assert!(woken.by_fd(0) && woken.listeners == 0, "{woken:?}");
}
