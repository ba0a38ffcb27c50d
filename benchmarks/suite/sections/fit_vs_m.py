"""Section [1]: train_agent with hyperparameter optimisation at m = 1 000 ... 60 000 samples of
one output dim, vs scikit-learn where its O(m^3) time fits in the timeout, with the
approximation error of the reduced-rank posterior [signal_std] (direct for m <= 5 000, the fit
record's estimate beyond). The fitted tables, pickled in ``tmp`` as ``table_<m>.pkl``, serve
sections 5, 7 and 8."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from suite.data import N_SCALES
from suite.measure import train_defaults
from suite.tables import error_summary, fmt, fmt_or_na, m_label, status_lines
from suite.workers import ERROR_REACH, run_worker

#: Approximation error is measured directly (against the exact GP) up to this m.
DIRECT_ERROR_MAX_M = 5_000


def _sklearn_row(cfg: dict, m: int, sk_1k: dict | None) -> dict[str, Any]:
    """scikit-learn's fit at m, or its O(m^3) estimate from the first measured row sk_1k."""
    est = None if sk_1k is None else sk_1k["time_s"] * (m / sk_1k["m"]) ** 3
    if sk_1k is not None and est is not None and est > cfg["timeout"]:
        return {"status": f"skipped: O(m^3), ~{est:.0f} s estimated from m = {sk_1k['m']}",
                "estimate_s": est}  # fmt: skip
    return run_worker(
        "sklearn_fit",
        {"m": m, "n_scales": N_SCALES, "restarts": cfg["restarts"],
         "repeats": cfg["sk_repeats"] if m <= 1000 else 1, "exact_lml": m <= 5000},
        cfg["timeout"],
    )  # fmt: skip


def _measure(cfg: dict, tmp: Path) -> list[dict]:
    """The rows {m, gpdmp, sklearn} of cfg["fit_ms"]."""
    rows = []
    sk_1k = None
    for m in cfg["fit_ms"]:
        spec = {
            "m": m,
            "n_scales": N_SCALES,
            "repeats": cfg["fit_repeats"] if m <= 1000 else 1,
            "table_path": str(tmp / f"table_{m}.pkl"),
            "error_check": m <= DIRECT_ERROR_MAX_M,
            "exact_lml": m <= cfg["exact_m"],
        }
        ours = run_worker("fit", spec, cfg["timeout"])
        sk = _sklearn_row(cfg, m, sk_1k)
        if sk.get("status") == "ok" and sk_1k is None:
            sk_1k = {**sk, "m": m}
        rows.append({"m": m, "gpdmp": ours, "sklearn": sk})
    return rows


def _print_table(cfg: dict, d: dict, rows: list[dict]) -> None:
    print(
        f"\n[1] fit with hyperparameter optimisation vs m: one output dim, 100 s at Table I "
        f"gains (s~ in [-5, 0]) holding {N_SCALES} generating length-scales; train_agent "
        f"defaults (method {d['method']!r}, restarts {d['restarts']}, optimize "
        f"{'/'.join(d['optimize'])}, exact_max {d['exact_max']}, max_basis {d['max_basis']}); "
        f"scikit-learn with the same bounds, start and {cfg['restarts']} restarts"
    )
    print(
        "  err: max |mean diff| and max |std diff| / sigma_f over the data and "
        f"{ERROR_REACH:g} length-scales beyond, of the reduced-rank posterior; direct = the timed "
        "model vs the exact GP at the same hyperparameters; refit = the same on a "
        f'method "hilbert" refit (the timed posterior is exact; m <= {DIRECT_ERROR_MAX_M}); '
        "estimate = train_agent's note (vs a second basis). M: sine features of the posterior, "
        "(M) those of the search when the posterior is exact"
    )
    print(
        f"{'m':>6} {'method':>7} {'M':>5} {'gpdmp [s]':>10} {'l fit':>8} {'span/l':>7} "
        f"{'err mean':>9} {'err std':>9} {'err src':>8} {'sklearn [s]':>12} {'speed-up':>9}"
    )
    for r in rows:
        o, s = r["gpdmp"], r["sklearn"]
        ok_o, ok_s = o.get("status") == "ok", s.get("status") == "ok"
        sp = f"{s['time_s'] / o['time_s']:.1f}x" if ok_o and ok_s else "-"
        src, em, es = error_summary(o)
        sk_t = "n/a"
        if ok_s:
            sk_t = fmt(s, "time_s")
        elif "estimate_s" in s:
            sk_t = f"~{s['estimate_s']:.{'0f' if s['estimate_s'] < 1e5 else '1e'}} est"
        print(
            f"{r['m']:>6} {o.get('method', '-'):>7} {m_label(o):>5} {fmt(o, 'time_s'):>10} "
            f"{fmt(o, 'lengthscale', '.4f', 0):>8} {fmt(o, 'spanned_lengthscales', '.1f', 0):>7} "
            f"{fmt_or_na(em):>9} {fmt_or_na(es):>9} {src:>8} {sk_t:>12} {sp:>9}"
        )


