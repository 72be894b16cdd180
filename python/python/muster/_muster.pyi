# Type stubs of the extension module (the Rust core); the documented API is muster/__init__.py.
from typing import Optional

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

class Model:
    y_star: list[list[float]]
    weights: list[list[float]]
    cv_obs: list[list[Optional[float]]]
    cv_div: list[Optional[float]]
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
    def add(self, q: list[list[float]], x: list[list[int]], available: Optional[list[int]] = None) -> None: ...
    def add_jsonl(self, path: str) -> int: ...
    def merge(self, other: Accumulator) -> None: ...
    def model(self) -> Model: ...

def allocate(
    q: list[list[float]],
    available: list[int],
    *,
    y_star: Optional[list[list[float]]] = None,
    weights: Optional[list[list[float]]] = None,
    model: Optional[Model] = None,
    assign_all: bool = False,
    task_size: Optional[list[list[int]]] = None,
    top_k: Optional[int] = None,
    method: str = "preference",
    objective: str = "squared",
    exact: bool = True,
    time_limit_ms: int = 1000,
    formula: Optional[str] = None,
) -> dict: ...

def error_of_kind(kind: str, message: str) -> MusterError: ...
