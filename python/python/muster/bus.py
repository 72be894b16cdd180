"""A client of a muster fleet over zenoh (the official ``eclipse-zenoh`` package, JSON
encoding): request allocations from the fleet's allocators, submit demonstrations to its
learner (acknowledged, exactly once with a producer id and sequence numbers), read the
current model, watch weight updates, and see which services are alive.

    >>> from muster.bus import Client
    >>> with Client(connect=["tcp/127.0.0.1:7447"], fleet="default") as fleet:
    ...     fleet.submit(demos, producer="robot-7", seq=1)
    ...     team = fleet.allocate(q, available)
    ...     team.x, team.model_version, team.served_by

Install the zenoh package with ``pip install ./python[bus]`` (or ``pip install
eclipse-zenoh==1.10.2``). Keys and messages are those of docs/bus.md; errors the
services reply with are raised as the ``MusterError`` subclass of their kind.
"""

from __future__ import annotations

import json
import os
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable, Iterable, List, Optional, Sequence

import numpy as np

from . import Allocation, Model, MusterError, _muster
from . import _allocation, _opt_rows, _rows

try:
    import zenoh
except ImportError as e:  # pragma: no cover - the message is the point
    raise ImportError(
        "muster.bus needs the eclipse-zenoh package: pip install eclipse-zenoh==1.10.2"
    ) from e

def _error(body: dict) -> MusterError:
    """An error reply ``{"error": {"kind", "message"}}`` as the exception of its kind."""
    err = body.get("error", {}) if isinstance(body, dict) else {}
    return _muster.error_of_kind(err.get("kind", "internal_error"), err.get("message", str(body)))


def _timeout(what: str) -> MusterError:
    return _muster.error_of_kind("timeout", what)


@dataclass(frozen=True)
class ServedAllocation(Allocation):
    """An :class:`muster.Allocation` from the fleet, with the replica that answered."""

    served_by: Optional[str] = None


def _demo_doc(d: Any) -> dict:
    if isinstance(d, dict):
        doc = {"q": _rows(d["q"], float, "q"), "x": _rows(d["x"], int, "x")}
        if d.get("available") is not None:
            doc["available"] = [int(v) for v in d["available"]]
        return doc
    q, x = d
    return {"q": _rows(q, float, "q"), "x": _rows(x, int, "x")}


def _fill_password(conf: "zenoh.Config", password_file: Optional[str]) -> None:
    """Read the password of a profile that names a user (transport.auth.usrpwd.user) from
    ``password_file`` (or MUSTER_ZENOH_PASSWORD_FILE), or from PATH where the profile's
    password is ``"file:PATH"``, as the shipped secure profiles have it (``muster certs``
    writes the file). The same rule as the Rust services' (muster_services::transport::net)."""
    def get(key: str) -> Optional[str]:
        v = json.loads(conf.get_json(key))
        return v if isinstance(v, str) else None

    password_file = password_file or os.environ.get("MUSTER_ZENOH_PASSWORD_FILE")
    user = get("transport/auth/usrpwd/user")
    if password_file and user is None:
        raise _muster.InvalidInputError(
            f"a password file ({password_file}) was given but the zenoh profile names no user")
    if not password_file:
        given = get("transport/auth/usrpwd/password")
        if given is None or not given.startswith("file:"):
            return
        password_file = given[len("file:"):]
    try:
        with open(password_file, encoding="ascii") as f:
            password = (f.readline() or "").strip()
    except (OSError, UnicodeDecodeError) as e:
        raise _muster.InvalidInputError(
            f"the password of zenoh user {user!r}: reading {password_file}: {e} "
            "(muster certs writes it beside the certificates)") from e
    if len(password) < 16 or ":" in password or any(not c.isprintable() or c.isspace()
                                                    for c in password):
        raise _muster.InvalidInputError(
            f"the password file {password_file} holds no valid password "
            "(at least 16 printable characters, no ':' or spaces)")
    conf.insert_json5("transport/auth/usrpwd/password", json.dumps(password))


