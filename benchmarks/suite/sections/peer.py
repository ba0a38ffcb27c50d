"""Section [6], the DMP peer: a 1 000-sample 2-D curve, gpdmp train (fixed data-derived
hyperparameters, optimised, and fixed at the optimised values) + replay vs movement_primitives'
DMP.imitate + open_loop, both at movement_primitives' gains and dt = 1 ms: times [s] and the
RMSE [unit] to the demonstration. Runs in this process (numba compile excluded)."""

from __future__ import annotations

import statistics
from typing import Any

import numpy as np

from suite.data import curve_demo, peer_params
from suite.measure import median_time

FIXED_ROW = "gpdmp fixed (data-derived)"
OPT_ROW = "gpdmp optimised (l, sigma_f, sigma_n)"
FIXED_OPT_ROW = "gpdmp fixed (= optimised values)"
#: The default posterior at this m is the exact one (m <= [gp] exact_max); the reduced-rank one
#: ([gp] method = "hilbert") reproduces the demonstration as closely at a quarter of the cost.
FIXED_HILBERT_ROW = "gpdmp fixed, method = hilbert"
MP_ROW = "movement_primitives DMP (10 weights/dim)"
DT = 1e-3  # [s]
_HYPER_NAMES = ("lengthscale", "signal_std", "noise_std")


def rmse_to_demo(t: np.ndarray, x: np.ndarray, demo) -> float:
    """RMS Euclidean distance, x (T', n) at t (T',) linearly interpolated to the demo times."""
    xr = np.stack([np.interp(demo.t, t, x[:, k]) for k in range(x.shape[1])], axis=1)
    return float(np.sqrt(np.mean(np.sum((xr - demo.x) ** 2, axis=1))))


def _gp_row(
    demo, p, optimize: frozenset[str], reps: int, hyper=None, method: str = "auto"
) -> tuple[dict, Any]:
    """(row, model) of gpdmp: median train and replay times [s] and the replay's RMSE."""
    from gpdmp_cli.core.dmp.train import train_agent
    from gpdmp_cli.core.team.cooperation import Cooperation
    from gpdmp_cli.core.team.rollout import AgentDynamics, rollout

    coop = Cooperation(n_agents=1, links=np.zeros((0, 2), dtype=np.int64),
                       distance=np.zeros(0), weight=np.zeros(0), scheme="none")  # fmt: skip
    box: dict[str, Any] = {}

    def train() -> None:
        box["m"] = train_agent("a", [demo], p, hyper=hyper or {}, optimize=optimize,
                               method=method)  # fmt: skip

    t_tr = median_time(train, reps)
    mdl = box["m"]

    def rep() -> None:
        box["r"] = rollout([AgentDynamics(p, mdl.table)], coop, mdl.start[None],
                           (p.tau * mdl.v0)[None], mdl.goal[None], demo.duration, DT)  # fmt: skip

    t_rep = median_time(rep, reps)
    ro = box["r"]
    row = {
        "train_s": t_tr,
        "replay_s": t_rep,
        "total_s": t_tr + t_rep,
        "rmse": rmse_to_demo(ro.t, ro.x[:, 0], demo),
        "method": mdl.gp_method,
        "lengthscale": mdl.lengthscale.tolist(),
        "noise_std": mdl.noise_std.tolist(),
    }
    return row, mdl


def _gpdmp_rows(cfg: dict, demo, p) -> dict[str, dict]:
    from gpdmp_cli.core.dmp.train import train_agent

    reps = cfg["peer_repeats"]
    train_agent("warm", [demo], p)  # numba cache load of the reduced-rank search, excluded
    train_agent("warm", [demo], p, method="hilbert")
    rows: dict[str, dict] = {}
    rows[FIXED_ROW] = _gp_row(demo, p, frozenset(), reps)[0]
    rows[FIXED_HILBERT_ROW] = _gp_row(demo, p, frozenset(), reps, method="hilbert")[0]
    rows[OPT_ROW], mdl = _gp_row(demo, p, frozenset(_HYPER_NAMES), cfg["peer_opt_repeats"])
    fixed_opt = {k: tuple(getattr(mdl, k).tolist()) for k in _HYPER_NAMES}
    rows[FIXED_OPT_ROW] = _gp_row(demo, p, frozenset(), reps, hyper=fixed_opt)[0]
    return rows


def _mp_row(cfg: dict, demo) -> dict:
    """movement_primitives' DMP: median imitate and open_loop times [s] and the RMSE."""
    from movement_primitives.dmp import DMP

    reps = cfg["peer_repeats"]
    box: dict[str, Any] = {}
    T, Y = demo.t, demo.x

    def mp_imitate() -> None:
        dmp = DMP(n_dims=2, execution_time=demo.duration, dt=DT)
        dmp.imitate(T, Y)
        dmp.configure(start_y=Y[0], goal_y=Y[-1])
        box["dmp"] = dmp

    def mp_open() -> None:
        box["out"] = box["dmp"].open_loop()

    mp_imitate()
    mp_open()  # first call: imports / Cython setup outside the timing
    t_im = median_time(mp_imitate, reps)
    t_ol = median_time(mp_open, reps)
    Tm, Ym = box["out"]
    return {"train_s": t_im, "replay_s": t_ol, "total_s": t_im + t_ol,
            "rmse": rmse_to_demo(Tm, Ym, demo)}  # fmt: skip


