//! Play a bot: make one from the built-in MLP guest (as `patrol new-bot` does), write it,
//! load it back as a vendor would (requiring a bot section), and call `act`.
//!
//! `cargo run --release -p patrol-runtime --example play_bot`

use patrol_runtime::{
    Activation, BotInfo, Distribution, Head, Layout, Limits, Runtime, RuntimeConfig,
};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // One runtime per process: compiles guests, holds the engine. Fuel-metered by default.
    let runtime = Runtime::new(RuntimeConfig::default())?;

    // A bot for matching pennies' player 1: one observation, two actions, 8 hidden units.
    let mlp = runtime.load_bytes("builtin:mlp", patrol_guests::MLP, Limits::default())?;
    let layout = Layout::mlp(1, &[8], Activation::Tanh, Head::Categorical { n: 2 });
    let params: Vec<f32> = (0..layout.param_count())
        .map(|i| (i as f32 * 0.37).sin() * 0.3)
        .collect();
    let info = BotInfo {
        game: "matching-pennies".into(),
        player: 1,
        method: "example".into(),
        seed: 0,
        extra: serde_json::Value::Null,
    };
    let bytes = mlp.bake("example", &layout, &params, info)?;
    let dir = std::env::temp_dir().join(format!("patrol-example-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let path = dir.join("bot.wasm");
    std::fs::write(&path, &bytes)?;

    // What a game server does: load (compile and check) once, instantiate per match.
    let bot = runtime.load_bot_file(&path, Limits::default())?;
    println!(
        "{}: {} bytes, sha256 {}, plays {:?}",
        path.display(),
        bytes.len(),
        bot.sha256(),
        bot.spec().action_space
    );
    let mut player = bot.instantiate()?;
    player.reset(42)?;
    match player.act(&[0.0])? {
        Distribution::Categorical { logits } => println!("logits {logits:?}"),
        other => println!("{other:?}"),
    }
    std::fs::remove_dir_all(&dir)?;
    Ok(())
}
