"""muster: learn which traits an expert cares about from demonstrations of task
allocation, and allocate heterogeneous teams the way that expert would.

numpy in and out; the work is done by the Rust core (the same code as the muster CLI
and services), with the GIL released while allocating. Errors are ``MusterError``
subclasses whose ``kind`` is the wire's error kind (``invalid_input``,
``dimension_mismatch``, ``infeasible``, ``no_model``, ...), with the same messages.

    >>> import muster
    >>> model = muster.learn("demos.jsonl")          # or an iterable of {"q", "x"} dicts
    >>> team = model.allocate(q, available)           # the expert's way
    >>> team.x                                        # numpy int array, tasks x species
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any, Iterable, Mapping, Optional, Sequence, Union

import numpy as np

from . import _muster
from ._muster import (  # noqa: F401  (re-exported)
    DimensionMismatchError,
    InfeasibleError,
    InvalidInputError,
    IoError,
    LimitExceededError,
    MusterError,
    NoModelError,
    ParseError,
    SolverError,
    TimeoutError,
)

__version__ = _muster.__version__

__all__ = [
    "Accumulator",
    "Allocation",
    "Model",
    "allocate",
    "learn",
    "load_model",
    "MusterError",
    "InvalidInputError",
    "ParseError",
    "DimensionMismatchError",
    "InfeasibleError",
    "NoModelError",
    "SolverError",
    "TimeoutError",
    "LimitExceededError",
    "IoError",
]


def _rows(a: Any, dtype: Any, what: str) -> list:
    """A 2-d array-like as a list of rows of `dtype` (Q is float, X is unsigned int)."""
    arr = np.asarray(a)
    if arr.ndim != 2:
        raise InvalidInputError(f"{what} must be 2-d, got {arr.ndim}-d")
    if dtype is int:
        if arr.size and (not np.all(np.isfinite(arr)) or np.any(arr < 0) or np.any(arr != np.floor(arr))):
            raise InvalidInputError(f"{what} must hold non-negative integers")
        return arr.astype(np.int64).tolist()
    return arr.astype(np.float64).tolist()


def _opt_rows(a: Any, what: str) -> Optional[list]:
    return None if a is None else _rows(a, float, what)


class Model:
    """A learned model: target ``y_star`` (M x U), weights ``weights`` (M x U), the CVs
    they come from (``cv_obs`` M x U, ``cv_div`` U, NaN where undefined), ``n``
    demonstrations, ``version``, ``formula``, ``kind`` (``cv_formula`` or ``inverse``)."""

    __slots__ = ("_m",)

    def __init__(self, inner: "_muster.Model"):
        self._m = inner

    @property
    def y_star(self) -> np.ndarray:
        return np.asarray(self._m.y_star, dtype=np.float64)

    @property
    def weights(self) -> np.ndarray:
        return np.asarray(self._m.weights, dtype=np.float64)

    @property
    def cv_obs(self) -> np.ndarray:
        return np.asarray([[np.nan if v is None else v for v in r] for r in self._m.cv_obs], dtype=np.float64)

    @property
    def cv_div(self) -> np.ndarray:
        return np.asarray([np.nan if v is None else v for v in self._m.cv_div], dtype=np.float64)

    @property
    def n(self) -> int:
        return self._m.n

    @property
    def version(self) -> int:
        return self._m.version

    @property
    def formula(self) -> str:
        return self._m.formula

    @property
    def kind(self) -> str:
        return self._m.kind

    def to_json(self) -> str:
        """The model document (``muster.model/3`` JSON), as ``muster learn`` writes it."""
        return self._m.to_json()

    @staticmethod
    def from_json(text: str) -> "Model":
        return Model(_muster.Model.from_json(text))

    def allocate(self, q: Any, available: Sequence[int], **kwargs: Any) -> "Allocation":
        """``muster.allocate(q, available, model=self, **kwargs)``."""
        return allocate(q, available, model=self, **kwargs)

    def __repr__(self) -> str:
        return repr(self._m)


def load_model(path: Union[str, os.PathLike]) -> Model:
    """A model from a JSON file (``muster learn`` output, or ``Model.to_json()``)."""
    return Model(_muster.Model.load(os.fspath(path)))


class Accumulator:
    """The streaming learner: add demonstrations as they come (O(M*U) memory), merge
    accumulators of separate streams, take the model at any time."""

    def __init__(self, formula: str = "scaled", alpha: Optional[float] = None, beta: Optional[float] = None,
                 tau: Optional[float] = None, c: Optional[float] = None, half_life: Optional[float] = None):
        params = _muster.weight_params(formula, alpha, beta, tau, c)
        self._a = _muster.Accumulator(params, half_life)

    def add(self, q: Any, x: Any, available: Optional[Sequence[int]] = None) -> None:
        """One demonstration: Q (S x U, traits >= 0), X (M x S agents per task and species)."""
        self._a.add(_rows(q, float, "q"), _rows(x, int, "x"), None if available is None else [int(v) for v in available])

    def add_batch(self, qs: Any, xs: Any) -> None:
        """Demonstrations as 3-d arrays: ``qs`` N x S x U and ``xs`` N x M x S."""
        qs, xs = np.asarray(qs), np.asarray(xs)
        if qs.ndim != 3 or xs.ndim != 3 or len(qs) != len(xs):
            raise InvalidInputError("add_batch needs qs of N x S x U and xs of N x M x S")
        for q, x in zip(qs, xs):
            self.add(q, x)

    def add_jsonl(self, path: Union[str, os.PathLike]) -> int:
        """Demonstrations from a JSON Lines file (one ``{"q", "x"}`` per line); how many."""
        return self._a.add_jsonl(os.fspath(path))

    def merge(self, other: "Accumulator") -> None:
        self._a.merge(other._a)

    @property
    def n(self) -> int:
        return self._a.n

    def model(self) -> Model:
        return Model(self._a.model())


def learn(demos: Union[str, os.PathLike, Iterable[Any], tuple], formula: str = "scaled", alpha: Optional[float] = None,
          beta: Optional[float] = None, tau: Optional[float] = None, c: Optional[float] = None,
          half_life: Optional[float] = None) -> Model:
    """Learn a model from demonstrations: a path to JSON Lines, an iterable of dicts
    ``{"q", "x", "available"?}`` (or ``(q, x)`` pairs), or a pair of 3-d arrays
    ``(qs, xs)``. ``formula`` is ``scaled`` (the authors' code, the default) or ``paper``
    (the paper's text); ``alpha``, ``beta``, ``tau``, ``c`` override its parameters."""
    acc = Accumulator(formula, alpha, beta, tau, c, half_life)
    if isinstance(demos, (str, os.PathLike)):
        acc.add_jsonl(demos)
    elif isinstance(demos, tuple) and len(demos) == 2 and np.asarray(demos[0]).ndim == 3:
        acc.add_batch(*demos)
    else:
        for d in demos:
            if isinstance(d, Mapping):
                acc.add(d["q"], d["x"], d.get("available"))
            else:
                q, x = d
                acc.add(q, x)
    return acc.model()


@dataclass(frozen=True)
class Allocation:
    """An allocated team: ``x`` (M x S agents per task and species), the ``objective``
    under the weights used, a proven ``lower_bound``, whether it is ``optimal``, the
    ``traits_used``, ``solve_micros``, and the ``model_version`` when a model gave the
    target or weights."""

    x: np.ndarray
    objective: float
    lower_bound: float
    optimal: bool
    traits_used: list
    solve_micros: int
    model_version: Optional[int]


def allocate(q: Any, available: Sequence[int], *, y_star: Any = None, weights: Any = None, model: Optional[Model] = None,
             assign_all: bool = False, task_size: Any = None, top_k: Optional[int] = None, method: str = "preference",
             objective: str = "squared", exact: bool = True, time_limit_ms: int = 1000,
             formula: Optional[str] = None) -> Allocation:
    """Allocate team ``q`` (S x U) with ``available`` agents per species to the tasks.

    The target and weights come from ``y_star``/``weights`` or else from ``model``.
    ``method``: ``preference`` (the model's weights), ``no_preference`` (all equal),
    ``no_inherent_diversity``; ``objective``: ``squared`` (the paper's text) or
    ``task_norms`` (the authors' code); ``task_size``: M pairs ``[lo, hi]``; ``top_k``
    keeps the k traits of highest weight; ``exact=False`` stops after rounding and local
    search. The same checks, defaults and errors as an allocator serving the request."""
    r = _muster.allocate(
        _rows(q, float, "q"),
        [int(v) for v in available],
        y_star=_opt_rows(y_star, "y_star"),
        weights=_opt_rows(weights, "weights"),
        model=None if model is None else model._m,
        assign_all=bool(assign_all),
        task_size=None if task_size is None else [[int(lo), int(hi)] for lo, hi in task_size],
        top_k=top_k,
        method=method,
        objective=objective,
        exact=bool(exact),
        time_limit_ms=int(time_limit_ms),
        formula=formula,
    )
    return _allocation(r, Allocation)


def _allocation(r: Mapping[str, Any], cls: type, **extra: Any) -> Any:
    """An allocation reply (the wire's fields, as a dict) as ``cls``."""
    return cls(
        x=np.asarray(r["x"], dtype=np.int64),
        objective=r["objective"],
        lower_bound=r["lower_bound"],
        optimal=r["optimal"],
        traits_used=list(r["traits_used"]),
        solve_micros=r["solve_micros"],
        model_version=r.get("model_version"),
        **extra,
    )
