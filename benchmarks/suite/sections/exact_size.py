"""Section [4], exact-size fits (m = 1 000): gpdmp "auto" (reduced-rank search, exact
posterior), gpdmp "exact" and scikit-learn, each with its time [s] and the EXACT log marginal
likelihood [nats] at its optimum, per output dim; and what "an equal optimum" means
(``lml_tolerance``), which the targets use too."""

from __future__ import annotations

from suite.data import N_SCALES
from suite.workers import run_worker

#: "Equal" log marginal likelihood: within max(LML_TOL_ABS, LML_TOL_REL |LML|) nats.
LML_TOL_ABS, LML_TOL_REL = 1e-3, 1e-6
AUTO_ROW = 'gpdmp "auto" (reduced-rank search, exact posterior)'
EXACT_ROW = 'gpdmp "exact"'
SK_ROW = "scikit-learn GaussianProcessRegressor"
#: The keys of a worker row that the table of [4] keeps.
_KEEP = ("status", "time_s", "times_s", "lengthscale", "signal_std", "noise_std", "lml_exact",
         "lml_rounding", "method")  # fmt: skip


def lml_tolerance(b: float, rounding: float = 0.0) -> float:
    """What "equal" means for exact LMLs near b: the optimiser tolerance max(LML_TOL_ABS,
    LML_TOL_REL |b|), or the LMLs' own rounding (``exact_lml_rounding``) if larger."""
    return max(LML_TOL_ABS, LML_TOL_REL * abs(b), rounding)


def lml_equal_or_better(a: float, b: float, rounding: float = 0.0) -> bool:
    """a >= b up to lml_tolerance(b, rounding)."""
    return a >= b - lml_tolerance(b, rounding)


def _case_rows(cfg: dict, fit: dict, data: str, m: int) -> dict[str, dict]:
    """The three fits of a case; "auto" and sklearn of the synthetic case are the rows of [1]."""
    base = {"data": data, "m": m, "n_scales": N_SCALES, "exact_lml": True}
    row = next((r for r in fit["rows"] if r["m"] == m), None) if data == "synthetic" else None
    if row is not None:
        auto, sk = row["gpdmp"], row["sklearn"]
    else:
        auto = run_worker("fit", {**base, "repeats": cfg["fit_repeats"]}, cfg["timeout"])
        sk = run_worker(
            "sklearn_fit",
            {**base, "restarts": cfg["restarts"], "repeats": cfg["sk_repeats"]},
            cfg["timeout"],
        )
    exact = run_worker(
        "fit", {**base, "repeats": cfg["exact_repeats"], "method": "exact"}, cfg["timeout"]
    )
    return {name: {k: r[k] for k in _KEEP if k in r}
            for name, r in ((AUTO_ROW, auto), (EXACT_ROW, exact), (SK_ROW, sk))}  # fmt: skip


def _print_case(title: str, rows: dict[str, dict]) -> list[float]:
    """Print a case's table; return the best exact LML per dim."""
    ok = [r for r in rows.values() if r.get("status") == "ok" and r.get("lml_exact")]
    n_dims = len(ok[0]["lml_exact"]) if ok else 0
    best = [max(r["lml_exact"][d] for r in ok) for d in range(n_dims)]
    print(f"  {title}")
    print(f"  {'fit':<62} {'time [s]':>9} {'dim':>3} {'l':>9} {'sigma_f':>10} "
          f"{'sigma_n':>10} {'exact LML':>13} {'- best':>10} {'rounding':>9}")  # fmt: skip
    for name, r in rows.items():
        if r.get("status") != "ok":
            print(f"  {name:<62} {r.get('status')}")
            continue
        for d in range(n_dims):
            head = f"{name:<62} {r['time_s']:>9.3f}" if d == 0 else " " * 72
            print(
                f"  {head} {d:>3} {r['lengthscale'][d]:>9.5g} {r['signal_std'][d]:>10.5g} "
                f"{r['noise_std'][d]:>10.5g} {r['lml_exact'][d]:>13.4f} "
                f"{r['lml_exact'][d] - best[d]:>10.2e} {r['lml_rounding'][d]:>9.1e}"
            )
    return best


def bench_exact_size(cfg: dict, fit: dict) -> dict:
    """Section [4]: per case the three fits with their times and exact LMLs per output dim."""
    m = cfg["exact_m"]
    cases = [("synthetic", f"synthetic, m = {m}, 1-D ({N_SCALES} length-scales; as in [1])")]
    if cfg["exact_curve"]:
        cases.append(("curve", "the 2-D curve of [6], m = 1000 per dim, its gains"))
    out = {}
    print(
        f"\n[4] exact-size fits, {cfg['restarts']} restarts, the same bounds and start; time = all "
        "dims (train_agent: the whole call; sklearn: the sum of its per-dim fits); LML = exact "
        "log marginal likelihood (core.gp.gp) at each optimum, per dim; - best: vs the best of the "
        f"three per dim; equal optimum = within max({LML_TOL_ABS:g}, {LML_TOL_REL:g} |LML|, "
        "rounding) nats, rounding = |exact LML - the same by core.gp.gp.posterior| (the larger "
        "of the two compared)"
    )
    for data, title in cases:
        rows = _case_rows(cfg, fit, data, m)
        best = _print_case(title, rows)
        out[data] = {"title": title, "rows": rows, "best": best}
    return {"m": m, "cases": out}
