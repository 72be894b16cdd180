"""The Python package against hand-computed values, the Rust CLI on the same requests,
the wire's error kinds, and the GIL released while solving."""

import json
import os
import pathlib
import subprocess
import threading
import time

import numpy as np
import pytest

import muster

REPO = pathlib.Path(__file__).resolve().parents[2]

# Two demonstrations of 1 task, 1 species, 2 traits: Y1 = 2 * [1, 2] = [2, 4] and
# Y2 = 1 * [3, 2] = [3, 2].
DEMOS = [{"q": [[1.0, 2.0]], "x": [[2]]}, {"q": [[3.0, 2.0]], "x": [[1]]}]


def test_learn_against_hand_computed_values():
    m = muster.learn(DEMOS)
    assert (m.n, m.version, m.formula, m.kind) == (2, 1, "scaled", "cv_formula")
    np.testing.assert_allclose(m.y_star, [[2.5, 3.0]])
    # Population sigma over the mean: trait 0 of Y is 2, 3 (0.5 / 2.5), trait 1 is 4, 2
    # (1 / 3); Q rows stacked: trait 0 is 1, 3 (1 / 2), trait 1 is 2, 2 (0).
    np.testing.assert_allclose(m.cv_obs, [[0.2, 1 / 3]])
    np.testing.assert_allclose(m.cv_div, [0.5, 0.0])
    # Scaled formula: CVs over their maximum, [0.6, 1] and [1, 0]; W = d/2 cos(2 o) + 0.5,
    # rows normalised.
    w = np.array([0.5 * np.cos(1.2) + 0.5, 0.5])
    np.testing.assert_allclose(m.weights, [w / w.sum()])
    # The paper's formula: raw CVs clipped to [0, 1], beta = 0.5, no normalisation.
    p = muster.learn(DEMOS, formula="paper")
    np.testing.assert_allclose(
        p.weights, [[0.5 / 2 * np.cos(2 * 0.2 + 0.5) + 0.5, 0.5]]
    )


def test_every_input_form_learns_the_same(tmp_path):
    path = tmp_path / "demos.jsonl"
    path.write_text("".join(json.dumps(d) + "\n" for d in DEMOS))
    by_path = muster.learn(path)
    by_pairs = muster.learn([(np.array(d["q"]), np.array(d["x"])) for d in DEMOS])
    by_arrays = muster.learn((np.array([d["q"] for d in DEMOS]), np.array([d["x"] for d in DEMOS])))
    acc_a, acc_b = muster.Accumulator(), muster.Accumulator()
    acc_a.add(DEMOS[0]["q"], DEMOS[0]["x"])
    acc_b.add(DEMOS[1]["q"], DEMOS[1]["x"])
    acc_a.merge(acc_b)
    merged = acc_a.model()
    ref = muster.learn(DEMOS)
    for m in (by_path, by_pairs, by_arrays, merged):
        assert m.n == 2
        np.testing.assert_allclose(m.weights, ref.weights, rtol=1e-12)
        np.testing.assert_allclose(m.y_star, ref.y_star, rtol=1e-12)
    back = muster.Model.from_json(ref.to_json())
    np.testing.assert_array_equal(back.weights, ref.weights)
    (tmp_path / "model.json").write_text(ref.to_json())
    assert muster.load_model(tmp_path / "model.json").n == 2


def muster_binary():
    """The Rust CLI: $MUSTER_BIN (CI sets it), else the workspace's debug build."""
    b = os.environ.get("MUSTER_BIN")
    if b:
        assert pathlib.Path(b).is_file(), f"MUSTER_BIN={b} does not exist"
        return b
    for cand in (REPO / "target" / "debug" / "muster", REPO / "target" / "release" / "muster"):
        if cand.is_file():
            return str(cand)
    pytest.skip("no muster binary: build the workspace or set MUSTER_BIN")


