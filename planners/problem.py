"""Everything a planner derives from an instance before it schedules (built inside R_C)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from .conflicts import (
    DEFAULT_SLICE_FACTOR,
    ConflictModel,
    build_conflict_model,
    update_conflict_model,
)
from .instance import Instance
from .precedence import PrecedenceGraph
from .timing import TimingModel, realize
from .trajectory import Trajectory


@dataclass(frozen=True, eq=False)
class Problem:
    """An instance with its conflict model, timing model and precedence graph."""

    instance: Instance
    conflicts: ConflictModel
    timing: TimingModel
    precedence: PrecedenceGraph
    # A plan of this instance to start from (a MAPF solver's, an earlier run's), in robot
    # order; planners that take one (`Planner.accepts_hint`) may use it, the others ignore it.
    hint: tuple[Trajectory, ...] | None = None

    @classmethod
    def build(
        cls,
        instance: Instance,
        slice_factor: float | None = DEFAULT_SLICE_FACTOR,
        hint: Sequence[Trajectory] | None = None,
        memory_limit: float | None = None,
    ) -> Problem:
        """The models of `instance`; `memory_limit` (bytes) refuses a conflict model that would
        not fit (`conflicts.ModelTooLarge`)."""
        conflicts = build_conflict_model(
            instance, slice_factor=slice_factor, memory_limit=memory_limit
        )
        return cls._of(instance, conflicts, hint)

    @classmethod
    def _of(
        cls, instance: Instance, conflicts: ConflictModel, hint: Sequence[Trajectory] | None
    ) -> Problem:
        """The timing model and precedence graph that follow from a conflict model."""
        return cls(
            instance=instance,
            conflicts=conflicts,
            timing=TimingModel.build(instance, conflicts),
            precedence=PrecedenceGraph.from_conflicts(conflicts),
            hint=None if hint is None else tuple(hint),
        )

    def with_paths(self, paths: Mapping[int, np.ndarray]) -> Problem:
        """The problem of the instance with the paths of some robots replaced
        (`Instance.with_paths`), its conflict model updated rather than rebuilt (the boxes of
        the other pairs stay: a re-routing move changes a few of many paths). No hint."""
        instance = self.instance.with_paths(paths)
        return self._of(instance, update_conflict_model(self.conflicts, instance, paths), None)

    def realize(self, schedule: list[np.ndarray]) -> list[Trajectory]:
        """Realized trajectories of an ideal schedule (one departure array per robot)."""
        t = self.timing
        return [
            Trajectory(
                robot.id,
                realize(
                    t.checkpoints[r],
                    schedule[r],
                    t.vmax[r],
                    t.tau[r],
                    t.moving[r] if t.legs[r] else None,
                ),
            )
            for r, robot in enumerate(self.instance.robots)
        ]

    def actuation_time(self, schedule: list[np.ndarray]) -> float:
        """R_A of a schedule: the latest real arrival (ideal arrival + tau)."""
        return max(self.timing.arrival(r, dep) for r, dep in enumerate(schedule))

    def stats(self) -> dict:
        return {
            "boxes": self.conflicts.n_boxes,
            "conflict_pairs": int(len(self.conflicts.pairs())),
            "checkpoints": int(self.timing.offset[-1]),
            "precedence_edges": self.precedence.n_edges,
            "conflict_model_seconds": self.conflicts.build_seconds,
        }
