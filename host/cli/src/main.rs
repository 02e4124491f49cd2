//! The `patrol` command line. Thin: it parses arguments and calls the libraries.

mod bench;
mod bench_games;
mod commands;
mod train;

use clap::{Parser, Subcommand};

/// Train and play robust bots for two-player zero-sum games (PATROL, USENIX
/// Security 2023). Bots and attackers are sandboxed WebAssembly components.
#[derive(Parser)]
#[command(name = "patrol", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Show what a guest or bot file is: world, spec, layout, parameter count, limits, sha256.
    Inspect(commands::InspectArgs),
    /// Call a guest's `act` once on an observation and print the distribution as JSON.
    Act(commands::ActArgs),
    /// Write a freshly initialised MLP bot (one .wasm file) for a game side or a layout.
    NewBot(commands::NewBotArgs),
    /// List every registered game with its spec.
    Games(commands::GamesArgs),
    /// Print the exact Nash equilibrium and value of a toy game as JSON (matrix games by
    /// linear programming; Euclidean games: the listed one).
    Nash(commands::NashArgs),
    /// Print each side's best response and the exploitability (NashConv) of a strategy pair
    /// in a toy game, as JSON.
    Exploitability(commands::ExploitabilityArgs),
    /// Play N episodes between two guests or bots, in parallel, and report rates with 95%
    /// confidence intervals.
    Match(commands::MatchArgs),
    /// Record one episode between two guests to a JSON replay and a self-contained HTML page
    /// that animates it (3-D bodies for physics games, a timeline for the macro simulator).
    Replay(commands::ReplayArgs),
    /// The built-in demo: create a bot, inspect it, play it against a scripted guest, then
    /// train both sides of a toy game with PATROL (about 5 s).
    Demo(commands::DemoArgs),
    /// Benchmarks, reported as ratios against baselines measured in the same run.
    Bench(bench::BenchArgs),
    /// Train both sides of a game with PATROL or a baseline; writes the bots, the training
    /// curve (JSON lines) and a summary.
    Train(train::TrainArgs),
    /// Re-run an experiment of the paper (`toy`: Experiment I on the toy games).
    Experiment(train::ExperimentArgs),
}

fn main() {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Inspect(a) => commands::inspect(a),
        Command::Act(a) => commands::act(a),
        Command::NewBot(a) => commands::new_bot(a),
        Command::Games(a) => commands::games(a),
        Command::Match(a) => commands::play(a),
        Command::Nash(a) => commands::nash(a),
        Command::Exploitability(a) => commands::exploitability(a),
        Command::Demo(a) => commands::demo(a),
        Command::Replay(a) => commands::replay(a),
        Command::Bench(a) => bench::run(a),
        Command::Train(a) => train::train(a),
        Command::Experiment(a) => train::experiment(a),
    };
    if let Err(e) = result {
        // One line: the chain of causes, outermost first.
        let msg = e
            .chain()
            .map(|c| c.to_string())
            .collect::<Vec<_>>()
            .join(": ");
        eprintln!("error: {}", msg.replace('\n', " "));
        std::process::exit(1);
    }
}