def test_allocate_agrees_with_the_rust_cli(tmp_path):
    rng = np.random.default_rng(3)
    demos = []
    for _ in range(40):
        q = rng.uniform(0, 10, size=(3, 3))
        x = rng.integers(0, 4, size=(2, 3))
        demos.append({"q": q.tolist(), "x": x.tolist()})
    model = muster.learn(demos)
    (tmp_path / "model.json").write_text(model.to_json())
    binary = muster_binary()
    for seed in range(5):
        q = np.random.default_rng(100 + seed).uniform(0, 10, size=(3, 3))
        available = [3, 4, 2]
        for objective in ("squared", "task_norms"):
            ours = model.allocate(q, available, objective=objective)
            req = {"q": q.tolist(), "available": available, "objective": objective}
            (tmp_path / "req.json").write_text(json.dumps(req))
            out = subprocess.run(
                [binary, "allocate", "--model", str(tmp_path / "model.json"), str(tmp_path / "req.json")],
                capture_output=True, text=True, check=True,
            )
            theirs = json.loads(out.stdout)
            assert ours.optimal and theirs["optimal"]
            assert ours.model_version == theirs["model_version"] == 1
            assert ours.objective == pytest.approx(theirs["objective"], rel=1e-9, abs=1e-12)
            np.testing.assert_array_equal(ours.x, np.array(theirs["x"]))
            assert ours.x.shape == (2, 3) and ours.x.dtype == np.int64


def test_a_model_with_its_confidence_from_the_rust_cli(tmp_path):
    """`muster learn` writes muster.model/4 with the bootstrap's intervals; the package
    reads them as arrays, and a model learned here (no confidence) has none."""
    rng = np.random.default_rng(5)
    lines = []
    for _ in range(60):
        q = rng.uniform(1, 10, size=(3, 3))
        x = rng.integers(0, 4, size=(2, 3))
        lines.append(json.dumps({"q": q.tolist(), "x": x.tolist()}) + "\n")
    (tmp_path / "demos.jsonl").write_text("".join(lines))
    out = subprocess.run(
        [muster_binary(), "learn", str(tmp_path / "demos.jsonl"), "--confidence", "100"],
        capture_output=True, text=True, check=True,
    )
    m = muster.Model.from_json(out.stdout)
    c = m.confidence
    assert c is not None and c.method == "poisson_bootstrap"
    assert c.level == 0.9 and 2 <= c.replicates <= 100
    assert c.weights_lo.shape == c.weights_hi.shape == m.weights.shape == (2, 3)
    assert np.all(c.weights_lo <= c.weights_hi)
    assert np.all(c.y_star_lo <= c.y_star_hi)
    assert c.order_probability.shape == (2,)
    assert np.all((0 <= c.order_probability) & (c.order_probability <= 1))
    assert json.loads(m.to_json())["format"] == "muster.model/4"
    assert muster.learn(DEMOS).confidence is None
    assert json.loads(muster.learn(DEMOS).to_json())["format"] == "muster.model/3"


def test_errors_carry_the_wire_kinds():
    m = muster.learn(DEMOS)
    with pytest.raises(muster.InvalidInputError) as e:
        muster.learn([{"q": [[-1.0, 2.0]], "x": [[1]]}])
    assert e.value.kind == "invalid_input" and "negative" in str(e.value)
    with pytest.raises(muster.DimensionMismatchError) as e:
        m.allocate([[1.0, 2.0, 3.0]], [2])
    assert e.value.kind == "dimension_mismatch"
    with pytest.raises(muster.InfeasibleError) as e:
        m.allocate([[1.0, 2.0]], [1], task_size=[[2, 3]])
    assert e.value.kind == "infeasible"
    with pytest.raises(muster.NoModelError) as e:
        muster.allocate([[1.0, 2.0]], [2])
    assert e.value.kind == "no_model"
    with pytest.raises(muster.InvalidInputError):
        m.allocate([[1.0, 2.0]], [2], method="best")
    assert issubclass(muster.NoModelError, muster.MusterError)


def ticks_while(solve):
    """Run ``solve`` in a thread while this one records a tick every millisecond (it can
    only while the solver does not hold the GIL): the solve's span (start, end, result)
    and the ticks."""
    span = {}

    def run():
        span["start"] = time.monotonic()
        span["result"] = solve()
        span["end"] = time.monotonic()

    t = threading.Thread(target=run)
    ticks = []
    t.start()
    while t.is_alive():
        ticks.append(time.monotonic())
        time.sleep(0.001)
    t.join()
    return span, ticks


