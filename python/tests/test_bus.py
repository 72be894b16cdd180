"""muster.bus against real learner and allocator processes (`muster serve`) over zenoh
on loopback: submit (acknowledged, exactly once), model, allocate (agreeing with the
in-process allocation under the same model), watch, alive, and the services' errors."""

import asyncio
import os
import random
import socket
import subprocess
import threading
import time

import numpy as np
import pytest

import muster

if os.environ.get("CI"):
    import zenoh  # noqa: F401  (CI installs it: the test must not skip there)
else:
    pytest.importorskip("zenoh")

from muster.bus import AsyncClient, Client  # noqa: E402

from test_muster import muster_binary  # noqa: E402


def free_endpoint():
    """A free loopback port below the ephemeral range (as zenoh_link::free_port)."""
    for _ in range(1000):
        port = random.randint(10000, 32000)
        with socket.socket() as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                continue
        return f"tcp/127.0.0.1:{port}"
    raise RuntimeError("no free port")


@pytest.fixture
def services():
    """A learner and an allocator (`muster serve`) on loopback: (fleet name, endpoints)."""
    binary = muster_binary()
    name = f"py-{os.getpid()}"
    learner_at, allocator_at = free_endpoint(), free_endpoint()
    env = dict(os.environ, MUSTER_LOG="warn")
    common = ["--fleet", name, "--no-multicast-scouting", "--no-ipc"]
    procs = [
        subprocess.Popen([binary, "serve", "learner", *common, "-l", learner_at], env=env),
        subprocess.Popen([binary, "serve", "allocator", *common, "-e", learner_at, "-l", allocator_at], env=env),
    ]
    try:
        yield name, [learner_at, allocator_at]
    finally:
        for p in procs:
            p.terminate()
        for p in procs:
            p.wait(timeout=10)


@pytest.fixture
def fleet(services):
    name, endpoints = services
    with Client(connect=endpoints, fleet=name) as c:
        c.wait_for("learner")
        c.wait_for("allocator")
        yield c


TEAM = np.array([[10.0, 5.0, 20.0], [5.0, 20.0, 10.0], [20.0, 10.0, 5.0]])


def demos(n, seed):
    rng = np.random.default_rng(seed)
    return [{"q": TEAM * rng.uniform(0.8, 1.2, size=(3, 3)), "x": rng.integers(0, 6, size=(3, 3)),
             "available": [15, 15, 15]} for _ in range(n)]


def test_submit_model_allocate_watch_alive(fleet):
    seen = []
    stop = fleet.watch(lambda m: seen.append(m.version))
    with pytest.raises(muster.NoModelError):
        fleet.model()
    ack = fleet.submit(demos(30, 1), producer="py", seq=1)
    assert (ack["accepted"], ack["demonstrations"], ack["duplicate"]) == (30, 30, False)
    again = fleet.submit(demos(30, 1), producer="py", seq=1)
    assert again["duplicate"] and again["accepted"] == 0
    bad = fleet.submit([{"q": [[-1.0, 0.0, 0.0]], "x": [[1], [1], [1]]}] + demos(2, 2), producer="py", seq=2)
    assert bad["accepted"] == 2 and len(bad["rejected"]) == 1
    model = fleet.model()
    assert (model.n, model.version) == (32, ack["version"] + 1)
    # The allocator serves that model: the same team as the in-process allocation with it.
    deadline = time.monotonic() + 20
    while True:
        served = fleet.allocate(TEAM, [15, 15, 15])
        if served.model_version == model.version or time.monotonic() > deadline:
            break
        time.sleep(0.05)
    assert served.model_version == model.version
    assert served.served_by and served.served_by.startswith("allocator")
    local = model.allocate(TEAM, [15, 15, 15])
    np.testing.assert_array_equal(served.x, local.x)
    assert served.objective == pytest.approx(local.objective, rel=1e-9)
    assert served.optimal
    # Errors of the services arrive as the exception of their kind.
    with pytest.raises(muster.DimensionMismatchError):
        fleet.allocate([[1.0, 2.0]], [3])
    with pytest.raises(muster.InfeasibleError):
        fleet.allocate(TEAM, [1, 1, 1], task_size=[[2, 2]] * 3)
    # Watching saw the versions in order; the services are alive.
    time.sleep(0.3)
    stop()
    assert seen and seen == sorted(seen) and seen[-1] == model.version
    assert fleet.alive("allocator") and fleet.alive("learner")
    assert any(a.startswith("learner/") for a in fleet.alive())


def test_the_model_s_confidence_and_suggestions(fleet):
    """The learner's bootstrap: the model's document with its confidence, and a pool of
    teams ranked by the disagreement of its models."""
    rng = np.random.default_rng(9)
    pool = [(TEAM * rng.uniform(0.5, 1.5, size=(3, 3)), [15, 15, 15]) for _ in range(6)]
    with pytest.raises(muster.NoModelError):
        fleet.suggest(pool)
    ack = fleet.submit(demos(25, 4))
    plain = fleet.model()
    assert plain.confidence is None
    m = fleet.model(confidence=True)
    assert m.version == ack["version"] and m.confidence is not None
    assert m.confidence.weights_lo.shape == (3, 3) and m.confidence.order_probability.shape == (3,)
    assert np.all(m.confidence.weights_lo <= m.confidence.weights_hi)
    r = fleet.suggest(pool, models=10, top=4)
    assert len(r["suggestions"]) == 4 and r["demonstrations"] == 25
    d = [s["disagreement"] for s in r["suggestions"]]
    assert d == sorted(d, reverse=True) and all(0 <= v < 1 for v in d)
    with pytest.raises(muster.InvalidInputError):
        fleet.suggest([([[-1.0, 1.0, 1.0]], [1])])


