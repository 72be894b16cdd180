#!/usr/bin/env python3
"""A stock rclpy client of `muster ros2` (docs/ros2.md).

Needs rclpy and the muster_interfaces package generated for Python (ros2/scripts/
rclpy-env.sh makes both in a virtual environment). Every subcommand prints JSON lines on
stdout, so scripts and tests can read what it did:

    muster_client.py allocate REQUEST.json [--repeat N] [--concurrent]
    ... every subcommand also takes --prefix /muster (the node) and --timeout SECONDS
    muster_client.py submit DEMOS.jsonl --producer ID [--first-seq K] [--batch B] [--seqs 3,5]
    muster_client.py stream DEMOS.jsonl [--rate HZ]
    muster_client.py watch-model [--count N] [--timeout S] [--save MODEL.json]
    muster_client.py status [--count N] [--role ROLE]

REQUEST.json is muster's own allocation request (`muster allocate` reads the same file),
DEMOS.jsonl its demonstrations (`muster simulate` writes them): this client turns their
rows into the row-major arrays of muster_interfaces.
"""

import argparse
import json
import sys
import time

import rclpy
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from muster_interfaces.msg import Demonstration, Model, StatusReport
from muster_interfaces.srv import Allocate, SubmitDemonstrations


def flat(rows):
    return [v for row in rows for v in row]


def number(v):
    """JSON has no NaN; muster's files may say "NaN" to test refusals."""
    return float("nan") if v == "NaN" else float(v)


def allocate_request(doc):
    """muster's allocation request (JSON object) as an Allocate.Request."""
    req = Allocate.Request()
    q = doc["q"]
    req.team.species = len(q)
    req.team.traits = len(q[0]) if q else 0
    req.team.q = [number(v) for v in flat(q)]
    req.team.available = [int(a) for a in doc["available"]]
    req.assign_all = bool(doc.get("assign_all", False))
    req.task_size = [int(v) for v in flat(doc.get("task_size") or [])]
    req.top_k = int(doc.get("top_k") or 0)
    req.method = doc.get("method") or ""
    req.formula = doc.get("formula") or ""
    req.objective = doc.get("objective") or ""
    req.heuristic = doc.get("exact") is False
    req.time_limit_ms = int(doc.get("time_limit_ms") or 0)
    for name in ("y_star", "weights"):
        if doc.get(name):
            req.tasks = len(doc[name])
            setattr(req, name, [number(v) for v in flat(doc[name])])
    if "traits" in doc:  # a deliberately wrong dimension, for tests of refusals
        req.team.traits = int(doc["traits"])
    return req


def response_json(resp, seconds):
    out = {
        "ok": resp.ok,
        "error_kind": resp.error_kind,
        "error_message": resp.error_message,
        "round_trip_us": round(seconds * 1e6),
    }
    if resp.ok:
        x = list(resp.x)
        s = resp.species
        out.update(
            x=[x[m * s:(m + 1) * s] for m in range(resp.tasks)],
            objective=resp.objective,
            lower_bound=resp.lower_bound,
            optimal=resp.optimal,
            gap=resp.gap,
            model_version=resp.model_version if resp.has_model_version else None,
            traits_used=list(resp.traits_used),
            served_by=resp.served_by,
            solve_micros=resp.solve_micros,
        )
    return out


def demonstration(doc):
    d = Demonstration()
    x, q = doc["x"], doc["q"]
    d.tasks, d.species = len(x), len(q)
    d.traits = len(q[0]) if q else 0
    d.x = [int(v) for v in flat(x)]
    d.q = [number(v) for v in flat(q)]
    d.available = [int(a) for a in doc.get("available") or []]
    return d


def read_demos(path):
    with open(path) as f:
        return [demonstration(json.loads(line)) for line in f if line.strip()]


def service(node, kind, name, timeout):
    # rclpy's default service QoS keeps the last 10 responses: a client with more calls
    # in flight than that would lose the responses that arrive while it is busy.
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    client = node.create_client(kind, name, qos_profile=qos)
    if not client.wait_for_service(timeout_sec=timeout):
        raise SystemExit(f"no service {name} within {timeout} s")
    return client


def call(node, client, req, timeout):
    start = time.perf_counter()
    fut = client.call_async(req)
    rclpy.spin_until_future_complete(node, fut, timeout_sec=timeout)
    if not fut.done():
        raise SystemExit(f"no response within {timeout} s")
    return fut.result(), time.perf_counter() - start


def emit(obj):
    print(json.dumps(obj), flush=True)


def cmd_allocate(node, a):
    with open(a.request) as f:
        req = allocate_request(json.load(f))
    client = service(node, Allocate, f"{a.prefix}/allocate", a.timeout)
    if a.concurrent:
        # Every call in flight at once: the node answers each on its own.
        start = time.perf_counter()
        futs = [client.call_async(req) for _ in range(a.repeat)]
        deadline = time.monotonic() + a.timeout
        while not all(f.done() for f in futs) and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
        if not all(f.done() for f in futs):
            raise SystemExit(f"{sum(not f.done() for f in futs)} calls unanswered")
        total = time.perf_counter() - start
        for f in futs:
            emit(response_json(f.result(), total))
        return
    for _ in range(a.repeat):
        resp, seconds = call(node, client, req, a.timeout)
        emit(response_json(resp, seconds))


