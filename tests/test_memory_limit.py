"""The conflict model's memory bound (DESIGN §5): a model that would not fit is refused before
it is built, with one line naming the cause; stsf-lns keeps its route plan instead."""

from __future__ import annotations

import argparse

import pytest

from stsf.benchmarks.argtypes import byte_size
from stsf.benchmarks.cli import main
from stsf.benchmarks.instances.generate import generate
from stsf.benchmarks.instances.mapimport import import_movingai
from stsf.benchmarks.instances.movingai import vendored_map
from stsf.planners.conflicts import BYTES_PER_BOX, ModelTooLarge, build_conflict_model
from stsf.planners.registry import make_planner
from stsf.planners.verify import verify


def test_a_model_over_the_limit_is_refused_before_it_is_built():
    inst = generate("crossing", 20, 1)
    boxes = build_conflict_model(inst).n_boxes
    assert build_conflict_model(inst, memory_limit=(boxes + 1) * BYTES_PER_BOX).n_boxes == boxes
    with pytest.raises(ModelTooLarge, match="boxes"):
        build_conflict_model(inst, memory_limit=boxes * BYTES_PER_BOX / 2)
    with pytest.raises(ModelTooLarge, match="over the memory limit"):
        make_planner("stsf-n", memory_limit=1000).plan(inst)


def test_solve_refuses_with_one_line_and_writes_nothing(tmp_path, capsys):
    path, out = tmp_path / "inst.json", tmp_path / "sol.json"
    generate("crossing", 20, 1).save(path)
    code = main(["solve", str(path), "--planner", "stsf-1", "--memory-limit", "1K", "-o", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "memory limit" in err[0] and "--memory-limit" in err[0]
    assert not out.exists()


def test_stsf_lns_keeps_its_route_plan_where_the_box_model_would_not_fit():
    inst = import_movingai(
        vendored_map("random-32-32-10"), vendored_map("random-32-32-10-random-1.scen"), agents=60
    ).instance
    result = make_planner("stsf-lns", memory_limit=10_000).plan(inst)
    assert result.stats["start"] == "timed routes on the reservation table"
    assert result.stats["routes"]["box_model_fits"] is False
    assert verify(inst, result.to_solution(inst, "stsf-lns")).valid


@pytest.mark.parametrize(
    ("text", "value"),
    [("16G", 16 * 1024**3), ("512MiB", 512 * 1024**2), ("2e9", 2e9), ("1.5kb", 1536.0)],
)
def test_memory_sizes(text, value):
    assert byte_size(text) == value


@pytest.mark.parametrize("text", ["", "G", "-1G", "lots", "0"])
def test_bad_memory_sizes(text):
    with pytest.raises(argparse.ArgumentTypeError):
        byte_size(text)
