#!/usr/bin/env python3
"""The NATS backend's cost, measured on loopback in one invocation (issue 18, section 4).

Starts nats-server (JetStream) on a free port, makes 4 matching-pennies bot entries
(12 ordered pairs), and times `patrol tournament` on them: locally on 1 thread, and with
--nats on 1 and 2 `patrol worker`s of one thread each, for several chunk sizes (episodes per
work item). Prints episodes/s, each remote run's ratio to the local one, the overhead per
work item ((remote wall - local wall) / items, 1 worker) and the break-even item size: the
chunk at which the overhead equals the item's own compute time.

    python3 scripts/bench_nats.py [PATROL_BINARY] [--episodes N] [--game G --chunks A,B,...]

With --game (e.g. sumo-ants) the entries are 4 freshly initialised MLP bots (64-64) of that
game instead.

Prints JSON on the last line.
"""
import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time

patrol = sys.argv[1] if len(sys.argv) > 1 and not sys.argv[1].startswith("--") else os.path.join(
    os.environ.get("CARGO_TARGET_DIR", os.path.expanduser("~/.cache/patrol-target")), "release", "patrol")
episodes = 200_000
def flag(name, default):
    return sys.argv[sys.argv.index(name) + 1] if name in sys.argv else default


episodes = int(flag("--episodes", episodes))
game = flag("--game", "matching-pennies")
chunks = [int(c) for c in flag("--chunks", "100,1000,10000,100000").split(",")]
if shutil.which("nats-server") is None:
    sys.exit("error: nats-server is not installed (apt-get install nats-server)")

tmp = tempfile.mkdtemp(prefix="patrol-bench-nats-")
port = socket.socket()
port.bind(("127.0.0.1", 0))
port_no = port.getsockname()[1]
port.close()
url = f"nats://127.0.0.1:{port_no}"
server = subprocess.Popen(["nats-server", "-js", "-a", "127.0.0.1", "-p", str(port_no),
                           "-sd", os.path.join(tmp, "js")],
                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
workers = []
try:
    for _ in range(200):
        try:
            socket.create_connection(("127.0.0.1", port_no), timeout=0.1).close()
            break
        except OSError:
            time.sleep(0.05)
    entries = os.path.join(tmp, "entries")
    os.makedirs(entries)
    for i, h in enumerate([0.2, -0.5, 0.9, 0.0]):
        out = os.path.join(entries, f"b{i}.wasm")
        if game == "matching-pennies":
            p = os.path.join(tmp, f"p{i}.json")
            with open(p, "w") as f:
                f.write(f"[{h}, 0]")
            args = ["--hidden", "", "--params", p]
        else:
            args = ["--hidden", "64,64", "--seed", str(i)]
        subprocess.run([patrol, "new-bot", "--game", game, *args, "--out", out],
                       check=True, capture_output=True)

    runs = [0]

    def tournament(out, chunk, nats=None):
        # A seed of its own per run: every run plays episodes it has not played before.
        runs[0] += 1
        cfg = os.path.join(tmp, f"c{runs[0]}.toml")
        with open(cfg, "w") as f:
            f.write(f"episodes = {episodes}\nchunk = {chunk}\nseed = {runs[0]}\n")
        args = [patrol, "tournament", "--game", game, "--entries", entries,
                "--config", cfg, "--threads", "1", "--out", os.path.join(tmp, out)]
        if nats:
            args += ["--nats", nats]
        t = time.perf_counter()
        subprocess.run(args, check=True, capture_output=True)
        return time.perf_counter() - t

    def start_workers(n):
        for w in workers:
            w.terminate()
            w.wait()
        workers.clear()
        for _ in range(n):
            workers.append(subprocess.Popen([patrol, "worker", "--nats", url, "--threads", "1"],
                                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        time.sleep(1.0)

    pairs = 12
    total = pairs * episodes
    rows = []
    tournament("warm", chunks[-1])  # the compile cache
    for chunk in chunks:
        items = pairs * ((episodes + chunk - 1) // chunk)
        local = tournament(f"local-{chunk}", chunk)
        start_workers(1)
        one = tournament(f"w1-{chunk}", chunk, url)
        start_workers(2)
        two = tournament(f"w2-{chunk}", chunk, url)
        per_item_local = local / items
        overhead = (one - local) / items
        rows.append({
            "chunk": chunk, "items": items,
            "local_episodes_per_s": total / local,
            "one_worker_episodes_per_s": total / one,
            "two_workers_episodes_per_s": total / two,
            "one_worker_vs_local": local / one,
            "two_workers_vs_local": local / two,
            "overhead_per_item_us": overhead * 1e6,
            "local_seconds_per_item_us": per_item_local * 1e6,
        })
    # Break-even: the chunk whose compute time equals the overhead per item, from the
    # largest chunk's per-episode time and the smallest chunks' overhead.
    per_episode = min(r["local_seconds_per_item_us"] / r["chunk"] for r in rows)
    overhead = min(r["overhead_per_item_us"] for r in rows[:2])
    print(f"NATS backend on loopback ({os.cpu_count()} cores; {game}, 4 MLP entries, "
          f"12 pairs x {episodes} episodes; tournament wall time, entries loaded included)")
    print(f"{'chunk':>8} {'items':>6} {'local ep/s':>12} {'1 worker':>12} {'2 workers':>12} "
          f"{'1w/local':>9} {'2w/local':>9} {'overhead/item':>14}")
    for r in rows:
        print(f"{r['chunk']:>8} {r['items']:>6} {r['local_episodes_per_s']:>12,.0f} "
              f"{r['one_worker_episodes_per_s']:>12,.0f} {r['two_workers_episodes_per_s']:>12,.0f} "
              f"{r['one_worker_vs_local']:>8.2f}x {r['two_workers_vs_local']:>8.2f}x "
              f"{r['overhead_per_item_us']:>11,.0f} us")
    if overhead > 0:
        print(f"per episode locally: {per_episode:.2f} us; break-even item: "
              f"{overhead / per_episode:,.0f} episodes ({overhead:,.0f} us of overhead per item)")
    else:
        print(f"per episode locally: {per_episode:.2f} us; the overhead per item is below "
              f"this run's noise")
    print(json.dumps({"episodes_per_pair": episodes, "rows": rows,
                      "per_episode_us": per_episode, "overhead_per_item_us": overhead,
                      "break_even_episodes": overhead / per_episode if overhead > 0 else None}))
finally:
    for w in workers:
        w.terminate()
        w.wait()
    server.terminate()
    server.wait()
    shutil.rmtree(tmp, ignore_errors=True)
