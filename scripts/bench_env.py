"""Benchmark the assembly env: steps per second on one core, physics on and off, and a vector env's speed-up.

Furniture: procedural assemblies with exactly ``--parts`` parts (10 by default), a small pool
reused across episodes (the per-furniture set-up, manual and part surfaces, collision hulls with
the free mode, is cached after the first episode; "cold" figures include it). Agents: the oracle
(its slots' ground-truth verdicts are cached after its first episode) and random actions (parts
claim other slots, whose references are judged anew). Physics is the judge on the placed parts
with ``--physics-modes`` (the env's default ``jointed,welded``: two static equilibria a step).

    python scripts/bench_env.py            # one core, then AsyncVectorEnv with 2 workers
    python scripts/bench_env.py --physics-modes jointed,welded,free   # with free settling
"""

from __future__ import annotations

import argparse
import os
import time

import gymnasium as gym
from tqdm import tqdm

import envs
from assembly_sim.datasets.procedural import CATEGORIES, generate
from envs.agents import OracleAgent, RandomAgent, run_episode


def pool(n_parts: int, size: int) -> list:
    """``size`` procedural assemblies with exactly ``n_parts`` parts, cycling through the categories."""
    found, seed = [], 0
    with tqdm(total=size, desc=f"finding {n_parts}-part furniture", leave=False) as bar:
        while len(found) < size and seed < 2000:
            asm = generate(CATEGORIES[seed % len(CATEGORIES)], seed // len(CATEGORIES))
            if asm.n_parts == n_parts:
                found.append(asm)
                bar.update()
            seed += 1
    return found


def make(assemblies: list, physics: bool, args: argparse.Namespace) -> gym.Env:
    """The order-given env on ``assemblies`` with the benchmark's physics settings."""
    modes = tuple(m for m in args.physics_modes.split(",") if m)
    return gym.make(envs.ORDER_GIVEN_ID, assemblies=assemblies, physics=physics, physics_modes=modes,
                    settle_seconds=args.settle)


def single(assemblies: list, agent_name: str, physics: bool, args: argparse.Namespace) -> tuple[float, float]:
    """(cold, warm) steps per second of one env in this process."""
    env = make(assemblies, physics, args)
    rates = []
    for phase in ("cold", "warm"):
        agent = OracleAgent() if agent_name == "oracle" else RandomAgent(seed=1)
        n = len(assemblies) if phase == "cold" else args.episodes
        steps, t0 = 0, time.perf_counter()
        for k in range(n):
            steps += run_episode(env, agent, seed=k, options={"index": k % len(assemblies)})["steps"]
        rates.append(steps / (time.perf_counter() - t0))
    env.close()
    return rates[0], rates[1]


def vector(assemblies: list, workers: int, args: argparse.Namespace) -> float:
    """Steps per second (summed over workers) of an AsyncVectorEnv under random actions, physics on, warm."""
    fns = [lambda: make(assemblies, True, args) for _ in range(workers)]
    steps = args.vector_steps
    vec = gym.vector.AsyncVectorEnv(fns) if workers > 1 else gym.vector.SyncVectorEnv(fns)
    vec.reset(seed=list(range(workers)))
    vec.action_space.seed(0)
    for _ in range(2 * len(assemblies) * assemblies[0].n_parts // workers):  # warm every worker's caches
        vec.step(vec.action_space.sample())
    t0 = time.perf_counter()
    for _ in range(steps // workers):
        vec.step(vec.action_space.sample())
    rate = workers * (steps // workers) / (time.perf_counter() - t0)
    vec.close()
    return rate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--parts", type=int, default=10, help="part count of the furniture (default 10)")
    parser.add_argument("--pool", type=int, default=6, help="furniture in the pool (default 6)")
    parser.add_argument("--episodes", type=int, default=12, help="warm episodes per measurement (default 12)")
    parser.add_argument(
        "--settle", type=float, default=0.25, help="free settling seconds per step (env default 0.25)"
    )
    parser.add_argument("--physics-modes", default="jointed,welded",
                        help="the judge's stability modes (env default jointed,welded)")
    parser.add_argument("--workers", type=int, default=2, help="AsyncVectorEnv workers (default 2)")
    parser.add_argument("--vector-steps", type=int, default=240, help="steps timed in the vector comparison")
    args = parser.parse_args()

    assemblies = pool(args.parts, args.pool)
    cores = os.sched_getaffinity(0)
    print(f"{len(assemblies)} furniture with {args.parts} parts: {', '.join(a.id for a in assemblies)}")
    os.sched_setaffinity(0, {min(cores)})  # "one core": this process only
    print(f"single env on one core, physics modes {args.physics_modes}, settle {args.settle} s "
          "(steps/s, cold = first episode per furniture):")
    for physics in (True, False):
        for agent in ("oracle", "random"):
            cold, warm = single(assemblies, agent, physics, args)
            label = "physics on " if physics else "physics off"
            print(f"  {label}  {agent:<6}  warm {warm:7.1f}   cold {cold:7.1f}")
    os.sched_setaffinity(0, cores)
    print(f"vector env, random actions, physics on, {len(cores)} cores available:")
    base = vector(assemblies, 1, args)
    par = vector(assemblies, args.workers, args)
    print(f"  1 env (sync)          {base:7.1f} steps/s")
    print(f"  {args.workers} workers (async)     {par:7.1f} steps/s   speed-up x{par / base:.2f}")


if __name__ == "__main__":
    main()