def cmd_submit(node, a):
    demos = read_demos(a.demos)
    client = service(node, SubmitDemonstrations, f"{a.prefix}/submit_demonstrations", a.timeout)
    batches = [demos[i:i + a.batch] for i in range(0, len(demos), a.batch)]
    seqs = [int(s) for s in a.seqs.split(",")] if a.seqs else None
    for i, batch in enumerate(batches):
        seq = a.first_seq + i
        if seqs is not None and seq not in seqs:
            continue
        req = SubmitDemonstrations.Request()
        req.producer, req.seq, req.demonstrations = a.producer, seq, batch
        resp, seconds = call(node, client, req, a.timeout)
        emit({
            "seq": seq,
            "ok": resp.ok,
            "error_kind": resp.error_kind,
            "error_message": resp.error_message,
            "accepted": resp.accepted,
            "rejected": list(resp.rejected),
            "version": resp.version,
            "demonstrations": resp.demonstrations,
            "duplicate": resp.duplicate,
            "round_trip_us": round(seconds * 1e6),
        })


def cmd_stream(node, a):
    demos = read_demos(a.demos)
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)
    pub = node.create_publisher(Demonstration, f"{a.prefix}/demonstrations", qos)
    deadline = time.monotonic() + a.timeout
    while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    # Seeing the subscription does not mean it sees us yet: best-effort samples sent
    # before both ends have matched are lost, so give discovery a moment.
    settle = time.monotonic() + 1.0
    while time.monotonic() < settle:
        rclpy.spin_once(node, timeout_sec=0.05)
    for d in demos:
        pub.publish(d)
        if a.rate > 0:
            time.sleep(1.0 / a.rate)
    emit({"published": len(demos)})


def model_qos():
    # What the node publishes with: a late subscriber gets the current model at once.
    return QoSProfile(
        depth=1,
        history=HistoryPolicy.KEEP_LAST,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )


def cmd_watch_model(node, a):
    got = []
    start = time.perf_counter()

    def on_model(m):
        if m.version > a.above:
            got.append(m)
        emit({
            "version": m.version,
            "demonstrations": m.demonstrations,
            "kind": m.kind,
            "formula": m.formula,
            "tasks": m.tasks,
            "traits": m.traits,
            "weights": list(m.weights),
            "learner": m.learner,
            "after_ms": round((time.perf_counter() - start) * 1e3),
        })
        if a.save:
            with open(a.save, "w") as f:
                f.write(m.document_json)

    node.create_subscription(Model, f"{a.prefix}/model", on_model, model_qos())
    deadline = time.monotonic() + a.timeout
    while len(got) < a.count and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    if len(got) < a.count:
        raise SystemExit(f"{len(got)} of {a.count} models within {a.timeout} s")
    # Whatever else comes within --settle seconds (a late subscriber may get the version
    # before the current one first: docs/ros2.md, "Model").
    settle = time.monotonic() + a.settle
    while time.monotonic() < settle:
        rclpy.spin_once(node, timeout_sec=0.05)


def cmd_status(node, a):
    got = []

    def on_status(s):
        if a.role and s.role != a.role:
            return
        got.append(s)
        emit({"role": s.role, "id": s.id, "seq": s.seq, "model_version": s.model_version,
              "report": json.loads(s.report_json)})

    qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
    node.create_subscription(StatusReport, f"{a.prefix}/status", on_status, qos)
    deadline = time.monotonic() + a.timeout
    while len(got) < a.count and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    if len(got) < a.count:
        raise SystemExit(f"{len(got)} of {a.count} status reports within {a.timeout} s")


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--prefix", default="/muster", help="the node's namespace and name")
    common.add_argument("--timeout", type=float, default=30.0, help="seconds to wait")
    sub = p.add_subparsers(dest="cmd", required=True)
    add = lambda name, help: sub.add_parser(name, help=help, parents=[common])  # noqa: E731
    s = add("allocate", "allocate a team (muster's request JSON)")
    s.add_argument("request")
    s.add_argument("--repeat", type=int, default=1)
    s.add_argument("--concurrent", action="store_true", help="all calls in flight at once")
    s = add("submit", "submit demonstrations, acknowledged")
    s.add_argument("demos")
    s.add_argument("--producer", default="")
    s.add_argument("--first-seq", type=int, default=1)
    s.add_argument("--batch", type=int, default=100)
    s.add_argument("--seqs", help="only these sequence numbers (comma-separated)")
    s = add("stream", "publish demonstrations, best effort")
    s.add_argument("demos")
    s.add_argument("--rate", type=float, default=0, help="per second (0: as fast as possible)")
    s = add("watch-model", "print models as they come")
    s.add_argument("--count", type=int, default=1)
    s.add_argument("--save", help="write the last model's document here")
    s.add_argument("--above", type=int, default=-1,
                   help="count only versions above this one (all are printed)")
    s.add_argument("--settle", type=float, default=0.5,
                   help="then go on printing for this many seconds (a late subscriber may "
                        "get a few earlier versions first: the last line is the newest)")
    s = add("status", "print status reports")
    s.add_argument("--count", type=int, default=1)
    s.add_argument("--role", help="only this role (learner, allocator, ros2)")
    a = p.parse_args()

    rclpy.init()
    node = rclpy.create_node("muster_client")
    try:
        {"allocate": cmd_allocate, "submit": cmd_submit, "stream": cmd_stream,
         "watch-model": cmd_watch_model, "status": cmd_status}[a.cmd](node, a)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
