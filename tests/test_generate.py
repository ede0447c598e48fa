"""The instance generator: reproducible, valid, sequentially feasible by default."""

from __future__ import annotations

import numpy as np
import pytest

from stsf.benchmarks.instances.generate import FAMILIES, GenerationError, generate
from stsf.planners.conflicts import build_conflict_model
from stsf.planners.instance import Instance
from stsf.planners.precedence import PrecedenceGraph

CASES = [
    ("paper", {}),
    ("formation", {"pattern": "grid"}),
    ("formation", {"pattern": "circle"}),
    ("formation", {"pattern": "ring"}),
    ("formation", {"pattern": "text"}),
    ("crossing", {}),
    ("corridor", {}),
]


@pytest.mark.parametrize("family, params", CASES)
def test_reproducible_valid_and_sequentially_feasible(family, params):
    a = generate(family, 40, 7, **params)
    b = generate(family, 40, 7, **params)
    assert a.to_dict() == b.to_dict()
    assert generate(family, 40, 8, **params).to_dict() != a.to_dict()
    again = Instance.from_dict(a.to_dict())  # passes validation: no overlapping ends
    assert again.n == 40
    graph = PrecedenceGraph.from_conflicts(build_conflict_model(a))
    assert graph.topological_order() is not None
    assert a.meta["family"] == family and a.meta["seed"] == 7 and a.meta["n_robots"] == 40
    assert a.meta["generator"]["params"]


def test_paper_family_matches_the_paper_setting():
    inst = generate("paper", 240, 1)
    lengths = np.array([r.length for r in inst.robots])
    assert inst.meta["generator"]["params"]["field"] == 50.0
    assert 22 < lengths.mean() < 30
    assert abs(np.mean([r.radius for r in inst.robots]) - 0.30) < 0.02
    assert abs(np.mean([r.vmax for r in inst.robots]) - 0.15) < 0.01
    big = generate("paper", 480, 1)  # density kept: the field grows with sqrt(n)
    assert big.meta["generator"]["params"]["field"] == pytest.approx(50 * 2**0.5)


def test_deadlocks_allowed_can_produce_cycles():
    cyclic = 0
    for seed in range(1, 6):
        inst = generate("paper", 150, seed, allow_deadlocks=True, field=25)
        graph = PrecedenceGraph.from_conflicts(build_conflict_model(inst))
        cyclic += graph.topological_order() is None
    assert cyclic > 0


def test_bad_parameters_are_refused():
    with pytest.raises(GenerationError, match="unknown family"):
        generate("nope", 3, 1)
    with pytest.raises(GenerationError, match="unknown parameter"):
        generate("paper", 3, 1, colour="red")
    with pytest.raises(GenerationError, match="pattern"):
        generate("formation", 3, 1, pattern="hexagon")
    with pytest.raises(GenerationError, match="crowded"):
        generate("paper", 400, 1, field=5)
    assert set(FAMILIES) >= {"paper", "formation", "crossing"}
