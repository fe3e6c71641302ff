//! What iceoryx2 0.10 allocates on the heap per operation of a stage's hot loop, counted by the
//! stage runtime's allocator, and that the runtime's own wait allocates nothing. One test in
//! its own binary, so no other test allocates while it counts.
//!
//! If an iceoryx2 upgrade changes a figure, this test says so: update BENCHMARKS.md
//! ("Allocations") and the steady-state test in tests/e2e/probe.rs with it.

use std::time::Duration;

use glide_runtime::Ipc;
use glide_runtime::alloc_count::allocations;
use glide_runtime::stage::{open_pubsub, open_wakeup_service, take_newest};
use iceoryx2::prelude::*;

const N: u64 = 1000;

/// Allocations per call of `f`, after a warm-up.
fn per_call(mut f: impl FnMut()) -> f64 {
    for _ in 0..20 {
        f();
    }
    let before = allocations();
    for _ in 0..N {
        f();
    }
    (allocations() - before) as f64 / N as f64
}

#[test]
fn heap_allocations_per_hot_loop_operation() {
    glide_runtime::stage::quiet_iceoryx2_logs();
    let name = format!("glide-alloc-test-{}", std::process::id());
    let node = glide_runtime::stage::node_builder()
        .create::<Ipc>()
        .expect("node");
    let data = open_pubsub::<[u64; 8]>(&node, &format!("{name}/data")).expect("data service");
    let publisher = data.publisher_builder().create().expect("publisher");
    let subscriber = data.subscriber_builder().create().expect("subscriber");
    let wake = open_wakeup_service(&node, &format!("{name}/wake")).expect("event service");
    let notifier = wake.notifier_builder().create().expect("notifier");
    let listener = wake.listener_builder().create().expect("listener");

    let publish = || {
        publisher
            .loan_uninit()
            .expect("loan")
            .write_payload([1; 8])
            .send()
            .expect("send")
    };
    let loan_send = per_call(|| {
        publish();
    });
    let mut keep = None;
    let receive = per_call(|| {
        publish();
        assert!(take_newest(&subscriber, &mut keep));
    }) - loan_send;
    let notify = per_call(|| {
        notifier.notify().expect("notify");
    });
    let ours = per_call(|| {
        notifier.notify().expect("notify");
        let woken =
            glide_runtime::wait::wait(&[&listener], &[], Duration::from_secs(1)).expect("wait");
        assert!(woken.by_listener(0));
    }) - notify;
    let waitset = WaitSetBuilder::new().create::<Ipc>().expect("waitset");
    let _guard = waitset.attach_notification(&listener).expect("attach");
    let _tick = waitset
        .attach_interval(Duration::from_secs(1))
        .expect("interval");
    let waitset_wake = per_call(|| {
        notifier.notify().expect("notify");
        waitset
            .wait_and_process_once(|_| CallbackProgression::Continue)
            .expect("waitset wait");
        listener.try_wait(|_| {}).expect("drain");
    }) - notify;

    println!(
        "allocations per call: loan+send {loan_send}, receive {receive}, notify {notify}, runtime wait {ours}, WaitSet wake {waitset_wake}"
    );
    assert_eq!(receive, 0.0, "receiving allocates");
    assert_eq!(notify, 0.0, "notifying allocates");
    assert_eq!(
        ours, 0.0,
        "the runtime's wait (ppoll on the listeners) allocates"
    );
    // iceoryx2 0.10 puts each loaned sample's shared state in a fresh Arc
    // (`ChunkMutSharedState::new`; upstream eclipse-iceoryx/iceoryx2#101), and its WaitSet
    // collects the triggered descriptors into fresh Vecs on every wake. Our loops therefore
    // allocate exactly once per message they publish and never wait on a WaitSet.
    assert_eq!(
        loan_send, 1.0,
        "iceoryx2's per-loan allocation changed: update BENCHMARKS.md and tests/e2e/probe.rs"
    );
    assert_eq!(
        waitset_wake, 2.0,
        "iceoryx2's WaitSet allocations per wake changed: update the docs of glide_runtime::wait"
    );
}
