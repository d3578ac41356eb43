"""Problem -> Plan (paper §3): the planner, one module per concept.

    planning     `plan(problem) -> Plan`: run state, fixed trajectories, refinement, conclusion
    state        what one run shares (problem, estimate, family, solver, timings) and a step
    endpoints    constraints that already fail at a = 0 or 1
    convex_step  one SDP with its active set (SOS in the SDP or explicit Bernstein certificates)
    solvers      the solvers, their time limit and the table that reads their status
    separation   separating planes for the sphere obstacles (initial, re-aimed)
    families     the visibility, depth and workspace families of a trajectory family
    rotation_scp the freed rotation (gamma >= 2): certified sequential convex programs
"""

from vsplan.planner.planning import plan

__all__ = ["plan"]
