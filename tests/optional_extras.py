"""Skip markers for the tests that need an optional extra of ``pyproject.toml``.

A file of tests skips only the tests that use the extra, not itself: its other tests
(argument checks, aggregation, geometry) run on an install without the extra too.
"""

from __future__ import annotations

import pytest


def gtsam_installed() -> bool:
    """The optional extra ``bearing-slam[gtsam]`` can be imported."""
    try:
        import gtsam  # noqa: F401
    except ImportError:
        return False
    return True


#: The test runs the GTSAM batch smoother (``pip install 'bearing-slam[gtsam]'``).
needs_gtsam = pytest.mark.skipif(not gtsam_installed(), reason="needs the optional extra bearing-slam[gtsam]")
