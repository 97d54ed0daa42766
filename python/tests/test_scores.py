"""The Python package on real data: GRASS chairs from the shared datasets (the tests fail when
they are missing, unless SCORES_SKIP_DATA_TESTS is set), synthetic boxes, errors."""

import json
import os
import re
from pathlib import Path

import numpy as np
import pytest

import scores

REPO = Path(__file__).resolve().parents[2]
SHARED = Path(os.environ.get("SCORES_DATA", REPO.parent / "shared" / "data"))


def shared(rel):
    path = SHARED / rel
    if not path.exists():
        if os.environ.get("SCORES_SKIP_DATA_TESTS"):
            pytest.skip(f"{path} is missing")
        raise AssertionError(f"{path} is missing: these tests need the shared datasets")
    return path


@pytest.fixture(scope="module")
def grass(tmp_path_factory):
    out = tmp_path_factory.mktemp("data") / "grass"
    n = scores.import_dataset("grass", shared("grass-chairs"), out)
    assert n == 2459
    return out


@pytest.fixture(scope="module")
def model():
    return scores.Model.load("chair")


def chair_boxes():
    """A seat, a back and four legs (12 numbers per box, axis-aligned)."""
    def box(c, l):
        return list(c) + list(l) + [1, 0, 0, 0, 1, 0]
    rows = [box((0, 0.45, 0), (0.5, 0.05, 0.44)), box((0, 0.75, -0.2), (0.5, 0.55, 0.04))]
    for x in (-0.22, 0.22):
        for z in (-0.19, 0.19):
            rows.append(box((x, 0.21, z), (0.04, 0.42, 0.05)))
    return np.array(rows, dtype=np.float64)


def test_boxes_round_trip_through_shapes_and_json(tmp_path):
    boxes = chair_boxes()
    s = scores.Shape.from_boxes("c", boxes, category="chair", labels=["seat", "back"] + ["leg"] * 4)
    assert len(s) == 6 and s.has_hierarchy and s.category == "chair"
    np.testing.assert_allclose(s.boxes(), boxes, atol=1e-12)
    assert s.placed_boxes().shape == (6, 12)
    s.save(tmp_path / "c.json")
    back = scores.Shape.load(tmp_path / "c.json")
    np.testing.assert_allclose(back.boxes(), boxes, atol=1e-12)
    assert back.labels[0] == "seat"
    again = scores.Shape.from_json(back.to_json())
    assert again.id == "c" and len(again) == 6
    assert re.search(r"^parts\s+6 ", s.summary(), re.M), s.summary()


def test_bad_input_raises_scores_error(tmp_path):
    with pytest.raises(scores.ScoresError, match="12 columns"):
        scores.Shape.from_boxes("x", np.zeros((2, 11)))
    with pytest.raises(scores.ScoresError, match="box 0"):
        scores.Shape.from_boxes("x", np.full((1, 12), np.nan))
    with pytest.raises(scores.ScoresError, match="nope.json"):
        scores.Shape.load(tmp_path / "nope.json")
    with pytest.raises(scores.ScoresError, match="shipped model"):
        scores.Model.load("sofa")
    with pytest.raises(scores.ScoresError, match="kind"):
        scores.import_dataset("ply", tmp_path, tmp_path / "out")


def test_two_grass_chairs_compose_into_one_standing_chair(grass, model):
    assert len(scores.load_dataset(grass, split="test")) == 485
    shapes = {s.id: s for s in scores.load_dataset(grass)}
    assert len(shapes) == 2459
    a, b = shapes["grass-0010"], shapes["grass-0300"]
    # Upper parts of a (at or above its seat), lower parts of b.
    cut_a = np.median(a.boxes()[:, 1])
    cut_b = np.median(b.boxes()[:, 1])
    upper = [i for i, bx in enumerate(a.boxes()) if bx[1] >= cut_a]
    lower = [i for i, bx in enumerate(b.boxes()) if bx[1] < cut_b]
    assert upper and lower
    r = scores.compose(model, [(a, upper), (b, lower)], seed=1)
    assert r.final_energy <= r.initial_energy
    assert len(r.input) == len(upper) + len(lower)
    card = scores.scorecard(r.shape)
    assert card["floating_boxes"] == 0 and card["stands"], card
    prov = r.shape.provenance
    assert {p[0] for p in prov if p} <= {"grass-0010", "grass-0300"}
    log = r.log()
    assert log and all("energy" in row for row in log)
    assert isinstance(r.change_details(), list)
    assert model.energy(r.shape) > 0


def test_render_export_and_trimesh(tmp_path, grass):
    s = scores.load_dataset(grass, split="test")[0]
    img = s.render(120, 90, views=2)
    assert img.shape == (90, 240, 3) and img.dtype == np.uint8
    assert (img != img[0, 0]).any(axis=2).mean() > 0.05  # the chair shows
    s.export(tmp_path / "s.glb")
    s.export(tmp_path / "s.obj")
    trimesh = pytest.importorskip("trimesh")
    scene = trimesh.load(tmp_path / "s.glb")
    assert len(scene.geometry) >= 1
    boxes = scores.to_trimesh(s)
    assert len(boxes.geometry) == len(s.placed_boxes())
    # The boxes' volumes are the product of their lengths.
    vol = sum(g.volume for g in boxes.geometry.values())
    assert vol == pytest.approx(float(np.prod(s.placed_boxes()[:, 3:6], axis=1).sum()), rel=1e-6)


def test_the_compose_job_writes_a_result_folder(tmp_path, grass, model):
    shapes = sorted((grass / "shapes").glob("grass-00*.json"))[:2]
    report = scores.compose_files(model, [(shapes[0], [0, 1]), (shapes[1], None)], tmp_path / "out", pictures=False)
    assert report["output_parts"] >= 2
    for f in ["composed.json", "composed.glb", "report.json", "input.json"]:
        assert (tmp_path / "out" / f).exists(), f
    with pytest.raises(scores.ScoresError, match="earlier run"):
        scores.compose_files(model, [(shapes[0], [0, 1]), (shapes[1], None)], tmp_path / "out", pictures=False)
    json.loads((tmp_path / "out" / "report.json").read_text())


def test_shipped_models_and_categories():
    names = [m["name"] for m in scores.shipped_models()]
    assert names == ["chair", "partnet-chair", "partnet-table", "partnet-storage"]
    assert scores.Model.load("partnet-table").category == "table"
    # A shape without a category composes with the chair model.
    s = scores.Shape.from_boxes("u", chair_boxes())
    assert s.category is None
    r = scores.compose(scores.Model.load(), [(s, [0, 1]), (s, [2, 3, 4, 5])])
    assert len(r.shape) >= 5


def test_structmerge_trials_are_scored_like_the_bench(grass, model):
    shape = scores.load_dataset(grass, split="test")[3]
    n = len(shape)
    inp, truth = scores.structmerge_trial(shape, list(range(n // 2)), list(range(n // 2, n)), seed=2)
    before = scores.merge_error(inp, truth)
    assert before > 0 and scores.merge_error(truth, truth) == pytest.approx(0, abs=1e-9)
    r = scores.compose(model, [inp], eta=1.0, attach=False, keep_contact=False, as_placed=True)
    assert scores.merge_error(r.shape, truth) < before
    with pytest.raises(scores.ScoresError, match="groups"):
        scores.structmerge_trial(shape, [], [0])
