//! Host bindings generated from `wit/policy.wit`. Only the interface-level handles are used
//! (`exports::patrol::policy::{agent, trainable}`), so one binding serves both worlds.

wasmtime::component::bindgen!({
    path: "../../wit",
    world: "policy",
});
