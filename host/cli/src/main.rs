//! The `patrol` command line. Thin: it parses arguments and calls the libraries.

mod attack;
mod bench;
mod bench_games;
mod bench_nats;
mod bench_table;
mod commands;
mod crossplay;
mod matrix;
mod tournament;
mod train;
mod worker;

use clap::error::ErrorKind;
use clap::{CommandFactory, Parser, Subcommand};

/// Train and play robust bots for two-player zero-sum games (PATROL, USENIX
/// Security 2023). Bots and attackers are sandboxed WebAssembly components.
#[derive(Parser)]
#[command(name = "patrol", version, about, long_about = None, after_help = after_help())]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// The promises every command keeps, shown under `patrol --help`; the bounds are
/// `patrol_learn::bounds`'.
fn after_help() -> String {
    use patrol_learn::bounds::*;
    format!(
        "\
Outputs: every file is written to a temporary name beside it and renamed into place, so an
interrupted command leaves old files whole. A run folder (train, experiment toy, matrix and attacks,
attack and demo --out DIR) records its arguments in DIR/run.json: the same command on an unfinished run
resumes it from its checkpoint (a guest attack starts again); a finished run, a folder made with
other arguments, or a non-empty folder that is not a run folder is refused unless --force is
given (which discards that command's files in DIR and starts again). A tournament's folder
holds its SQLite store: the same command resumes it, another tournament's store is refused.
experiment crossplay --out DIR holds one train run folder per method and run (each refuses
other settings) and the matches played: the same command continues it, a larger --runs adds
runs, and its results are recomputed from what DIR holds.
A single output file (new-bot --out, replay --out/--json, certify --out/--embed, keygen
--out) that exists is refused unless --force is given.

Bounds: --threads, ppo.threads and a2c.threads 1 to {MAX_THREADS}; match --episodes and
eval_episodes 1 to {MAX_EPISODES}; envs x steps_per_env at most {MAX_BATCH_ROWS} rows;
pairs (K) at most {MAX_PAIRS}; iterations (I) at most {MAX_ITERATIONS}; an experiment at
most {MAX_RUNS} runs.

Exit status: 0 on success (and for --help and --version); 1 on any error, reported as one
line on stderr that starts with `error:`."
    )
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
    /// Re-run an experiment of the paper (`toy`: Experiment I; `crossplay`: II; `attacks`:
    /// III-IV), or the m × n matrix-game benchmark (`matrix`).
    Experiment(train::ExperimentArgs),
    /// Attack a frozen bot: train an adversarial policy with PPO (black box, the victim
    /// sandboxed), or play a submitted self-adapting adversary; writes the curve, a summary
    /// and (PPO) the attacker as a bot file.
    Attack(attack::AttackArgs),
    /// Certify a bot: its value against its NE partner with Hoeffding's ε, the training gap,
    /// the lower bound (PATROL bots), the exact worst case (toy games) and an audit of
    /// attacks; optionally signed and embedded in the bot.
    Certify(attack::CertifyArgs),
    /// Check a certificate: the bot's content hash, the signature (--key), and a fresh
    /// re-estimate of its value. Prints a one-line verdict; exit 0 or 1.
    Verify(attack::VerifyArgs),
    /// Write an ed25519 key pair for signing certificates.
    Keygen(attack::KeygenArgs),
    /// A round robin of untrusted entries (a folder of .wasm files) with a resumable SQLite
    /// result store, fault policy, ratings and a report (JSON, Markdown, HTML).
    Tournament(tournament::TournamentArgs),
    /// Serve work items from a NATS JetStream server: the episodes of commands run with
    /// `--nats` elsewhere. Stops cleanly on SIGTERM.
    Worker(worker::WorkerArgs),
}

/// Exit codes, as the README promises: 0 for success (and for `--help` and `--version`), 1 for
/// any error, which is one line on stderr that starts with `error:`.
fn main() {
    reset_sigpipe();
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => match e.kind() {
            ErrorKind::DisplayHelp | ErrorKind::DisplayVersion => e.exit(),
            _ => {
                eprintln!("error: {}", argument_error(&e));
                std::process::exit(1);
            }
        },
    };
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
        Command::Attack(a) => attack::attack(a),
        Command::Certify(a) => attack::certify(a),
        Command::Verify(a) => attack::verify(a),
        Command::Keygen(a) => attack::keygen(a),
        Command::Tournament(a) => tournament::tournament(a),
        Command::Worker(a) => worker::worker(a),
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

/// A clap error in one line: what was wrong, and where the command's help is.
fn argument_error(e: &clap::Error) -> String {
    let text = e.render().to_string();
    // The first paragraph, in one line (a missing-arguments error lists them below it).
    let what = text
        .trim_start()
        .lines()
        .map(str::trim)
        .take_while(|l| !l.is_empty())
        .collect::<Vec<_>>()
        .join(" ");
    let what = what
        .strip_prefix("error:")
        .unwrap_or(&what)
        .trim()
        .to_string();
    let mut lines = text.lines().map(str::trim);
    // The (sub)command the arguments name (`patrol match`, `patrol experiment toy`).
    let mut cmd = Cli::command();
    let mut names = vec!["patrol".to_string()];
    for arg in std::env::args().skip(1) {
        let Some(sub) = cmd.find_subcommand(&arg).cloned() else {
            continue;
        };
        names.push(sub.get_name().to_string());
        cmd = sub;
    }
    let command = names.join(" ");
    // clap's own hint for a misspelling (`tip: a similar argument exists: '--seed'`).
    let tip = lines
        .find_map(|l| l.strip_prefix("tip:"))
        .map(|t| format!(" ({})", t.trim()))
        .unwrap_or_default();
    match e.kind() {
        ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand | ErrorKind::MissingSubcommand => {
            format!("`{command}` needs a command; see `{command} --help`")
        }
        _ => format!("{what}{tip}; see `{command} --help`"),
    }
}

/// Rust ignores SIGPIPE, so writing to a closed pipe (`patrol nash ... | head`) made
/// `println!` panic; with the default disposition the process ends quietly, as other
/// command-line tools do.
fn reset_sigpipe() {
    #[cfg(unix)]
    // SAFETY: called first in `main`, before any other thread exists; SIG_DFL is valid.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}
