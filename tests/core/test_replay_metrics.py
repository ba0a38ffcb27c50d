"""The metrics a replay is judged by, each on a case small enough to work out by hand:
tracking_rmse over the training mask and over all samples, goal_error (gpdmp_cli.core.team.replay),
and the per-link distance / displacement / tilt errors, the formation error, the goal mismatch,
the leader switches and the recovery from a push (gpdmp_cli.core.team.team_metrics)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from gpdmp_cli.core.demos.demo import Demonstration
from gpdmp_cli.core.dmp.dmp import DmpParams
from gpdmp_cli.core.dmp.model import AgentModel
from gpdmp_cli.core.team.cooperation import Cooperation
from gpdmp_cli.core.team.model import TeamModel
from gpdmp_cli.core.team.replay import replay, tracking_rmse
from gpdmp_cli.core.team.rollout import Push
from gpdmp_cli.core.team.team_metrics import _norm, goal_mismatch, leader_switches, team_metrics

#: Movements made for their arithmetic, not to come to rest under a fitted forcing term: the
#: diagnostics they draw are tested in tests/core/test_diagnostics.py.
NOT_DIAGNOSED = pytest.mark.filterwarnings("ignore::gpdmp_cli.errors.GpdmpWarning")


def _demo(t: list[float] | np.ndarray, x: list | np.ndarray, mask: list[bool]) -> Demonstration:
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float).reshape(t.shape[0], -1)
    return Demonstration(t=t, x=x, xd=np.zeros_like(x), xdd=np.zeros_like(x),
                         mask=np.array(mask), source="by hand")  # fmt: skip


def _agent(name: str, demos: list[Demonstration], params: DmpParams = DmpParams()) -> AgentModel:
    """An agent trained on ``demos`` with fixed hyperparameters (the metrics only read its
    demonstrations and what the rollout made of them)."""
    from gpdmp_cli.core.dmp.train import train_agent

    hyper = {"lengthscale": (0.5,), "signal_std": (1.0,), "noise_std": (1e-3,)}
    return train_agent(name, demos, params, hyper=hyper, optimize=frozenset())


def _solo(n_agents: int) -> Cooperation:
    return Cooperation(n_agents, np.zeros((0, 2), dtype=np.int64), np.zeros(0), np.zeros(0),
                       scheme="none")  # fmt: skip


# --- tracking_rmse by hand ----------------------------------------------------------------------


@NOT_DIAGNOSED
def test_tracking_rmse_by_hand_over_the_training_mask_and_over_all_samples() -> None:
    """Two agents, five demonstration samples each.

    Agent a (2-D): demo at t = 0..4 s, replayed at time scale 2 (tau_replay / tau_train), so
    demo sample k is compared with the replay at 2k s. The replay is off by (3, 4), (0, 0),
    (0, 1), (6, 8), (1, 0): squared errors 25, 0, 1, 100, 1. The mask keeps the first three:
    over training samples sqrt(26 / 3), over all sqrt(127 / 5).

    Agent b (1-D): two demos, one starting at t = 10 s (compared from its own start), one of
    two samples with its second masked out. The replay x = 2 + 2 t at t = 0, 1 is
    interpolated linearly at 0.5 (3). Demo 1 (x = 0 at 0, 0.5, 1): errors 2, 3, 4; demo 2
    (x = 1 at 0, 1): errors 1, (3). Pooled over samples, not averaged per demo:
    sqrt((4 + 9 + 16 + 1) / 4) = sqrt(7.5) over training samples, sqrt(39 / 5) over all.
    """
    demo_x = np.array([[k, 0.0] for k in range(5)])
    a = _agent("a", [_demo(range(5), demo_x, [True, True, True, False, False])])
    t_rep = np.arange(9.0)  # 0..8 s
    x_rep = np.zeros((9, 2))
    x_rep[::2] = demo_x + np.array([[3, 4], [0, 0], [0, 1], [6, 8], [1, 0]])
    x_rep[1::2] = 0.5 * (x_rep[:-1:2] + x_rep[2::2])  # between the samples: never compared
    train, every = tracking_rmse(t_rep, x_rep, a, 2.0)
    # exact sums of squares of small integers; the interpolation at the replay's own sample
    # times and the square root round to a few ulp
    assert_allclose([train, every], [math.sqrt(26 / 3), math.sqrt(127 / 5)], rtol=1e-14)

    b = _agent("b", [_demo([10.0, 10.5, 11.0], [0.0, 0.0, 0.0], [True, True, True]),
                     _demo([0.0, 1.0], [1.0, 1.0], [True, False])])  # fmt: skip
    train, every = tracking_rmse(np.array([0.0, 1.0]), np.array([[2.0], [4.0]]), b, 1.0)
    assert_allclose([train, every], [math.sqrt(7.5), math.sqrt(39 / 5)], rtol=1e-14)  # as above


@NOT_DIAGNOSED
def test_tracking_rmse_without_training_samples_is_nan_and_all_samples_still_count() -> None:
    a = _agent("a", [_demo([0.0, 1.0], [0.0, 0.0], [True, True])])
    none = dataclasses.replace(a, demos=(_demo([0.0, 1.0], [0.0, 0.0], [False, False]),))
    train, every = tracking_rmse(np.array([0.0, 1.0]), np.array([[3.0], [4.0]]), none, 1.0)
    assert math.isnan(train)
    assert_allclose(every, math.sqrt(12.5), rtol=1e-15)  # (9 + 16) / 2; a square root's rounding


# --- the replay's metrics on a team whose path is known in closed form -------------------------

#: Critically damped (beta = alpha / 4), w = alpha / (2 tau) = 2 /s: from rest at 0 towards g,
#: x(t) = g S(t), S(t) = 1 - (1 + 2 t) e^(-2 t); at 20 s it is at g to e^-40 ~ 4e-18, so the
#: forcing targets of a demonstration on this path are ~1e-16 and the trained f is ~0.
FAST = DmpParams(alpha=4.0, beta=1.0, gamma=0.5, tau=1.0)
DEMO_T = np.arange(201) / 10.0  # 20 s at 10 Hz
MASK_A = DEMO_T <= 5.0  # a taught for its first 5 s
MASK_B = (DEMO_T >= 1.0) & (DEMO_T <= 3.0)  # b from 1 to 3 s


def _S(t: np.ndarray) -> np.ndarray:
    return 1.0 - (1.0 + 2.0 * t) * np.exp(-2.0 * t)


def _spring_demo(g: float, mask: np.ndarray) -> Demonstration:
    t = DEMO_T
    e = np.exp(-2.0 * t)
    return Demonstration(t=t, x=(g * _S(t))[:, None], xd=(g * 4.0 * t * e)[:, None],
                         xdd=(g * (4.0 - 8.0 * t) * e)[:, None], mask=mask,
                         source="spring")  # fmt: skip


@pytest.fixture(scope="module")
def spring_team() -> TeamModel:
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the ~1e-16 targets: "mostly noise", not the point
        a = _agent("a", [_spring_demo(1.0, MASK_A)], FAST)
        b = _agent("b", [_spring_demo(2.0, MASK_B)], FAST)
    return TeamModel(agents=(a, b), cooperation=_solo(2), dt=1e-3)


@pytest.mark.parametrize("tau", [1.0, 2.0])
def test_replay_tracking_and_goal_error_of_a_moved_goal_in_closed_form(
    spring_team: TeamModel, tau: float
) -> None:
    """The goals moved to 1.5 (a, trained towards 1) and 1.0 (b, trained towards 2): with f = 0
    and no cooperation each replay is x = g' S(t / tau) while its demo is g S(t), so the error
    at demo sample t_k (compared at tau t_k) is (g' - g) S(t_k) whatever tau; a's mask keeps
    t <= 5 s, b's 1 s <= t <= 3 s."""
    r = replay(spring_team, goals={"a": np.array([1.5]), "b": np.array([1.0])}, tau=tau)
    assert r.metrics["duration"] == pytest.approx(1.5 * 20.0 * tau, rel=1e-12)  # the default
    s = _S(DEMO_T)
    for name, shift, mask in (("a", 0.5, MASK_A), ("b", -1.0, MASK_B)):
        m = r.metrics["agents"][name]
        want_train = abs(shift) * np.sqrt(np.mean(s[mask] ** 2))
        want_all = abs(shift) * np.sqrt(np.mean(s**2))
        # RK4 at dt = 1 ms on a rate of 2/s: <= ~(2e-3)^4 ~ 2e-11 relative (measured 3e-14)
        assert_allclose(m["tracking_rmse"], want_train, rtol=1e-10)
        assert_allclose(m["tracking_rmse_all"], want_all, rtol=1e-10)
        assert abs(m["tracking_rmse"] - want_all) > 0.05 * want_all  # the mask matters here
        # after 30 tau s the spring is at its goal to (1 + 60) e^-60 ~ 6e-25; what is left is
        # the trained f of the ~1e-15 targets (its table reaches ~1e-13): measured 9e-14
        assert m["goal_error"] <= 1e-12


def test_replay_goal_error_is_the_distance_to_the_goal_at_the_end(spring_team: TeamModel) -> None:
    """Stopped after 2 s, a (goal 1.5) is at 1.5 S(2) and b (goal 1) at S(2): goal errors
    1.5 (1 + 4) e^-4 and 5 e^-4; the spring is the same at tau = 2 after 4 s."""
    for tau in (1.0, 2.0):
        r = replay(spring_team, goals={"a": np.array([1.5]), "b": np.array([1.0])}, tau=tau,
                   duration=2.0 * tau)  # fmt: skip
        got = [r.metrics["agents"][n]["goal_error"] for n in ("a", "b")]
        # RK4 at dt = 1 ms, as above (measured 2e-14 relative); the values are ~0.1
        assert_allclose(got, [1.5 * 5.0 * math.exp(-4.0), 5.0 * math.exp(-4.0)], rtol=1e-10)


# --- team metrics by hand ------------------------------------------------------------------------


def test_link_metrics_by_hand() -> None:
    """Three samples of two 2-D agents; link (0, 1), distance 1, offset (1, 0), displacement
    kind. x_1 - x_0 = (1, 0), (0, 2), (2, 0): distance errors 0, 1, 1; displacement errors
    0, sqrt(5), 1; tilt 0, 90, 0 deg. The formation error is the displacement error: max
    sqrt(5), RMS sqrt(6 / 3). Goals (0, 0) and (1, 1) differ from the offset by 1."""
    x = np.zeros((3, 2, 2))
    x[:, 1] = [[1.0, 0.0], [0.0, 2.0], [2.0, 0.0]]
    coop = Cooperation(2, np.array([[0, 1]]), np.array([1.0]), np.ones(1),
                       formation=("displacement",), offset=np.array([[1.0, 0.0]]))  # fmt: skip
    mismatch = goal_mismatch(np.array([[0.0, 0.0], [1.0, 1.0]]), coop)
    assert_allclose(mismatch, [1.0], rtol=1e-15)  # a norm of (0, 1)
    m, le = team_metrics(np.arange(3.0), x, coop, (), ("l", "r"), mismatch)
    (link,) = m["links"]
    assert link["between"] == ["l", "r"] and link["formation"] == "displacement"
    assert link["offset"] == [1.0, 0.0] and link["distance"] == 1.0
    got = [link["distance_error_max"], link["distance_error_rms"], link["displacement_error_max"],
           link["displacement_error_rms"], link["tilt_max_deg"], link["goal_mismatch"],
           m["formation_error_max"], m["formation_error_rms"], m["tilt_max_deg"]]  # fmt: skip
    want = [1.0, math.sqrt(2 / 3), math.sqrt(5), math.sqrt(2), 90.0, 1.0, math.sqrt(5),
            math.sqrt(2), 90.0]  # fmt: skip
    # norms, means and an atan2 of small exact numbers: a few ulp
    assert_allclose(got, want, rtol=1e-13, atol=1e-13)
    assert_allclose(le.own[:, 0], [0.0, math.sqrt(5), 1.0], rtol=1e-15, atol=1e-15)  # as above
    assert m["pushes"] == []

    # the same link of kind distance: its own error is the distance error; without an offset
    # it has no displacement, tilt or goal mismatch (None, not NaN, in the metrics)
    dist = Cooperation(2, np.array([[0, 1]]), np.array([1.0]), np.ones(1))
    m, le = team_metrics(np.arange(3.0), x, dist, (), ("l", "r"), goal_mismatch(x[0], dist))
    (link,) = m["links"]
    assert link["displacement_error_max"] is None and link["tilt_max_deg"] is None
    assert link["goal_mismatch"] is None and m["tilt_max_deg"] is None
    assert_allclose(le.own[:, 0], [0.0, 1.0, 1.0], rtol=0, atol=1e-15)  # |2 - 1| exact
    assert_allclose(m["formation_error_rms"], math.sqrt(2 / 3), rtol=1e-15)  # a sqrt's rounding


def test_push_recovery_and_leader_switches_by_hand() -> None:
    """1-D, agents 0 and 1 linked at distance 1, agent 2 alone; dt = 1 s. The link's error
    e = 0, 0, 1, 0.5, 0.04, 0.01, 0 (x_1 = 1 + e): pushed at t = 2 s the error peaks at 1 and
    stays below 5 % of it from t = 4 s on, 2 s after the push. A push of the unlinked agent
    has no error to recover. The leader 0, 0, 1, 1, -1, 0, 0 changes three times."""
    e = np.array([0.0, 0.0, 1.0, 0.5, 0.04, 0.01, 0.0])
    x = np.zeros((7, 3, 1))
    x[:, 1, 0] = 1.0 + e
    x[:, 2, 0] = 5.0
    coop = Cooperation(3, np.array([[0, 1]]), np.array([1.0]), np.ones(1))
    pushes = (Push(1, 2.0, (0.5,)), Push(2, 5.0, (-1.0,)))
    m, _ = team_metrics(np.arange(7.0), x, coop, pushes, ("a", "b", "c"), np.full(1, np.nan))
    first, second = m["pushes"]
    assert first["agent"] == "b" and first["t"] == 2.0 and first["dx"] == [0.5]
    assert_allclose(first["error_peak"], 1.0, rtol=1e-15)  # (1 + 1) - 1, exact
    assert first["recovery_time"] == 2.0  # t[4] - t[2], exact
    assert second["agent"] == "c" and second["error_peak"] is None
    assert second["recovery_time"] is None
    assert leader_switches(np.array([0, 0, 1, 1, -1, 0, 0])) == 3
    assert leader_switches(np.array([2])) == 0 and leader_switches(np.array([1, 1, 1])) == 0


def test_a_push_that_never_recovers_has_no_recovery_time() -> None:
    """The error steps from 0 to 1 at the push and stays: no time from which it is below 5 %."""
    x = np.zeros((5, 2, 1))
    x[:, 1, 0] = 1.0 + np.array([0.0, 0.0, 1.0, 1.0, 1.0])
    coop = Cooperation(2, np.array([[0, 1]]), np.array([1.0]), np.ones(1))
    m, _ = team_metrics(np.arange(5.0), x, coop, (Push(1, 2.0, (1.0,)),), ("a", "b"),
                        np.full(1, np.nan))  # fmt: skip
    assert m["pushes"][0]["error_peak"] == 1.0 and m["pushes"][0]["recovery_time"] is None


@pytest.mark.parametrize("shape", [(200,), (40, 6)])
def test_the_norm_of_the_link_errors_is_numpys(shape):
    """team_metrics' column-by-column norm against np.linalg.norm over 1-10 dimensions and 12
    decades of scale: the same squares, added in an order numpy may choose otherwise (it sums
    pairwise, and by SIMD lanes on some processors), so within a rounding of the sum: n ulp,
    half of it after the root."""
    rng = np.random.default_rng(3)
    for n in range(1, 11):
        a = rng.standard_normal((*shape, n)) * 10.0 ** rng.uniform(-6, 6, (*shape, 1))
        assert_allclose(_norm(a), np.linalg.norm(a, axis=-1), rtol=n * np.finfo(float).eps,
                        atol=0, err_msg=f"n = {n}")  # fmt: skip
