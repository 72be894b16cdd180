"""``python -m muster.bench``: allocate calls per second from Python, and the overhead of
a call over the Rust solve it wraps, on the settings of ``muster bench allocate``:
(a) the paper's (3 tasks, 3 species of 15 agents, 3 traits) and (b) a FIFA-like line-up
(11 players, 37 traits, positions of 1, 4, 4 and 2, every player assigned).

The overhead is the median of (wall time of ``muster.allocate`` minus its
``solve_micros``): argument conversion, the request's checks and set-up, the reply.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

import muster


def paper(rng):
    mu = np.array([[10.0, 5.0, 20.0], [5.0, 20.0, 10.0], [20.0, 10.0, 5.0]])
    return dict(
        q=mu * rng.uniform(0.8, 1.2, size=(3, 3)),
        available=[15, 15, 15],
        y_star=rng.uniform(60, 160, size=(3, 3)),
        weights=rng.uniform(0.1, 1.0, size=(3, 3)),
    )


def fifa(rng):
    sizes = [1, 4, 4, 2]
    return dict(
        q=rng.uniform(0, 1, size=(11, 37)),
        available=[1] * 11,
        assign_all=True,
        task_size=[[s, s] for s in sizes],
        y_star=np.array(sizes, dtype=float)[:, None] * rng.uniform(0.3, 0.7, size=(4, 37)),
        weights=rng.uniform(0.1, 1.0, size=(4, 37)),
    )


def run(name, make, n, objective):
    rng = np.random.default_rng(42)
    problems = [make(rng) for _ in range(n)]
    for p in problems[:10]:  # warm up
        muster.allocate(**p, objective=objective)
    walls, solves = [], []
    t_all = time.perf_counter()
    for p in problems:
        t = time.perf_counter()
        a = muster.allocate(**p, objective=objective)
        walls.append((time.perf_counter() - t) * 1e6)
        solves.append(a.solve_micros)
    total = time.perf_counter() - t_all
    over = [w - s for w, s in zip(walls, solves)]
    print(
        f"{name:<34} {objective:<10} {n / total:>9.0f} calls/s   call median {statistics.median(walls):>8.1f} µs"
        f"   Rust solve median {statistics.median(solves):>7.1f} µs   Python overhead median {statistics.median(over):>6.1f} µs"
    )


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m muster.bench", description=__doc__.split("\n\n")[0])
    ap.add_argument("-n", type=int, default=1000, help="problems per setting (default 1000)")
    a = ap.parse_args(argv)
    for objective in ("squared", "task_norms"):
        run("(a) paper's setting", paper, a.n, objective)
        run("(b) FIFA-like 4x11x37", fifa, a.n, objective)


if __name__ == "__main__":
    main()
