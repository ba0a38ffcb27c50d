"""Section [7], peak memory at m = 60 000 [MB]: train (the fit subprocesses of [1] and [2],
VmHWM during the fit) and replay (3 agents with the headline's table, VmHWM reset just before
it, and tracemalloc), each in its own subprocess."""

from __future__ import annotations

from pathlib import Path

from suite.workers import run_worker


def _trains(m: int, fit: dict, head: dict) -> list[tuple[str, dict]]:
    """(label, fit row) of the fits at m: the row of [1] and the headline."""
    row = next((r for r in fit["rows"] if r["m"] == m), None)
    trains = []
    if row is not None:
        trains.append(("1-D (row of [1])", row["gpdmp"]))
    if head["spec"]["m"] == m:
        trains.append((f"{head['spec']['n_dims']}-D (headline [2])", head["result"]))
    return trains


def _replay(cfg: dict, tmp: Path, m: int, head: dict) -> dict:
    """The replay_mem worker on the headline's table (else the one of [1]) at m."""
    path = tmp / "table_headline.pkl"
    if not path.exists() or head["spec"]["m"] != m:
        path = tmp / f"table_{m}.pkl"
    if not path.exists():
        return {"status": f"not available: no trained model at m = {m}"}
    spec = {"table_path": str(path), "N": 3, "seconds": cfg["mem_replay_s"]}
    return run_worker("replay_mem", spec, cfg["timeout"])


def _print_replay(cfg: dict, rep: dict) -> None:
    if rep.get("status") != "ok":
        print(f"  replay: {rep.get('status')}")
        return
    during = rep["peak_rss_replay_mb"]
    print(
        f"  replay (3 agents, {rep['table_dims']}-D table of {rep['table_nodes']} nodes, "
        f"{rep['table_mb']:.1f} MB, {cfg['mem_replay_s']:g} s at 1 kHz): peak RSS during the "
        f"replay {'n/a' if during is None else format(during, '.0f')} MB (before it: peak "
        f"{rep['peak_rss_before_replay_mb']:.0f} MB, current {rep['rss_now_before_mb']:.0f}"
        f" MB; after {rep['rss_now_after_mb']:.0f} MB); tracemalloc peak "
        f"{rep['tracemalloc_peak_mb']:.1f} MB (the result arrays: {rep['result_mb']:.1f} MB)"
    )


def bench_memory(cfg: dict, tmp: Path, fit: dict, head: dict) -> dict:
    """Section [7]: {"m", "train": {label: fit row without its notes}, "replay": row}."""
    m = cfg["mem_m"]
    trains = _trains(m, fit, head)
    rep = _replay(cfg, tmp, m, head)
    print(
        f"\n[7] peak memory at m = {m} (each in its own subprocess; peak RSS = VmHWM; "
        "tracemalloc = Python/numpy allocations during the replay only)"
    )
    for label, t in trains:
        if t.get("status") == "ok":
            print(
                f"  train {label:<22} ({t['method']}): peak RSS {t['peak_rss_fit_mb']:.0f} MB; "
                f"before the fit {t['rss_before_fit_mb']:.0f} MB (interpreter, imports, data): "
                f"+{t['peak_rss_fit_mb'] - t['rss_before_fit_mb']:.0f} MB for the fit"
            )
        else:
            print(f"  train {label}: {t.get('status')}")
    if not trains:
        print(f"  train: not measured (m = {m} neither in [1] nor the headline)")
    _print_replay(cfg, rep)
    return {"m": m, "train": {lab: {k: v for k, v in t.items() if k != "notes"}
                              for lab, t in trains}, "replay": rep}  # fmt: skip
