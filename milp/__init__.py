"""Exact baselines (DESIGN §9): one disjunctive model (`milp.model`), two back ends.

`milp.pyomo_highs.MILPPlanner` ("milp") solves it as a big-M MILP in Pyomo with HiGHS and
`milp.cpsat.CPSATPlanner` ("cpsat") in OR-Tools CP-SAT; `milp.exact` is their shared driver.
Importing this package imports neither Pyomo nor OR-Tools.
"""
