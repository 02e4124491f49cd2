//! Replays: an episode's frames (each game's [`Game::render_state`]) with its outcome, and a
//! self-contained HTML viewer for them.
//!
//! [`to_html`] writes one page with the replay inlined as JSON and a small script drawing on a
//! 2-D canvas — no network, no CDN, it opens from a file. It understands two kinds of frame:
//!
//! - `{"kind":"bodies", "t", "bodies":[{"id","player","shape","size","pos","rot"}], "arena",
//!   "score"}` (the physics games): a 3-D perspective view of the bodies and the arena; drag to
//!   turn the camera, wheel to zoom.
//! - `{"kind":"timeline", "t", "players":[{"minerals","gas","workers","supply","supply_cap",
//!   "army_value","units":{..},"buildings":{..}}, ..], "events":[..]}` (the StarCraft-style
//!   simulator): line charts of both sides' economy and army over time, a cursor at the
//!   scrubber, and a table of the frame under it.
//!
//! Both have play/pause, a scrubber, a speed choice and the outcome.

use serde::{Deserialize, Serialize};

use crate::{Action, Game, GameError, Outcome, load_game};

/// One recorded episode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Replay {
    /// The game description it was loaded from, e.g. `sumo-ants(arena=3)`.
    pub game: String,
    pub seed: u64,
    /// Who played each side (policy names or file names).
    pub players: [String; 2],
    /// `render_state()` after reset, then after every step.
    pub frames: Vec<serde_json::Value>,
    /// Set when the episode finished.
    pub outcome: Option<Outcome>,
    /// Both players' returns (sums of rewards).
    pub returns: [f64; 2],
    /// Steps played.
    pub steps: u32,
}

/// Plays one episode of `game` from `seed`, asking `policy(player, observation)` for each
/// player's action every step, and records every frame. Stops at the episode's end or after
/// `max_steps` steps (whichever comes first). A game without `render_state` records no
/// frames.
pub fn record(
    game: &mut dyn Game,
    game_desc: &str,
    seed: u64,
    players: [String; 2],
    max_steps: u32,
    mut policy: impl FnMut(usize, &[f32]) -> Action,
) -> Result<Replay, GameError> {
    let mut obs = game.reset(seed);
    let mut replay = Replay {
        game: game_desc.to_string(),
        seed,
        players,
        frames: game.render_state().into_iter().collect(),
        outcome: None,
        returns: [0.0; 2],
        steps: 0,
    };
    while replay.steps < max_steps {
        let actions = [policy(0, &obs[0]), policy(1, &obs[1])];
        let step = game.step(&actions)?;
        replay.steps += 1;
        for p in 0..2 {
            replay.returns[p] += step.rewards[p] as f64;
        }
        replay.frames.extend(game.render_state());
        obs = step.obs;
        if step.done {
            replay.outcome = step.outcome;
            break;
        }
    }
    Ok(replay)
}

/// [`record`] for a game loaded by description, with a scripted policy, to the episode's end.
pub fn record_scripted(
    game_desc: &str,
    seed: u64,
    players: [String; 2],
    policy: impl FnMut(usize, &[f32]) -> Action,
) -> Result<Replay, GameError> {
    let mut game = load_game(game_desc)?;
    let limit = game.spec().max_steps;
    record(game.as_mut(), game_desc, seed, players, limit, policy)
}

/// A self-contained HTML page that animates the replay.
pub fn to_html(replay: &Replay) -> String {
    let data = script_json(&serde_json::to_string(replay).unwrap_or_else(|_| "null".into()));
    let title = html_escape(&format!(
        "{} — {} vs {} (seed {})",
        replay.game, replay.players[0], replay.players[1], replay.seed
    ));
    // One pass over the template: the title and the data are never searched for markers,
    // so a label reading `{{DATA}}` or `{{TITLE}}` stays a label.
    let (before, after) = PAGE
        .split_once("{{DATA}}")
        .expect("the page has a data slot");
    let mut page = before.replace("{{TITLE}}", &title);
    page.push_str(&data);
    page.push_str(&after.replace("{{TITLE}}", &title));
    page
}

