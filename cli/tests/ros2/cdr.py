#!/usr/bin/env python3
"""rclpy's own CDR (de)serialisation of muster_interfaces messages, for the rmw_zenoh test.

    cdr.py encode-allocate REQUEST.json   -> hex of an Allocate.Request's CDR bytes
    cdr.py decode-allocate HEX            -> the Allocate.Response as JSON
    cdr.py decode-model HEX               -> the Model as JSON

REQUEST.json is muster's own request JSON (examples/ros2/muster_client.py maps it). The
bytes come from rclpy.serialization (Fast CDR through rmw_fastrtps), an implementation
independent of muster's, so the test checks muster's CDR against it on the wire.
"""

import json
import os
import sys

from rclpy.serialization import deserialize_message, serialize_message

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "..", "examples", "ros2"))
from muster_client import allocate_request  # noqa: E402
from muster_interfaces.msg import Model  # noqa: E402
from muster_interfaces.srv import Allocate  # noqa: E402


def main():
    cmd, arg = sys.argv[1], sys.argv[2]
    if cmd == "encode-allocate":
        with open(arg) as f:
            print(serialize_message(allocate_request(json.load(f))).hex())
    elif cmd == "decode-allocate":
        r = deserialize_message(bytes.fromhex(arg), Allocate.Response)
        x, s = list(r.x), r.species
        print(json.dumps({"ok": r.ok, "error_kind": r.error_kind, "error_message": r.error_message,
                          "x": [x[m * s:(m + 1) * s] for m in range(r.tasks)],
                          "objective": r.objective, "served_by": r.served_by,
                          "optimal": r.optimal}))
    elif cmd == "decode-model":
        m = deserialize_message(bytes.fromhex(arg), Model)
        print(json.dumps({"version": m.version, "demonstrations": m.demonstrations,
                          "tasks": m.tasks, "traits": m.traits, "weights": list(m.weights),
                          "kind": m.kind}))
    else:
        raise SystemExit(f"unknown command {cmd}")


if __name__ == "__main__":
    main()
