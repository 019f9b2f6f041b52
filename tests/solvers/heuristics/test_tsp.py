"""Tour helpers: nearest neighbour, 2-opt and or-opt never make a tour longer."""
from etruck_opt.solvers.heuristics import tsp


def test_tsp_helpers():
    m = [[0, 2, 9, 10], [1, 0, 6, 4], [15, 7, 0, 8], [6, 3, 12, 0]]
    nn = tsp.nearest_neighbour(m, 0, [1, 2, 3])
    assert sorted(nn) == [1, 2, 3]
    best = tsp.nn_2opt(m, 0, [1, 2, 3], 0)
    assert tsp.tour_cost(m, 0, best, 0) <= tsp.tour_cost(m, 0, nn, 0)
    oo = tsp.or_opt(m, 0, best, 0)
    assert tsp.tour_cost(m, 0, oo, 0) <= tsp.tour_cost(m, 0, best, 0)
    assert sorted(oo) == [1, 2, 3]
