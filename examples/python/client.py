#!/usr/bin/env python3
"""A muster client in Python: publish demonstrations, get the model, request an allocation.

Uses only the official `eclipse-zenoh` package (pip install eclipse-zenoh) and JSON.

    python3 examples/python/client.py --connect tcp/127.0.0.1:7447 --fleet default
    python3 examples/python/client.py --mode client --connect tcp/ROUTER:7447 --fleet fleet

Over the secure router topology (docs/security.md), with the client identity, which may
ask for the model and allocations but not submit demonstrations:

    python3 examples/python/client.py --config configs/zenoh/secure/router/client.json5 \
        --connect tls/ROUTER:7447 --fleet fleet --no-demos

Prints one JSON line per step, and exits non-zero if a step fails.
"""
import argparse
import json
import sys
import time

import zenoh


def open_session(endpoints, mode="peer", config=None):
    """A session from a zenoh JSON5 profile (its mode kept) or the defaults in `mode`."""
    if config is not None:
        conf = zenoh.Config.from_file(config)
    else:
        conf = zenoh.Config()
        conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("connect/endpoints", json.dumps(endpoints))
    conf.insert_json5("scouting/multicast/enabled", "false")
    return zenoh.open(conf)


def get_json(session, key, payload=None, timeout=5.0):
    """One query; returns (ok, object) with the reply or error reply decoded from JSON."""
    kwargs = {"timeout": timeout}
    if payload is not None:
        kwargs["payload"] = json.dumps(payload)
        kwargs["encoding"] = zenoh.Encoding.APPLICATION_JSON
    for reply in session.get(key, **kwargs):
        if reply.ok is not None:
            return True, json.loads(reply.ok.payload.to_string())
        return False, json.loads(reply.err.payload.to_string())
    return False, {"error": {"kind": "timeout", "message": f"no reply on {key}"}}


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
    base = f"muster/{args.fleet}"
    with open_session(args.connect, args.mode, args.config) as session:
        time.sleep(0.5)  # let the session discover the services
        team = [[10.0, 5.0, 20.0], [5.0, 20.0, 10.0], [20.0, 10.0, 5.0]]
        if not args.no_demos and submit_demos(session, base, team):
            return 1
        return 1 if model_and_allocate(session, base, team) else 0


def submit_demos(session, base, team):
    """Submit (acknowledged) and publish demonstrations; True on failure."""
    demos = [
        {"q": team, "x": [[4, 1, 1], [1, 5, 2], [2, 2, 6]], "available": [15, 15, 15]},
        {"q": team, "x": [[5, 1, 1], [1, 6, 2], [2, 1, 5]], "available": [15, 15, 15]},
        {"q": [[-1.0, 0, 0]], "x": [[1], [1], [1]]},  # invalid: rejected, the rest kept
    ]
    ok, ack = get_json(session, f"{base}/demos/submit", {"demos": demos})
    print(json.dumps({"step": "submit", "ok": ok, "reply": ack}))
    if not ok or ack["accepted"] != 2:
        return True
    # Fire-and-forget publication works too.
    session.put(f"{base}/demos", json.dumps({"demos": demos[:1]}),
                encoding=zenoh.Encoding.APPLICATION_JSON)
    time.sleep(0.3)
    return False


def model_and_allocate(session, base, team):
    """The model, an allocation with it, and a malformed request; True on failure."""
    ok, model = get_json(session, f"{base}/model")
    print(json.dumps({"step": "model", "ok": ok, "version": model.get("version"),
                      "demonstrations": model.get("demonstrations")}))
    if not ok or model["format"] not in ("muster.model/1", "muster.model/2", "muster.model/3"):
        return True
    request = {"q": team, "available": [15, 15, 15]}
    deadline = time.time() + 5
    while True:
        ok, reply = get_json(session, f"{base}/allocate", request)
        if not ok or reply.get("model_version", 0) >= model["version"] or time.time() > deadline:
            break
        time.sleep(0.1)
    print(json.dumps({"step": "allocate", "ok": ok, "reply": reply}))
    if not ok:
        return True
    ok, err = get_json(session, f"{base}/allocate", {"q": "not a matrix"})
    print(json.dumps({"step": "bad_request", "ok": ok, "reply": err}))
    if ok or "error" not in err:
        return True
    return False


if __name__ == "__main__":
    sys.exit(main())
