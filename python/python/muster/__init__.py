"""muster: learn which traits an expert cares about from demonstrations of task
allocation, and allocate heterogeneous teams the way that expert would.

numpy in and out, read in place: float64 and int64 arrays (any strides) go to the Rust
core (the same code as the muster CLI and services) without conversion, anything else
(lists, other dtypes) is converted once. The GIL is released while
allocating, and ``allocate_many`` solves a whole batch of teams on several threads in one
call. Errors are ``MusterError``
subclasses whose ``kind`` is the wire's error kind (``invalid_input``,
``dimension_mismatch``, ``infeasible``, ``no_model``, ...), with the same messages.

    >>> import muster
    >>> model = muster.learn("demos.jsonl")          # or an iterable of {"q", "x"} dicts
    >>> team = model.allocate(q, available)           # the expert's way
    >>> team.x                                        # numpy int array, tasks x species
"""

from __future__ import annotations

import os
from typing import Any, Iterable, List, Mapping, Optional, Sequence, Union

import numpy as np

from . import _muster
from ._muster import (  # noqa: F401  (re-exported)
    Allocation,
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
    "allocate_many",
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
    """A 2-d array-like as a list of rows of `dtype` (Q is float, X is unsigned int): the
    wire's JSON form, for muster.bus."""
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


_ND = np.ndarray
_F64 = np.dtype(np.float64)
_I64 = np.dtype(np.int64)


def _f64(a: Any, ndim: int, what: str) -> np.ndarray:
    """``a`` as a float64 array of ``ndim`` dimensions: the array itself when it is one
    (read in place by the core, whatever its strides), else one copy."""
    if type(a) is not _ND or a.dtype is not _F64:
        try:
            a = np.asarray(a, dtype=np.float64)
        except (TypeError, ValueError) as e:
            raise InvalidInputError(f"{what}: not an array of numbers ({e})") from None
    if a.ndim != ndim:
        raise InvalidInputError(f"{what} must be {ndim}-d, got {a.ndim}-d")
    return a


def _i64(a: Any, ndim: int, what: str) -> np.ndarray:
    """Agent counts (X) as an int64 array of ``ndim`` dimensions: the array itself when it
    is one, else one copy; floats must hold whole numbers (negative counts are refused by
    the core, with their position)."""
    if type(a) is not _ND or a.dtype is not _I64:
        arr = np.asarray(a)
        if arr.dtype.kind == "f":
            if arr.size and (not np.all(np.isfinite(arr)) or np.any(arr != np.floor(arr))):
                raise InvalidInputError(f"{what} must hold non-negative integers")
        elif arr.dtype.kind not in "iub":
            raise InvalidInputError(f"{what} must hold non-negative integers, not {arr.dtype}")
        a = arr.astype(np.int64, copy=False)
    if a.ndim != ndim:
        raise InvalidInputError(f"{what} must be {ndim}-d, got {a.ndim}-d")
    return a


def _arguments(e: Exception) -> InvalidInputError:
    """An argument the core could not take (pyo3's TypeError or OverflowError naming it)
    as the package's error."""
    return InvalidInputError(str(e))


class Model:
    """A learned model: target ``y_star`` (M x U), weights ``weights`` (M x U), the CVs
    they come from (``cv_obs`` M x U, ``cv_div`` U, NaN where undefined), ``n``
    demonstrations, ``version``, ``formula``, ``kind`` (``cv_formula`` or ``inverse``) and,
    where the document has one, its ``confidence``."""

    __slots__ = ("_m",)

    def __init__(self, inner: "_muster.Model"):
        self._m = inner

    @property
    def y_star(self) -> np.ndarray:
        return self._m.y_star

    @property
    def weights(self) -> np.ndarray:
        return self._m.weights

    @property
    def cv_obs(self) -> np.ndarray:
        return self._m.cv_obs

    @property
    def cv_div(self) -> np.ndarray:
        return self._m.cv_div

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

    @property
    def confidence(self) -> "Optional[_muster.Confidence]":
        """How sure the model is, or None: ``level``, ``replicates``, per-cell intervals
        ``weights_lo``/``weights_hi`` and ``y_star_lo``/``y_star_hi`` (M x U) and per task
        ``order_probability`` (M), the share of bootstrap models ranking its traits as
        this one does (docs/confidence.md)."""
        return self._m.confidence

    def to_json(self) -> str:
        """The model document (``muster.model/4`` JSON with a confidence, else
        ``muster.model/3``), as ``muster learn`` writes it."""
        return self._m.to_json()

    @staticmethod
    def from_json(text: str) -> "Model":
        return Model(_muster.Model.from_json(text))

    def allocate(self, q: Any, available: Sequence[int], **kwargs: Any) -> Allocation:
        """``muster.allocate(q, available, model=self, **kwargs)``."""
        return _muster.allocate(q, available, model=self._m, **kwargs)

    def allocate_many(self, qs: Any, available: Any, **kwargs: Any) -> List[Allocation]:
        """``muster.allocate_many(qs, available, model=self, **kwargs)``."""
        return _muster.allocate_many(qs, available, model=self._m, **kwargs)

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
        try:
            self._a.add(_f64(q, 2, "q"), _i64(x, 2, "x"), None if available is None else list(available))
        except (TypeError, OverflowError) as e:
            raise _arguments(e) from None

    def add_batch(self, qs: Any, xs: Any) -> None:
        """Demonstrations as 3-d arrays: ``qs`` N x S x U and ``xs`` N x M x S, read in place
        when they are float64 and int64. The whole batch is checked before any
        of it is added; the error names the first bad demonstration (``item i``)."""
        self._a.add_batch(_f64(qs, 3, "qs"), _i64(xs, 3, "xs"))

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


# allocate(q, available, *, y_star=None, weights=None, model=None, assign_all=False,
#          task_size=None, top_k=None, method="preference", objective="squared",
#          exact=True, time_limit_ms=1000, formula=None) -> Allocation
# allocate_many(qs, available, *, ...the same..., threads=0) -> list[Allocation]
#
# The extension's own functions (their docstrings say what they do; _muster.pyi types
# them): the arguments are read and checked in Rust, with no Python call in between, as a
# call costs a few µs in all. Arguments of a wrong Python type (a string for a number)
# raise TypeError; values muster cannot take raise the MusterError subclass of their kind.
allocate = _muster.allocate
allocate_many = _muster.allocate_many


def _allocation(r: Mapping[str, Any], cls: type, **extra: Any) -> Any:
    """An allocation reply (the wire's fields, as a dict) as ``cls``."""
    x = np.asarray(r["x"], dtype=np.int64)
    if x.ndim != 2:
        x = x.reshape(len(r["x"]), -1)
    return cls(
        x=x,
        objective=float(r["objective"]),
        lower_bound=float(r["lower_bound"]),
        optimal=bool(r["optimal"]),
        traits_used=list(r["traits_used"]),
        solve_micros=int(r["solve_micros"]),
        model_version=r.get("model_version"),
        **extra,
    )
