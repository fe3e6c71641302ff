//! `glide-live-watch --port 8765 [--duration S] [--topics PREFIX,...]`: connects to a live view
//! (services/start.sh --live) as a plain client, subscribes to every channel (or those under the
//! prefixes given), and prints the server's name and capabilities, the channels advertised and
//! the messages received per channel: a check from the command line that the view is up, and
//! the client of BENCHMARKS.md's live-view measurement. Exit 1 when nothing is listening.

use std::collections::BTreeMap;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::Parser;
use glide_record::live_client::{Event, LiveClient};
use glide_runtime::{Fatal, exit_on_error};

/// Watches a live view of the pipeline.
#[derive(Parser)]
#[command(version, about)]
struct Args {
    /// The live view's port on 127.0.0.1.
    #[arg(long, default_value_t = glide_record::live::DEFAULT_PORT)]
    port: u16,
    /// How long to watch, seconds.
    #[arg(long, default_value_t = 5.0)]
    duration: f64,
    /// Subscribe only to topics starting with one of these (comma-separated; default: all).
    #[arg(long, value_delimiter = ',')]
    topics: Vec<String>,
}

fn main() -> ExitCode {
    exit_on_error("glide-live-watch", run(Args::parse()))
}

fn run(args: Args) -> Result<(), Fatal> {
    glide_runtime::check_duration(Some(args.duration))?;
    let prefixes = args.topics.clone();
    let until = Instant::now() + Duration::from_secs_f64(args.duration);
    let mut client = LiveClient::connect(
        args.port,
        Instant::now() + Duration::from_secs(2),
        move |t| prefixes.is_empty() || prefixes.iter().any(|p| t.starts_with(p.as_str())),
    )
    .map_err(|e| Fatal::runtime(e.to_string()))?;
    let mut counts: BTreeMap<String, (u64, u64)> = BTreeMap::new();
    while Instant::now() < until {
        match client
            .next_event()
            .map_err(|e| Fatal::runtime(e.to_string()))?
        {
            Some(Event::ServerInfo { name, capabilities }) => {
                glide_runtime::say!("glide-live-watch: {name}; capabilities {capabilities:?}")
            }
            Some(Event::Advertised(topics)) => {
                glide_runtime::say!("glide-live-watch: {} channels advertised", topics.len())
            }
            Some(Event::Message { topic, bytes }) => {
                let c = counts.entry(topic).or_default();
                c.0 += 1;
                c.1 += bytes as u64;
            }
            Some(Event::Status { level, message }) => {
                glide_runtime::say!("glide-live-watch: status {level}: {message}")
            }
            Some(Event::Closed) => {
                glide_runtime::say!("glide-live-watch: the server closed the connection");
                break;
            }
            None => {}
        }
    }
    glide_runtime::say!("glide-live-watch: received in {:.1} s:", args.duration);
    for (topic, (n, bytes)) in &counts {
        glide_runtime::say!("  {topic}: {n} messages, {:.1} kB", *bytes as f64 / 1e3);
    }
    Ok(())
}