/// JSON made safe to inline in a `<script>` element, whatever strings it holds (labels,
/// game names and frames come from guests and users).
///
/// Inside `<script>` the HTML parser does not read JSON: `</script` ends the element, and
/// `<!--` followed by `<script` switches it into a state where the real `</script>` no
/// longer ends it, so the page's code never runs. Escaping every `<` (and `>`, `&` for good
/// measure) as a JSON `\u` escape leaves the parser nothing to see, and `JSON.parse` reads
/// back the same strings. U+2028 and U+2029 are escaped too: valid in JSON, they end a line
/// in older JavaScript engines. These characters only occur inside JSON strings, where the
/// escapes mean the same characters.
pub fn script_json(json: &str) -> String {
    let mut out = String::with_capacity(json.len());
    for c in json.chars() {
        match c {
            '<' => out.push_str("\\u003c"),
            '>' => out.push_str("\\u003e"),
            '&' => out.push_str("\\u0026"),
            '\u{2028}' => out.push_str("\\u2028"),
            '\u{2029}' => out.push_str("\\u2029"),
            c => out.push(c),
        }
    }
    out
}

fn html_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

const PAGE: &str = r##"<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{{TITLE}}</title>
<style>
body{font:14px system-ui,sans-serif;margin:0;background:#f4f4f2;color:#222}
header{padding:8px 14px;background:#263238;color:#fff}
header h1{font-size:16px;margin:0}
#outcome{font-weight:bold;margin-left:12px}
#controls{display:flex;gap:10px;align-items:center;padding:8px 14px}
#scrub{flex:1}
#view{display:block;margin:0 14px;background:#fff;border:1px solid #ccc;cursor:grab}
#charts{margin:0 14px}
table{border-collapse:collapse;margin:10px 14px}
td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}
th{background:#eceff1}
.p0{color:#1e64c8}.p1{color:#c8321e}
#events{margin:0 14px 14px;font-family:monospace;white-space:pre-wrap}
</style></head><body>
<header><h1>{{TITLE}}<span id="outcome"></span></h1></header>
<div id="controls"><button id="play">▶ play</button>
<input id="scrub" type="range" min="0" value="0" step="1">
<span id="label"></span>
<label>speed <select id="speed"><option>0.25</option><option>0.5</option><option selected>1</option><option>2</option><option>4</option></select></label></div>
<canvas id="view" width="960" height="540"></canvas>
<div id="charts"></div><div id="table"></div><div id="events"></div>
<script type="application/json" id="replay">{{DATA}}</script>
<script>
"use strict";
const R = JSON.parse(document.getElementById("replay").textContent);
const frames = R.frames || [];
const kind = frames.length ? frames[0].kind : "none";
const COL = ["#1e64c8", "#c8321e", "#8d8d8d"];
const $ = id => document.getElementById(id);
const scrub = $("scrub"), canvas = $("view"), ctx = canvas.getContext("2d");
scrub.max = Math.max(0, frames.length - 1);
const names = {"player1-wins": R.players[0] + " (player 1) wins",
  "player2-wins": R.players[1] + " (player 2) wins", "draw": "draw"};
$("outcome").textContent = " · " + (R.outcome ? names[R.outcome] : "unfinished") +
  " · returns " + R.returns.map(x => x.toFixed(2)).join(" / ") + " · " + R.steps + " steps";
let cur = 0, playing = false, last = null, acc = 0;

// ---------- bodies: a 3-D view ----------
let yaw = -0.9, pitch = 0.55, dist = 9, target = [0, 0, 0.5];
function rotq(q, v) { // rotate v by quaternion q = [x, y, z, w]
  const [x, y, z, w] = q, [vx, vy, vz] = v;
  const tx = 2 * (y * vz - z * vy), ty = 2 * (z * vx - x * vz), tz = 2 * (x * vy - y * vx);
  return [vx + w * tx + (y * tz - z * ty), vy + w * ty + (z * tx - x * tz), vz + w * tz + (x * ty - y * tx)];
}
const add = (a, b) => [a[0] + b[0], a[1] + b[1], a[2] + b[2]];
const mul = (a, s) => [a[0] * s, a[1] * s, a[2] * s];
function project(p) { // world (z up) -> [sx, sy, depth]
  const d = [p[0] - target[0], p[1] - target[1], p[2] - target[2]];
  const cy = Math.cos(yaw), sy = Math.sin(yaw), cp = Math.cos(pitch), sp = Math.sin(pitch);
  const x1 = cy * d[0] + sy * d[1], y1 = -sy * d[0] + cy * d[1];
  const right = y1, up = d[2] * cp - x1 * sp, fwd = x1 * cp + d[2] * sp;
  const depth = dist + fwd, f = canvas.height * 1.2 / Math.max(depth, 0.1);
  return [canvas.width / 2 - right * f, canvas.height / 2 - up * f, depth, f];
}
function line3(a, b, color, width) {
  const p = project(a), q = project(b);
  ctx.strokeStyle = color; ctx.lineWidth = width || 1;
  ctx.beginPath(); ctx.moveTo(p[0], p[1]); ctx.lineTo(q[0], q[1]); ctx.stroke();
}
function fitCamera() {
  const a = frames.length ? frames[0].arena || {} : {};
  if (a.type === "ring") { dist = a.radius * 3.2; }
  else if (a.type === "table") { dist = 2.9 * (a.half_length || 1.1); target = [0, 0, 0]; }
  else if (a.type === "goal") { dist = 11; target = [a.goal_x / 2, 0, 0.5]; }
  else if (a.type === "field") { dist = 11; target = [a.finish_x / 2, 0, 0.5]; }
}
function drawArena(a) {
  ctx.fillStyle = "#fff"; ctx.fillRect(0, 0, canvas.width, canvas.height);
  const g = "#b0bec5";
  for (let i = -8; i <= 8; i++) { line3([i, -8, 0], [i, 8, 0], "#eceff1"); line3([-8, i, 0], [8, i, 0], "#eceff1"); }
  if (!a) return;
  if (a.type === "ring") {
    let prev = null;
    for (let i = 0; i <= 72; i++) {
      const t = i / 72 * 2 * Math.PI, p = [a.radius * Math.cos(t), a.radius * Math.sin(t), 0];
      if (prev) line3(prev, p, "#546e7a", 3); prev = p;
    }
  } else if (a.type === "field") {
    line3([a.finish_x, -a.half_width, 0], [a.finish_x, a.half_width, 0], "#2e7d32", 4);
  } else if (a.type === "goal") {
    const x = a.goal_x, w = a.half_width, h = a.height;
    line3([x, -w, 0], [x, -w, h], "#37474f", 4); line3([x, w, 0], [x, w, h], "#37474f", 4);
    line3([x, -w, h], [x, w, h], "#37474f", 4); line3([x, -4, 0], [x, 4, 0], g, 2);
    line3([a.field[0], -a.field[1], 0], [x, -a.field[1], 0], g, 2);
    line3([a.field[0], a.field[1], 0], [x, a.field[1], 0], g, 2);
  } else if (a.type === "table") {
    const L = a.half_length, W = a.half_width, c = [[-L, -W], [L, -W], [L, W], [-L, W]];
    for (let i = 0; i < 4; i++) line3([...c[i], 0], [...c[(i + 1) % 4], 0], "#546e7a", 2);
    line3([0, -W, 0], [0, W, 0], g, 1);
  }
}
function drawBodies(f) {
  drawArena(f.arena);
  // In the ring, each player's torso path on the floor up to this frame: who pushed whom where.
  if (f.arena && f.arena.type === "ring") [0, 1].forEach(pl => {
    const k = f.bodies.findIndex(b => b.player === pl);
    if (k < 0) return;
    ctx.strokeStyle = COL[pl] + "99"; ctx.lineWidth = 2; ctx.beginPath();
    let started = false;
    for (let i = 0; i <= cur; i++) {
      const q = frames[i].bodies && frames[i].bodies[k];
      if (!q) continue;
      const p = project([q.pos[0], q.pos[1], 0]);
      if (started) ctx.lineTo(p[0], p[1]); else ctx.moveTo(p[0], p[1]);
      started = true;
    }
    ctx.stroke();
  });
  // The ball's path up to this frame (Pong, Kick-And-Defend): where it went and came back.
  f.bodies.forEach((b, k) => {
    if (b.shape !== "ball" || b.player != null) return;
    ctx.strokeStyle = "#ff8f0099"; ctx.lineWidth = 1.5; ctx.beginPath();
    let started = false;
    for (let i = 0; i <= cur; i++) {
      const q = frames[i].bodies && frames[i].bodies[k];
      if (!q) continue;
      const p = project(q.pos);
      if (started) ctx.lineTo(p[0], p[1]); else ctx.moveTo(p[0], p[1]);
      started = true;
    }
    ctx.stroke();
  });
  const items = f.bodies.map(b => {
    const col = COL[b.player == null ? 2 : b.player];
    const s = b.size;
    if (b.shape === "capsule" || b.shape === "cylinder") {
      const h = s[1], e = rotq(b.rot, [0, 0, h]);
      const a = add(b.pos, e), c = add(b.pos, mul(e, -1));
      const pa = project(a), pc = project(c);
      return {depth: (pa[2] + pc[2]) / 2, draw() {
        ctx.strokeStyle = col; ctx.lineCap = b.shape === "capsule" ? "round" : "butt";
        ctx.lineWidth = Math.max(1, 2 * s[0] * (pa[3] + pc[3]) / 2);
        ctx.beginPath(); ctx.moveTo(pa[0], pa[1]); ctx.lineTo(pc[0], pc[1]); ctx.stroke();
        ctx.lineCap = "butt";
      }};
    }
    if (b.shape === "ball") {
      const p = project(b.pos);
      return {depth: p[2], draw() {
        ctx.fillStyle = col; ctx.beginPath(); ctx.arc(p[0], p[1], Math.max(1.5, s[0] * p[3]), 0, 7); ctx.fill();
        ctx.strokeStyle = "#0006"; ctx.lineWidth = 1; ctx.stroke();
      }};
    }
    // box: its 12 edges over a translucent fill of its faces
    const corners = [];
    for (const dx of [-1, 1]) for (const dy of [-1, 1]) for (const dz of [-1, 1])
      corners.push(project(add(b.pos, rotq(b.rot, [dx * s[0], dy * s[1], dz * s[2]]))));
    const faces = [[0, 1, 3, 2], [4, 5, 7, 6], [0, 1, 5, 4], [2, 3, 7, 6], [0, 2, 6, 4], [1, 3, 7, 5]];
    const depth = corners.reduce((t, c) => t + c[2], 0) / 8;
    return {depth, draw() {
      ctx.fillStyle = col + "88"; ctx.strokeStyle = col; ctx.lineWidth = 1;
      for (const fc of faces) {
        ctx.beginPath(); ctx.moveTo(corners[fc[0]][0], corners[fc[0]][1]);
        for (const k of fc.slice(1)) ctx.lineTo(corners[k][0], corners[k][1]);
        ctx.closePath(); ctx.fill(); ctx.stroke();
      }
    }};
  });
  items.sort((a, b) => b.depth - a.depth).forEach(i => i.draw());
  ctx.fillStyle = "#222"; ctx.font = "13px system-ui";
  ctx.fillText("t = " + (+f.t).toFixed(2) + " s", 10, 20);
  ctx.fillText("drag: turn · wheel: zoom", 10, canvas.height - 10);
  COL.slice(0, 2).forEach((c, i) => { ctx.fillStyle = c; ctx.fillText("■ " + R.players[i], canvas.width - 200, 20 + 18 * i); });
}
let drag = null;
canvas.addEventListener("mousedown", e => { drag = [e.clientX, e.clientY]; canvas.style.cursor = "grabbing"; });
window.addEventListener("mouseup", () => { drag = null; canvas.style.cursor = "grab"; });
window.addEventListener("mousemove", e => {
  if (!drag || kind !== "bodies") return;
  yaw += (e.clientX - drag[0]) * 0.01;
  pitch = Math.max(-0.1, Math.min(1.5, pitch + (e.clientY - drag[1]) * 0.01));
  drag = [e.clientX, e.clientY]; show(cur);
});
canvas.addEventListener("wheel", e => { e.preventDefault(); dist *= e.deltaY > 0 ? 1.1 : 0.9; show(cur); }, {passive: false});

// ---------- timeline: charts and a table ----------
const METRICS = ["minerals", "gas", "workers", "supply", "supply_cap", "army_value"];
function chart(metric) {
  const c = document.createElement("canvas"); c.width = 300; c.height = 150;
  c.style.margin = "4px"; c.style.background = "#fff"; c.style.border = "1px solid #ccc";
  return c;
}
const charts = kind === "timeline" ? METRICS.map(m => { const c = chart(m); $("charts").appendChild(c); return [m, c]; }) : [];
function val(f, p, m) { const v = f.players && f.players[p] ? f.players[p][m] : 0; return typeof v === "number" ? v : 0; }
function drawCharts() {
  const t0 = frames.length ? +frames[0].t : 0, t1 = frames.length ? +frames[frames.length - 1].t : 1;
  for (const [m, c] of charts) {
    const g = c.getContext("2d"); g.clearRect(0, 0, c.width, c.height);
    let max = 1; for (const f of frames) for (const p of [0, 1]) max = Math.max(max, val(f, p, m));
    const X = t => 30 + (c.width - 40) * ((t - t0) / Math.max(1e-9, t1 - t0)), Y = v => c.height - 20 - (c.height - 40) * v / max;
    g.fillStyle = "#222"; g.font = "12px system-ui"; g.fillText(m + " (max " + Math.round(max) + ")", 30, 14);
    for (const p of [0, 1]) {
      g.strokeStyle = COL[p]; g.lineWidth = 1.5; g.beginPath();
      frames.forEach((f, i) => { const x = X(+f.t), y = Y(val(f, p, m)); i ? g.lineTo(x, y) : g.moveTo(x, y); });
      g.stroke();
    }
    const x = X(+frames[cur].t); g.strokeStyle = "#0008"; g.beginPath(); g.moveTo(x, 20); g.lineTo(x, c.height - 20); g.stroke();
  }
}
function esc(s) { return String(s).replace(/[&<>]/g, c => ({"&": "&amp;", "<": "&lt;", ">": "&gt;"}[c])); }
function drawTimeline(f) {
  ctx.fillStyle = "#fff"; ctx.fillRect(0, 0, canvas.width, canvas.height);
  canvas.height = 1; drawCharts();
  const ps = f.players || [];
  let rows = METRICS.map(m => "<tr><th>" + m + "</th>" + [0, 1].map(p => "<td class=p" + p + ">" + esc(val(f, p, m)) + "</td>").join("") + "</tr>");
  for (const key of ["units", "buildings"]) {
    const names = new Set(); ps.forEach(p => Object.keys((p && p[key]) || {}).forEach(n => names.add(n)));
    for (const n of [...names].sort())
      rows.push("<tr><th>" + key + ": " + esc(n) + "</th>" + [0, 1].map(p => "<td class=p" + p + ">" + esc(((ps[p] || {})[key] || {})[n] || 0) + "</td>").join("") + "</tr>");
  }
  $("table").innerHTML = "<table><tr><th>t = " + (+f.t).toFixed(1) + "</th><th class=p0>" + esc(R.players[0]) +
    "</th><th class=p1>" + esc(R.players[1]) + "</th></tr>" + rows.join("") + "</table>";
  $("events").textContent = (f.events || []).map(e => typeof e === "string" ? e : JSON.stringify(e)).join("\n");
}

function show(i) {
  cur = Math.max(0, Math.min(frames.length - 1, i)); scrub.value = cur;
  if (!frames.length) { $("label").textContent = "no frames"; return; }
  const f = frames[cur];
  $("label").textContent = "frame " + cur + " / " + (frames.length - 1) + " · t = " + (+f.t).toFixed(2);
  if (f.kind === "bodies") drawBodies(f); else if (f.kind === "timeline") drawTimeline(f);
}
scrub.addEventListener("input", () => { playing = false; $("play").textContent = "▶ play"; show(+scrub.value); });
$("play").addEventListener("click", () => {
  if (cur >= frames.length - 1) show(0);
  playing = !playing; $("play").textContent = playing ? "❚❚ pause" : "▶ play"; last = null;
});
function tick(ts) {
  if (playing && frames.length > 1) {
    if (last != null) {
      acc += (ts - last) / 1000 * +$("speed").value;
      const dt = Math.max(1e-3, (+frames[frames.length - 1].t - +frames[0].t) / (frames.length - 1)) || 0.03;
      while (acc >= dt && cur < frames.length - 1) { acc -= dt; cur++; }
      show(cur);
      if (cur >= frames.length - 1) { playing = false; $("play").textContent = "▶ play"; }
    }
    last = ts;
  }
  requestAnimationFrame(tick);
}
// `#frame=N` (or `#frame=end`) opens the replay at that frame, e.g. for a screenshot.
const at = /frame=(\d+|end)/.exec(location.hash);
fitCamera(); show(at ? (at[1] === "end" ? frames.length - 1 : +at[1]) : 0); requestAnimationFrame(tick);
</script></body></html>
"##;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replay_records_a_physics_episode_and_writes_a_self_contained_page() {
        let r = record_scripted(
            "sumo-ants(max_steps=30)",
            3,
            ["left".into(), "right".into()],
            |p, _| Action::Box(vec![if p == 0 { 0.3 } else { -0.3 }; 8]),
        )
        .unwrap();
        assert_eq!(r.frames.len(), r.steps as usize + 1);
        assert!(r.outcome.is_some());
        assert_eq!(r.returns[0], -r.returns[1]);
        let back: Replay = serde_json::from_str(&serde_json::to_string(&r).unwrap()).unwrap();
        assert_eq!(
            (&back.game, back.steps, back.outcome),
            (&r.game, r.steps, r.outcome)
        );
        assert_eq!(back.frames.len(), r.frames.len());
        let html = to_html(&r);
        assert!(html.starts_with("<!DOCTYPE html>"));
        assert!(html.contains("\"kind\":\"bodies\""));
        for net in ["http://", "https://", "src=\"", "<link"] {
            assert!(!html.contains(net), "the page must not load {net}");
        }
    }

    #[test]
    fn replay_page_escapes_script_ends_and_draws_timelines() {
        let frame = serde_json::json!({
            "kind": "timeline", "t": 1.0,
            "players": [
                {"minerals": 50, "gas": 0, "workers": 12, "supply": 12, "supply_cap": 15,
                 "army_value": 0, "units": {"marine": 1}, "buildings": {"</script>": 1}},
                {"minerals": 40, "gas": 0, "workers": 12, "supply": 12, "supply_cap": 15,
                 "army_value": 0, "units": {}, "buildings": {}}
            ],
            "events": ["</script><script>alert(1)</script>"]
        });
        let r = Replay {
            game: "sc<x>".into(),
            seed: 1,
            players: ["a".into(), "b".into()],
            frames: vec![frame],
            outcome: Some(Outcome::Draw),
            returns: [0.0, 0.0],
            steps: 1,
        };
        let html = to_html(&r);
        assert_eq!(
            html.matches("</script>").count(),
            2,
            "only the page's own two scripts end"
        );
        assert!(html.contains("sc&lt;x&gt;"));
        assert!(html.contains("\"kind\":\"timeline\""));
    }
}
