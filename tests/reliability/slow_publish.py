"""``python slow_publish.py DELAY MARKER gpdmp-args...``: run ``gpdmp`` with every rename of
its publishing step (``io.atomic._publish_one``) followed by DELAY seconds, and touch the file
MARKER after the first rename — a deterministic window in the middle of a publishing run for
``test_publish_lock``."""

from __future__ import annotations

import sys
import time
from pathlib import Path


def main() -> None:
    delay, marker, args = float(sys.argv[1]), Path(sys.argv[2]), sys.argv[3:]
    from gpdmp_cli.cli.app import app
    from gpdmp_cli.io import atomic

    publish_one = atomic._publish_one

    def publish_slowly(tmp: str, target: object) -> None:
        publish_one(tmp, target)  # type: ignore[arg-type]
        marker.touch()
        time.sleep(delay)

    atomic._publish_one = publish_slowly  # type: ignore[assignment]
    app(args, prog_name="gpdmp")


if __name__ == "__main__":
    main()
