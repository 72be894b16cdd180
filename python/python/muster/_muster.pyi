# Type stubs of the extension module (the Rust core); the documented API is muster/__init__.py.
# Arrays are read in place: float64 and int64 of C layout (muster/__init__.py copies others).
from typing import Optional, Sequence, Union

import numpy as np
import numpy.typing as npt

F64 = npt.NDArray[np.float64]
I64 = npt.NDArray[np.int64]

__version__: str

class MusterError(Exception):
    kind: str

class InvalidInputError(MusterError): ...
class ParseError(MusterError): ...
class DimensionMismatchError(MusterError): ...
class InfeasibleError(MusterError): ...
class NoModelError(MusterError): ...
class SolverError(MusterError): ...
class TimeoutError(MusterError): ...
class LimitExceededError(MusterError): ...
class IoError(MusterError): ...

class WeightParams: ...

def weight_params(
    formula: str = "scaled",
    alpha: Optional[float] = None,
    beta: Optional[float] = None,
    tau: Optional[float] = None,
    c: Optional[float] = None,
) -> WeightParams: ...

class Confidence:
    method: str
    level: float
    replicates: int
    weights_lo: F64
    weights_hi: F64
    y_star_lo: F64
    y_star_hi: F64
    order_probability: F64

class Model:
    confidence: Optional[Confidence]
    y_star: F64
    weights: F64
    cv_obs: F64
    cv_div: F64
    n: int
    version: int
    tasks: int
    traits: int
    kind: str
    formula: str
    def to_json(self) -> str: ...
    @staticmethod
    def from_json(text: str) -> Model: ...
    @staticmethod
    def load(path: str) -> Model: ...

class Accumulator:
    n: int
    def __init__(self, params: WeightParams, half_life: Optional[float] = None) -> None: ...
    def add(self, q: F64, x: I64, available: Optional[Sequence[int]] = None) -> None: ...
    def add_batch(self, qs: F64, xs: I64) -> None: ...
    def add_jsonl(self, path: str) -> int: ...
    def merge(self, other: Accumulator) -> None: ...
    def model(self) -> Model: ...

class Allocation:
    x: I64
    objective: float
    lower_bound: float
    optimal: bool
    traits_used: list[int]
    solve_micros: int
    core_micros: Optional[int]
    model_version: Optional[int]
    def __new__(
        cls,
        *,
        x: I64,
        objective: float,
        lower_bound: float,
        optimal: bool,
        traits_used: list[int],
        solve_micros: int,
        model_version: Optional[int] = None,
        core_micros: Optional[int] = None,
    ) -> Allocation: ...

def allocate(
    q: npt.ArrayLike,
    available: npt.ArrayLike,
    *,
    y_star: Optional[npt.ArrayLike] = None,
    weights: Optional[npt.ArrayLike] = None,
    model: Optional[object] = None  # a muster.Model or a _muster.Model,
    assign_all: bool = False,
    task_size: Optional[Sequence[Sequence[int]]] = None,
    top_k: Optional[int] = None,
    method: str = "preference",
    objective: str = "squared",
    exact: bool = True,
    time_limit_ms: int = 1000,
    formula: Optional[str] = None,
) -> Allocation: ...

def allocate_many(
    qs: Union[npt.ArrayLike, Sequence[npt.ArrayLike]],
    available: npt.ArrayLike,
    *,
    y_star: Optional[npt.ArrayLike] = None,
    weights: Optional[npt.ArrayLike] = None,
    model: Optional[object] = None  # a muster.Model or a _muster.Model,
    assign_all: bool = False,
    task_size: Optional[Sequence[Sequence[int]]] = None,
    top_k: Optional[int] = None,
    method: str = "preference",
    objective: str = "squared",
    exact: bool = True,
    time_limit_ms: int = 1000,
    formula: Optional[str] = None,
    threads: int = 0,
) -> list[Allocation]: ...

def error_of_kind(kind: str, message: str) -> MusterError: ...
