//! The `shockdic` command line: clap derive → validated options → one library call.
use std::process::ExitCode;

use std::path::PathBuf;

use anyhow::Context;
use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "shockdic",
    version,
    about = "Stereo DIC and shock metrics for plate-impact experiments"
)]
struct Cli {
    /// Silence progress bars and timing lines.
    #[arg(long, global = true)]
    quiet: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the 2-D shock solver on a scene file (plate impact) and write the free-surface
    /// record, snapshots and a summary.
    Simulate {
        /// Scene file (TOML).
        scene: PathBuf,
        /// Output folder (created).
        #[arg(short, long)]
        output: PathBuf,
        /// Worker threads (overrides `solver.threads`; 0 = all cores).
        #[arg(long)]
        threads: Option<usize>,
    },
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Simulate {
            scene,
            output,
            threads,
        } => {
            let opts = shockdic::solver::RunOptions {
                show_progress: !cli.quiet,
                threads,
            };
            let s = shockdic::solver::simulate_file(&scene, &output, &opts)
                .with_context(|| format!("simulate {}", scene.display()))?;
            if !cli.quiet {
                eprintln!(
                    "simulated {:.2} µs in {} steps ({:.1} s, {:.0} ns/zone-step); energy drift {:.3e}; results in {}",
                    s.end_time_s * 1e6,
                    s.steps,
                    s.run_time_s,
                    s.grind_ns_per_zone_step,
                    s.energy.drift_relative,
                    output.display()
                );
            }
            Ok(())
        }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}
