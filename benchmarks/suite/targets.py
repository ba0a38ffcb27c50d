"""The "targets" block: each target of issue 6 as {"target", "met" (True / False / None: not
measurable), "value"}, computed from the results of the sections of this run (no number is
typed in). Times [s] or [us], errors [sigma_f], LMLs [nats]."""

from __future__ import annotations

from suite.sections.exact_size import AUTO_ROW, SK_ROW, lml_equal_or_better, lml_tolerance
from suite.sections.fit_vs_m import DIRECT_ERROR_MAX_M
from suite.sections.peer import FIXED_ROW, MP_ROW, OPT_ROW
from suite.tables import error_summary

ERROR_TARGET = 1e-3  # [signal_std]

Target = dict  # {"target": str, "met": bool | None, "value": str}


def _target(name: str, ok: bool | None, value: str) -> Target:
    return {"target": name, "met": ok, "value": value}


def _within_error(name: str, em: float, es: float) -> Target:
    return _target(name, em <= ERROR_TARGET and es <= ERROR_TARGET,
                   f"mean {em:.1e}, std {es:.1e} sigma_f")  # fmt: skip


def _headline(h: dict, suffix: str = "defaults") -> list[Target]:
    name = f"60 s / 1 kHz / 3-D fit (m = 60 000 per dim, {suffix}) <= 10 s"
    if h.get("status") != "ok":
        return [_target(name, False, h.get("status", "not measured"))]
    return [_target(name, h["time_s"] <= 10.0,
                    f"{h['time_s']:.2f} s ({h['method']}, M = {h['M']}, peak RSS "
                    f"{h['peak_rss_fit_mb']:.0f} MB)")]  # fmt: skip


def _raw(r: dict) -> list[Target]:
    name = "raw 60 s / 1 kHz / 3-D recording: gpdmp train (defaults, optimised) <= 10 s"
    track = "raw recording: replay tracking RMSE <= 1 mm and goal error <= 1 mm"
    if r.get("status") != "ok":
        return [_target(name, False, r.get("status", "not measured"))]
    return [
        _target(name, r["train_s"] <= 10.0,
                f"{r['train_s']:.2f} s (M = {r['M']}; gpdmp record before it "
                f"{r['record_s']:.2f} s)"),
        _target(track, r["tracking_rmse"] <= 1e-3 and r["goal_error"] <= 1e-3,
                f"{1e3 * r['tracking_rmse']:.4f} mm, {1e3 * r['goal_error']:.3f} mm"),
    ]  # fmt: skip


def _approximation(fit_rows: list[dict], h: dict) -> list[Target]:
    """The reduced-rank error: direct (m <= DIRECT_ERROR_MAX_M), else the fit record's estimate,
    and the headline's estimate on every dim."""
    out = []
    for r in fit_rows:
        src, em, es = error_summary(r["gpdmp"])
        if r["m"] <= DIRECT_ERROR_MAX_M:
            name = (f"m = {r['m']}: reduced-rank mean and std within {ERROR_TARGET:g} sigma_f "
                    "of the exact GP (direct)")  # fmt: skip
            if src in ("direct", "refit") and em is not None and es is not None:
                out.append(_within_error(name, em, es))
            else:
                e = r["gpdmp"].get("error", {})
                status = (e or {}).get("status") or r["gpdmp"].get("status", "n/a")
                out.append(_target(name, False, status))
        elif src == "estimate" and em is not None and es is not None:
            name = f"m = {r['m']}: error estimate (notes) within {ERROR_TARGET:g} sigma_f"
            out.append(_within_error(name, em, es))
    if h.get("status") == "ok" and h["notes_error"]:
        em = max(a for a, _ in h["notes_error"])
        es = max(b for _, b in h["notes_error"])
        name = f"headline: error estimate (notes) within {ERROR_TARGET:g} sigma_f, every dim"
        out.append(_within_error(name, em, es))
    return out


def _exact_size(exact: dict) -> list[Target]:
    """gpdmp "auto" vs sklearn per case: as fast, at an equal or better exact optimum."""
    out = []
    for data, case in exact["cases"].items():
        sk = case["rows"][SK_ROW]
        r = case["rows"][AUTO_ROW]  # the default; the "exact" row is in the table of [4]
        label = (f"exact-size ({data}, m = {exact['m']}): {AUTO_ROW.split(' (')[0]} "
                 "as fast as sklearn at an equal or better exact optimum")  # fmt: skip
        if not (r.get("status") == "ok" and sk.get("status") == "ok" and sk.get("lml_exact")):
            bad = r if r.get("status") != "ok" else sk
            out.append(_target(label, False, bad.get("status", "no exact LML")))
            continue
        gaps = [a - b for a, b in zip(r["lml_exact"], sk["lml_exact"], strict=True)]
        rnd = [max(a, b) for a, b in zip(r["lml_rounding"], sk["lml_rounding"], strict=True)]
        better = all(lml_equal_or_better(a, b, e) for a, b, e in
                     zip(r["lml_exact"], sk["lml_exact"], rnd, strict=True))  # fmt: skip
        out.append(_target(label, r["time_s"] <= sk["time_s"] and better,
                           f"{r['time_s']:.2f} s vs {sk['time_s']:.2f} s "
                           f"({sk['time_s'] / r['time_s']:.1f}x); exact LML - sklearn's per dim: "
                           + ", ".join(f"{g:+.2e} (tolerance {lml_tolerance(b, e):.1e})"
                                       for g, b, e in zip(gaps, sk["lml_exact"], rnd,
                                                          strict=True))))  # fmt: skip
    return out


