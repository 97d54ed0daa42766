"""SCORES: shape composition with recursive substructure priors.

Load a model once (``Model.load("chair")`` or a model folder), then compose parts of shapes::

    import scores
    model = scores.Model.load("chair")
    a, b = scores.Shape.load("a.json"), scores.Shape.load("b.json")
    result = scores.compose(model, [(a, [0, 1]), (b, [2, 3, 4, 5])])
    result.shape.save("composed.json")

Boxes are numpy arrays of 12 numbers per box: centre (x, y, z), lengths along axis 1, axis 2
and their cross product, axis 1 (x, y, z), axis 2 (x, y, z). Errors raise ``ScoresError`` with
the library's message.
"""

from __future__ import annotations

import json
from typing import Iterable, Optional, Sequence, Tuple, Union

from ._scores import (  # noqa: F401  (re-exported)
    Composition,
    Model,
    ScoresError,
    Shape,
    import_dataset,
    load_dataset,
    merge_error,
    structmerge_trial,
)
from . import _scores

__all__ = [
    "Composition",
    "Model",
    "ScoresError",
    "Shape",
    "compose",
    "compose_files",
    "import_dataset",
    "load_dataset",
    "merge_error",
    "structmerge_trial",
    "shipped_models",
    "scorecard",
    "to_trimesh",
]

SourceLike = Union[Shape, Tuple[Shape, Optional[Sequence[int]]], Tuple[Shape, Optional[Sequence[int]], Sequence[float]]]


def _source(s: SourceLike):
    if isinstance(s, Shape):
        return (s, None, None)
    if len(s) == 2:
        shape, parts = s
        offset = None
    elif len(s) == 3:
        shape, parts, offset = s
    else:
        raise ScoresError(f"a source is a Shape, (shape, parts) or (shape, parts, offset), got {s!r}")
    return (
        shape,
        None if parts is None else [int(p) for p in parts],
        None if offset is None else [float(x) for x in offset],
    )


def compose(
    model: Model,
    sources: Iterable[SourceLike],
    *,
    iterations: int = 20,
    eta: float = 0.7,
    seed: int = 0,
    attach: bool = True,
    keep_contact: bool = True,
    structural_edits: bool = True,
    resample: bool = True,
    adjust: bool = True,
    as_placed: bool = False,
) -> Composition:
    """Composes parts of several shapes into one with a loaded model.

    ``sources``: shapes (all their parts), or ``(shape, part_indices)`` or
    ``(shape, part_indices, (dx, dy, dz))`` tuples. The result holds the composed shape (each
    part's provenance says where it came from), the assembled input, the structural changes
    (``changes`` in words, ``change_details()`` as dicts) and the per-iteration ``log()``.
    ``eta`` is the structural-change threshold (1: never add or remove parts). With
    ``as_placed`` the one whole shape given is composed where it is, with its own hierarchy (no
    assembly: how StructMerge composes ``structmerge_trial`` inputs).
    """
    return _scores.compose(
        model,
        [_source(s) for s in sources],
        iterations,
        float(eta),
        seed,
        attach,
        keep_contact,
        structural_edits,
        resample,
        adjust,
        as_placed,
    )


def compose_files(
    model: Model,
    sources: Iterable[Tuple[str, Optional[Sequence[int]]]],
    out: str,
    *,
    iterations: int = 20,
    eta: float = 0.7,
    seed: int = 0,
    pictures: bool = True,
    docking: bool = True,
    force: bool = False,
) -> dict:
    """The whole ``scores compose`` job: shape files in, a result folder ``out`` out
    (composed.json / .glb / .obj with the source meshes, report.json, pictures). Returns the
    report as a dict."""
    srcs = [(str(p), None if parts is None else [int(i) for i in parts]) for p, parts in sources]
    text = _scores.compose_files(model, srcs, str(out), iterations, float(eta), seed, pictures, docking, force)
    return json.loads(text)


def shipped_models() -> list:
    """The models inside the package: name, category and training data of each."""
    return json.loads(_scores.shipped_models_json())


def scorecard(shape: Shape) -> dict:
    """Plausibility measures that do not come from a model: floating boxes, interpenetration,
    bilateral symmetry error, whether the shape stands, and more."""
    return json.loads(shape.scorecard_json())


def to_trimesh(shape: Shape):
    """The shape's boxes (symmetry instances included) as one ``trimesh.Trimesh`` per box, in
    a ``trimesh.Scene`` (needs trimesh)."""
    import numpy as np
    import trimesh

    scene = trimesh.Scene()
    for i, b in enumerate(shape.placed_boxes()):
        centre, lengths, a1, a2 = b[0:3], b[3:6], b[6:9], b[9:12]
        a3 = np.cross(a1, a2)
        transform = np.eye(4)
        transform[:3, 0], transform[:3, 1], transform[:3, 2] = a1, a2, a3
        transform[:3, 3] = centre
        scene.add_geometry(trimesh.creation.box(extents=lengths, transform=transform), node_name=f"box{i}")
    return scene


def _change_details(self: Composition) -> list:
    return json.loads(self.changes_json)


def _log(self: Composition) -> list:
    return json.loads(self.log_json)


Composition.change_details = _change_details  # type: ignore[attr-defined]
Composition.log = _log  # type: ignore[attr-defined]
Shape.to_trimesh = to_trimesh  # type: ignore[attr-defined]
Shape.scorecard = scorecard  # type: ignore[attr-defined]
