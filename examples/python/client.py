#!/usr/bin/env python3
"""A muster client in Python: submit demonstrations, get the model, request an allocation,
with the package's bus client (`pip install "./python[bus]"`: muster and eclipse-zenoh).

    python3 examples/python/client.py --connect tcp/127.0.0.1:7447 --fleet default
    python3 examples/python/client.py --mode client --connect tcp/ROUTER:7447 --fleet fleet

Over the secure router topology (docs/security.md), with the client identity, which may
ask for the model and allocations but not submit demonstrations:

    python3 examples/python/client.py --config configs/zenoh/secure/router/client.json5 \\
        --connect tls/ROUTER:7447 --fleet fleet --no-demos

Prints one JSON line per step, and exits non-zero if a step fails.
"""
import argparse
import json
import sys
import time

import muster
from muster.bus import Client

TEAM = [[10.0, 5.0, 20.0], [5.0, 20.0, 10.0], [20.0, 10.0, 5.0]]


def step(name, **fields):
    print(json.dumps({"step": name, **fields}))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--connect", required=True, action="append",
                    help="zenoh endpoint, e.g. tcp/127.0.0.1:7447 (repeatable)")
    ap.add_argument("--fleet", default="default")
    ap.add_argument("--mode", default="peer", choices=["peer", "client"],
                    help="zenoh mode: peer (to the services directly) or client (of a router)")
    ap.add_argument("--config", help="a zenoh JSON5 profile (e.g. the secure client's); "
                    "its mode is kept, --connect replaces its endpoints")
    ap.add_argument("--no-demos", action="store_true",
                    help="skip submitting and publishing demonstrations (an identity that "
                    "may only ask for the model and allocations)")
    args = ap.parse_args()
    with Client(args.connect, fleet=args.fleet, mode=args.mode, config=args.config) as fleet:
        time.sleep(0.5)  # let the session discover the services
        if not args.no_demos:
            demos = [
                {"q": TEAM, "x": [[4, 1, 1], [1, 5, 2], [2, 2, 6]], "available": [15, 15, 15]},
                {"q": TEAM, "x": [[5, 1, 1], [1, 6, 2], [2, 1, 5]], "available": [15, 15, 15]},
                {"q": [[-1.0, 0, 0]], "x": [[1], [1], [1]]},  # invalid: rejected, the rest kept
            ]
            ack = fleet.submit(demos)
            step("submit", ok=True, reply=ack)
            if ack["accepted"] != 2:
                return 1
            fleet.publish(demos[:1])  # fire and forget works too
            time.sleep(0.3)
        model = fleet.model()
        step("model", ok=True, version=model.version, demonstrations=model.n)
        deadline = time.time() + 5
        while True:
            team = fleet.allocate(TEAM, [15, 15, 15])
            if team.model_version >= model.version or time.time() > deadline:
                break
            time.sleep(0.1)
        step("allocate", ok=True, reply={"x": team.x.tolist(), "objective": team.objective,
                                         "optimal": team.optimal, "model_version": team.model_version,
                                         "served_by": team.served_by})
        try:  # a request the allocator refuses: its error comes back as the exception of its kind
            fleet.allocate([[-1.0, 0.0, 0.0]], [1])
            step("bad_request", ok=True, reply={})
            return 1
        except muster.MusterError as e:
            step("bad_request", ok=False, reply={"error": {"kind": e.kind, "message": str(e)}})
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except muster.MusterError as e:
        step("failed", ok=False, reply={"error": {"kind": e.kind, "message": str(e)}})
        sys.exit(1)
