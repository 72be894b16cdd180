#!/usr/bin/env python3
"""A muster client in Python: publish demonstrations, get the model, request an allocation.

Uses only the official `eclipse-zenoh` package (pip install eclipse-zenoh) and JSON.

    python3 examples/python/client.py --connect tcp/127.0.0.1:7447 --fleet default
    python3 examples/python/client.py --mode client --connect tcp/ROUTER:7447 --fleet fleet

Prints one JSON line per step, and exits non-zero if a step fails.
"""
import argparse
import json
import sys
import time

import zenoh


def open_session(endpoints, mode="peer"):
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
    args = ap.parse_args()
    base = f"muster/{args.fleet}"
    with open_session(args.connect, args.mode) as session:
        time.sleep(0.5)  # let the session discover the services
        team = [[10.0, 5.0, 20.0], [5.0, 20.0, 10.0], [20.0, 10.0, 5.0]]
        demos = [
            {"q": team, "x": [[4, 1, 1], [1, 5, 2], [2, 2, 6]], "available": [15, 15, 15]},
            {"q": team, "x": [[5, 1, 1], [1, 6, 2], [2, 1, 5]], "available": [15, 15, 15]},
            {"q": [[-1.0, 0, 0]], "x": [[1], [1], [1]]},  # invalid: rejected, the rest kept
        ]
        ok, ack = get_json(session, f"{base}/demos/submit", {"demos": demos})
        print(json.dumps({"step": "submit", "ok": ok, "reply": ack}))
        if not ok or ack["accepted"] != 2:
            return 1
        # Fire-and-forget publication works too.
        session.put(f"{base}/demos", json.dumps({"demos": demos[:1]}),
                    encoding=zenoh.Encoding.APPLICATION_JSON)
        time.sleep(0.3)
        ok, model = get_json(session, f"{base}/model")
        print(json.dumps({"step": "model", "ok": ok, "version": model.get("version"),
                          "demonstrations": model.get("demonstrations")}))
        if not ok or model["format"] not in ("muster.model/1", "muster.model/2"):
            return 1
        request = {"q": team, "available": [15, 15, 15]}
        deadline = time.time() + 5
        while True:
            ok, reply = get_json(session, f"{base}/allocate", request)
            if not ok or reply.get("model_version", 0) >= model["version"] or time.time() > deadline:
                break
            time.sleep(0.1)
        print(json.dumps({"step": "allocate", "ok": ok, "reply": reply}))
        if not ok:
            return 1
        ok, err = get_json(session, f"{base}/allocate", {"q": "not a matrix"})
        print(json.dumps({"step": "bad_request", "ok": ok, "reply": err}))
        if ok or "error" not in err:
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
