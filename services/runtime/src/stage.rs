//! What every stage repeats: its node, its heartbeat, signal handling, and the ports with the
//! QoS the whole pipeline agrees on.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use iceoryx2::identifiers::UniqueNodeId;
use iceoryx2::node::{NodeView, NodeWaitFailure};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::{Notifier, NotifierCreateError};
use iceoryx2::port::publisher::{Publisher, PublisherCreateError};
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use ipc_types::{FrameHeader, Heartbeat, ServiceNames, StageId, Stamp, monotonic_now_ns};

use crate::fault::FaultPlan;

/// `[stages.<name>]`'s heartbeat timing: what a stage's heartbeat and the watchdog's deadline
/// run at (the workcell config, `glide-config`, reads and checks it).
#[derive(Debug, Clone, Copy, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StageTiming {
    /// The stage sends a heartbeat at least this often, seconds.
    pub heartbeat_period_s: f64,
    /// A stage silent for longer than this has missed its deadline, seconds.
    pub deadline_s: f64,
}

/// The iceoryx2 service flavour every stage uses: inter-process, shared memory.
pub type Ipc = ipc::Service;

/// Subscribers a data service admits: its consumer, the tools (latency-probe, calibration,
/// tests) and room for a restarting consumer whose dead port is not yet cleaned up.
pub const MAX_SUBSCRIBERS: usize = 8;
/// Publishers a data service admits: its one producer. No other process (of any user that can
/// open the shared memory) can publish robot commands beside control or an override beside the
/// watchdog; a restarted producer first cleans up its dead predecessor's port
/// ([`create_sole_publisher`]).
pub const MAX_PUBLISHERS: usize = 1;
/// Nodes a service admits.
pub const MAX_NODES: usize = 16;
/// Samples a subscriber queues; older ones are overwritten, so a slow consumer always gets
/// the newest data instead of a backlog.
pub const SUBSCRIBER_BUFFER: usize = 2;
/// Samples a recorder's subscriber queues (`glide-record`): 0.128 s at 500 Hz, so a recorder
/// that is late by a few cycles loses nothing. The stages' own subscribers stay at
/// [`SUBSCRIBER_BUFFER`]; this is only the services' upper bound.
pub const RECORDER_BUFFER: usize = 64;
/// Samples a subscriber may hold at once (a frame through detection, plus one).
pub const SUBSCRIBER_BORROWED: usize = 2;

/// Alignment of frame payloads, bytes (a cache line; OpenCV's SIMD loads like it).
pub const FRAME_ALIGNMENT: usize = 64;

/// A stage that cannot start or run.
#[derive(Debug, thiserror::Error)]
pub enum StageError {
    /// The instance name cannot root service names.
    #[error("instance name: {0}")]
    Instance(#[from] ipc_types::InstanceNameError),
    /// `GLIDE_FAULT_<STAGE>` is malformed.
    #[error(transparent)]
    FaultSpec(#[from] crate::fault::FaultSpecError),
    /// An injected fault (`GLIDE_FAULT_<STAGE>` exit-while) made the stage exit at start.
    #[error("injected fault: exiting at start while {0} exists")]
    InjectedExit(std::path::PathBuf),
    /// The service already has its one publisher, in another live process.
    #[error(
        "{service} is already published by {owners}: only its owner may publish it; stop that process first"
    )]
    AlreadyPublished {
        /// The service.
        service: String,
        /// Who publishes it (pid and node name).
        owners: String,
    },
    /// iceoryx2 refused an operation; `what` says which.
    #[error("{what}: {detail}")]
    Ipc {
        /// The operation, e.g. "open service glide/x/frames".
        what: String,
        /// iceoryx2's error.
        detail: String,
    },
}

/// Maps an iceoryx2 error to [`StageError::Ipc`], naming the operation.
macro_rules! ipc {
    ($expr:expr, $($what:tt)+) => {
        $expr.map_err(|e| StageError::Ipc { what: format!($($what)+), detail: format!("{e:?}") })
    };
}

/// Whether a loop goes on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    /// Keep going.
    Continue,
    /// SIGINT or SIGTERM arrived: finish up and return.
    Stop,
}

/// Counters a stage reports with each heartbeat.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct HealthCounters {
    /// Inputs processed.
    pub processed: u64,
    /// Inputs dropped.
    pub dropped: u64,
    /// Outputs that met the stage's success criterion.
    pub succeeded: u64,
}

