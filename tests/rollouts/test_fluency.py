import numpy as np
import pytest

from mesh.env.events import EV_NONE, EV_NOOP, EV_POT_ONION
from mesh.rollouts.fluency import active_mask, fluency_metrics, pose_changed

S, INT, U = 4, 5, 0


def test_active_definition():
    acts = np.array([[U, S], [INT, INT], [INT, S]])
    ev = np.array([[EV_NONE, EV_NONE], [EV_NOOP, EV_POT_ONION], [EV_POT_ONION, EV_NONE]])
    assert active_mask(acts, ev).tolist() == [[True, False], [False, True], [True, False]]
    moved = np.array([[False, False], [False, False], [False, False]])
    assert active_mask(acts, ev, moved).tolist() == [[False, False], [False, True], [True, False]]


def test_idle_concurrent_and_delay():
    # human (0): active steps 0-1, robot (1): active 4-5 then human again 7.
    h = [U, U, S, S, S, S, S, U]
    r = [S, S, S, S, U, U, S, S]
    acts = np.array([h, r]).T
    ev = np.zeros_like(acts)
    m = fluency_metrics(acts, ev, human_index=0, step_s=0.5)
    assert m["human_idle_s"] == pytest.approx(5 * 0.5)
    assert m["robot_idle_s"] == pytest.approx(6 * 0.5)
    assert m["concurrent_s"] == 0.0
    # handovers: human ends 1 -> robot starts 4 (2 idle steps); robot ends 5 -> human starts 7 (1).
    assert m["functional_delay_s"] == pytest.approx(1.5 * 0.5)
    m1 = fluency_metrics(acts, ev, human_index=1, step_s=0.5)
    assert m1["human_idle_s"] == m["robot_idle_s"]


def test_no_handover_when_concurrent():
    acts = np.array([[U, U], [U, U], [S, S]])
    m = fluency_metrics(acts, np.zeros_like(acts), 0)
    assert m["concurrent_s"] == pytest.approx(0.3)
    assert m["functional_delay_s"] == 0.0


def test_pose_changed_and_shape_errors():
    pos = np.array([[1, 2], [1, 3], [1, 3]])
    ori = np.array([[0, 0], [1, 0], [1, 0]])
    assert pose_changed(pos, ori).tolist() == [[True, True], [False, False]]
    with pytest.raises(ValueError):
        fluency_metrics(np.zeros((3, 3)), np.zeros((3, 3)), 0)