def _interleaved(cfg: dict, demo, p) -> dict[str, dict]:
    """Issue 23's comparison: rounds of gpdmp fixed train + replay (the default posterior and
    ``method = "hilbert"``) and movement_primitives' imitate + open_loop, one after the other
    in a rotating order, so that the machine's drift (here up to 1.7x within minutes) moves
    all three alike. {name: {"ratios": per-round time / the peer's, "median_ratio",
    "median_ms"}} for "default" and "hilbert", and {"median_ms"} for the peer."""
    from movement_primitives.dmp import DMP

    from gpdmp_cli.core.dmp.train import train_agent
    from gpdmp_cli.core.team.cooperation import Cooperation
    from gpdmp_cli.core.team.rollout import AgentDynamics, rollout

    coop = Cooperation(n_agents=1, links=np.zeros((0, 2), dtype=np.int64),
                       distance=np.zeros(0), weight=np.zeros(0), scheme="none")  # fmt: skip

    def gpdmp(method: str) -> None:
        mdl = train_agent("a", [demo], p, hyper={}, optimize=frozenset(), method=method)
        rollout([AgentDynamics(p, mdl.table)], coop, mdl.start[None], (p.tau * mdl.v0)[None],
                mdl.goal[None], demo.duration, DT)  # fmt: skip

    def peer() -> None:
        dmp = DMP(n_dims=2, execution_time=demo.duration, dt=DT)
        dmp.imitate(demo.t, demo.x)
        dmp.configure(start_y=demo.x[0], goal_y=demo.x[-1])
        dmp.open_loop()

    runs = {"default": lambda: gpdmp("auto"), "hilbert": lambda: gpdmp("hilbert"),
            "peer": peer}  # fmt: skip
    names = list(runs)
    times: dict[str, list[float]] = {k: [] for k in names}
    for k in range(cfg["peer_pairs"]):
        for name in names[k % 3 :] + names[: k % 3]:
            times[name].append(median_time(runs[name], 1))
    out: dict[str, dict] = {"peer": {"median_ms": 1e3 * statistics.median(times["peer"])}}
    for name in ("default", "hilbert"):
        ratios = [a / b for a, b in zip(times[name], times["peer"], strict=True)]
        out[name] = {"ratios": ratios, "median_ratio": statistics.median(ratios),
                     "median_ms": 1e3 * statistics.median(times[name])}  # fmt: skip
    return out


def _print_rows(cfg: dict, D: float, rows: dict[str, dict], mp_status: str) -> None:
    print(
        f"\n[6] single agent, 1 000-sample 2-D curve (min-jerk + bump, unit scale), "
        f"{D:.3f} s at dt = {DT * 1e3:g} ms; gpdmp gains alpha = 25, beta = 6.25, "
        f"gamma = ln 100, tau = {D:.3f} s (= movement_primitives' defaults); numba compile "
        f"excluded; medians of {cfg['peer_repeats']} ({cfg['peer_opt_repeats']} for the "
        "optimised fit)"
    )
    print(f"  {'method':<42} {'posterior':>9} {'train [ms]':>11} {'replay [ms]':>12} "
          f"{'total [ms]':>11} {'RMSE':>10}")  # fmt: skip
    for name, r in rows.items():
        print(
            f"  {name:<42} {r.get('method', '-'):>9} {1e3 * r['train_s']:>11.2f} "
            f"{1e3 * r['replay_s']:>12.2f} {1e3 * r['total_s']:>11.2f} {r['rmse']:>10.2e}"
        )
    if mp_status != "ok":
        print(f"  movement_primitives: {mp_status}")


def bench_peer(cfg: dict) -> dict:
    """Section [6]: {"rows": {name: row}, "movement_primitives": its status, "gains"}."""
    demo = curve_demo()
    # movement_primitives' gains, so both integrate the same transformation system over the same
    # duration at the same dt.
    p = peer_params(demo.duration)
    rows = _gpdmp_rows(cfg, demo, p)
    mp_status = "ok"
    try:
        rows[MP_ROW] = _mp_row(cfg, demo)
    except Exception as e:  # a missing or broken peer is reported, not fatal
        mp_status = f"not available: {type(e).__name__}: {e}"
    _print_rows(cfg, demo.duration, rows, mp_status)
    interleaved = None
    if mp_status == "ok":
        interleaved = _interleaved(cfg, demo, p)
        print(f"  interleaved, {cfg['peer_pairs']} rounds of the three in a rotating order "
              f"(train + replay; the peer: imitate + open_loop), medians: peer "
              f"{interleaved['peer']['median_ms']:.2f} ms")  # fmt: skip
        for name in ("default", "hilbert"):
            r = interleaved[name]
            print(f"    gpdmp fixed, {name:<8} {r['median_ms']:7.2f} ms, per-round ratio to the "
                  f"peer: median {r['median_ratio']:.2f}x (range {min(r['ratios']):.2f}-"
                  f"{max(r['ratios']):.2f}x)")  # fmt: skip
    gains = {"alpha": p.alpha, "beta": p.beta, "gamma": p.gamma, "tau": p.tau}
    return {"rows": rows, "movement_primitives": mp_status, "interleaved": interleaved,
            "gains": gains}  # fmt: skip