/// A running stage: its node, its heartbeat and its health report.
///
/// Signal handling is iceoryx2's own (SIGINT and SIGTERM end [`Stage::wait`] and any
/// [`WaitSet`] of the stage's), with a flag of ours chained in front (`signal-hook`), since
/// iceoryx2 keeps only the last signal and a later SIGCONT would hide a SIGTERM; `ctrlc` is not
/// used, since iceoryx2 would silently replace its handler. Both are installed in
/// [`Stage::start`], so a signal during start-up is not lost and the stage still leaves through
/// its normal path, releasing its shared memory.
pub struct Stage {
    id: StageId,
    names: ServiceNames,
    node: Node<Ipc>,
    heartbeat: Notifier<Ipc>,
    health: Publisher<Ipc, Heartbeat, ()>,
    heartbeat_seq: u64,
    stop: AtomicBool,
    /// Set by our own SIGINT/SIGTERM handler.
    signalled: Arc<AtomicBool>,
    faults: FaultPlan,
    /// `GLIDE_ALLOC_TRACE`: backtraces of this many allocations after that many heartbeats.
    alloc_trace: Option<(u64, u64)>,
    _heartbeat_service: iceoryx2::service::port_factory::event::PortFactory<Ipc>,
    _health_service:
        iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, Heartbeat, ()>,
}

impl Stage {
    /// Creates the stage's node (named `<stage>@<instance>`), installs signal handling, and
    /// opens its heartbeat (an event service with `timing.deadline_s` as its deadline) and its
    /// health service.
    ///
    /// Faults injected through `GLIDE_FAULT_<STAGE>` (see [`crate::fault`]) act here and in
    /// [`Stage::beat`].
    pub fn start(id: StageId, instance: &str, timing: StageTiming) -> Result<Self, StageError> {
        let names = ServiceNames::new(instance)?;
        let faults = FaultPlan::from_env(id)?;
        let alloc_trace =
            crate::alloc_count::trace_request_from_env().map_err(|detail| StageError::Ipc {
                what: format!("{id}: environment variable GLIDE_ALLOC_TRACE"),
                detail,
            })?;
        if faults.exit_now() {
            return Err(StageError::InjectedExit(
                faults.exit_while.clone().unwrap_or_default(),
            ));
        }
        quiet_iceoryx2_logs();
        let node_name = format!("{}@{}", id.as_str(), instance);
        let node_name = ipc!(NodeName::new(&node_name), "node name '{node_name}'")?;
        let node = ipc!(
            node_builder()
                .name(&node_name)
                .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
                .create::<Ipc>(),
            "create node for stage {id}"
        )?;
        // A killed predecessor's ports would hold the single publisher and notifier slots.
        let _ = node.try_cleanup_dead_nodes();
        // Installs iceoryx2's SIGINT/SIGTERM handler now instead of at the first wait.
        let stop = AtomicBool::new(matches!(
            node.wait(Duration::ZERO),
            Err(NodeWaitFailure::TerminationRequest)
        ));
        // iceoryx2 remembers only the *last* signal it caught, so a SIGCONT (which the watchdog
        // sends after SIGTERM, to wake a stopped stage) can overwrite a termination request
        // before the stage looks. A flag of our own, set by a handler chained in front of
        // iceoryx2's, keeps it.
        let signalled = Arc::new(AtomicBool::new(false));
        for signal in [signal_hook::consts::SIGTERM, signal_hook::consts::SIGINT] {
            signal_hook::flag::register(signal, Arc::clone(&signalled)).map_err(|e| {
                StageError::Ipc {
                    what: format!("install the handler for signal {signal} of {id}"),
                    detail: e.to_string(),
                }
            })?;
        }

        let heartbeat_service = open_heartbeat_service(&node, &names, id, timing)?;
        let heartbeat = match heartbeat_service.notifier_builder().create() {
            Ok(n) => n,
            Err(NotifierCreateError::ExceedsMaxSupportedNotifiers) => {
                // Its one notifier belongs to a live stage of the same instance (a dead one's
                // was cleaned up at start): name it.
                let mut owners = Vec::new();
                heartbeat_service
                    .dynamic_config()
                    .list_notifiers(|details| {
                        owners.push(details.node_id);
                        CallbackProgression::Continue
                    });
                return Err(StageError::AlreadyPublished {
                    service: names.heartbeat(id),
                    owners: describe_nodes(&owners),
                });
            }
            Err(e) => {
                return Err(StageError::Ipc {
                    what: format!("create heartbeat notifier of {id}"),
                    detail: format!("{e:?}"),
                });
            }
        };
        let health_name = names.health(id);
        let health_service = open_pubsub::<Heartbeat>(&node, &health_name)?;
        let health = create_sole_publisher(
            &node,
            &health_name,
            || publisher_nodes(&health_service),
            || health_service.publisher_builder().create(),
        )?;
        Ok(Self {
            id,
            names,
            node,
            heartbeat,
            health,
            heartbeat_seq: 0,
            stop,
            signalled,
            faults,
            alloc_trace,
            _heartbeat_service: heartbeat_service,
            _health_service: health_service,
        })
    }