def test_two_threads_share_a_client(fleet):
    fleet.submit(demos(20, 3))
    results = []

    def run():
        results.append([fleet.allocate(TEAM, [15, 15, 15], y_star=np.full((3, 3), 100.0),
                                       weights=np.ones((3, 3))).x.tolist() for _ in range(20)])

    threads = [threading.Thread(target=run) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(results) == 2 and all(r == results[0] for r in results)
    assert all(x == results[0][0] for x in results[0])


def test_a_profile_s_password_is_read_from_the_file_it_names(tmp_path):
    """The secure profiles hold no password but "file:certs/USER.password" (which `muster
    certs` writes): it is read from there, or from the file given; a missing or malformed
    file is a clear error."""
    import json

    import zenoh

    from muster.bus import _fill_password

    certs = tmp_path / "certs"
    certs.mkdir()
    (certs / "client.password").write_text("Abcdefghijklmnop0123456789XYZabc\n")

    def conf():
        return zenoh.Config.from_json5(json.dumps({
            "mode": "client",
            "transport": {
                "link": {"tls": {"connect_certificate": str(certs / "client.pem")}},
                "auth": {"usrpwd": {"user": "client",
                                    "password": f"file:{certs / 'client.password'}"}},
            },
        }))

    c = conf()
    _fill_password(c, None)
    assert json.loads(c.get_json("transport/auth/usrpwd/password")) == \
        "Abcdefghijklmnop0123456789XYZabc"
    given = tmp_path / "given"
    given.write_text("0123456789abcdefghij\n")
    c = conf()
    _fill_password(c, str(given))
    assert json.loads(c.get_json("transport/auth/usrpwd/password")) == "0123456789abcdefghij"
    (certs / "client.password").write_text("short\n")
    with pytest.raises(muster.InvalidInputError, match="client.password"):
        _fill_password(conf(), None)
    (certs / "client.password").unlink()
    with pytest.raises(muster.InvalidInputError, match="muster certs writes it"):
        _fill_password(conf(), None)


def test_the_async_client_does_what_the_blocking_one_does(services):
    """AsyncClient against the same real services: submit (acknowledged, exactly once),
    model, allocate (many at once on one event loop), the services' errors, a timeout
    that comes back as an error, alive, and watch as an async iterator that ends when
    closed."""
    name, endpoints = services

    async def main():
        async with AsyncClient(connect=endpoints, fleet=name) as fleet:
            await fleet.wait_for("learner")
            await fleet.wait_for("allocator")
            updates = fleet.watch()
            with pytest.raises(muster.NoModelError):
                await fleet.model()
            ack = await fleet.submit(demos(30, 4), producer="aio", seq=1)
            assert (ack["accepted"], ack["demonstrations"], ack["duplicate"]) == (30, 30, False)
            again = await fleet.submit(demos(30, 4), producer="aio", seq=1)
            assert again["duplicate"] and again["accepted"] == 0
            model = await fleet.model()
            assert model.n == 30
            first = await asyncio.wait_for(updates.__anext__(), 10)
            assert 1 <= first.version <= model.version
            deadline = time.monotonic() + 20
            while True:
                served = await fleet.allocate(TEAM, [15, 15, 15])
                if served.model_version == model.version or time.monotonic() > deadline:
                    break
                await asyncio.sleep(0.05)
            assert served.model_version == model.version
            assert served.served_by and served.served_by.startswith("allocator")
            np.testing.assert_array_equal(served.x, model.allocate(TEAM, [15, 15, 15]).x)
            # Twenty requests in flight at once on one loop: one answer each, all alike.
            many = await asyncio.gather(*[fleet.allocate(TEAM, [15, 15, 15]) for _ in range(20)])
            assert len(many) == 20 and all((m.x == served.x).all() for m in many)
            with pytest.raises(muster.DimensionMismatchError):
                await fleet.allocate([[1.0, 2.0]], [3])
            assert await fleet.alive("allocator") and await fleet.alive("learner")
            await fleet.publish(demos(3, 5))
            deadline = time.monotonic() + 10
            while (await fleet.model()).n < 33 and time.monotonic() < deadline:
                await asyncio.sleep(0.05)
            assert (await fleet.model()).n == 33
            updates.close()
            rest = [m.version async for m in updates]
            assert rest == sorted(rest)
        # A fleet nobody serves: the query ends with zenoh's timeout, as an error.
        async with AsyncClient(connect=endpoints, fleet=name + "-nobody") as empty:
            t = time.monotonic()
            with pytest.raises(muster.TimeoutError):
                await empty.allocate(TEAM, [15, 15, 15], timeout=0.5)
            assert time.monotonic() - t < 5
        with pytest.raises(muster.InvalidInputError, match="not open"):
            await AsyncClient(connect=endpoints, fleet=name).model()

    asyncio.run(asyncio.wait_for(main(), 90))
