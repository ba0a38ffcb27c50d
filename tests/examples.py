"""How many examples a Hypothesis property test draws: every one of them in the full suite
(what CI runs), a fifth (at least 5) in the fast tier ``pytest -m "not slow"``, which
``tests/conftest.py`` announces by setting GPDMP_FAST_TESTS=1 before the tests are imported."""

from __future__ import annotations

import os


def examples(n: int) -> int:
    """The max_examples of a property test that draws ``n`` in the full suite."""
    return max(5, n // 5) if os.environ.get("GPDMP_FAST_TESTS") == "1" else n