    /// The stage's identity.
    pub fn id(&self) -> StageId {
        self.id
    }

    /// The service names of this pipeline instance.
    pub fn names(&self) -> &ServiceNames {
        &self.names
    }

    /// The stage's node, to open its data services with.
    pub fn node(&self) -> &Node<Ipc> {
        &self.node
    }

    /// Sends a heartbeat: the deadline event the watchdog waits on, and the health report.
    /// A late notification (`MissedDeadline`) is still delivered and is not an error here: the
    /// watchdog already knows.
    pub fn beat(&mut self, counters: HealthCounters) {
        let stall = self.faults.stall_now();
        if !stall.is_zero() {
            std::thread::sleep(stall);
        }
        self.heartbeat_seq += 1;
        // The journal's held lines, written if the file takes them now; then its counts.
        crate::journal::retry_pending();
        let journal = crate::journal::health();
        if let Some((n, after)) = self
            .alloc_trace
            .filter(|(_, after)| *after == self.heartbeat_seq)
        {
            crate::say_err!(
                "{}: GLIDE_ALLOC_TRACE: heartbeat {after}, the next {n} allocations' backtraces follow",
                self.id
            );
            crate::alloc_count::trace_next(n);
        }
        if let Ok(sample) = self.health.loan_uninit() {
            crate::alloc_count::note_loan();
            let sample = sample.write_payload(Heartbeat {
                stamp: Stamp {
                    seq: self.heartbeat_seq,
                    publish_ns: monotonic_now_ns(),
                    ..Stamp::default()
                },
                stage: self.id as u32,
                pid: std::process::id(),
                processed: counters.processed,
                dropped: counters.dropped,
                succeeded: counters.succeeded,
                allocations: crate::alloc_count::allocations(),
                loans: crate::alloc_count::loans(),
                journal_failed_writes: journal.failed_writes,
                journal_pending: journal.pending.min(u64::from(u32::MAX)) as u32,
                journal_lost: journal.lost.min(u64::from(u32::MAX)) as u32,
            });
            let _ = sample.send();
        }
        let _ = self.heartbeat.notify();
    }

    /// Sleeps for the injected processing delay (`GLIDE_FAULT_<STAGE>` delay-s), if any: a
    /// stage calls this once per input it processes.
    pub fn injected_delay(&self) {
        if !self.faults.delay.is_zero() {
            std::thread::sleep(self.faults.delay);
        }
    }

    /// Sleeps for `cycle` (or until a signal). Returns [`Flow::Stop`] once SIGINT or SIGTERM
    /// has arrived; other interruptions (SIGSTOP/SIGCONT) just end the sleep early.
    pub fn wait(&self, cycle: Duration) -> Flow {
        if self.stop_requested() {
            return Flow::Stop;
        }
        match self.node.wait(cycle) {
            Ok(()) | Err(NodeWaitFailure::Interrupt) => self.poll_stop(),
            Err(NodeWaitFailure::TerminationRequest) => self.request_stop(),
        }
    }

    /// Checks for a pending termination request without sleeping.
    pub fn poll_stop(&self) -> Flow {
        if self.stop_requested() {
            return Flow::Stop;
        }
        match self.node.wait(Duration::ZERO) {
            Err(NodeWaitFailure::TerminationRequest) => self.request_stop(),
            _ => Flow::Continue,
        }
    }

