"""Type stubs of the scores._scores extension (see scores/__init__.py for the wrappers)."""

from pathlib import Path
from typing import List, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

PathLike = Union[str, Path]

class ScoresError(Exception):
    """An error from the scores library (the message names the file or option and the problem)."""

class Shape:
    """A shape: parts (oriented boxes with optional labels, meshes and provenance) and an
    optional binary hierarchy of adjacency and symmetry nodes."""

    @staticmethod
    def load(path: PathLike) -> "Shape": ...
    @staticmethod
    def from_json(text: str) -> "Shape": ...
    @staticmethod
    def from_boxes(
        id: str,
        boxes: npt.NDArray[np.float64],
        hierarchy: bool = True,
        category: Optional[str] = None,
        labels: Optional[Sequence[str]] = None,
    ) -> "Shape": ...
    def save(self, path: PathLike) -> None: ...
    def to_json(self) -> str: ...
    @property
    def id(self) -> str: ...
    @property
    def category(self) -> Optional[str]: ...
    @category.setter
    def category(self, value: Optional[str]) -> None: ...
    @property
    def folder(self) -> Optional[Path]: ...
    @property
    def labels(self) -> List[Optional[str]]: ...
    @property
    def meshes(self) -> List[Optional[str]]: ...
    @property
    def provenance(self) -> List[Optional[Tuple[str, int]]]: ...
    @property
    def has_hierarchy(self) -> bool: ...
    def __len__(self) -> int: ...
    def boxes(self) -> npt.NDArray[np.float64]: ...
    def placed_boxes(self) -> npt.NDArray[np.float64]: ...
    def build_hierarchy(self) -> None: ...
    def summary(self) -> str: ...
    def scorecard_json(self) -> str: ...
    def render(self, width: int = 400, height: int = 400, views: int = 1) -> npt.NDArray[np.uint8]: ...
    def export(self, path: PathLike, meshes: bool = True) -> None: ...

class Model:
    """A trained SCORES model, loaded once."""

    @staticmethod
    def load(spec: PathLike = "chair") -> "Model": ...
    @property
    def category(self) -> Optional[str]: ...
    def energy(self, shape: Shape) -> float: ...

class Composition:
    """What a composition did."""

    shape: Shape
    input: Shape
    changes: List[str]
    changes_json: str
    log_json: str
    initial_energy: float
    final_energy: float
    added: List[int]
    removed: int
    seconds: float

def compose(
    model: Model,
    sources: Sequence[Tuple[Shape, Optional[Sequence[int]], Optional[Sequence[float]]]],
    iterations: int,
    eta: float,
    seed: int,
    attach: bool,
    keep_contact: bool,
    structural_edits: bool,
    resample: bool,
    adjust: bool,
    as_placed: bool = False,
) -> Composition: ...
def compose_files(
    model: Model,
    sources: Sequence[Tuple[str, Optional[Sequence[int]]]],
    out: str,
    iterations: int,
    eta: float,
    seed: int,
    pictures: bool,
    docking: bool,
    force: bool,
) -> str: ...
def import_dataset(
    kind: str,
    input: PathLike,
    out: PathLike,
    category: Optional[str] = None,
    seed: int = 0,
    test_fraction: float = 0.2,
    force: bool = False,
    segmentation: Optional[int] = None,
) -> int: ...
def load_dataset(folder: PathLike, split: Optional[str] = None) -> List[Shape]: ...
def shipped_models_json() -> str: ...
def structmerge_trial(
    shape: Shape, a: Sequence[int], b: Sequence[int], noise: float = 0.05, distance: float = 0.2, seed: int = 0
) -> Tuple[Shape, Shape]: ...
def merge_error(output: Shape, truth: Shape) -> float: ...
