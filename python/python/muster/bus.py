"""A client of a muster fleet over zenoh (the official ``eclipse-zenoh`` package, JSON
encoding): request allocations from the fleet's allocators, submit demonstrations to its
learner (acknowledged, exactly once with a producer id and sequence numbers), read the
current model, watch weight updates, and see which services are alive.

    >>> from muster.bus import Client
    >>> with Client(connect=["tcp/127.0.0.1:7447"], fleet="default") as fleet:
    ...     fleet.submit(demos, producer="robot-7", seq=1)
    ...     team = fleet.allocate(q, available)
    ...     team.x, team.model_version, team.served_by

``AsyncClient`` is the same client for asyncio (``await fleet.allocate(...)``, ``async for
model in fleet.watch()``).

Install the zenoh package with ``pip install ./python[bus]`` (or ``pip install
eclipse-zenoh==1.10.2``). Keys and messages are those of docs/bus.md; errors the
services reply with are raised as the ``MusterError`` subclass of their kind.
"""

from __future__ import annotations

import asyncio
import json
import os
import threading
import time
from typing import Any, Callable, Iterable, List, Mapping, Optional, Sequence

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


class ServedAllocation(Allocation):
    """An :class:`muster.Allocation` from the fleet, with the replica that answered
    (``served_by``, None when the reply does not name it)."""

    def __new__(cls, *, served_by: Optional[str] = None, **fields: Any) -> "ServedAllocation":
        self = super().__new__(cls, **fields)
        self.served_by = served_by
        return self

    def __repr__(self) -> str:
        return super().__repr__()[:-1] + f", served_by={self.served_by!r})"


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


def _open(connect: Sequence[str], fleet: str, mode: str, config: Optional[str],
          password_file: Optional[str]) -> "zenoh.Session":
    """The zenoh session of a client (blocking: it connects)."""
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
    return zenoh.open(conf)


def _query_args(payload: Any, timeout: float) -> dict:
    kwargs: dict = {"timeout": timeout}
    if payload is not None:  # without one, the services answer in JSON
        kwargs["payload"] = json.dumps(payload)
        kwargs["encoding"] = zenoh.Encoding.APPLICATION_JSON
    return kwargs


def _reply(reply: Any):
    """A zenoh reply as (body, the replica's id when it names itself), or the error it
    carries raised."""
    if reply.ok is not None:
        att = reply.ok.attachment
        by = att.to_string() if att is not None else None
        return json.loads(reply.ok.payload.to_string()), by
    raise _error(json.loads(reply.err.payload.to_string()))


def _batch(demos: Iterable[Any], producer: Optional[str], seq: Optional[int]) -> dict:
    batch: dict = {"demos": [_demo_doc(d) for d in demos]}
    if producer is not None:
        batch["producer"] = producer
    if seq is not None:
        batch["seq"] = int(seq)
    return batch


def _allocate_request(q: Any, available: Sequence[int], y_star: Any, weights: Any, assign_all: bool,
                      task_size: Any, top_k: Optional[int], method: str, objective: str, exact: bool,
                      time_limit_ms: int, formula: Optional[str]) -> dict:
    """The wire's allocation request (docs/bus.md)."""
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
    return req


def _suggest_request(teams: Iterable[Any], models: Optional[int], top: Optional[int]) -> dict:
    docs = []
    for t in teams:
        q, available = (t["q"], t["available"]) if isinstance(t, Mapping) else t
        docs.append({"q": np.asarray(q, dtype=float).tolist(), "available": [int(a) for a in available]})
    req: dict = {"teams": docs}
    if models is not None:
        req["models"] = int(models)
    if top is not None:
        req["top"] = int(top)
    return req


