"""Skip markers for the tests that need an optional extra of ``pyproject.toml``.

A file of tests skips only the tests that use the extra, not itself: its other tests
(argument checks, aggregation, geometry) run on an install without the extra too.
"""

from __future__ import annotations

import pytest


def _importable(module: str) -> bool:
    try:
        __import__(module)
    except ImportError:
        return False
    return True


#: The test runs the GTSAM batch smoother (``pip install 'bearing-slam[gtsam]'``).
needs_gtsam = pytest.mark.skipif(not _importable("gtsam"), reason="needs the optional extra bearing-slam[gtsam]")
