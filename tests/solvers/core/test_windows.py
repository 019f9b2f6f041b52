"""Port windows: when a re-planned truck may charge at a station whose ports others hold."""
import math

import numpy as np

from etruck_opt.solvers.core.windows import PORT_SEP, start_times

W = [(2.0, 3.0, 2.0), (3.5, 5.0, 3.5)]  # (open, close, last arrival of the trucks charging in it)


def one(arrive, dur, wait_ok, windows=W):
    return float(start_times(np.array(arrive), np.array(dur), windows, wait_ok))


def test_a_visit_in_free_time_starts_on_arrival():
    assert one(0.0, 1.0, False) == 0.0  # ends before the first window opens
    assert one(3.0, 0.4, False) == 3.0  # fits the gap between the windows
    assert one(6.0, 9.0, False) == 6.0
    assert one(0.0, 5.0, True, []) == 0.0  # no windows: nothing to wait for


def test_a_visit_must_end_port_sep_before_a_window_opens():
    assert one(1.0, 1.0 - PORT_SEP, False) == 1.0
    assert math.isnan(one(1.0, 1.0 - PORT_SEP / 2, False))
    assert math.isnan(one(2.5, 0.0, False))  # passing a full station still needs a port


def test_waiting_is_allowed_only_behind_trucks_already_there():
    assert math.isnan(one(2.5, 0.1, False))  # no waiting: refused
    assert one(2.5, 0.1, True) == 3.0  # arrived after the window opened: waits for it to close
    assert math.isnan(one(1.5, 1.0, True))  # arrived first: under FCFS it would delay the others
    assert math.isnan(one(2.5, 1.0, True))  # after the wait it would run into the next window
    assert one(3.7, 1.0, True) == 5.0


def test_arrays_broadcast_label_by_target():
    S = start_times(np.array([[0.0], [2.5]]), np.array([[0.4, 2.5]]), W, True)
    assert S.shape == (2, 2)
    assert S[0, 0] == 0.0 and math.isnan(S[0, 1]) and S[1, 0] == 3.0 and math.isnan(S[1, 1])


def test_a_truck_waits_through_a_window_only_behind_every_truck_that_charges_in_it():
    assert math.isnan(one(2.5, 0.1, True, [(2.0, 3.0, 2.6)]))  # one charging there came after it
    assert one(2.7, 0.1, True, [(2.0, 3.0, 2.6)]) == 3.0
    # back-to-back charges of trucks that queued before it: it waits through both
    queue = [(1.0, 1.4, 1.0), (1.4, 1.8, 1.05)]
    assert one(1.1, 0.4, True, queue) == 1.8
    # the second charge's truck came after it: FCFS would serve it first, so no start is allowed
    assert math.isnan(one(1.5, 0.5, True, [(1.0, 2.0, 1.0), (2.0, 3.0, 1.8)]))
