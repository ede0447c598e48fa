"""`stsf-lns`: large-neighbourhood search on top of STSF, the toolkit's recommended planner.

It runs as a list of phases (DESIGN §17; lns/phases.py), each on one shared search
state (lns/state.py), with its tuned constants in one policy (lns/policy.py):

- before any model: a synchronised plan where it keeps every pair apart, and on maps the route
  plan, timed routes on the reservation table (lns/early.py, heuristics/routes.py);
- the start: stsf-1's plan;
- phase 0b on crowded maps: a discrete MAPF plan (lns/discrete.py);
- phase 0: stsf-n itself, to its Lemma-1 stop, no model built; under `rt` what follows is
  loss-capped against that point's R_T (planners/stopping.LossGuard);
- phase 1: the ordering evolution, every plan retimed (earliest schedule of its box orders);
- phase 1b on maps: re-routing the robots that set R_A;
- phase 2: CP-SAT on the whole instance when it is small, else on neighbourhoods of robots
  (lns/operators.py), mixed with evolution steps by their R_A gain per second;
- compaction: on maps the final plan is moved earlier under the cruise bounds (lns/finish.py).

Every candidate plan is *retimed*: its order per box is kept and every robot moves to the
earliest schedule of those orders, which is feasible and never later. Moves are kept when R_A
does not get worse (ties only when the sum of arrivals drops), and the run ends by the stopping
rule (`stop`, default `rt`: planners/stopping.py).

Layering: builds on the hub, on `stsf.paths` (routing) and on `stsf.milp` (the shared model and
the CP-SAT back end); `stsf.milp` never imports `stsf.heuristics`.
"""

from .discrete import DISCRETE_START
from .early import ROUTES_START
from .planner import LNSPlanner
from .policy import DEFAULT_LOSS_CAP, LNSPolicy

__all__ = ["DEFAULT_LOSS_CAP", "DISCRETE_START", "LNSPlanner", "LNSPolicy", "ROUTES_START"]
