//! The `lanecastd` command line: parse flags, load the model, serve until SIGINT/SIGTERM,
//! reload the weights on SIGHUP.
//! In the library so that the system tests can build the same program under their own name.

use std::io::IsTerminal;
use std::path::PathBuf;

use crate::engine::EngineOptions;
use crate::metrics::MetricsExporter;
use crate::reload::{ReloadSpec, Reloader};
use crate::{DaemonConfig, Engine, Server};
use anyhow::Context;
use clap::{CommandFactory, FromArgMatches, Parser};
use tracing::{info, warn};

/// Serves GIMTP trajectory predictions over iceoryx2 shared memory.
///
/// Without --weights the daemon runs the default weights embedded in the binary
/// (trained on simulated traffic: weights/MODEL_CARD.md).
#[derive(Debug, Parser)]
#[command(name = "lanecastd", disable_version_flag = true)]
struct Args {
    /// Print the crate version, the protocol, and the model version and config hash of the
    /// model it would serve (the embedded one, or --weights / the config's), then exit.
    #[arg(long, short = 'V')]
    version: bool,
    /// TOML config file (flags override it).
    #[arg(long)]
    config: Option<PathBuf>,
    /// safetensors weights file written by the model crate.
    #[arg(long)]
    weights: Option<PathBuf>,
    /// Base iceoryx2 service name.
    #[arg(long)]
    service: Option<String>,
    /// spin | block | hybrid | hybrid:<spin budget in us>.
    #[arg(long)]
    wait: Option<String>,
    /// Groups per forward pass.
    #[arg(long)]
    max_batch: Option<usize>,
    /// Client ports on the service (each client connection is one).
    #[arg(long)]
    max_clients: Option<usize>,
    /// iceoryx2 nodes on each service (default: max-clients + 8).
    #[arg(long)]
    max_nodes: Option<usize>,
    /// Requests in flight per client.
    #[arg(long)]
    max_requests_per_client: Option<usize>,
    #[arg(long)]
    max_groups_per_request: Option<usize>,
    /// Groups waiting for compute at most; beyond, `overloaded` (fairly shared by the clients).
    #[arg(long)]
    max_queue_groups: Option<usize>,
    /// Longest a group waits for compute before it is answered `deadline_exceeded` (0 = no limit).
    #[arg(long)]
    max_queue_delay_ms: Option<u64>,
    /// Under sustained overload, queue only this much compute and refuse what waits longer (0 = off).
    #[arg(long)]
    overload_delay_ms: Option<u64>,
    /// With several clients connected, cut batches to about this much compute (0 = off).
    #[arg(long)]
    batch_slice_ms: Option<f64>,
    /// iceoryx2 configuration file (default: iceoryx2's built-in defaults; never
    /// ./config/iceoryx2.toml of the working directory).
    #[arg(long)]
    iceoryx2_config: Option<PathBuf>,
    /// Compute threads: 1, or 2 (a worker takes half of every batch); at most the machine's CPUs.
    #[arg(long)]
    compute_threads: Option<usize>,
    /// Pin the serving thread to this CPU.
    #[arg(long)]
    pin_cpu: Option<usize>,
    /// Pin the compute worker (--compute-threads 2) to this CPU.
    #[arg(long)]
    worker_cpu: Option<usize>,
    /// Serve Prometheus metrics at http://ADDR/metrics, e.g. 127.0.0.1:9464.
    #[arg(long)]
    metrics_addr: Option<std::net::SocketAddr>,
}

fn config_from(args: &Args) -> anyhow::Result<DaemonConfig> {
    let mut c = match &args.config {
        Some(path) => DaemonConfig::from_toml_file(path)?,
        None => DaemonConfig::default(),
    };
    macro_rules! set {
        ($($field:ident),*) => { $( if let Some(v) = &args.$field { c.$field = v.clone().into(); } )* };
    }
    set!(
        service,
        wait,
        max_batch,
        max_clients,
        max_requests_per_client,
        max_groups_per_request,
        max_queue_groups,
        max_queue_delay_ms,
        overload_delay_ms,
        batch_slice_ms,
        compute_threads,
        metrics_addr
    );
    for (flag, field) in [(&args.weights, &mut c.weights), (&args.iceoryx2_config, &mut c.iceoryx2_config)] {
        if flag.is_some() {
            field.clone_from(flag);
        }
    }
    for (flag, field) in [
        (args.max_nodes, &mut c.max_nodes),
        (args.pin_cpu, &mut c.pin_cpu),
        (args.worker_cpu, &mut c.worker_cpu),
    ] {
        if flag.is_some() {
            *field = flag;
        }
    }
    let origin = || match &args.config {
        Some(path) => format!("config file {} (with the command line's options)", path.display()),
        None => "command-line options".to_string(),
    };
    c.check().with_context(origin)?;
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    if c.compute_threads > cpus {
        return Err(anyhow::anyhow!(
            "compute_threads {} exceeds the {cpus} CPUs of this machine: give 1 to {cpus} (at most 2)",
            c.compute_threads
        ))
        .with_context(origin);
    }
    Ok(c)
}

/// What `weights` names, for the error when it does not load.
fn loading(weights: Option<&std::path::Path>) -> String {
    match weights {
        Some(path) => format!("loading weights file {}", path.display()),
        None => "loading the embedded weights".to_string(),
    }
}

