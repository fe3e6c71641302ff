//! `transport-bench`: what shared memory buys over what a user would otherwise reach for.
//! Two processes (this binary spawns itself as the echo side) pass one message out and an
//! 8-byte acknowledgement back, per payload size from 64 B to a 1920×1080 RGB frame:
//! - iceoryx2: the payload written once into a loaned shared-memory sample (as the camera
//!   writes a frame), sent zero-copy; the echo side reads it in place;
//! - Unix-domain stream socket: the same payload serialised with bincode (a copy), written,
//!   read and deserialised on the other side (a copy);
//!
//! each polling (busy receive) and event-woken (iceoryx2 event / blocking read). Round trips,
//! µs, as p50 and p99 and the ratio socket / iceoryx2.
//!
//!   cargo build --release -p transport-bench
//!   target/release/transport-bench --json bench-results/transport.json

use std::io::{Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::process::{Command, ExitCode};
use std::time::{Duration, Instant};

use clap::Parser;
use glide_runtime::Ipc;
use hdrhistogram::Histogram;
use iceoryx2::prelude::*;

/// Payload sizes, bytes: small messages, a 640×480, 1280×720 and 1920×1080 BGR frame.
const SIZES: [usize; 6] = [64, 1024, 65_536, 921_600, 2_764_800, 6_220_800];
const MAX: usize = 6_220_800;

/// iceoryx2 zero-copy against a Unix-domain socket, two processes, round trips.
#[derive(Parser)]
#[command(about)]
struct Args {
    /// Round trips per size and mode for payloads up to 64 KiB (a tenth of it for frames).
    #[arg(long, default_value_t = 2000)]
    iterations: u32,
    /// Write the figures here as JSON.
    #[arg(long)]
    json: Option<std::path::PathBuf>,
    /// Internal: run as the echo side of this transport and mode (`iox:poll`, `uds:event`, ...).
    #[arg(long, hide = true)]
    echo: Option<String>,
    /// Internal: the echo side's run name (iceoryx2) or socket path.
    #[arg(long, hide = true)]
    echo_target: Option<String>,
}

/// A failure, as text. Not `Debug` itself, so any `Debug` error converts into it with `?`.
struct BenchError(String);

impl<E: std::fmt::Debug> From<E> for BenchError {
    fn from(e: E) -> Self {
        BenchError(format!("{e:?}"))
    }
}

type Result<T> = std::result::Result<T, BenchError>;

fn main() -> ExitCode {
    let args = Args::parse();
    let result = match &args.echo {
        Some(spec) => echo(spec, args.echo_target.as_deref().unwrap_or_default()),
        None => bench(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(BenchError(e)) => {
            eprintln!("transport-bench: error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn names(run: &str) -> [String; 4] {
    [
        format!("bench/{run}/ping"),
        format!("bench/{run}/pong"),
        format!("bench/{run}/ping-event"),
        format!("bench/{run}/pong-event"),
    ]
}

fn node() -> Result<Node<Ipc>> {
    glide_runtime::stage::quiet_iceoryx2_logs();
    Ok(glide_runtime::stage::node_builder()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()?)
}

fn slice_service(
    node: &Node<Ipc>,
    name: &str,
) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, [u8], ()>> {
    Ok(node
        .service_builder(&ServiceName::new(name)?)
        .publish_subscribe::<[u8]>()
        .subscriber_max_buffer_size(2)
        .history_size(0)
        .enable_safe_overflow(true)
        .open_or_create()?)
}

fn event_service(
    node: &Node<Ipc>,
    name: &str,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<Ipc>> {
    Ok(node
        .service_builder(&ServiceName::new(name)?)
        .event()
        .open_or_create()?)
}

/// The echo side: `<iox|uds>:<poll|event>` on `run` (a run name, or the socket's path) — it
/// answers every message with an 8-byte acknowledgement until the other side goes away.
fn echo(spec: &str, run: &str) -> Result<()> {
    let (transport, mode) = spec
        .split_once(':')
        .ok_or_else(|| BenchError(format!("--echo {spec}: expected <iox|uds>:<poll|event>")))?;
    let event = mode == "event";
    if transport == "iox" {
        let node = node()?;
        let [ping, pong, ping_ev, pong_ev] = names(run);
        let sub = slice_service(&node, &ping)?
            .subscriber_builder()
            .buffer_size(2)
            .create()?;
        let publisher = slice_service(&node, &pong)?
            .publisher_builder()
            .initial_max_slice_len(8)
            .create()?;
        let listener = event_service(&node, &ping_ev)?
            .listener_builder()
            .create()?;
        let notifier = event_service(&node, &pong_ev)?
            .notifier_builder()
            .create()?;
        let started = Instant::now();
        let mut last = Instant::now();
        loop {
            if let Some(sample) = sub.receive()? {
                let p = sample.payload();
                // Touch the payload where it lies: first and last byte.
                let ack = [p[0], p[p.len() - 1], 0, 0, 0, 0, 0, 0];
                drop(sample);
                let reply = publisher.loan_slice_uninit(8)?;
                reply.write_from_slice(&ack).send()?;
                if event {
                    notifier.notify()?;
                }
                last = Instant::now();
            } else if event {
                listener.timed_wait(|_| {}, Duration::from_millis(100))?;
            }
            if last.elapsed() > Duration::from_secs(3) && started.elapsed() > Duration::from_secs(3)
            {
                return Ok(());
            }
        }
    } else {
        let mut stream = UnixStream::connect(run)?;
        stream.set_read_timeout(Some(Duration::from_secs(30)))?;
        if !event {
            stream.set_nonblocking(true)?;
        }
        let mut len = [0u8; 8];
        let mut buffer = vec![0u8; MAX + 16];
        loop {
            if read_exact_spinning(&mut stream, &mut len).is_err() {
                return Ok(()); // The other side closed.
            }
            let n = u64::from_le_bytes(len) as usize;
            read_exact_spinning(&mut stream, &mut buffer[..n])?;
            let (payload, _): (Vec<u8>, usize) =
                bincode::decode_from_slice(&buffer[..n], bincode::config::standard())?;
            let ack = [payload[0], payload[payload.len() - 1], 0, 0, 0, 0, 0, 0];
            write_all_spinning(&mut stream, &ack)?;
        }
    }
}

fn read_exact_spinning(stream: &mut UnixStream, buf: &mut [u8]) -> std::io::Result<()> {
    let mut got = 0;
    while got < buf.len() {
        match stream.read(&mut buf[got..]) {
            Ok(0) => return Err(std::io::ErrorKind::UnexpectedEof.into()),
            Ok(n) => got += n,
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => std::hint::spin_loop(),
            Err(e) => return Err(e),
        }
    }
    Ok(())
}

fn write_all_spinning(stream: &mut UnixStream, buf: &[u8]) -> std::io::Result<()> {
    let mut sent = 0;
    while sent < buf.len() {
        match stream.write(&buf[sent..]) {
            Ok(n) => sent += n,
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => std::hint::spin_loop(),
            Err(e) => return Err(e),
        }
    }
    Ok(())
}

fn histogram() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 10_000_000_000, 3)
        .unwrap_or_else(|_| Histogram::new(3).unwrap_or_else(|_| unreachable!()))
}

fn iterations_for(size: usize, base: u32) -> u32 {
    if size > 65_536 {
        (base / 10).max(20)
    } else {
        base
    }
}

fn spawn_echo(spec: &str, target: &str) -> Result<std::process::Child> {
    Ok(Command::new(std::env::current_exe()?)
        .args(["--echo", spec, "--echo-target", target])
        .spawn()?)
}

/// How long one round trip may take before the echo side counts as gone.
const ROUND_TRIP_LIMIT: Duration = Duration::from_secs(10);

/// Round-trip histograms per payload size, ns: with the fill, and without it.
type WithAndWithoutFill = (Vec<Histogram<u64>>, Vec<Histogram<u64>>);

/// Round trips over iceoryx2, ns per size: with the payload's fill (writing the frame into
/// the loaned sample), and without it (what the transport itself costs; a camera captures
/// straight into the sample, so the fill is the frame's production, not its transport).
fn bench_iox(run: &str, event: bool, base: u32) -> Result<WithAndWithoutFill> {
    let node = node()?;
    let [ping, pong, ping_ev, pong_ev] = names(run);
    let publisher = slice_service(&node, &ping)?
        .publisher_builder()
        .initial_max_slice_len(MAX)
        .create()?;
    let sub = slice_service(&node, &pong)?
        .subscriber_builder()
        .buffer_size(2)
        .create()?;
    let notifier = event_service(&node, &ping_ev)?
        .notifier_builder()
        .create()?;
    let listener = event_service(&node, &pong_ev)?
        .listener_builder()
        .create()?;
    let mut child = spawn_echo(
        &format!("iox:{}", if event { "event" } else { "poll" }),
        run,
    )?;
    // Until the echo side is connected, a sample reaches nobody.
    let until = Instant::now() + Duration::from_secs(10);
    while publisher
        .loan_slice_uninit(64)?
        .write_from_fn(|i| i as u8)
        .send()?
        == 0
    {
        if Instant::now() > until {
            return Err(BenchError("the echo process did not connect".into()));
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    std::thread::sleep(Duration::from_millis(200));
    while sub.receive()?.is_some() {}
    let source = vec![7u8; MAX];
    let (mut out, mut transport) = (Vec::new(), Vec::new());
    for size in SIZES {
        let (mut h, mut t) = (histogram(), histogram());
        for i in 0..iterations_for(size, base) + 10 {
            let t0 = Instant::now();
            let sample = publisher.loan_slice_uninit(size)?;
            let fill_start = Instant::now();
            let sample = sample.write_from_slice(&source[..size]);
            let fill = fill_start.elapsed();
            sample.send()?;
            if event {
                notifier.notify()?;
            }
            loop {
                if sub.receive()?.is_some() {
                    break;
                }
                if event {
                    listener.timed_wait(|_| {}, Duration::from_millis(100))?;
                }
                if t0.elapsed() > ROUND_TRIP_LIMIT {
                    let _ = child.kill();
                    return Err(BenchError(format!(
                        "no answer from the echo process within {ROUND_TRIP_LIMIT:?}"
                    )));
                }
            }
            if i >= 10 {
                let round_trip = t0.elapsed();
                let _ = h.record(round_trip.as_nanos() as u64);
                let _ = t.record(round_trip.saturating_sub(fill).as_nanos().max(1) as u64);
            }
        }
        out.push(h);
        transport.push(t);
    }
    let _ = child.kill();
    let _ = child.wait();
    Ok((out, transport))
}

/// Round trips over a Unix-domain stream socket, bincode-serialised, ns per size.
fn bench_uds(run: &str, event: bool, base: u32) -> Result<Vec<Histogram<u64>>> {
    let path = std::env::temp_dir().join(format!("{run}.sock"));
    let _ = std::fs::remove_file(&path);
    let listener = UnixListener::bind(&path)?;
    let mut child = spawn_echo(
        &format!("uds:{}", if event { "event" } else { "poll" }),
        &path.display().to_string(),
    )?;
    listener.set_nonblocking(true)?;
    let until = Instant::now() + ROUND_TRIP_LIMIT;
    let mut stream = loop {
        match listener.accept() {
            Ok((stream, _)) => break stream,
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock && Instant::now() < until => {
                std::thread::sleep(Duration::from_millis(5))
            }
            Err(e) => {
                let _ = child.kill();
                return Err(BenchError(format!(
                    "the echo process did not connect to {}: {e}",
                    path.display()
                )));
            }
        }
    };
    stream.set_nonblocking(false)?;
    // A dead echo side ends a blocking read with EOF; a hung one with this timeout.
    stream.set_read_timeout(Some(ROUND_TRIP_LIMIT))?;
    if !event {
        stream.set_nonblocking(true)?;
    }
    let source = vec![7u8; MAX];
    let mut encoded = vec![0u8; MAX + 16];
    let mut ack = [0u8; 8];
    let mut out = Vec::new();
    for size in SIZES {
        let mut h = histogram();
        for i in 0..iterations_for(size, base) + 10 {
            let t0 = Instant::now();
            // What a user without shared memory writes: the message serialised, then sent.
            let n = bincode::encode_into_slice(
                &source[..size],
                &mut encoded,
                bincode::config::standard(),
            )?;
            write_all_spinning(&mut stream, &(n as u64).to_le_bytes())?;
            write_all_spinning(&mut stream, &encoded[..n])?;
            read_exact_spinning(&mut stream, &mut ack)?;
            if i >= 10 {
                let _ = h.record(t0.elapsed().as_nanos() as u64);
            }
        }
        out.push(h);
    }
    drop(stream);
    let _ = child.wait();
    let _ = std::fs::remove_file(&path);
    Ok(out)
}

fn bench(args: &Args) -> Result<()> {
    let run = format!("tb-{}", std::process::id());
    let us = |h: &Histogram<u64>, q: f64| h.value_at_quantile(q) as f64 / 1e3;
    let mut rows = Vec::new();
    println!(
        "round trips, µs: iceoryx2 with the payload's fill, iceoryx2 transport alone (fill excluded), Unix socket with bincode"
    );
    println!(
        "{:>10} {:>6} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>8} {:>8}",
        "bytes",
        "mode",
        "iox p50",
        "iox p99",
        "xport p50",
        "xport p99",
        "uds p50",
        "uds p99",
        "uds/iox",
        "uds/xprt"
    );
    for (mode, event) in [("poll", false), ("event", true)] {
        let (iox, transport) = bench_iox(&format!("{run}-{mode}"), event, args.iterations)?;
        let uds = bench_uds(&format!("{run}-{mode}"), event, args.iterations)?;
        for (i, size) in SIZES.iter().enumerate() {
            let ratio = us(&uds[i], 0.5) / us(&iox[i], 0.5);
            let ratio_transport = us(&uds[i], 0.5) / us(&transport[i], 0.5);
            println!(
                "{size:>10} {mode:>6} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {ratio:>7.1}x {ratio_transport:>7.1}x",
                us(&iox[i], 0.5),
                us(&iox[i], 0.99),
                us(&transport[i], 0.5),
                us(&transport[i], 0.99),
                us(&uds[i], 0.5),
                us(&uds[i], 0.99)
            );
            rows.push(serde_json::json!({
                "bytes": size, "mode": mode, "round_trips": iox[i].len(),
                "iceoryx2_p50_us": us(&iox[i], 0.5), "iceoryx2_p99_us": us(&iox[i], 0.99),
                "iceoryx2_transport_p50_us": us(&transport[i], 0.5), "iceoryx2_transport_p99_us": us(&transport[i], 0.99),
                "uds_p50_us": us(&uds[i], 0.5), "uds_p99_us": us(&uds[i], 0.99),
                "ratio_p50": ratio, "ratio_transport_p50": ratio_transport,
            }));
        }
    }
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_string_pretty(&rows)?)?;
    }
    Ok(())
}
