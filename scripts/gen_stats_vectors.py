#!/usr/bin/env python3
"""Generate reference vectors for `muster::stats` from SciPy.

Writes tests/data/stats_vectors.json (relative to the repository root), which
`paper/tests/it/stats_scipy.rs` checks against. The output is deterministic: every case
is drawn from one seeded numpy Generator, in a fixed order.

Each case holds 2..4 groups of samples, SciPy's Kruskal-Wallis result for all
groups together, and SciPy's two-sided asymptotic Mann-Whitney U result (with
continuity correction) for every ordered pair (i, j), i < j, with x = groups[i]
and y = groups[j], with the one-sided results ("less", "greater") beside it.

Usage:  python3 scripts/gen_stats_vectors.py
Requires numpy and scipy (pip install numpy scipy).
"""

import json
import math
import pathlib

import numpy as np
import scipy
from scipy import stats

SEED = 20240601
OUT = pathlib.Path(__file__).resolve().parent.parent / "paper" / "tests" / "data" / "stats_vectors.json"


def continuous(rng, sizes, shifts=None, scale=1.0, decimals=6):
    shifts = shifts or [0.0] * len(sizes)
    return [np.round(rng.normal(s, scale, n), decimals) for n, s in zip(sizes, shifts)]


def rounded(rng, sizes, shifts=None, scale=2.0):
    """Normal samples rounded to integers: many ties."""
    shifts = shifts or [0.0] * len(sizes)
    return [np.round(rng.normal(s, scale, n)) for n, s in zip(sizes, shifts)]


def likert(rng, sizes, probs):
    """Integer scores 1..len(p): very heavy ties."""
    return [rng.choice(np.arange(1, len(p) + 1), size=n, p=p).astype(float) for n, p in zip(sizes, probs)]


def skewed(rng, sizes, scales):
    return [np.round(rng.exponential(s, n), 5) for n, s in zip(sizes, scales)]


def build_cases(rng):
    cases = []

    def add(name, groups):
        cases.append((name, [np.asarray(g, dtype=float) for g in groups]))

    # Continuous, no ties, various (equal and unequal) sizes and group counts.
    add("cont_3_3", continuous(rng, [3, 3]))
    add("cont_3_4_5", continuous(rng, [3, 4, 5]))
    add("cont_5_8", continuous(rng, [5, 8], [0.0, 0.7]))
    add("cont_10x3", continuous(rng, [10, 10, 10]))
    add("cont_20_35", continuous(rng, [20, 35], [0.0, 0.3]))
    add("cont_50_60_70_80", continuous(rng, [50, 60, 70, 80], [0.0, 0.1, 0.2, 0.3]))
    add("cont_200_200", continuous(rng, [200, 200], [0.0, 0.15]))
    add("cont_200_150_100_3", continuous(rng, [200, 150, 100, 3]))
    add("cont_3_200", continuous(rng, [3, 200], [1.0, 0.0]))
    add("cont_4_17_90", continuous(rng, [4, 17, 90], [0.0, 0.5, -0.2]))
    add("cont_7_9_11_13", continuous(rng, [7, 9, 11, 13]))
    add("cont_wide_range", continuous(rng, [40, 45, 50], scale=1e6, decimals=1))

    # Many ties (rounded values).
    add("ties_round_6_7", rounded(rng, [6, 7]))
    add("ties_round_30_40", rounded(rng, [30, 40], [0.0, 1.0]))
    add("ties_round_100_120_80", rounded(rng, [100, 120, 80], [0.0, 0.3, 0.6]))
    add("ties_round_200x4", rounded(rng, [200, 200, 200, 200], [0.0, 0.0, 0.2, 0.1]))
    add("ties_likert_30_40", likert(rng, [30, 40], [[0.1, 0.2, 0.4, 0.2, 0.1], [0.05, 0.15, 0.4, 0.25, 0.15]]))
    add("ties_likert_12_15_9", likert(rng, [12, 15, 9], [[0.3, 0.4, 0.3]] * 3))
    add("ties_binary_50_70", likert(rng, [50, 70], [[0.5, 0.5], [0.35, 0.65]]))
    add("ties_heavy_small", [[1.0, 1.0, 1.0, 1.0, 2.0], [1.0, 1.0, 1.0, 2.0, 2.0], [1.0, 2.0, 2.0, 2.0]])
    add("ties_half_0_5", [np.round(g * 2) / 2 for g in continuous(rng, [25, 30, 35])])

    # Skewed data.
    add("skew_exp_15_25", skewed(rng, [15, 25], [1.0, 2.0]))
    add("skew_exp_60_80_100", skewed(rng, [60, 80, 100], [1.0, 1.2, 1.0]))

    # Very small p-values: well-separated groups.
    add("sep_50x3", continuous(rng, [50, 50, 50], [0.0, 3.0, 6.0]))
    add("sep_200_200", continuous(rng, [200, 200], [0.0, 5.0]))
    add("sep_disjoint_100_120", [np.arange(100.0), np.arange(100.0, 220.0)])
    add("sep_ties_150_150_150", rounded(rng, [150, 150, 150], [0.0, 4.0, 8.0]))
    add("sep_200x4", continuous(rng, [200, 200, 200, 200], [0.0, 2.0, 4.0, 6.0]))

    # p close to 1: groups that are permutations of one another, or interleaved.
    base = np.round(rng.normal(0.0, 1.0, 40), 6)
    add("p1_permuted_40_40", [base, rng.permutation(base)])
    base_t = np.round(rng.normal(0.0, 2.0, 30))
    add("p1_permuted_ties_30x3", [base_t, rng.permutation(base_t), rng.permutation(base_t)])
    add("p1_interleaved_5_5", [[1.0, 4.0, 5.0, 8.0, 9.0], [2.0, 3.0, 6.0, 7.0, 10.0]])
    add("p1_symmetric_3_4", [[-1.0, 0.0, 1.0], [-2.0, -0.5, 0.5, 2.0]])

    # Negative, mixed-sign values and a constant group among varying ones.
    add("mixed_sign_12_14", continuous(rng, [12, 14], [-5.0, -4.5], scale=3.0))
    add("const_group_8_10", [np.full(8, 2.5), np.round(rng.normal(2.5, 1.0, 10), 6)])

    # Random mixture: 2..4 groups, sizes 3..200 (log-uniform), with or without ties.
    for r in range(30):
        k = int(rng.integers(2, 5))
        sizes = [int(round(math.exp(rng.uniform(math.log(3), math.log(200))))) for _ in range(k)]
        shifts = list(rng.normal(0.0, 0.4, k))
        mode = ("cont", "round", "coarse")[r % 3]
        if mode == "cont":
            groups = continuous(rng, sizes, shifts)
        elif mode == "round":
            groups = rounded(rng, sizes, shifts, scale=3.0)
        else:
            groups = rounded(rng, sizes, shifts, scale=0.8)
        add(f"rand_{r:02}_{mode}_" + "_".join(map(str, sizes)), groups)

    return cases