def _update(sample: Any) -> Optional[Model]:
    """A weight update as a model, None if it cannot be read (skipped: a malformed update
    is not the watcher's problem)."""
    try:
        return Model.from_json(sample.payload.to_string())
    except Exception:
        return None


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
        self.fleet = fleet
        self._base = f"muster/{fleet}"
        self._session = _open(connect, fleet, mode, config, password_file)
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
        for reply in self._session.get(key, **_query_args(payload, timeout)):
            return _reply(reply)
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

    def model(self, timeout: float = 5.0, confidence: bool = False) -> Model:
        """The learner's current model (a ``no_model`` error before its first one); with
        ``confidence``, its ``muster.model/4`` document, whose ``Model.confidence`` holds
        the intervals and order probabilities (None where the learner keeps none)."""
        key = f"{self._base}/model" + ("?confidence" if confidence else "")
        doc, _ = self._query(key, timeout=timeout)
        return Model.from_json(json.dumps(doc))

    def suggest(self, teams: Iterable[Any], *, models: Optional[int] = None, top: Optional[int] = None,
                timeout: float = 20.0) -> dict:
        """Which teams to demonstrate next: ``teams`` (dicts ``{"q", "available"}`` or
        ``(q, available)`` pairs) ranked by the disagreement of the learner's bootstrap
        models, ``{"suggestions": [{"team", "disagreement", "distinct"}, ...], "version",
        "demonstrations"}``, most informative first (docs/confidence.md)."""
        return self._query(f"{self._base}/suggest", _suggest_request(teams, models, top), timeout)[0]

    def submit(self, demos: Iterable[Any], producer: Optional[str] = None, seq: Optional[int] = None,
               timeout: float = 10.0) -> dict:
        """Submit demonstrations (dicts ``{"q", "x", "available"?}`` or ``(q, x)``) and wait
        for the learner's acknowledgement ``{"accepted", "rejected", "version",
        "demonstrations", "duplicate"}``: they are applied (and durable, with a state
        directory) when it returns. With ``producer`` and ``seq``, a retry is applied once."""
        batch = _batch(demos, producer, seq)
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
        req = _allocate_request(q, available, y_star, weights, assign_all, task_size, top_k, method,
                                objective, exact, time_limit_ms, formula)
        r, by = self._query(f"{self._base}/allocate", req, timeout)
        return _allocation(r, ServedAllocation, served_by=by)

    def watch(self, callback: Callable[[Model], None]) -> Callable[[], None]:
        """Call ``callback(model)`` on every weight update the learner publishes (on
        zenoh's thread); returns a function that stops watching. Updates that cannot be
        read are skipped."""
        lock = threading.Lock()

        def on_sample(sample: Any) -> None:
            m = _update(sample)
            if m is not None:
                with lock:
                    callback(m)

        sub = self._session.declare_subscriber(f"{self._base}/weights", on_sample)
        self._watchers.append(sub)

        def stop() -> None:
            if sub in self._watchers:
                self._watchers.remove(sub)
                sub.undeclare()

        return stop


