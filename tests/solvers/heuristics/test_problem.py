"""The heuristics' problem: a delivery pool becomes one unit per allowed truck."""
from etruck_opt.solvers.heuristics import Problem
from tests.helpers import pool_of, random_instance


def test_problem_units_of_pool():
    inst = pool_of(random_instance(5, 1, 10, "flexible", noise=False), max_trucks=3)
    prob = Problem(inst)
    assert len(prob.pool_units) == 3 and all(u.pool for u in prob.units)
