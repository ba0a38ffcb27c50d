"""Reading and formatting the rows a worker returns (a failed measurement has a "status" other
than "ok" and prints as "n/a" or its status): values, the approximation error of a fit row and
its basis size, for the tables of sections 1-3 and the targets."""

from __future__ import annotations


def fmt(r: dict, key: str, spec: str = ".2f", idx: int | None = None) -> str:
    """r[key] (or r[key][idx]) formatted, "n/a" for a failed measurement or a missing value."""
    if r.get("status") != "ok" or r.get(key) is None:
        return "n/a"
    v = r[key] if idx is None else r[key][idx]
    return "n/a" if v is None else format(v, spec)


def fmt_or_na(v: float | None, spec: str = ".1e") -> str:
    """v formatted, "n/a" for None."""
    return "n/a" if v is None else format(v, spec)


def status_lines(label: str, r: dict) -> None:
    """Print the status of a failed measurement (nothing for an "ok" one)."""
    if r.get("status") != "ok":
        print(f"  {label}: {r.get('status')}")


def error_summary(r: dict) -> tuple[str, float | None, float | None]:
    """(source, max mean error, max std error) [signal_std] of a fit row, over its dims.

    source: "direct" (the timed model vs the exact GP), "refit" (a method "hilbert" refit vs
    the exact GP), "estimate" (the fit record's error estimate, vs a second basis) or "-"."""
    if r.get("status") != "ok":
        return "-", None, None
    e = r.get("error")
    if e and e.get("status") == "ok" and e["post_mean"]:
        src = "direct" if e["model"] == "timed" else "refit"
        return src, max(e["post_mean"]), max(e["post_std"])
    if r.get("notes_error"):
        return "estimate", max(a for a, _ in r["notes_error"]), max(b for _, b in r["notes_error"])
    return "-", None, None


def m_label(o: dict) -> str:
    """The basis size of a fit row: posterior M, or (search M) for an exact posterior."""
    if o.get("status") != "ok":
        return "-"
    if o["M"] is not None:
        return ",".join(str(v) for v in o["M"])
    return f"({','.join(str(s['M']) for s in o['search'])})" if o["search"] else "-"