def py_float(v):
    v = float(v)
    if not math.isfinite(v):
        raise ValueError(f"non-finite value {v!r} in a reference vector")
    return v


def main():
    rng = np.random.default_rng(SEED)
    out_cases = []
    for name, groups in build_cases(rng):
        kw = stats.kruskal(*groups)
        pairs = []
        for i in range(len(groups)):
            for j in range(i + 1, len(groups)):
                x, y = groups[i], groups[j]
                if np.all(np.concatenate([x, y]) == x[0]):
                    continue  # all identical: muster returns an error here
                r = stats.mannwhitneyu(x, y, alternative="two-sided", method="asymptotic", use_continuity=True)
                pair = {"i": i, "j": j, "statistic": py_float(r.statistic), "pvalue": py_float(r.pvalue)}
                for alt in ("less", "greater"):
                    a = stats.mannwhitneyu(x, y, alternative=alt, method="asymptotic", use_continuity=True)
                    pair[alt] = {"statistic": py_float(a.statistic), "pvalue": py_float(a.pvalue)}
                pairs.append(pair)
        out_cases.append(
            {
                "name": name,
                "groups": [[py_float(v) for v in g] for g in groups],
                "kruskal": {"statistic": py_float(kw.statistic), "pvalue": py_float(kw.pvalue)},
                "mannwhitneyu": pairs,
            }
        )
    doc = {
        "generator": "scripts/gen_stats_vectors.py",
        "seed": SEED,
        "scipy_version": scipy.__version__,
        "numpy_version": np.__version__,
        "mannwhitneyu_options": {"alternative": "two-sided", "method": "asymptotic", "use_continuity": True},
        "cases": out_cases,
    }
    OUT.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(doc, separators=(",", ":"))
    OUT.write_text(text + "\n")
    n_mwu = sum(len(c["mannwhitneyu"]) for c in out_cases)
    print(f"wrote {OUT}: {len(out_cases)} cases ({len(out_cases)} kruskal, {n_mwu} mannwhitneyu), {len(text)} bytes")


if __name__ == "__main__":
    main()
