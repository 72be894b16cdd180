"""``python -m muster.bench``: allocate calls per second from Python, and the overhead of
a call over the Rust solve it wraps, on the settings of ``muster bench allocate``:
(a) the paper's (3 tasks, 3 species of 15 agents, 3 traits) and (b) a FIFA-like line-up
(11 players, 37 traits, positions of 1, 4, 4 and 2, every player assigned).

The overhead is the median of (wall time of ``muster.allocate`` minus its
``solve_micros``, the search): argument checks, reading the arrays, the request's and the
problem's set-up, the reply. The second figure subtracts ``core_micros`` instead, all the
Rust core's time on the call (its checks and the problem's set-up, which a Rust caller
pays too): what is left is the binding's own cost, Python and pyo3.
Each setting is measured with float64 arrays (read in place) and with the same problems
as nested lists (copied once into arrays), then ``allocate_many`` over all of them in
one call, on one thread and on every core.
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


def run(name, make, n, objective, form="arrays"):
    rng = np.random.default_rng(42)
    problems = [make(rng) for _ in range(n)]
    if form == "lists":
        problems = [{k: v.tolist() if isinstance(v, np.ndarray) else v for k, v in p.items()} for p in problems]
    for p in problems[:10]:  # warm up
        muster.allocate(**p, objective=objective)
    walls, solves, cores = [], [], []
    t_all = time.perf_counter()
    for p in problems:
        t = time.perf_counter()
        a = muster.allocate(**p, objective=objective)
        walls.append((time.perf_counter() - t) * 1e6)
        solves.append(a.solve_micros)
        cores.append(a.core_micros)
    total = time.perf_counter() - t_all
    over = statistics.median(w - s for w, s in zip(walls, solves))
    binding = statistics.median(w - c for w, c in zip(walls, cores))
    print(
        f"{name:<28} {form:<6} {objective:<10} {n / total:>9.0f} calls/s   call median {statistics.median(walls):>7.1f} µs"
        f"   Rust solve median {statistics.median(solves):>6.1f} µs   Python overhead median {over:>5.1f} µs"
        f" (binding alone {binding:>4.1f} µs)"
    )


def run_many(name, make, n, objective, threads):
    """allocate_many over the teams of one setting in one call; its settings are shared,
    so every team gets the first problem's target and weights."""
    rng = np.random.default_rng(42)
    problems = [make(rng) for _ in range(n)]
    first = problems[0]
    qs = np.stack([p["q"] for p in problems])
    shared = {k: v for k, v in first.items() if k not in ("q",)}
    muster.allocate_many(qs[:10], **shared, objective=objective, threads=threads)  # warm up
    t = time.perf_counter()
    out = muster.allocate_many(qs, **shared, objective=objective, threads=threads)
    total = time.perf_counter() - t
    solve = statistics.median(a.solve_micros for a in out)
    label = "every core" if threads == 0 else f"{threads} thread"
    print(
        f"{name:<28} many   {objective:<10} {n / total:>9.0f} calls/s   ({label}; {n} teams in one call,"
        f" {total * 1e6 / n:.1f} µs per team, Rust solve median {solve:.1f} µs)"
    )


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m muster.bench", description=__doc__.split("\n\n")[0])
    ap.add_argument("-n", type=int, default=1000, help="problems per setting (default 1000)")
    a = ap.parse_args(argv)
    for objective in ("squared", "task_norms"):
        for name, make in (("(a) paper's setting", paper), ("(b) FIFA-like 4x11x37", fifa)):
            for form in ("arrays", "lists"):
                run(name, make, a.n, objective, form)
            for threads in (1, 0):
                run_many(name, make, a.n, objective, threads)


if __name__ == "__main__":
    main()
