//! The project's one integration-test binary (like ripgrep's): it drives the real `patrol`
//! binary and the real guest components. One module per feature.

mod util;

mod allocation;
mod attacks;
mod bots;
mod cli_errors;
mod competent;
mod crossplay;
mod matches;
mod matrix;
mod nats;
mod parity;
mod physics;
mod solvers;
mod starcraft;
mod tournament;
mod toy;