/// The flags are `Option`s so that a TOML file can set them too, which hides their defaults
/// from clap: `--help` gets them from `DaemonConfig::default()` instead.
fn parse_args() -> Args {
    let d = DaemonConfig::default();
    let defaults = [
        ("weights", "the embedded weights".to_string()),
        ("service", d.service.clone()),
        ("wait", d.wait.clone()),
        ("max_batch", d.max_batch.to_string()),
        ("batch_slice_ms", d.batch_slice_ms.to_string()),
        ("max_clients", d.max_clients.to_string()),
        ("max_nodes", d.max_nodes().to_string() + " (max-clients + 8)"),
        ("max_requests_per_client", d.max_requests_per_client.to_string()),
        ("max_groups_per_request", d.max_groups_per_request.to_string()),
        ("max_queue_groups", d.max_queue_groups.to_string()),
        ("max_queue_delay_ms", d.max_queue_delay_ms.to_string()),
        ("overload_delay_ms", d.overload_delay_ms.to_string()),
        ("compute_threads", d.compute_threads.to_string()),
        ("iceoryx2_config", "iceoryx2's built-in defaults".to_string()),
        ("metrics_addr", "off".to_string()),
    ];
    let mut command = Args::command();
    for (id, value) in defaults {
        command = command.mut_arg(id, |a| {
            let help = a.get_help().map(ToString::to_string).unwrap_or_default();
            a.help(format!("{help} [default: {value}]"))
        });
    }
    Args::from_arg_matches(&command.get_matches()).unwrap_or_else(|e| e.exit())
}

/// Colour only for a person at a terminal: not in files or journals, not under `NO_COLOR`.
fn log_colour() -> bool {
    std::io::stderr().is_terminal() && std::env::var_os("NO_COLOR").is_none_or(|v| v.is_empty())
}

/// Errors end the daemon with one line (the cause chain, no backtrace) and exit status 1.
pub fn main() -> std::process::ExitCode {
    match serve() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("lanecastd: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

/// `lanecastd --version`: what would serve, without serving.
fn print_version(weights: Option<&std::path::Path>) -> anyhow::Result<()> {
    let (model, source, model_version) =
        crate::engine::load_model(weights).with_context(|| loading(weights))?;
    println!("lanecastd {} (protocol {})", env!("CARGO_PKG_VERSION"), lanecast_schema::PROTOCOL_VERSION);
    println!("model version {model_version:016x} ({source})");
    println!("config hash {:016x}", model.config().config_hash());
    Ok(())
}

fn serve() -> anyhow::Result<()> {
    // iceoryx2 installs its SIGINT/SIGTERM handlers on first use: do it before anything else,
    // so a SIGTERM during start-up (model loading, ports) stops the daemon cleanly once it runs
    // instead of killing it. Nothing can be pending yet: without handlers it would have killed us.
    let _ = iceoryx2_bb_posix::signal::SignalHandler::termination_requested();
    let terminate = crate::reload::catch_termination()?;
    // Likewise SIGHUP (reload) from the start, so it never kills the daemon.
    let sighup = crate::reload::catch_sighup()?;
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .with_ansi(log_colour())
        .init();
    lanecast_schema::protocol::quiet_iceoryx2_logs();
    let args = parse_args();
    let config = config_from(&args)?;
    if args.version {
        return print_version(config.weights.as_deref());
    }
    if let Some(cpu) = config.pin_cpu {
        lanecast_engine::pin_current_thread(cpu).context("--pin-cpu")?;
    }
    if let Some(cpu) = config.worker_cpu {
        // Tried on a thread of its own first, so the error names the option, not the weights.
        let pinned = std::thread::spawn(move || lanecast_engine::pin_current_thread(cpu)).join();
        pinned
            .map_err(|_| anyhow::anyhow!("--worker-cpu: the trial thread panicked"))?
            .context("--worker-cpu")?;
    }
    let opts = EngineOptions {
        max_batch: config.max_batch,
        compute_threads: config.compute_threads.max(1),
        worker_cpu: config.worker_cpu,
    };
    let engine = Engine::load_with(config.weights.as_deref(), &opts)
        .with_context(|| loading(config.weights.as_deref()))?;
    let cfg = engine.config();
    let summary = format!(
        "model {} (version {:016x}, config {:016x}: T={} F={} dt={}s, {} kernels)",
        engine.source(),
        engine.model_version(),
        cfg.config_hash(),
        cfg.t_hist,
        cfg.f_fut,
        cfg.dt,
        engine.isa()
    );
    let spec = ReloadSpec { weights: config.weights.clone(), options: opts, limits: engine.limits() };
    let mut server = Server::new(config.clone(), engine)?;
    let iox = lanecast_schema::protocol::iceoryx2_config(config.iceoryx2_config.as_deref())?;
    let reloader = Reloader::spawn(iox, &config.service, spec, sighup)?;
    server.accept_reloads(reloader.slot());
    let metrics =
        config.metrics_addr.map(|addr| MetricsExporter::spawn(addr, server.status_handle())).transpose()?;
    info!(
        "lanecastd serving '{}' with wait strategy {}: {summary}, max_batch {}, max_clients {}, \
         max_nodes {}, max_requests_per_client {}, max_groups_per_request {}, max_queue_groups {}, \
         max_queue_delay_ms {}, overload_delay_ms {}, batch_slice_ms {}, compute_threads {}",
        config.service,
        server.wait_strategy(),
        config.max_batch,
        config.max_clients,
        config.max_nodes(),
        config.max_requests_per_client,
        config.max_groups_per_request,
        config.max_queue_groups,
        config.max_queue_delay_ms,
        config.overload_delay_ms,
        config.batch_slice_ms,
        config.compute_threads,
    );
    match crate::access::Access::of_this_process() {
        Ok(access) => info!("access: {access}"),
        Err(e) => warn!("access: the modes of the shared memory could not be read: {e}"),
    }
    crate::systemd::ready(&format!(
        "serving '{}' with model {:016x}",
        config.service,
        server.status().model_version
    ));
    server.run(&terminate)?;
    crate::systemd::stopping();
    drop((reloader, metrics));
    info!("lanecastd stopped");
    Ok(())
}
