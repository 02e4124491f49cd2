//! The bounds every game description, toy game file and expression is checked against
//! *before* it is parsed, solved or allocated for.
//!
//! A description comes from a user, a file or a network peer; whatever it holds, loading it
//! answers `Ok` or a [`GameError`](crate::GameError) that names the bound, never a stack
//! overflow, an allocation abort or a solve that runs for hours. Each bound is checked on the
//! raw input first (bytes, nesting, counts), so the work done before a refusal is linear in
//! the input and small.
//!
//! The defaults are [`Limits::DEFAULT`]; each field says what it bounds, its default and why
//! that default. They are plain data, so a tool can print them (`patrol games` does not yet).

use serde::Serialize;

/// The bounds of the games crate's inputs. See each field for its default and the reason.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Limits {
    /// Bytes of a game description `name(key=value, ...)`. Default 128 KiB: Linux passes at
    /// most 128 KiB in one command-line argument (`MAX_ARG_STRLEN`), so no description typed
    /// or scripted on a command line is refused; larger games belong in a file.
    pub max_description_bytes: usize,
    /// Bytes of a toy game file. Default 64 MiB: a 1000 × 1000 payoff matrix (the most
    /// [`max_matrix_entries`](Self::max_matrix_entries) allows) is about 10 MB of JSON with
    /// long decimals; the file is read whole, so this caps the memory a file can ask for.
    pub max_file_bytes: u64,
    /// Bytes of a Euclidean game's expression `f(x, y)`. Default 4 KiB: the paper's functions
    /// are under 40 bytes, a polynomial of a hundred terms fits, and it keeps parsing (which
    /// is quadratic in the nesting inside evalexpr) far below a millisecond.
    pub max_expression_bytes: usize,
    /// How deep an expression's operator tree may nest, counted conservatively on the text
    /// before it is parsed: each pair of parentheses, each function call and each operator
    /// or comma within a pair of parentheses adds a level (so `x+x+...+x` with 300 `+` is 301
    /// levels, as deep as evalexpr's tree for it). Default 256: evalexpr parses, evaluates
    /// and drops its tree recursively, a level costs a few hundred bytes of stack, and 256
    /// levels stay well inside a 256 KiB thread stack (tested), far below the 2 MiB of a
    /// spawned thread; no hand-written `f` comes near it.
    pub max_expression_depth: usize,
    /// Entries (`rows × columns`) of a payoff matrix. Default 1,000,000 (1000 × 1000, 8 MB of
    /// `f64`): playing and best responses are linear in it.
    pub max_matrix_entries: usize,
    /// Entries of a payoff matrix whose Nash equilibrium may be computed by linear
    /// programming ([`MatrixGame::solve`](crate::toy::MatrixGame::solve), used by `nash` and
    /// `exploitability`). Default 250,000 (500 × 500): the dense simplex's time grows with
    /// about the cube of the size — on random games, measured on 2 shared cores: 200 × 200
    /// 0.6 s, 400 × 400 3.3 s, 600 × 600 12 s, 800 × 800 38 s — so 500 × 500 takes several
    /// seconds, and 3000 × 3000 would take hours.
    pub max_lp_entries: usize,
    /// Magnitude of a payoff entry. Default 1e12: payoffs become `f32` rewards (finite up to
    /// ~3.4e38) that are summed over many episodes, and the LP rescales by `max − min`, which
    /// must stay finite and keep precision; 1e12 is far beyond any game's scoring.
    pub max_payoff_magnitude: f64,
    /// Bytes of an action name, a game's name or its description text in a toy game file.
    /// Default 4 KiB: names are for reports and tables.
    pub max_name_bytes: usize,
    /// Dimension of a box action space built by
    /// [`try_uniform_box`](crate::try_uniform_box). Default 65,536:
    /// the largest built-in game has 16 actuators; a box is two `f32` vectors, so this keeps
    /// one at 512 KiB, while a dimension of 4 billion would ask for 32 GB and abort.
    pub max_box_dimension: usize,
    /// Steps of an episode (`max_steps=` of the physics games and the StarCraft-style
    /// simulator). Default 1,000,000: 100 times the longest default episode, and small
    /// enough that step counters (`u32`) and game clocks never overflow.
    pub max_episode_steps: u32,
}

impl Limits {
    /// The bounds every loader in this crate uses.
    pub const DEFAULT: Limits = Limits {
        max_description_bytes: 128 * 1024,
        max_file_bytes: 64 * 1024 * 1024,
        max_expression_bytes: 4096,
        max_expression_depth: 256,
        max_matrix_entries: 1_000_000,
        max_lp_entries: 250_000,
        max_payoff_magnitude: 1e12,
        max_name_bytes: 4096,
        max_box_dimension: 65_536,
        max_episode_steps: 1_000_000,
    };
}

impl Default for Limits {
    fn default() -> Self {
        Limits::DEFAULT
    }
}