def test_the_gil_is_released_while_solving():
    # A large problem that runs to its time limit; while it solves in one thread, Python
    # code runs in the other (it could not while the solver held the GIL). At 20 tasks
    # and 200 species the search ended on its own after about 0.29 s on the 2-core CI
    # machine, under the 0.3 s this test needs; at 30 and 300 it is the time limit that
    # ends it (about 0.43 s).
    rng = np.random.default_rng(7)
    m_n, s_n, u_n = 30, 300, 30
    q = rng.uniform(0, 10, size=(s_n, u_n))
    y = rng.uniform(50, 100, size=(m_n, u_n))
    w = rng.uniform(0.1, 1, size=(m_n, u_n))
    span, ticks = ticks_while(lambda: muster.allocate(q, [3] * s_n, y_star=y, weights=w, time_limit_ms=600))
    assert span["end"] - span["start"] > 0.3, "the solve ended too early to tell"
    inside = [x for x in ticks if span["start"] + 0.1 < x < span["end"] - 0.1]
    assert len(inside) > 10, f"only {len(inside)} ticks while solving: the GIL was held"
    assert span["result"].x.shape == (m_n, s_n)


def test_two_threads_solve_at_once_with_the_same_answers():
    m = muster.learn(DEMOS)
    q = [[1.0, 2.0], [2.0, 1.0]]
    alone = m.allocate(q, [4, 4])
    results = [None, None]

    def run(i):
        results[i] = [m.allocate(q, [4, 4]) for _ in range(50)]

    threads = [threading.Thread(target=run, args=(i,)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for rs in results:
        for r in rs:
            np.testing.assert_array_equal(r.x, alone.x)
            assert r.objective == alone.objective


def test_the_benchmark_runs(capsys):
    from muster import bench

    bench.main(["-n", "12"])
    out = capsys.readouterr().out.splitlines()
    assert len(out) == 16 and all("calls/s" in line for line in out)
    assert sum("Python overhead median" in line for line in out) == 8
    assert sum("teams in one call" in line for line in out) == 8


def test_the_fifa_example_places_most_players(monkeypatch, capsys):
    # examples/python/fifa.py on the shared FIFA 20 file, small: it reproduces the study's
    # order of magnitude (about 7.5 of 11 players at their real position; placing them at
    # random would put 37/121 = 31 % there).
    # The shared data set beside the repository, as the Rust FIFA tests find it (and skip
    # without it, like them), or $MUSTER_FIFA_PLAYERS.
    players = pathlib.Path(
        os.environ.get("MUSTER_FIFA_PLAYERS", REPO.parent / "shared" / "data" / "fifa20" / "players_20.csv")
    )
    if not players.is_file():
        pytest.skip(f"{players} not found")
    import importlib.util

    spec = importlib.util.spec_from_file_location("fifa", REPO / "examples" / "python" / "fifa.py")
    fifa = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(fifa)
    monkeypatch.setattr("sys.argv", ["fifa.py", "--players", str(players), "--train", "200", "--test", "20"])
    scores = fifa.main()
    assert "4104 players" in capsys.readouterr().out
    assert scores["preference"] > 0.5 and scores["no_preference"] > 0.5, scores


def test_arrays_are_read_in_place_and_other_inputs_copied():
    # The same team as float64 C-order (read in place), Fortran order, a strided view and
    # nested lists (each copied once): the same answer; float32 is converted.
    rng = np.random.default_rng(11)
    m = muster.learn([{"q": rng.uniform(0, 10, size=(3, 3)), "x": rng.integers(0, 4, size=(2, 3))}
                      for _ in range(30)])
    q = rng.uniform(0, 10, size=(3, 3))
    ref = m.allocate(q, [3, 4, 2])
    wide = np.zeros((3, 6))
    wide[:, ::2] = q
    for form in (np.asfortranarray(q), wide[:, ::2], q.tolist()):
        r = m.allocate(form, [3, 4, 2])
        np.testing.assert_array_equal(r.x, ref.x)
        assert r.objective == ref.objective
    assert m.allocate(q.astype(np.float32), np.array([3, 4, 2])).x.shape == (2, 3)
    # The model's matrices are arrays; undefined CVs are NaN.
    assert isinstance(m.weights, np.ndarray) and m.weights.dtype == np.float64 and m.weights.shape == (2, 3)
    flat = muster.learn([{"q": [[1.0, 0.0]], "x": [[1]]}, {"q": [[2.0, 0.0]], "x": [[1]]}])
    assert np.isnan(flat.cv_obs[0, 1]) and np.isnan(flat.cv_div[1]) and flat.cv_div[0] > 0
    # What cannot be read is refused with the package's errors, naming the argument.
    with pytest.raises(muster.InvalidInputError, match="q must be 2-d"):
        m.allocate(q[0], [3, 4, 2])
    with pytest.raises(muster.InvalidInputError, match="q: not an array of numbers"):
        m.allocate([[1.0, 2.0, 3.0], [1.0]], [3, 4])
    with pytest.raises(muster.InvalidInputError):
        m.allocate(q, [3, -4, 2])
    with pytest.raises(muster.InvalidInputError):
        m.allocate(q, ["three", 4, 2])
    nan = q.copy()
    nan[1, 1] = np.nan
    with pytest.raises(muster.InvalidInputError):
        m.allocate(nan, [3, 4, 2])
    with pytest.raises(muster.DimensionMismatchError):
        m.allocate(q, [3, 4])


def test_a_batch_of_demonstrations_is_checked_whole():
    qs = np.array([d["q"] for d in DEMOS])
    xs = np.array([d["x"] for d in DEMOS])
    acc = muster.Accumulator()
    acc.add_batch(qs, xs)
    assert acc.n == 2
    bad = xs.copy()
    bad[1, 0, 0] = -1
    with pytest.raises(muster.InvalidInputError, match=r"xs\[1\]"):
        acc.add_batch(qs, bad)
    nan = qs.copy()
    nan[1, 0, 0] = np.nan
    with pytest.raises(muster.InvalidInputError, match="item 1"):
        acc.add_batch(nan, xs)
    with pytest.raises(muster.InvalidInputError, match="non-negative integers"):
        acc.add_batch(qs, xs + 0.5)
    assert acc.n == 2, "nothing of a refused batch is added"
    np.testing.assert_allclose(acc.model().weights, muster.learn(DEMOS).weights, rtol=1e-12)


def test_allocate_many_gives_what_allocate_gives_for_each_team():
    rng = np.random.default_rng(12)
    m = muster.learn([{"q": rng.uniform(0, 10, size=(3, 3)), "x": rng.integers(0, 4, size=(2, 3))}
                      for _ in range(30)])
    qs = rng.uniform(0, 10, size=(40, 3, 3))
    one_by_one = [m.allocate(q, [3, 4, 2]) for q in qs]
    for threads in (1, 2, 0):
        for form in (qs, list(qs)):
            many = m.allocate_many(form, [3, 4, 2], threads=threads)
            assert len(many) == 40
            for a, b in zip(many, one_by_one):
                np.testing.assert_array_equal(a.x, b.x)
                assert (a.objective, a.optimal, a.model_version) == (b.objective, b.optimal, b.model_version)
    # Teams of different sizes, each with its availability.
    teams = [rng.uniform(0, 10, size=(s, 3)) for s in (1, 2, 5)]
    avail = [[4], [2, 2], [1, 1, 1, 1, 1]]
    many = m.allocate_many(teams, avail, objective="task_norms")
    for a, q, av in zip(many, teams, avail):
        np.testing.assert_array_equal(a.x, m.allocate(q, av, objective="task_norms").x)
        assert a.x.shape == (2, len(av))
    # The first team that fails raises its kind, naming it.
    bad = qs.copy()
    bad[7, 0, 0] = -1.0
    with pytest.raises(muster.InvalidInputError, match="team 7:"):
        m.allocate_many(bad, [3, 4, 2])
    with pytest.raises(muster.InfeasibleError, match="team 0:"):
        m.allocate_many(qs[:3], [1, 1, 1], task_size=[[3, 3], [3, 3]])
    with pytest.raises(muster.DimensionMismatchError):
        m.allocate_many(qs[:3], [[3, 4, 2]] * 2)
    with pytest.raises(muster.InvalidInputError, match="threads"):
        m.allocate_many(qs[:3], [3, 4, 2], threads=-1)
    assert m.allocate_many(qs[:0], [3, 4, 2]) == []


def test_allocate_many_releases_the_gil_for_the_whole_batch():
    rng = np.random.default_rng(13)
    m_n, s_n, u_n = 30, 300, 30
    qs = rng.uniform(0, 10, size=(2, s_n, u_n))
    y = rng.uniform(50, 100, size=(m_n, u_n))
    w = rng.uniform(0.1, 1, size=(m_n, u_n))
    span, ticks = ticks_while(
        lambda: muster.allocate_many(qs, [3] * s_n, y_star=y, weights=w, time_limit_ms=400, threads=1))
    assert span["end"] - span["start"] > 0.5, "the batch ended too early to tell"
    inside = [x for x in ticks if span["start"] + 0.1 < x < span["end"] - 0.1]
    assert len(inside) > 20, f"only {len(inside)} ticks while solving: the GIL was held"
    assert [a.x.shape for a in span["result"]] == [(m_n, s_n)] * 2
