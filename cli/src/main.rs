//! `lanecast`: the command-line tool. One module per subcommand.

mod ablate;
mod calibrate;
mod daemon;
mod demo;
mod eval;
mod interrupt;
mod plot;
mod predict;
mod preprocess;
mod progress;
mod reload;
mod simulate;
mod soak;
mod stats;
mod traffic_stats;
mod train;

use clap::{Parser, Subcommand};

#[derive(Debug, Parser)]
#[command(name = "lanecast", version, about = "GIMTP highway trajectory prediction tools")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Simulate highway traffic and write a recording in the highD layout.
    Simulate(simulate::Args),
    /// Turn highD or NGSIM recordings into a vehicle-group sample cache.
    Preprocess(preprocess::Args),
    /// Ask a running lanecastd for the prediction of one vehicle group given as JSON.
    Predict(predict::Args),
    /// Print a running lanecastd's status: model, counters, latency percentiles.
    Stats(stats::Args),
    /// Readiness probe: exit 0 when lanecastd answers, 3 when nobody serves the name, 4 when a
    /// daemon holds the name but does not answer in time (hung or stopped).
    Probe(stats::ProbeArgs),
    /// Make lanecastd load its weights file again (as SIGHUP does); exit 1 if the new weights
    /// were refused (the old model keeps serving).
    Reload(reload::Args),
    /// Train GIMTP on a sample cache (two-stage loss of eq. 36).
    Train(train::Args),
    /// RMSE, NLL and intention accuracy of weights on recordings or a cache, beside constant velocity.
    Eval(eval::Args),
    /// Fit a temperature for the predicted sigmas on held-out samples; write weights with it.
    Calibrate(calibrate::Args),
    /// Train the three ablations of Table III beside the full model on the same data and seed.
    Ablate(ablate::Args),
    /// Draw one sample's prediction like the paper's Figures 9-11 (PNG and SVG).
    Plot(plot::Args),
    /// Stream a simulated recording through lanecastd and report predictions, error and latency.
    Demo(demo::Args),
    /// Open-loop clients against lanecastd: a row per interval, a JSON report, exit 1 on loss.
    Soak(soak::Args),
    /// Measure traffic statistics of recordings (the simulator's calibration table).
    TrafficStats(traffic_stats::Args),
}

/// Most threads a `--jobs` or `--threads` option takes: past the cores of any machine this runs
/// on (100,000 used to spend minutes starting threads).
const MAX_THREADS: usize = 256;

/// A `--jobs` or `--threads` value: 1 to [`MAX_THREADS`].
pub(crate) fn thread_count(text: &str) -> Result<usize, String> {
    match text.parse::<usize>() {
        Ok(n) if (1..=MAX_THREADS).contains(&n) => Ok(n),
        _ => Err(format!("give 1 to {MAX_THREADS} threads")),
    }
}

/// A count that means nothing at 0 (epochs, clients, seconds per report row).
pub(crate) fn at_least_one(text: &str) -> Result<usize, String> {
    match text.parse::<usize>() {
        Ok(n) if n >= 1 => Ok(n),
        _ => Err("give a whole number of at least 1".into()),
    }
}

/// Errors are printed as anyhow prints them, less the backtrace that `RUST_BACKTRACE=1` would add
/// to every ordinary failure (a bad file, an interrupted run): those are for the user, not a bug.
fn main() -> std::process::ExitCode {
    // Rust ignores SIGPIPE, so `lanecast predict | head` panicked in println! once the reader
    // left; a command-line tool ends quietly instead, as every other one in a pipe does.
    // SAFETY: restoring the default disposition of one signal before any thread starts.
    unsafe { libc::signal(libc::SIGPIPE, libc::SIG_DFL) };
    let Err(e) = run(Cli::parse().command) else { return std::process::ExitCode::SUCCESS };
    eprintln!("Error: {e}");
    let causes: Vec<_> = e.chain().skip(1).collect();
    if !causes.is_empty() {
        eprintln!("\nCaused by:");
    }
    for (i, cause) in causes.iter().enumerate() {
        match causes.len() {
            1 => eprintln!("    {cause}"),
            _ => eprintln!("    {i}: {cause}"),
        }
    }
    std::process::ExitCode::FAILURE
}

fn run(command: Command) -> anyhow::Result<()> {
    match command {
        Command::Simulate(args) => simulate::run(&args),
        Command::Preprocess(args) => preprocess::run(&args),
        Command::Predict(args) => predict::run(&args),
        Command::Stats(args) => stats::run(&args),
        Command::Probe(args) => match stats::probe(&args)? {
            0 => Ok(()),
            code => std::process::exit(code),
        },
        Command::Reload(args) => reload::run(&args),
        Command::Train(args) => train::run(&args),
        Command::Eval(args) => eval::run(&args),
        Command::Calibrate(args) => calibrate::run(&args),
        Command::Ablate(args) => ablate::run(&args),
        Command::Plot(args) => plot::run(&args),
        Command::Demo(args) => demo::run(&args),
        Command::Soak(args) => soak::run(&args),
        Command::TrafficStats(args) => traffic_stats::run(&args),
    }
}
