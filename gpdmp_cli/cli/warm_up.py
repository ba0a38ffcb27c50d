"""``gpdmp warm-up``: fill numba's cache once (``pipeline.warm_up``)."""

from __future__ import annotations

import typer

from gpdmp_cli.cli.common import guarded


@guarded
def warm_up() -> None:
    """Compile the kernels a first `gpdmp replay` needs (once per installation; later runs load
    them from numba's cache), record and train the bundled Exp 2 into the cache, and build the
    native library (the replay's kernels ahead of time, so that a replay imports no numba;
    needs a C compiler, about 25-35 s)."""
    from gpdmp_cli.pipeline.warm_up import warm_up as run

    total = sum(s for _, s in run(lambda line: typer.echo(line, err=True)))
    typer.echo(f"warm-up done in {total:.1f} s; `gpdmp replay` now starts warm")
