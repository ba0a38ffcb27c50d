"""Section [2], the headline: one train_agent call (defaults) on a 60 s, 1 kHz, 3-D recording
(m = 60 000 per dimension): wall and CPU time [s], method, M, fitted hyperparameters, the fit
record's error estimate [signal_std], peak RSS [MB]. Its table, pickled in ``tmp`` as
``table_headline.pkl``, serves the m = 60 000 rows of sections 5 and 7. The same fit with
rest_after_end (the default of ``gpdmp train``) is measured and reported beside it."""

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
    # `gpdmp train` rests the forcing term after the demonstration ([gp] rest_after_end = true):
    # the same recording with its virtual rest samples (longer input, more sine features)
    rest_spec = {**spec, "rest_after_end": True, "table_path": None}
    rest = run_worker("fit", rest_spec, cfg["timeout"])
    print("\n  the same with rest_after_end = true (the default of `gpdmp train`'s [gp]):")
    if rest.get("status") != "ok":
        print(f"  {rest.get('status')}")
    else:
        _print_result(rest)
    return {"spec": spec, "result": r, "rest": rest}