    /// Records a termination request seen elsewhere (e.g. by a [`WaitSet`]). iceoryx2 reports
    /// a signal once, so whoever sees it must record it here.
    pub fn request_stop(&self) -> Flow {
        self.stop.store(true, Ordering::SeqCst);
        Flow::Stop
    }

    /// True once SIGINT or SIGTERM has been seen.
    pub fn stop_requested(&self) -> bool {
        self.stop.load(Ordering::SeqCst) || self.signalled.load(Ordering::SeqCst)
    }

    /// Blocks until one of `listeners` has a wake-up, `timeout` passes or a signal arrives,
    /// and drains the listeners, so the next wait blocks again. Allocates nothing (see
    /// [`crate::wait`]). [`Flow::Stop`] once SIGINT or SIGTERM has arrived; other
    /// interruptions (SIGSTOP/SIGCONT) just end the wait.
    pub fn wait_for_events(
        &self,
        listeners: &[&Listener<Ipc>],
        timeout: Duration,
    ) -> Result<Flow, StageError> {
        self.wait_readable(listeners, &[], timeout)
            .map(|(flow, _)| flow)
    }

    /// As [`Stage::wait_for_events`], also waking when one of `fds` (a driver's socket, a
    /// child's pidfd) turns readable; says what woke it.
    pub fn wait_readable(
        &self,
        listeners: &[&Listener<Ipc>],
        fds: &[std::os::fd::RawFd],
        timeout: Duration,
    ) -> Result<(Flow, crate::wait::Woken), StageError> {
        if self.stop_requested() {
            return Ok((Flow::Stop, crate::wait::Woken::default()));
        }
        let woken = crate::wait::wait(listeners, fds, timeout).map_err(|e| match e {
            StageError::Ipc { what, detail } => StageError::Ipc {
                what: format!("{what} of {}", self.id),
                detail,
            },
            other => other,
        })?;
        Ok((self.poll_stop(), woken))
    }

    /// Opens (or creates) the publish–subscribe service `name` with the pipeline's QoS and
    /// creates a publisher on it.
    pub fn publisher<T: std::fmt::Debug + ZeroCopySend + 'static>(
        &self,
        name: &str,
    ) -> Result<Publisher<Ipc, T, ()>, StageError> {
        let service = open_pubsub::<T>(&self.node, name)?;
        create_sole_publisher(
            &self.node,
            name,
            || publisher_nodes(&service),
            || service.publisher_builder().create(),
        )
    }

    /// Opens (or creates) the publish–subscribe service `name` and creates a subscriber on it.
    pub fn subscriber<T: std::fmt::Debug + ZeroCopySend + 'static>(
        &self,
        name: &str,
    ) -> Result<Subscriber<Ipc, T, ()>, StageError> {
        let service = open_pubsub::<T>(&self.node, name)?;
        ipc!(
            service
                .subscriber_builder()
                .buffer_size(SUBSCRIBER_BUFFER)
                .create(),
            "create subscriber on {name}"
        )
    }

    /// A notifier on the wake-up event of `data_service`.
    pub fn wakeup_notifier(&self, data_service: &str) -> Result<Notifier<Ipc>, StageError> {
        let name = self.names.wakeup(data_service);
        let service = open_wakeup_service(&self.node, &name)?;
        ipc!(
            service.notifier_builder().create(),
            "create notifier on {name}"
        )
    }

    /// A listener on the wake-up event of `data_service`, to wait on with
    /// [`Stage::wait_for_events`].
    pub fn wakeup_listener(&self, data_service: &str) -> Result<Listener<Ipc>, StageError> {
        let name = self.names.wakeup(data_service);
        let service = open_wakeup_service(&self.node, &name)?;
        ipc!(
            service.listener_builder().create(),
            "create listener on {name}"
        )
    }
}

/// Publishes `value` on `publisher`; false when no sample could be loaned (every subscriber's
/// queue full of borrowed samples: the value is dropped, the newest one follows). Counts the
/// loan, which iceoryx2 0.10 pays with one heap allocation ([`crate::alloc_count`]).
pub fn publish<T: std::fmt::Debug + ZeroCopySend + 'static>(
    publisher: &Publisher<Ipc, T, ()>,
    value: T,
) -> bool {
    match publisher.loan_uninit() {
        Ok(sample) => {
            crate::alloc_count::note_loan();
            sample.write_payload(value).send().is_ok()
        }
        Err(_) => false,
    }
}

