"""What identifies an episode in a results folder: its resume key, and its settings spelled one way.

An episode is keyed by scenario, filter, seed index, particles, measurement source,
overrides, step cap and root seed (``spec_key`` of an ``EpisodeSpec``, ``record_key`` of
its record: equal). Overrides are keyed by what they mean (``canonical_overrides``: each
value read as its config field's type and spelled one way), so ``crossover_prob=0.10``
finds the episodes of ``crossover_prob=0.1``; a source is spelled as
``EpisodeSpec.source`` spells it, and a scenario file's path with ``os.path.normpath``.
"""

from __future__ import annotations

import functools
import json
import os
from typing import Any, Mapping

from filter.config import canonically_spelled
from scenarios.runner import (EpisodeSpec, _canonical_overrides, config_class, overrides_from_text, parse_source,
                              source_name)


def canonical_overrides(filter_name: str, overrides: Any) -> tuple[tuple[str, str], ...]:
    """``overrides`` (``(field, value)`` pairs or a mapping) sorted, with each value spelled
    one way per meaning by the type of its field in ``filter_name``'s config
    (``filter.config.canonical_spelling``: ``0.10`` -> ``0.1``, ``yes`` -> ``true``). The
    values parse to exactly what the given ones did. A field the config lacks, a value it
    cannot read and a ``module:function`` filter's overrides are left as given."""
    pairs = _canonical_overrides(overrides)
    config = config_class(filter_name)
    return pairs if config is None else canonically_spelled(config, pairs)


def _canonical_overrides_text(filter_name: Any, text: Any) -> Any:
    """A recorded ``overrides`` text (``EpisodeSpec.overrides_text``) spelled canonically;
    anything that is not such a text, unchanged."""
    if not isinstance(filter_name, str) or not isinstance(text, str):
        return text
    return _canonical_text(filter_name, text)


@functools.lru_cache(maxsize=1024)  # a store keys every record again after each append
def _canonical_text(filter_name: str, text: str) -> str:
    try:
        pairs = canonical_overrides(filter_name, overrides_from_text(text))
    except (TypeError, ValueError):  # not field=value pairs
        return text
    return ";".join(f"{k}={v}" for k, v in pairs)


def _key(scenario: Any, filt: Any, seed_index: Any, particles: Any, source: Any,
         overrides: Any, max_steps: Any, root_seed: Any) -> str:
    return json.dumps([scenario, filt, seed_index, particles, source, overrides, max_steps, root_seed])


def canonical_scenario(name: Any) -> Any:
    """A scenario as a results folder keys it: a ``.toml`` path spelled one way
    (``os.path.normpath``: ``./toml/a.toml`` and ``toml//a.toml`` are ``toml/a.toml``);
    a scenario name, or anything else, unchanged. The episodes still run the path as
    given; a spelling that names another file (``..`` after a link) is another world,
    which ``check_scenario_files`` refuses by its digest."""
    return os.path.normpath(name) if isinstance(name, str) and name.endswith(".toml") else name


def spec_key(spec: EpisodeSpec) -> str:
    """Resume key of an episode (its overrides spelled canonically: ``canonical_overrides``;
    a scenario file's path as ``canonical_scenario``)."""
    return _key(canonical_scenario(spec.scenario), spec.filter, spec.seed_index, spec.particles, spec.source,
                _canonical_overrides_text(spec.filter, spec.overrides_text), spec.max_steps, spec.seed)


def canonical_source_text(text: Any) -> Any:
    """A recorded measurement-source name spelled canonically (``EpisodeSpec.source``:
    ``frontend:merge_ramps=True`` -> ``frontend:merge_ramps=true``); anything that is not
    such a name, unchanged."""
    return _canonical_source(text) if isinstance(text, str) else text


@functools.lru_cache(maxsize=1024)  # a store keys every record again after each append
def _canonical_source(text: str) -> str:
    try:
        return source_name(*parse_source(text))
    except ValueError:
        return text


def canonical_settings(record: Mapping[str, Any]) -> dict[str, Any]:
    """A copy of ``record`` with its ``overrides``, ``source`` and scenario file path
    spelled as the batch keys them, so that one setting recorded under two spellings is
    one setting (for the resume key and the report's groups)."""
    return dict(record, overrides=_canonical_overrides_text(record.get("filter"), record.get("overrides")),
                source=canonical_source_text(record.get("source")),
                scenario=canonical_scenario(record.get("scenario")))


def record_key(record: dict[str, Any]) -> str:
    """Resume key of a recorded episode (equal to ``spec_key`` of its spec, whichever
    spelling of its overrides and source it was recorded with)."""
    r = canonical_settings(record)
    return _key(r.get("scenario"), r.get("filter"), r.get("seed_index"), r.get("particles"), r.get("source"),
                r.get("overrides"), r.get("max_steps"), r.get("root_seed"))
