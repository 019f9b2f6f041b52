"""Port capacity: the intervals in which a charger's ports are all taken."""


def test_blocked_intervals_count_visits_without_charge():
    from types import SimpleNamespace

    from etruck_opt.solvers.milp.ports import blocked_intervals
    from etruck_opt.solvers.milp.types import PORT_SEP, PortVisit, TruckSolution

    ctx = SimpleNamespace(ports=[1, 2])

    def sol(t, *visits):
        return TruckSolution(t, (), tuple(PortVisit(*v, (t, 0, 1)) for v in visits), 0.0)

    sols = {0: sol(0, (0, 5.0, 5.0), (1, 1.0, 3.0)), 1: sol(1, (1, 2.0, 4.0)), 2: sol(2)}
    out = blocked_intervals(ctx, sols, 2)
    assert out[0] == [(5.0, 5.0 + PORT_SEP)]  # passing a 1-port charger holds it for an instant
    assert out[1] == [(2.0, 3.0)]  # both ports of charger 1 busy