/// Drains `subscriber` into `keep`, leaving the newest sample there; true when any arrived.
/// Consumers act on the newest state, never on a backlog.
pub fn take_newest<T: std::fmt::Debug + ZeroCopySend + Copy + 'static>(
    subscriber: &Subscriber<Ipc, T, ()>,
    keep: &mut Option<T>,
) -> bool {
    let mut got = false;
    while let Ok(Some(sample)) = subscriber.receive() {
        *keep = Some(*sample.payload());
        got = true;
    }
    got
}

/// iceoryx2 warns on every start that no config file was loaded; our pipeline needs none.
/// `IOX2_LOG_LEVEL` still turns its logs back on.
pub fn quiet_iceoryx2_logs() {
    set_log_level_from_env_or(LogLevel::Error);
}

/// Moves the calling thread to the normal scheduler (SCHED_OTHER), for work a real-time
/// process does on the side (a reconnection, serving a live view, compressing images) that
/// must not take the cores from the safety chain. A thread it spawns inherits the policy.
pub fn this_thread_on_normal_scheduler() {
    let normal = libc::sched_param { sched_priority: 0 };
    // SAFETY: sched_setscheduler(2) on the calling thread (pid 0) with a valid parameter; a
    // refusal leaves the thread as it was, which is all a caller could do about it.
    let _ = unsafe { libc::sched_setscheduler(0, libc::SCHED_OTHER, &normal) };
}

/// The one iceoryx2 configuration of every process of the pipeline (stages, watchdog, tools,
/// tests): iceoryx2's built-in defaults, given to each node explicitly. Without it each process
/// would look for `config/iceoryx2.toml` under whatever folder it was started from (the
/// repository's own `config/` among them), then the user's and the system's, and two processes
/// started from different folders could disagree on where the shared memory lives. iceoryx2's
/// CLI (`iox2`, same version) uses the same defaults, so it sees the pipeline.
pub fn iceoryx2_config() -> &'static Config {
    static CONFIG: std::sync::OnceLock<Config> = std::sync::OnceLock::new();
    CONFIG.get_or_init(Config::default)
}

/// A node builder on [`iceoryx2_config`]: how every process makes its node.
pub fn node_builder() -> NodeBuilder {
    NodeBuilder::new().config(iceoryx2_config())
}

/// The nodes that hold a publisher of `service`.
pub fn publisher_nodes<
    P: IceoryxSend + std::fmt::Debug + ?Sized,
    H: std::fmt::Debug + ZeroCopySend,
>(
    service: &iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, P, H>,
) -> Vec<UniqueNodeId> {
    let mut nodes = Vec::new();
    service.dynamic_config().list_publishers(|details| {
        nodes.push(details.node_id);
        CallbackProgression::Continue
    });
    nodes
}

/// Creates the one publisher a service admits ([`MAX_PUBLISHERS`]). When the slot is taken,
/// dead nodes are cleaned up first (a restarted stage whose predecessor was killed) and the
/// creation is tried again; a publisher of a live process is named in the error.
pub fn create_sole_publisher<P>(
    node: &Node<Ipc>,
    name: &str,
    owners: impl Fn() -> Vec<UniqueNodeId>,
    create: impl Fn() -> Result<P, PublisherCreateError>,
) -> Result<P, StageError> {
    match create() {
        Ok(p) => return Ok(p),
        Err(PublisherCreateError::ExceedsMaxSupportedPublishers) => {}
        Err(e) => {
            return Err(StageError::Ipc {
                what: format!("create publisher on {name}"),
                detail: format!("{e:?}"),
            });
        }
    }
    let _ = node.try_cleanup_dead_nodes();
    match create() {
        Ok(p) => Ok(p),
        Err(PublisherCreateError::ExceedsMaxSupportedPublishers) => {
            Err(StageError::AlreadyPublished {
                service: name.to_owned(),
                owners: describe_nodes(&owners()),
            })
        }
        Err(e) => Err(StageError::Ipc {
            what: format!("create publisher on {name}"),
            detail: format!("{e:?}"),
        }),
    }
}

