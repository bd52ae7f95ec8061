//! `lanecast`: the command-line tool. One module per subcommand.

mod preprocess;
mod simulate;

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
}

fn main() -> anyhow::Result<()> {
    match Cli::parse().command {
        Command::Simulate(args) => simulate::run(&args),
        Command::Preprocess(args) => preprocess::run(&args),
    }
}
