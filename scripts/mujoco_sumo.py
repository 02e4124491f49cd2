"""MuJoCo's two-ant sumo, stepped with random actions: the peer of `patrol bench games`.

The model is gym-compete's sumo-ants as far as the simulator is concerned: two of Gym's
MuJoCo ants (a 0.25 m sphere torso, four legs of hip and ankle hinges, eight motors with gear
150 and control range [-1, 1]) facing each other 2 m apart on a flat arena of radius 3,
timestep 0.01 s, RK4 off (Euler, MuJoCo's default), contacts between everything. Each step
draws uniform random controls (seeded) and calls `mj_step` once.

Prints one JSON line per run: steps, seconds, steps_per_sec, sim_seconds_per_sec, timestep,
mujoco (its version). `patrol bench games --mujoco PYTHON` feeds this script to PYTHON on
stdin (it is built into the binary) and reads that line.

    python3 -m venv /tmp/mj && /tmp/mj/bin/pip install mujoco
    /tmp/mj/bin/python scripts/mujoco_sumo.py --steps 20000
"""

import argparse
import json
import time

import mujoco
import numpy as np

LEG = """
      <body pos="0 0 0">
        <geom fromto="0 0 0 {x1} {y1} 0" size="0.08" type="capsule"/>
        <body pos="{x1} {y1} 0">
          <joint axis="0 0 1" name="hip_{n}_{p}" pos="0 0 0" range="-30 30" type="hinge"/>
          <geom fromto="0 0 0 {x1} {y1} 0" size="0.08" type="capsule"/>
          <body pos="{x1} {y1} 0">
            <joint axis="{ax} {ay} 0" name="ankle_{n}_{p}" pos="0 0 0" range="{lo} {hi}" type="hinge"/>
            <geom fromto="0 0 0 {x2} {y2} 0" size="0.08" type="capsule"/>
          </body>
        </body>
      </body>"""

# (direction of the leg, ankle axis, ankle range) for Gym's four legs.
LEGS = [
    ((0.2, 0.2), (-1, 1), (30, 70)),
    ((-0.2, 0.2), (1, 1), (-70, -30)),
    ((-0.2, -0.2), (-1, 1), (-70, -30)),
    ((0.2, -0.2), (1, 1), (30, 70)),
]


def ant(p, x):
    legs = "".join(
        LEG.format(
            x1=dx, y1=dy, x2=2 * dx, y2=2 * dy, ax=ax, ay=ay, lo=lo, hi=hi, n=i, p=p
        )
        for i, ((dx, dy), (ax, ay), (lo, hi)) in enumerate(LEGS)
    )
    return f"""
    <body name="torso{p}" pos="{x} 0 0.75">
      <freejoint name="root{p}"/>
      <geom name="torso_geom{p}" pos="0 0 0" size="0.25" type="sphere"/>
      {legs}
    </body>"""


def model_xml():
    motors = "".join(
        f'<motor ctrllimited="true" ctrlrange="-1 1" gear="150" joint="{j}_{i}_{p}"/>'
        for p in (0, 1)
        for i in range(4)
        for j in ("hip", "ankle")
    )
    return f"""
<mujoco model="sumo-ants">
  <compiler angle="degree" inertiafromgeom="true"/>
  <option timestep="0.01"/>
  <default>
    <joint armature="1" damping="1" limited="true"/>
    <geom conaffinity="1" condim="3" density="5.0" friction="1 0.5 0.5" margin="0.01"/>
  </default>
  <worldbody>
    <geom name="arena" pos="0 0 0" size="3 3 0.1" type="plane"/>
    {ant(0, -1.0)}
    {ant(1, 1.0)}
  </worldbody>
  <actuator>{motors}</actuator>
</mujoco>"""


def run(steps, seed):
    model = mujoco.MjModel.from_xml_string(model_xml())
    data = mujoco.MjData(model)
    rng = np.random.default_rng(seed)
    controls = rng.uniform(-1.0, 1.0, size=(steps, model.nu))
    start = time.perf_counter()
    for t in range(steps):
        data.ctrl[:] = controls[t]
        mujoco.mj_step(model, data)
    seconds = time.perf_counter() - start
    dt = model.opt.timestep
    return {
        "steps": steps,
        "seconds": seconds,
        "steps_per_sec": steps / seconds,
        "sim_seconds_per_sec": steps * dt / seconds,
        "timestep": dt,
        "mujoco": mujoco.__version__,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    if a.steps < 1:
        ap.error("--steps must be at least 1")
    print(json.dumps(run(a.steps, a.seed)), flush=True)


if __name__ == "__main__":
    main()