/// "pid 123 (node glide-control@x)" for each node, from the node list.
fn describe_nodes(ids: &[UniqueNodeId]) -> String {
    let mut names = Vec::new();
    let _ = Node::<Ipc>::list(iceoryx2_config(), |state| {
        if let NodeState::Alive(view) = &state
            && ids.iter().any(|id| id.value() == view.id().value())
        {
            let pid = view
                .id()
                .pid::<Ipc>()
                .map(|p| p.value().to_string())
                .unwrap_or_else(|_| "?".into());
            let node_name = view
                .details()
                .as_ref()
                .map(|d| d.name().to_string())
                .unwrap_or_else(|| "unnamed".into());
            names.push(format!("pid {pid} (node {node_name})"));
        }
        CallbackProgression::Continue
    });
    if names.is_empty() {
        "another process".to_owned()
    } else {
        names.join(", ")
    }
}

fn service_name(name: &str) -> Result<ServiceName, StageError> {
    ipc!(ServiceName::new(name), "service name '{name}'")
}

/// Opens or creates the publish–subscribe service `name` with the pipeline-wide QoS. Every
/// process opens data services through this, so their settings always agree.
pub fn open_pubsub<T: std::fmt::Debug + ZeroCopySend + 'static>(
    node: &Node<Ipc>,
    name: &str,
) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, T, ()>, StageError>
{
    ipc!(
        node.service_builder(&service_name(name)?)
            .publish_subscribe::<T>()
            .max_publishers(MAX_PUBLISHERS)
            .max_subscribers(MAX_SUBSCRIBERS)
            .max_nodes(MAX_NODES)
            .subscriber_max_buffer_size(RECORDER_BUFFER)
            .subscriber_max_borrowed_samples(SUBSCRIBER_BORROWED)
            .history_size(0)
            .enable_safe_overflow(true)
            .open_or_create(),
        "open service {name}"
    )
}

/// Opens or creates the frames service: `[u8]` pixels with a [`FrameHeader`] user header,
/// 64-byte aligned so OpenCV's vector code works on the pixels in place.
pub fn open_frames_service(
    node: &Node<Ipc>,
    name: &str,
) -> Result<
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, [u8], FrameHeader>,
    StageError,
> {
    let alignment = Alignment::new(FRAME_ALIGNMENT).ok_or_else(|| StageError::Ipc {
        what: format!("align frames of {name}"),
        detail: format!("{FRAME_ALIGNMENT} is not a power of two"),
    })?;
    ipc!(
        node.service_builder(&service_name(name)?)
            .publish_subscribe::<[u8]>()
            .user_header::<FrameHeader>()
            .payload_alignment(alignment)
            .max_publishers(MAX_PUBLISHERS)
            .max_subscribers(MAX_SUBSCRIBERS)
            .max_nodes(MAX_NODES)
            .subscriber_max_buffer_size(SUBSCRIBER_BUFFER)
            .subscriber_max_borrowed_samples(SUBSCRIBER_BORROWED)
            .history_size(0)
            .enable_safe_overflow(true)
            .open_or_create(),
        "open frames service {name}"
    )
}

/// Opens or creates a wake-up event service.
pub fn open_wakeup_service(
    node: &Node<Ipc>,
    name: &str,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<Ipc>, StageError> {
    ipc!(
        node.service_builder(&service_name(name)?)
            .event()
            .max_notifiers(MAX_PUBLISHERS + 2)
            .max_listeners(MAX_SUBSCRIBERS)
            .max_nodes(MAX_NODES)
            .open_or_create(),
        "open event service {name}"
    )
}

/// Opens or creates the heartbeat event service of `stage`, with its deadline. The watchdog
/// opens the same service through this function, so the deadline always matches (iceoryx2
/// refuses a mismatch with `IncompatibleDeadline`).
pub fn open_heartbeat_service(
    node: &Node<Ipc>,
    names: &ServiceNames,
    stage: StageId,
    timing: StageTiming,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<Ipc>, StageError> {
    let name = names.heartbeat(stage);
    ipc!(
        node.service_builder(&service_name(&name)?)
            .event()
            .deadline(Duration::from_secs_f64(timing.deadline_s))
            // One notifier: a stale duplicate must never keep a dead stage looking alive.
            .max_notifiers(1)
            .max_listeners(MAX_SUBSCRIBERS)
            .max_nodes(MAX_NODES)
            .open_or_create(),
        "open heartbeat service {name}"
    )
}
