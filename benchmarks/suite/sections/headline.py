"""Section [2], the headline: one train_agent call (defaults) on a 60 s, 1 kHz, 3-D recording
(m = 60 000 per dimension): wall and CPU time [s], method, M, fitted hyperparameters, the fit
record's error estimate [signal_std], peak RSS [MB]. Its table, pickled in ``tmp`` as
``table_headline.pkl``, serves the m = 60 000 rows of sections 5 and 7. Beside it, what a user
runs: `gpdmp record` + `gpdmp train` with every default (noise-aware derivative, optimised
hyperparameters, the forcing term resting after the demonstration) on a raw 60 s, 1 kHz, 3-D
recording of a reach with 2e-5 m noise, and the tracking of its replay."""

from __future__ import annotations

import math
import os
from pathlib import Path

from suite.data import N_SCALES
from suite.measure import train_defaults
from suite.workers import run_worker

RATE = 1000.0  # [Hz]
SECONDS = 60.0  # [s]
N_DIMS = 3
RAW_NOISE = 2e-5  # [m] encoder-level position noise of the raw recording


def _print_result(r: dict) -> None:
    times = ", ".join(f"{t:.2f}" for t in r["times_s"])
    print(f"  fit time      {r['time_s']:.2f} s wall (median of {len(r['times_s'])}: {times} s; "
          f"warm-up {r['warmup_s']:.2f} s excluded)   target <= 10 s: "
          f"{'met' if r['time_s'] <= 10 else 'NOT met'}")  # fmt: skip
    print(f"                process CPU {r['cpu_s']:.2f} s (all threads; CPU / wall "
          f"{r['cpu_s'] / r['time_s']:.2f}); load average before the subprocess "
          f"{r['load1']:.2f} on {os.cpu_count()} CPUs")  # fmt: skip
    print(f"  method        {r['method']} posterior; M = {r['M']}")
    print(f"  {'dim':>3} {'l':>9} {'sigma_f':>10} {'sigma_n':>10} {'span/l':>7} "
          f"{'LML':>12} {'err mean':>9} {'err std':>9}")  # fmt: skip
    for k in range(N_DIMS):
        e = r["notes_error"][k] if k < len(r["notes_error"]) else (math.nan, math.nan)
        print(
            f"  {k:>3} {r['lengthscale'][k]:>9.4g} {r['signal_std'][k]:>10.4g} "
            f"{r['noise_std'][k]:>10.4g} {r['spanned_lengthscales'][k]:>7.1f} "
            f"{r['lml'][k]:>12.2f} {e[0]:>9.1e} {e[1]:>9.1e}"
        )
    print("      (err: the notes' estimate, posterior vs a second basis, [signal_std])")
    print(
        f"  peak RSS      {r['peak_rss_fit_mb']:.0f} MB (VmHWM of the subprocess during the "
        f"fit; {r['rss_before_fit_mb']:.0f} MB before it: interpreter, imports, data)"
    )
    print(
        f"  table         {r['table_nodes']} nodes; interpolation error "
        f"{r['table_error_mean']:.1e} (mean), {r['table_error_std']:.1e} (std) [target units]: "
        f"{r['table_error_rel']:.1e} min sigma_f"
    )


def bench_headline(cfg: dict, tmp: Path) -> dict:
    """Section [2]: {"spec": the fit worker's spec, "result": its row}."""
    m = round(SECONDS * RATE)
    spec = {
        "m": m,
        "n_scales": N_SCALES,
        "n_dims": N_DIMS,
        "duration": (m - 1) / RATE,  # m samples 1 ms apart
        "repeats": cfg["headline_repeats"],
        "table_path": str(tmp / "table_headline.pkl"),
    }
    r = run_worker("fit", spec, cfg["timeout"])
    d = train_defaults()
    print(
        f"\n[2] HEADLINE: one train_agent call (defaults: method {d['method']!r}, restarts "
        f"{d['restarts']}, optimize {'/'.join(d['optimize'])}) on a {SECONDS:g} s, "
        f"{RATE / 1e3:g} kHz, {N_DIMS}-D recording: m = {m} per dimension, "
        f"{N_SCALES} generating length-scales per dimension"
    )
    if r.get("status") != "ok":
        print(f"  {r.get('status')}")
    else:
        _print_result(r)
    raw_spec = {"seconds": SECONDS, "rate": RATE, "noise": RAW_NOISE, "folder": str(tmp),
                "repeats": cfg["headline_repeats"]}  # fmt: skip
    raw = run_worker("raw", raw_spec, cfg["timeout"])
    print(f"\n  what a user runs: gpdmp record + train, every default, on a raw {SECONDS:g} s, "
          f"{RATE / 1e3:g} kHz, 3-D recording of a minimum-jerk reach "
          f"({RAW_NOISE:g} m noise)")  # fmt: skip
    if raw.get("status") != "ok":
        print(f"  {raw.get('status')}")
    else:
        _print_raw(raw)
    return {"spec": spec, "result": r, "raw": raw}


def _print_raw(r: dict) -> None:
    print(f"  record {r['record_s']:.2f} s + train {r['train_s']:.2f} s = {r['total_s']:.2f} s "
          f"(median; {r['n_samples']} samples; compile warm-up {r['warmup_s']:.1f} s excluded)   "
          f"train target <= 10 s: {'met' if r['train_s'] <= 10 else 'NOT met'}")  # fmt: skip
    ells = ", ".join(f"{v:.3g}" for v in r["lengthscale"])
    print(f"  posterior {r['method']}, M = {r['M']}, l = {ells} [log-phase]")
    print(f"  replay: tracking RMSE {1e3 * r['tracking_rmse']:.4f} mm, goal error "
          f"{1e3 * r['goal_error']:.3f} mm; diagnoses {r['diagnostics'] or 'none'}, warnings "
          f"{r['warnings'] or 'none'}")  # fmt: skip
