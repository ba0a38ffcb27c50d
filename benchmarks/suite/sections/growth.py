"""Section [3], fit time growth (train_agent defaults): vs m (the rows of [1]), vs the number
of length-scales spanned at a fixed m, and vs the number of demonstrations (K recordings of
the headline's movement, differing in their noise: m = K x 60 000; K >= 2 adds the spread
noise, a heteroscedastic fit). Times [s], peak RSS [MB]."""

from __future__ import annotations

from suite.data import N_SCALES
from suite.tables import error_summary, fmt_or_na, m_label
from suite.workers import run_worker


def _vs_m(fit: dict) -> None:
    print(f"  vs m ({N_SCALES} length-scales; rows of [1]):")
    print(f"  {'m':>6} {'method':>7} {'M':>5} {'fit [s]':>8} {'us/sample':>10} {'x time':>7} "
          f"{'x m':>5}   (x: vs the previous row)")  # fmt: skip
    prev = None
    for r in fit["rows"]:
        o = r["gpdmp"]
        if o.get("status") != "ok":
            print(f"  {r['m']:>6} {o.get('status')}")
            continue
        grow = "-" if prev is None else f"{o['time_s'] / prev[1]:.2f}"
        gm = "-" if prev is None else f"{r['m'] / prev[0]:.0f}"
        print(f"  {r['m']:>6} {o['method']:>7} {m_label(o):>5} {o['time_s']:>8.2f} "
              f"{1e6 * o['time_s'] / r['m']:>10.1f} {grow:>7} {gm:>5}")  # fmt: skip
        prev = (r["m"], o["time_s"])


def _vs_scales(cfg: dict, fit: dict) -> list[dict]:
    m_s = cfg["scales_m"]
    rows = []
    for k in cfg["scales_list"]:
        same = [r["gpdmp"] for r in fit["rows"] if r["m"] == m_s and k == N_SCALES]
        res = same[0] if same else run_worker(
            "fit", {"m": m_s, "n_scales": k, "repeats": 1}, cfg["timeout"]
        )  # fmt: skip
        rows.append({"m": m_s, "n_scales": k, "gpdmp": res})
    return rows


def _print_rows(head: tuple[str, str], rows: list[dict], lead, cells) -> None:
    """The two head lines, then a line a row: lead(row) and cells(its fit) or its status."""
    for line in head:
        print(line)
    for r in rows:
        o = r["gpdmp"]
        print(f"  {lead(r)} {cells(o) if o.get('status') == 'ok' else o.get('status')}")


def _scale_cells(o: dict) -> str:
    src, em, es = error_summary(o)
    return (
        f"{o['method']:>7} {m_label(o):>5} {o['time_s']:>8.2f} "
        f"{o['lengthscale'][0]:>8.4f} {o['spanned_lengthscales'][0]:>7.1f} "
        f"{fmt_or_na(em):>9} {fmt_or_na(es):>9}  ({src})"
    )


def _demo_cells(o: dict) -> str:
    hetero = any("phase-dependent noise" in n for n in o["notes"])
    return (
        f"{o['method']:>7} {o['M']!s:>15} {o['time_s']:>8.2f} {o['peak_rss_fit_mb']:>14.0f} "
        f"{o['table_nodes']:>11}  {'+ spread (heteroscedastic)' if hetero else 'homoscedastic'}"
    )


def _vs_demos(cfg: dict, head: dict) -> tuple[int, list[dict]]:
    """(samples per demonstration, rows {n_demos, m, gpdmp}); K = 1 is the headline's row."""
    base = {k: v for k, v in head["spec"].items() if k not in ("table_path", "repeats")}
    rows = []
    for K in cfg["demos_list"]:
        if K == 1 and head["result"].get("status") == "ok":
            res = head["result"]
        else:
            res = run_worker("fit", {**base, "n_demos": K, "repeats": 1}, cfg["timeout"])
        rows.append({"n_demos": K, "m": K * base["m"], "gpdmp": res})
    return base["m"], rows


def bench_growth(cfg: dict, fit: dict, head: dict) -> dict:
    """Section [3]: {"m", "lengthscale_rows", "demo_rows"}; fit, head: sections [1], [2]."""
    rows = _vs_scales(cfg, fit)
    print("\n[3] fit time growth (train_agent defaults, one output dim)")
    _vs_m(fit)
    head_scales = (
        f"  vs spanned length-scales (m = {cfg['scales_m']}):",
        f"  {'generating':>10} {'method':>7} {'M':>5} {'fit [s]':>8} {'l fit':>8} "
        f"{'span/l':>7} {'err mean':>9} {'err std':>9}",
    )
    _print_rows(head_scales, rows, lambda r: f"{r['n_scales']:>10}", _scale_cells)
    m_demo, demo_rows = _vs_demos(cfg, head)
    head_demos = (
        f"  vs demonstrations (each {m_demo} samples, 3-D, as in [2]):",
        f"  {'demos':>5} {'m':>7} {'method':>7} {'M':>15} {'fit [s]':>8} {'peak RSS [MB]':>14} "
        f"{'table nodes':>11}  noise",
    )
    _print_rows(head_demos, demo_rows, lambda r: f"{r['n_demos']:>5} {r['m']:>7}", _demo_cells)
    return {"m": cfg["scales_m"], "lengthscale_rows": rows, "demo_rows": demo_rows}