class AsyncClient:
    """The asyncio twin of :class:`Client`: the same arguments and methods, awaitable, on
    eclipse-zenoh's own callbacks (its replies and samples arrive on zenoh's threads and
    are handed to the event loop with ``call_soon_threadsafe``; no thread waits per call).
    Open it with ``async with AsyncClient(...) as fleet`` or ``await AsyncClient(...).open()``
    (opening a zenoh session connects, so it runs in a worker thread).

        >>> async with AsyncClient(connect=["tcp/127.0.0.1:7447"]) as fleet:
        ...     team = await fleet.allocate(q, available)
        ...     async for model in fleet.watch():
        ...         print(model.version)
    """

    def __init__(self, connect: Sequence[str], fleet: str = "default", mode: str = "peer",
                 config: Optional[str] = None, password_file: Optional[str] = None):
        self.fleet = fleet
        self._base = f"muster/{fleet}"
        self._args = (list(connect), fleet, mode, config, password_file)
        self._session: Any = None
        self._watches: List["Updates"] = []

    async def open(self) -> "AsyncClient":
        """Open the zenoh session (idempotent); the client itself."""
        if self._session is None:
            self._session = await asyncio.to_thread(_open, *self._args)
        return self

    async def close(self) -> None:
        """Stop every watch and close the session."""
        for w in list(self._watches):
            w.close()
        if self._session is not None:
            session, self._session = self._session, None
            await asyncio.to_thread(session.close)

    async def __aenter__(self) -> "AsyncClient":
        return await self.open()

    async def __aexit__(self, *exc: Any) -> None:
        await self.close()

    def _live(self) -> Any:
        if self._session is None:
            raise _muster.InvalidInputError("the AsyncClient is not open (async with, or await open())")
        return self._session

    async def _query(self, key: str, payload: Any = None, timeout: float = 5.0):
        """One query: the first reply (body, the replica's id), or a timeout error when the
        replies end (zenoh's own timeout) without one."""
        session = self._live()
        loop = asyncio.get_running_loop()
        fut = loop.create_future()

        def settle(value: Any) -> None:  # on the loop
            if not fut.done():
                fut.set_result(value)

        def on_reply(reply: Any) -> None:  # zenoh's thread: copy the reply out, hand it over
            ok = reply.ok
            if ok is not None:
                att = ok.attachment
                got = ("ok", ok.payload.to_string(), att.to_string() if att is not None else None)
            else:
                got = ("err", reply.err.payload.to_string(), None)
            loop.call_soon_threadsafe(settle, got)

        def on_done() -> None:  # zenoh's thread: no more replies
            if not loop.is_closed():
                loop.call_soon_threadsafe(settle, None)

        session.get(key, zenoh.handlers.Callback(on_reply, on_done), **_query_args(payload, timeout))
        got = await fut
        if got is None:
            raise _timeout(f"no service answered {key} within {timeout}s")
        kind, body, by = got
        if kind == "err":
            raise _error(json.loads(body))
        return json.loads(body), by

    async def alive(self, role: Optional[str] = None, timeout: float = 1.0) -> List[str]:
        """:meth:`Client.alive`."""
        session = self._live()
        loop = asyncio.get_running_loop()
        fut = loop.create_future()
        prefix = f"{self._base}/alive/"
        key = prefix + (f"{role}/*" if role else "**")
        seen: set = set()

        def on_reply(reply: Any) -> None:
            if reply.ok is not None:
                k = str(reply.ok.key_expr)[len(prefix):]
                seen.add(k.split("/", 1)[1] if role else k)

        def on_done() -> None:
            if not loop.is_closed():
                loop.call_soon_threadsafe(lambda: fut.done() or fut.set_result(sorted(seen)))

        session.liveliness().get(key, zenoh.handlers.Callback(on_reply, on_done), timeout=timeout)
        return await fut

    async def wait_for(self, role: str = "allocator", timeout: float = 20.0) -> List[str]:
        """:meth:`Client.wait_for`."""
        deadline = time.monotonic() + timeout
        while True:
            ids = await self.alive(role, timeout=0.5)
            if ids:
                return ids
            if time.monotonic() > deadline:
                raise _timeout(f"no {role} of fleet {self.fleet} alive within {timeout}s")
            await asyncio.sleep(0.05)

    async def model(self, timeout: float = 5.0, confidence: bool = False) -> Model:
        """:meth:`Client.model`."""
        key = f"{self._base}/model" + ("?confidence" if confidence else "")
        doc, _ = await self._query(key, timeout=timeout)
        return Model.from_json(json.dumps(doc))

    async def suggest(self, teams: Iterable[Any], *, models: Optional[int] = None, top: Optional[int] = None,
                      timeout: float = 20.0) -> dict:
        """:meth:`Client.suggest`."""
        req = _suggest_request(teams, models, top)
        return (await self._query(f"{self._base}/suggest", req, timeout))[0]

    async def submit(self, demos: Iterable[Any], producer: Optional[str] = None, seq: Optional[int] = None,
                     timeout: float = 10.0) -> dict:
        """:meth:`Client.submit`: the learner's acknowledgement."""
        ack, _ = await self._query(f"{self._base}/demos/submit", _batch(demos, producer, seq), timeout)
        return ack

    async def publish(self, demos: Iterable[Any]) -> None:
        """:meth:`Client.publish` (best effort)."""
        body = json.dumps({"demos": [_demo_doc(d) for d in demos]})
        self._live().put(f"{self._base}/demos", body, encoding=zenoh.Encoding.APPLICATION_JSON)

    async def allocate(self, q: Any, available: Sequence[int], *, timeout: float = 5.0, y_star: Any = None,
                       weights: Any = None, assign_all: bool = False, task_size: Any = None,
                       top_k: Optional[int] = None, method: str = "preference", objective: str = "squared",
                       exact: bool = True, time_limit_ms: int = 1000,
                       formula: Optional[str] = None) -> ServedAllocation:
        """:meth:`Client.allocate`."""
        req = _allocate_request(q, available, y_star, weights, assign_all, task_size, top_k, method,
                                objective, exact, time_limit_ms, formula)
        r, by = await self._query(f"{self._base}/allocate", req, timeout)
        return _allocation(r, ServedAllocation, served_by=by)

    def watch(self, maxsize: int = 0) -> "Updates":
        """The learner's weight updates as an async iterator of models (unreadable updates
        skipped); ``close()`` it, or leave ``async with``, to stop. ``maxsize`` > 0 bounds
        the queue of updates not yet read, dropping the oldest when full."""
        updates = Updates(self, maxsize)
        self._watches.append(updates)
        return updates


class Updates:
    """An :meth:`AsyncClient.watch`: ``async for model in updates``."""

    def __init__(self, client: AsyncClient, maxsize: int):
        self._client = client
        self._queue: asyncio.Queue = asyncio.Queue()
        self._maxsize = maxsize
        loop = asyncio.get_running_loop()
        closed = object()
        self._closed = closed

        def put(m: Any) -> None:  # on the loop
            if self._sub is None:  # closed: the end is queued
                return
            if self._maxsize > 0 and self._queue.qsize() >= self._maxsize:
                self._queue.get_nowait()
            self._queue.put_nowait(m)

        def on_sample(sample: Any) -> None:  # zenoh's thread
            m = _update(sample)
            if m is not None and not loop.is_closed():
                loop.call_soon_threadsafe(put, m)

        self._sub = client._live().declare_subscriber(f"{client._base}/weights", on_sample)

    def close(self) -> None:
        """Stop watching: the iteration ends after the updates already received."""
        if self._sub is not None:
            sub, self._sub = self._sub, None
            sub.undeclare()
            self._queue.put_nowait(self._closed)
            if self in self._client._watches:
                self._client._watches.remove(self)

    def __aiter__(self) -> "Updates":
        return self

    async def __anext__(self) -> Model:
        m = await self._queue.get()
        if m is self._closed:
            raise StopAsyncIteration
        return m

    async def __aenter__(self) -> "Updates":
        return self

    async def __aexit__(self, *exc: Any) -> None:
        self.close()