class Client:
    """A zenoh session to a fleet. ``mode="peer"`` talks to the services directly (their
    endpoints in ``connect``), ``mode="client"`` through a router; ``config`` is a zenoh
    JSON5 profile (e.g. configs/zenoh/secure/router/client.json5), whose mode it keeps and
    whose endpoints ``connect`` replaces (give every router's, the session moves to another
    when its router goes). A profile's password ``"file:PATH"`` is read from PATH (the
    shipped profiles name ``certs/USER.password``, which ``muster certs`` writes), or from
    ``password_file`` / MUSTER_ZENOH_PASSWORD_FILE when given. Multicast scouting is off."""

    def __init__(self, connect: Sequence[str], fleet: str = "default", mode: str = "peer",
                 config: Optional[str] = None, password_file: Optional[str] = None):
        if mode not in ("peer", "client"):
            raise _muster.InvalidInputError(f"mode must be peer or client, not {mode!r}")
        if not fleet or any(c in fleet for c in "/*$?# "):
            raise _muster.InvalidInputError(f"fleet name {fleet!r} must be one key chunk")
        conf = zenoh.Config.from_file(config) if config else zenoh.Config()
        if not config:
            conf.insert_json5("mode", json.dumps(mode))
        conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
        conf.insert_json5("scouting/multicast/enabled", "false")
        _fill_password(conf, password_file)
        self.fleet = fleet
        self._base = f"muster/{fleet}"
        self._session = zenoh.open(conf)
        self._watchers: List[Any] = []

    def close(self) -> None:
        for w in self._watchers:
            w.undeclare()
        self._watchers.clear()
        self._session.close()

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def _query(self, key: str, payload: Any = None, timeout: float = 5.0):
        """One query: (reply object, the replica's id when it names itself)."""
        kwargs: dict = {"timeout": timeout}
        if payload is not None:  # without one, the services answer in JSON
            kwargs["payload"] = json.dumps(payload)
            kwargs["encoding"] = zenoh.Encoding.APPLICATION_JSON
        for reply in self._session.get(key, **kwargs):
            if reply.ok is not None:
                att = reply.ok.attachment
                by = att.to_string() if att is not None else None
                return json.loads(reply.ok.payload.to_string()), by
            raise _error(json.loads(reply.err.payload.to_string()))
        raise _timeout(f"no service answered {key} within {timeout}s")

    def alive(self, role: Optional[str] = None, timeout: float = 1.0) -> List[str]:
        """The services alive (their liveliness tokens): ``role/id`` for every role, or
        the ids of one role (``learner``, ``allocator``)."""
        prefix = f"{self._base}/alive/"
        key = prefix + (f"{role}/*" if role else "**")
        seen = set()
        for reply in self._session.liveliness().get(key, timeout=timeout):
            if reply.ok is not None:
                k = str(reply.ok.key_expr)[len(prefix):]
                seen.add(k.split("/", 1)[1] if role else k)
        return sorted(seen)

    def wait_for(self, role: str = "allocator", timeout: float = 20.0) -> List[str]:
        """Wait until a service of ``role`` is alive; its ids."""
        deadline = time.monotonic() + timeout
        while True:
            ids = self.alive(role, timeout=0.5)
            if ids:
                return ids
            if time.monotonic() > deadline:
                raise _timeout(f"no {role} of fleet {self.fleet} alive within {timeout}s")
            time.sleep(0.05)

    def model(self, timeout: float = 5.0) -> Model:
        """The learner's current model (a ``no_model`` error before its first one)."""
        doc, _ = self._query(f"{self._base}/model", timeout=timeout)
        return Model.from_json(json.dumps(doc))

    def submit(self, demos: Iterable[Any], producer: Optional[str] = None, seq: Optional[int] = None,
               timeout: float = 10.0) -> dict:
        """Submit demonstrations (dicts ``{"q", "x", "available"?}`` or ``(q, x)``) and wait
        for the learner's acknowledgement ``{"accepted", "rejected", "version",
        "demonstrations", "duplicate"}``: they are applied (and durable, with a state
        directory) when it returns. With ``producer`` and ``seq``, a retry is applied once."""
        batch: dict = {"demos": [_demo_doc(d) for d in demos]}
        if producer is not None:
            batch["producer"] = producer
        if seq is not None:
            batch["seq"] = int(seq)
        ack, _ = self._query(f"{self._base}/demos/submit", batch, timeout)
        return ack

    def publish(self, demos: Iterable[Any]) -> None:
        """Publish demonstrations, best effort (no acknowledgement)."""
        body = json.dumps({"demos": [_demo_doc(d) for d in demos]})
        self._session.put(f"{self._base}/demos", body, encoding=zenoh.Encoding.APPLICATION_JSON)

    def allocate(self, q: Any, available: Sequence[int], *, timeout: float = 5.0, y_star: Any = None,
                 weights: Any = None, assign_all: bool = False, task_size: Any = None, top_k: Optional[int] = None,
                 method: str = "preference", objective: str = "squared", exact: bool = True,
                 time_limit_ms: int = 1000, formula: Optional[str] = None) -> ServedAllocation:
        """An allocation from the fleet: the arguments of :func:`muster.allocate` (the
        target and weights from the allocator's model unless given), the reply with the
        model version used and the replica that answered."""
        req: dict = {
            "q": _rows(q, float, "q"),
            "available": [int(v) for v in available],
            "assign_all": bool(assign_all),
            "method": method,
            "objective": objective,
            "exact": bool(exact),
            "time_limit_ms": int(time_limit_ms),
        }
        for k, v in (("y_star", _opt_rows(y_star, "y_star")), ("weights", _opt_rows(weights, "weights")),
                     ("top_k", top_k), ("formula", formula)):
            if v is not None:
                req[k] = v
        if task_size is not None:
            req["task_size"] = [[int(lo), int(hi)] for lo, hi in task_size]
        r, by = self._query(f"{self._base}/allocate", req, timeout)
        return _allocation(r, ServedAllocation, served_by=by)

    def watch(self, callback: Callable[[Model], None]) -> Callable[[], None]:
        """Call ``callback(model)`` on every weight update the learner publishes (on
        zenoh's thread); returns a function that stops watching. Updates that cannot be
        read are skipped."""
        lock = threading.Lock()

        def on_sample(sample: Any) -> None:
            try:
                m = Model.from_json(sample.payload.to_string())
            except Exception:  # a malformed update is not the watcher's problem
                return
            with lock:
                callback(m)

        sub = self._session.declare_subscriber(f"{self._base}/weights", on_sample)
        self._watchers.append(sub)

        def stop() -> None:
            if sub in self._watchers:
                self._watchers.remove(sub)
                sub.undeclare()

        return stop