def _error_line(r: dict, e: dict) -> str:
    """The direct error check of a row: posterior and table, vs the exact GP."""
    line = (
        f"  m = {r['m']}: direct check on the {e['model']} model ({e['method']}, "
        f"{e['points'][0]} points): posterior mean {max(e['post_mean']):.2e}, std "
        f"{max(e['post_std']):.2e}; its table mean {max(e['table_mean']):.2e}, std "
        f"{max(e['table_std']):.2e} signal_std (rebuilt vs stored weights: "
        f"{max(e['weights_gap']):.1e} rel.)"
    )
    if "timed_table_mean" in e:
        line += (
            f"; the timed {r['gpdmp']['method']}-posterior model's table: mean "
            f"{max(e['timed_table_mean']):.2e}, std {max(e['timed_table_std']):.2e}"
        )
    return line


def _print_checks(rows: list[dict]) -> None:
    """Per row: failures, the direct error check or the fit record's estimate."""
    for r in rows:
        status_lines(f"m = {r['m']} gpdmp", r["gpdmp"])
        status_lines(f"m = {r['m']} sklearn", r["sklearn"])
        o = r["gpdmp"]
        e = o.get("error") if o.get("status") == "ok" else None
        if e and e.get("status") == "ok":
            print(_error_line(r, e))
        elif e:
            print(f"  m = {r['m']}: direct error check {e.get('status')}")
        if o.get("status") == "ok" and o["notes_error"] and (not e or e.get("status") != "ok"):
            a, b = o["notes_error"][0]
            print(f"  m = {r['m']}: notes' error estimate (vs a second basis): mean {a:.2g}, "
                  f"std {b:.2g} signal_std")  # fmt: skip


def _print_hyper(rows: list[dict]) -> None:
    """Fitted hyperparameters of both where both fitted, and the warm-up excluded."""
    for r in rows:
        o, s = r["gpdmp"], r["sklearn"]
        if o.get("status") == "ok" and s.get("status") == "ok":
            print(
                f"  m = {r['m']}: sklearn l = {s['lengthscale'][0]:.4f}, sigma_f = "
                f"{s['signal_std'][0]:.4g}, sigma_n = {s['noise_std'][0]:.4g}; gpdmp l = "
                f"{o['lengthscale'][0]:.4f}, sigma_f = {o['signal_std'][0]:.4g}, sigma_n = "
                f"{o['noise_std'][0]:.4g}"
            )
    ok = [r["gpdmp"] for r in rows if r["gpdmp"].get("status") == "ok"]
    if ok:
        print(
            f"  warm-up excluded (numba cache load + a 300-sample fit): "
            f"{min(o['warmup_s'] for o in ok):.2f}-{max(o['warmup_s'] for o in ok):.2f} s"
        )


def bench_fit(cfg: dict, tmp: Path) -> dict:
    """Section [1]: {"rows": [{m, gpdmp, sklearn}], "train_defaults"}."""
    rows = _measure(cfg, tmp)
    d = train_defaults()
    _print_table(cfg, d, rows)
    _print_checks(rows)
    _print_hyper(rows)
    return {"rows": rows, "train_defaults": d}
