"""Groups `perf report --no-children --sort dso,symbol --stdio` lines (on stdin) into the
parts of a training run, and prints each part's share of the samples, then the run's own
split (from the summary.json given as the argument). Used by scripts/profile-train.sh."""
import collections
import json
import re
import sys

PARTS = [
    ("physics (rapier)", r"rapier|parry|nalgebra|simba|patrol_games::physics"),
    ("macro simulator", r"patrol_games::starcraft"),
    ("policy forward (native MLP)", r"patrol_mlp_core|patrol_learn::native"),
    ("PPO update and value net", r"patrol_learn::(ppo|net|learner|value)|gemm|candle|matrixmultiply"),
    ("episode loop and sampling", r"patrol_learn::(rollout|matches|player)|rand_chacha"),
    ("idle workers (scheduler)", r"sched_yield|finish_task_switch|schedule|futex"),
    # The allocator apart from bulk copies: in the physics games most copies are rapier's own
    # (constraint structs copied inside its solver), not allocation.
    ("allocator (malloc, free)", r"malloc|free|realloc|_int_"),
    ("memory copies (memcpy, memset)", r"memcpy|memmove|memset"),
]

shares = collections.Counter()
for line in sys.stdin:
    m = re.match(r"\s*([\d.]+)%\s+(\S+)\s+\[([.k])\]\s+(.*)", line)
    if not m:
        continue
    pct, symbol = float(m.group(1)), m.group(4)
    part = next((name for name, pattern in PARTS if re.search(pattern, symbol)), None)
    if part is None:
        part = "kernel, other" if m.group(3) == "k" else "other"
    shares[part] += pct
total = sum(shares.values()) or 1.0
for part, pct in shares.most_common():
    print(f"{part:32s} {100 * pct / total:5.1f}% of CPU samples")
s = json.load(open(sys.argv[1]))
print(
    f"samples {s['samples']} in {s['seconds']:.1f} s: {s['samples'] / s['seconds']:.0f}/s; "
    f"value table {s['eval_samples'] / s['samples']:.0%} of the samples, "
    f"{s['eval_seconds'] / s['seconds']:.0%} of the wall time"
)
