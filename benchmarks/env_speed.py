"""Environment speed: steps per second with rendering, and the share spent in pyrender.

Drives ``BearingSlamEnv("Office")`` along its route with ``scenarios.route.RouteController``
(resetting when the route ends) for ``--steps`` steps (default 1 000), with blur and sensor
noise on, as a filter run would. The time inside the pyrender call (scene pose, draw,
read-back) is accumulated separately to give the render share of a step.

Reference measured in the same run: the same steps without the camera (physics, eq. 2
odometry inversion, visibility truth only: ``World.step`` + ``VisibilityOracle.visible``);
the printed ratio says how much the camera costs on this machine.

Prints a summary; ``--json PATH`` also writes ``{"steps_per_s": ..., "render_share": ...,
"ms_per_step": ..., "render_ms_per_step": ..., "reference_steps_per_s": ..., "ratio": ...}``.

    .venv/bin/python benchmarks/env_speed.py --json /tmp/env_speed.json
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from envs import BearingSlamEnv
from envs.world import World
from scenarios.cli import json_output, non_negative_int, positive_int, write_json
from scenarios.route import RouteController

WARMUP_STEPS = 20


def _timed_env_steps(n_steps: int, seed: int) -> tuple[float, float]:
    """Wall time of ``n_steps`` env steps and the part of it inside pyrender, seconds."""
    env = BearingSlamEnv("Office")
    _, info = env.reset(seed=seed)
    ctrl = RouteController(env.scenario)
    renderer = env._renderer
    inner = renderer.render
    spent = [0.0]

    def timed_render(pose: np.ndarray) -> np.ndarray:
        t0 = time.perf_counter()
        out = inner(pose)
        spent[0] += time.perf_counter() - t0
        return out

    renderer.render = timed_render
    for _ in range(WARMUP_STEPS):
        _, _, _, _, info = env.step(ctrl.action(info["pose"]))
    spent[0] = 0.0
    t0 = time.perf_counter()
    for _ in range(n_steps):
        _, _, terminated, truncated, info = env.step(ctrl.action(info["pose"]))
        if terminated or truncated:
            _, info = env.reset()
            ctrl = RouteController(env.scenario)
    total = time.perf_counter() - t0
    env.close()
    return total, spent[0]


def _timed_reference_steps(n_steps: int) -> float:
    """Wall time of ``n_steps`` camera-free steps (physics + visibility truth), seconds."""
    env = BearingSlamEnv("Office")  # only for its scenario and visibility oracle; never renders
    scenario, oracle = env.scenario, env._oracle
    world = World(scenario)
    ctrl = RouteController(scenario)
    t0 = time.perf_counter()
    for _ in range(n_steps):
        if ctrl.done:
            world, ctrl = World(scenario), RouteController(scenario)
        a = ctrl.action(world.pose)
        world.step(float(a[0]), float(a[1]))
        oracle.visible(world.space, world.pose)
    return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> dict[str, float]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=positive_int, default=1000, help="timed steps (default 1000)")
    parser.add_argument("--seed", type=non_negative_int, default=0)
    parser.add_argument("--json", type=json_output, default=None, help="also write the figures to this JSON file")
    args = parser.parse_args(argv)

    total, render = _timed_env_steps(args.steps, args.seed)
    reference = _timed_reference_steps(args.steps)
    result = {
        "steps_per_s": args.steps / total,
        "render_share": render / total,
        "ms_per_step": 1e3 * total / args.steps,
        "render_ms_per_step": 1e3 * render / args.steps,
        "reference_steps_per_s": args.steps / reference,
        "ratio": total / reference,
    }
    print(f"Office, {args.steps} steps, route-following, blur + noise on")
    print(f"  env with rendering : {result['steps_per_s']:8.1f} steps/s  ({result['ms_per_step']:.2f} ms/step)")
    print(f"  inside pyrender    : {result['render_ms_per_step']:8.2f} ms/step  (render share {result['render_share']:.1%})")
    print(f"  reference (no cam) : {result['reference_steps_per_s']:8.1f} steps/s  -> env step = {result['ratio']:.1f}x reference")
    if args.json is not None:
        write_json(args.json, result)
    return result


if __name__ == "__main__":
    main()
