"""``module:function`` references: code of your own named by a string (a filter factory,
a resampler), so that it can stand in a config field, on the command line and in a
results folder's records.
"""

from __future__ import annotations

import importlib
import os
import re
import sys
from typing import Any, Callable

#: ``module:function`` (``my_filters:wide``, ``lab.resamplers:keep_best``).
_REFERENCE = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*:[A-Za-z_][A-Za-z0-9_]*")


def is_reference(name: Any) -> bool:
    """Whether ``name`` is a ``module:function`` string."""
    return isinstance(name, str) and _REFERENCE.fullmatch(name) is not None


def import_callable(reference: str, what: str) -> Callable[..., Any]:
    """The callable a ``module:function`` reference names, imported.

    The module is looked up on ``sys.path`` and then in the working directory (what
    ``python -m`` would find; pool workers start there too): the working directory is
    appended to ``sys.path`` for the rest of the process.

    Args:
        reference: ``module:function``.
        what: what the reference is for (``"filter"``, ``"resampler"``), to begin the
            error messages with.

    Raises:
        ValueError: not of that form, the module does not import, or it has no such
            callable (the message says which).
    """
    if not is_reference(reference):
        raise ValueError(f"{what} {reference!r} is not a module:function reference")
    module_name, _, attr = reference.partition(":")
    if os.getcwd() not in sys.path:
        sys.path.append(os.getcwd())
    try:
        module = importlib.import_module(module_name)
    except Exception as exc:  # whatever the module raises on import, named with it
        raise ValueError(f"{what} {reference!r}: cannot import {module_name!r}: {type(exc).__name__}: {exc}") from None
    found = getattr(module, attr, None)
    if not callable(found):
        raise ValueError(f"{what} {reference!r}: module {module_name!r} has no callable {attr!r}")
    return found


def module_file(reference: str) -> str | None:
    """The source file of a ``module:function`` reference's module (imported already by
    ``import_callable``), or None when it has none."""
    path = getattr(sys.modules.get(reference.partition(":")[0]), "__file__", None)
    return path if path and os.path.isfile(path) else None