def _replay(replay: dict) -> list[Target]:
    out = []
    rep = [r for r in replay["gpdmp"] if r["status"] == "ok"]
    worst = max((r["gpdmp_us"] for r in rep), default=None)
    if worst is not None:
        ms = sorted({r["m"] for r in rep})
        out.append(_target("replay <= 1 us per agent-step at any m and N", worst <= 1.0,
                           f"worst {worst:.3f} us over m = {ms}"))  # fmt: skip
        out.append(_target("replay <= 0.4 us per agent-step at any m and N (issue 23: today's "
                           "cost kept)", worst <= 0.4, f"worst {worst:.3f} us"))  # fmt: skip
    missing = [r["m"] for r in replay["gpdmp"] if r["status"] != "ok"]
    if missing:
        out.append(_target("replay measured at every m", False, f"no model at m = {missing}"))
    sk5 = replay["sklearn_at"].get(5000)
    if worst is not None and sk5:
        out.append(_target(">= 1000x faster than sklearn predict at m = 5000",
                           sk5 / worst >= 1000, f"{sk5 / worst:.0f}x (sklearn {sk5:.0f} us vs "
                           f"worst gpdmp {worst:.3f} us)"))  # fmt: skip
    return out


def _peer(peer: dict) -> list[Target]:
    rows = peer["rows"]
    mp, fx, op = rows.get(MP_ROW), rows[FIXED_ROW], rows[OPT_ROW]
    out = []
    if mp:
        out.append(_target("gpdmp (fixed) within 3x movement_primitives' time",
                           fx["total_s"] <= 3 * mp["total_s"],
                           f"{1e3 * fx['total_s']:.1f} ms vs {1e3 * mp['total_s']:.1f} ms "
                           f"({fx['total_s'] / mp['total_s']:.2f}x)"))  # fmt: skip
        inter = peer.get("interleaved") or {}
        for name, key in (("default", "default"), ('method = "hilbert"', "hilbert")):
            r = inter.get(key)
            if r is not None:  # issue 23: no slower than the peer on its own ground
                out.append(_target(f"gpdmp fixed ({name}) <= 1.0x movement_primitives' time "
                                   "(interleaved rounds, median ratio)", r["median_ratio"] <= 1.0,
                                   f"{r['median_ms']:.1f} ms vs {inter['peer']['median_ms']:.1f} "
                                   f"ms, {r['median_ratio']:.2f}x (rounds {min(r['ratios']):.2f}-"
                                   f"{max(r['ratios']):.2f}x)"))  # fmt: skip
        rmse = f"{fx['rmse']:.2e} vs {mp['rmse']:.2e}"
        out.append(_target("gpdmp (fixed) lower RMSE than movement_primitives",
                           fx["rmse"] < mp["rmse"], rmse))  # fmt: skip
    else:
        out.append(_target("movement_primitives comparison", None, peer["movement_primitives"]))
    out.append(_target("gpdmp optimised train + replay < 1 s", op["total_s"] < 1.0,
                       f"{op['total_s']:.3f} s"))  # fmt: skip
    return out


def _team(t: dict) -> list[Target]:
    name = "10-agent ring 100 s replay < 10 s"
    if t.get("status") != "ok":
        return [_target(name, False, t.get("status", "not measured"))]
    return [_target(name, t["wall_s"] < 10.0, f"{t['wall_s']:.2f} s")]


def _startup(rows: dict) -> list[Target]:
    """Issue 23's start-up targets (section [9])."""
    out = []
    for name, key, limit in (
        ("gpdmp --help <= 0.3 s", "gpdmp --help", 0.3),
        ("warm Exp 2 replay, --rerun none, fresh process >= 100x real time (<= 1.5 s)",
         "warm replay, --rerun none", 1.5),
        ("warm Exp 2 replay with the .rrd, fresh process >= 60x real time (<= 2.5 s)",
         "warm replay, --rerun save", 2.5),
        ("cold first Exp 2 replay (empty numba cache) <= 12 s",
         "cold first replay, --rerun none", 12.0),
    ):  # fmt: skip
        r = rows[key]
        xrt = f" ({r['x_real_time']:.0f}x real time)" if "x_real_time" in r else ""
        out.append(_target(name, r["s"] <= limit, f"{r['s']:.3f} s{xrt}"))
    return out


def targets(res: dict) -> list[Target]:
    """The targets, in the order of the sections, from the results dict of ``suite.run``
    (of the sections that ran)."""
    out: list[Target] = []
    if "headline" in res:
        h = res["headline"]["result"]
        out += [*_headline(h), *_raw(res["headline"].get("raw", {}))]
        if "fit" in res:
            out += _approximation(res["fit"]["rows"], h)
    for key, fn in (("exact_size", _exact_size), ("replay", _replay), ("peer", _peer),
                    ("team", _team), ("startup", _startup)):  # fmt: skip
        if key in res:
            out += fn(res[key])
    return out
