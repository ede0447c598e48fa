"""The tuned constants of `stsf-lns`, in one place, each with the measurement behind it.

`LNSPolicy` is a parameter of the planner (`stsf-lns`'s `policy`): the defaults are what the
measurements in docs/DESIGN.md §13-14 chose; tests and studies pass other values instead of
patching module constants.
"""

from __future__ import annotations

from dataclasses import dataclass

from ...paths.planning import CROWDED_ROBOTS, CROWDED_SHARE, crowded_fleet

# stop=rt: after stsf-n's own run (phase 0) the later phases lose at most this share of its R_T
# (half the 0.5 % that issue 14 allows: the other half is timing noise between two runs). A
# planner parameter (`loss_cap`), not a policy constant: users turn it off.
DEFAULT_LOSS_CAP = 0.0025


@dataclass(frozen=True)
class LNSPolicy:
    """How `stsf-lns` decides between its phases (module docstring)."""

    # R_A within this share counts as "not worse": ties are kept only for a lower sum.
    tie_tolerance: float = 1e-9
    # Seconds a schedule may break a box by and still be feasible (rounding of longest paths).
    box_tolerance: float = 1e-9
    # Re-routing batches tried in a row without a gain before the phase ends (each builds a
    # model: three failed batches of the robots that wait longest rarely precede a gain).
    reroute_tries: int = 3
    # Where paths may change, phase 0 waits for its next gain at most as long as it took to
    # the last one, and at least this long (s): stsf-n's own stop binds only on fixed paths
    # (warehouse at 200 agents, avoid-endpoints: 373 s for 631 -> 625 s of R_A).
    phase_0_patience: float = 1.0
    # Building a CP-SAT model takes 13-20 us per variable, chain, row and decision (four map,
    # crossing and paper instances): the whole-instance run starts only where that fits.
    cpsat_seconds_per_element: float = 2e-5
    # A discrete MAPF plan is tried when phase 0's R_A is at least this many times the static
    # bound: robots wait most of the time, stepping aside beats waiting.
    discrete_trigger: float = 1.5
    # ... or this many times (stsf-1's R_A) where robots cover at least `dense_share` of the
    # free cells: always, since there stepping aside pays even at the paths' bound, whose
    # paths are no bound for a discrete plan (room-32-32-4 at 50 agents, 7 % of the cells,
    # scenario 1: stsf-1 at 1.03 x its paths' bound, 62.7 s; the discrete plan 49.0 s), while
    # on sparse maps new routes do better (warehouse at 200 agents, 3.5 %: 178.5 s re-routed
    # against 199.5 s on a discrete plan's paths).
    discrete_trigger_dense: float = 1.0
    dense_share: float = 0.05
    # The discrete plan is refined for this share of the gap, at most `discrete_seconds`, in
    # nominal seconds of work (heuristics/reroute.py: REFINE_EXPANSIONS_PER_SECOND).
    discrete_share: float = 0.05
    discrete_seconds: float = 3.0
    # Below this share of phase 0's plan compacted the discrete plan is the result at once;
    # above it the search goes on and must beat it (empty-16-16 at 50 agents: 23.0 s discrete,
    # 20.2 s searched; random-64-64-20 at 300: 17.8 s of R_C for no gain below 0.9).
    discrete_clear: float = 0.9
    # LaCAM's search where no other plan exists (a cycle no ordering gets round), in seconds.
    discrete_search_seconds: float = 30.0
    # The route plan is final unless the box model's search may gain more than it costs: that
    # cost per pair of robots sharing a cell of their paths (the box pipeline's R_C per box on
    # the shared maps, 16-50 us, times 2.1-3.3 boxes per such pair).
    route_box_seconds: float = 1e-4
    # ... and its memory from the same count: at most this many boxes per such pair (the
    # largest ratio on the shared maps), each `conflicts.BYTES_PER_BOX`.
    boxes_per_shared_cell: float = 3.3
    # Route plans are not made where more than `crowded_robots` robots cover more than this
    # share of the free cells (`crowded_fleet`): most of them cannot follow their paths behind
    # the others (a goal on the way) and search the map for a way round, where a discrete MAPF
    # plan, in which robots step aside, does the job. At 3,000 robots (6.4-10.6 % of the free
    # cells) the discrete plan's R_T beat the route plan's on Paris_1_256 and den520d (the
    # congestion-routed import cost 80-150 s; on shortest paths the route plan failed), not on
    # warehouse-20-40-10-2-2 (507 vs 466 s); at 10,000 (26 %) routing took hours. Small fleets
    # are cheap to route however crowded (empty-16-16 at 50 agents, 20 %: the route plan 22.1 s
    # against 26.4 s without it, scenario 4).
    route_max_share: float = CROWDED_SHARE
    crowded_robots: int = CROWDED_ROBOTS
    # A safe common-time plan this close to the static bound ends the search under rt: a
    # search could gain at most this share, less than building the conflict model costs.
    common_time_share: float = 0.01
    # Operators are drawn by their smoothed R_A gain per second, each keeping this floor share
    # so that one that has not paid yet is still tried now and then.
    operator_floor: float = 0.1
    # CP-SAT neighbourhoods grow by this factor (+1) after a success or a quick proof (one
    # within `quick_share` of its limit) and shrink by `shrink` after a time-out.
    grow: float = 1.25
    shrink: float = 0.8
    quick_share: float = 0.25
    min_cpsat_size: int = 3

    def crowded_fleet(self, robots: int, free_cells: int) -> bool:
        """Whether `robots` on a map of `free_cells` are a fleet too crowded for route plans
        (`paths.planning.crowded_fleet` at this policy's share and count)."""
        return crowded_fleet(robots, free_cells, self.route_max_share, self.crowded_robots)
