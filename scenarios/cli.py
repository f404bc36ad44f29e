"""The ``bearing-slam`` command line (also ``python -m scenarios``).

Subcommands::

    bearing-slam run --scenarios Office,Corridor --filters standard,modified --seeds 5 \\
        --particles 500 --out DIR [--measurements frontend[:FIELD=VALUE,...]|oracle[:correlation=RHO]] [--set FIELD=VALUE ...] \\
        [--jobs N] [--executor local|dask] [--scheduler ADDRESS] [--root-seed S] \\
        [--max-steps T] [--retry-failed] [--no-progress]
    bearing-slam report DIR [--reference FILTER ...] [--paired FIELD,...]
    bearing-slam video ...          (see scenarios.video)
    bearing-slam ablate --out DIR   (see scenarios.ablation)
    bearing-slam compare --out DIR  (see scenarios.compare)
    bearing-slam list [--fields]    scenario names, filters, measurement sources; --set fields

``--filters`` takes the names ``bearing-slam list`` shows, or ``module:function``: a filter
factory of your own (``scenarios.runner.make_filter``). Every argument is checked before
any episode starts (``check_arguments``); a bad one (unknown scenario, filter, ``--set``
field or value, ...) prints one line ``bearing-slam: error: ...`` on stderr and exits
with status 2. Ctrl-C stops a batch with status 130; the same command resumes it.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import math
import os
import re
import shlex
import sys
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence, TypeVar

T = TypeVar("T")

EXIT_USAGE = 2
EXIT_INTERRUPTED = 130
#: Exit status when stdout's reader went away (what Python's docs suggest for EPIPE).
EXIT_BROKEN_PIPE = 1

# Upper bounds of the batch options: generous, but finite, so that a typo's extra digits
# are refused before any work instead of filling the memory or the machine.
#: Seeds per scenario x filter: a batch lists every episode before it runs one (1e9 seeds
#: filled the memory before the first); the batches in scenarios/RESULTS.md use up to 36.
MAX_SEEDS = 10_000
#: Particles N: each episode's filter holds every particle's map (20 000 particles of a
#: few hundred landmarks are ~0.5 GB); the runs in scenarios/RESULTS.md use up to 1600.
MAX_PARTICLES = 20_000
#: Local worker processes (``--jobs``), each with its own OpenGL context; a Dask local
#: cluster starts them all, whatever the batch's size. More than the cores only compete.
MAX_JOBS = 256


class UsageError(Exception):
    """A bad command-line argument: reported as one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    """argparse with its errors raised as ``UsageError`` (one line, no usage dump)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise UsageError(f"{self.prog}: {message}")


def _csv_list(text: str) -> list[str]:
    items = [t.strip() for t in text.split(",") if t.strip()]
    if not items:
        raise argparse.ArgumentTypeError(f"expected a comma-separated list, got {text!r}")
    _refuse_repeats(items, text)
    return items


def _refuse_repeats(items: Sequence[Any], text: str) -> None:
    """``ArgumentTypeError`` naming the items the comma-separated option ``text`` lists more
    than once: their episodes would run once, and more likely another item was meant."""
    twice = sorted({t for t in items if items.count(t) > 1})
    if twice:
        raise argparse.ArgumentTypeError(f"{', '.join(map(repr, twice))} listed more than once in {text!r}")


def measurement_source(text: str) -> str:
    """argparse type of ``--measurements``: the canonical source name (``parse_source``)."""
    from scenarios.runner import parse_source, source_name

    try:
        return source_name(*parse_source(text))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def int_at_least(least: int) -> Callable[[str], int]:
    """An argparse type: an integer ``>= least`` (the benchmark scripts use these too)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if value < least:
            raise argparse.ArgumentTypeError(f"expected an integer >= {least}, got {value}")
        return value

    return parse


positive_int = int_at_least(1)
non_negative_int = int_at_least(0)


def _finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def positive_float(text: str) -> float:
    """An argparse type: a finite number > 0."""
    value = _finite_float(text)
    if not value > 0.0:
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return value


def non_negative_float(text: str) -> float:
    """An argparse type: a finite number >= 0."""
    value = _finite_float(text)
    if not value >= 0.0:
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {text!r}")
    return value


def json_output(text: str) -> Path:
    """An argparse type: a file path to write JSON to, in an existing folder (checked
    before the work whose result it would hold, not after)."""
    path = Path(text)
    if path.is_dir() or not path.parent.is_dir():
        what = "is a folder" if path.is_dir() else f"is in {path.parent}, which is not an existing folder"
        raise argparse.ArgumentTypeError(f"{text!r} {what}")
    return path


def write_json(path: Path, value: Any) -> None:
    """Write ``value`` to ``path`` as indented JSON with a final newline (a benchmark
    script's ``--json``, checked by ``json_output`` before the work)."""
    with open(path, "w", encoding="utf-8") as fh:
        json.dump(value, fh, indent=2)
        fh.write("\n")


def column_widths(rows: Sequence[Mapping[str, Any]], keys: Sequence[str], least: int = 24) -> tuple[int, ...]:
    """The width of each ``keys`` column of a benchmark script's printed table: its
    longest entry's (as ``str``), at least ``least``, so that a long name such as
    ``modified-no-map-management`` does not push its row out of line."""
    return tuple(max([least, *(len(str(row[key])) for row in rows)]) for key in keys)


def parse_episode_grid(
    description: str,
    argv: Sequence[str] | None,
    filters: Sequence[str] = (),
    json_help: str = "also write the episodes and the summary as JSON",
) -> tuple[argparse.Namespace, list[str], list[str]]:
    """The command line of a benchmark script that runs the ablation's episodes of its own
    (root seed 0): ``--scenarios``, ``--seeds``, ``--particles``, ``--max-steps``,
    ``--jobs``, ``--json``, and ``--filters`` among ``filters`` when any are given.

    Returns:
        ``(args, scenario names, filter names)``; an unknown scenario, or a filter not in
        ``filters``, is a usage error before any work.
    """
    from scenarios.schema import scenario_for

    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--scenarios", default="Office,Corridor,Loop", help="comma-separated (default Office,Corridor,Loop)")
    if filters:
        parser.add_argument("--filters", default=",".join(filters), help=f"comma-separated (default {','.join(filters)})")
    parser.add_argument("--seeds", type=positive_int, default=6, help="seed indices 0..S-1 of root seed 0 (default 6)")
    parser.add_argument("--particles", type=int_at_least(10), default=200, help="N (default 200)")
    parser.add_argument("--max-steps", type=positive_int, default=None, help="stop each episode after this many steps")
    parser.add_argument("--jobs", type=positive_int, default=2, help="worker processes (default 2)")
    parser.add_argument("--json", type=json_output, metavar="PATH", help=json_help)
    args = parser.parse_args(argv)
    scenarios = args.scenarios.split(",")
    for name in scenarios:
        try:
            scenario_for(name)
        except ValueError as exc:
            parser.error(str(exc))
    names = args.filters.split(",") if filters else []
    for name in names:
        if name not in filters:
            parser.error(f"--filters: expected names of {', '.join(filters)}, got {name!r}")
    return args, scenarios, names


def episode_readings(
    parser: argparse.ArgumentParser, results_dirs: Sequence[Path], reading: Callable[[Any], T]
) -> list[tuple[dict, T]]:
    """``(record, reading(log))`` of every ``ok`` episode of ``results_dirs``
    (``scenarios.results.ok_episodes_with_logs``), for the benchmark scripts that read saved
    logs: a folder without ``episodes.jsonl`` or a damaged log (named) is the parser's
    usage error."""
    from scenarios.results import ok_episodes_with_logs

    try:
        return [(record, reading(log)) for record, log in ok_episodes_with_logs(results_dirs)]
    except ValueError as exc:
        parser.error(str(exc))


def _at_most(limit: int, why: str) -> Any:
    """An argparse type: an integer in ``[1, limit]``; ``why`` says what the limit protects."""

    def parse(text: str) -> int:
        value = positive_int(text)
        if value > limit:
            raise argparse.ArgumentTypeError(f"expected an integer <= {limit} ({why}), got {value}")
        return value

    return parse


def _paired_fields(text: str) -> list[str]:
    from scenarios.report import METRICS

    fields = _csv_list(text)
    unknown = [f for f in fields if f not in METRICS]
    if unknown:
        raise argparse.ArgumentTypeError(f"unknown score {unknown[0]!r}; choose from {', '.join(METRICS)}")
    return fields


def _results_folder(text: str) -> Path:
    if not text.strip():
        # Path("") is the current folder: a batch would be written (or resumed) there.
        raise argparse.ArgumentTypeError(f"expected a results folder, got {text!r} (for this folder, say '.')")
    path = Path(text)
    if path.exists() and not path.is_dir():
        raise argparse.ArgumentTypeError(f"{text} is a file, not a results folder")
    return path


def _assignment(text: str) -> tuple[str, str]:
    name, sep, value = text.partition("=")
    if not sep or not name.strip() or not value.strip():
        raise argparse.ArgumentTypeError(f"expected FIELD=VALUE, got {text!r}")
    return name.strip(), value.strip()


def add_batch_arguments(p: argparse.ArgumentParser, *, defaults: dict[str, Any] | None = None) -> None:
    """The options ``run`` and ``ablate`` share (execution, seeds, step cap)."""
    d = {"seeds": 3, "particles": 500, **(defaults or {})}
    p.add_argument("--seeds", type=_at_most(MAX_SEEDS, "every episode is listed before the first runs"),
                   default=d["seeds"], help=f"seeds per scenario x filter, at most {MAX_SEEDS} (default {d['seeds']})")
    p.add_argument("--particles", type=_at_most(MAX_PARTICLES, "each filter holds every particle's map"),
                   default=d["particles"],
                   help=f"particles N, at least 10 for the particle filters (FastSLAM 2.0: 1), "
                        f"at most {MAX_PARTICLES} (default {d['particles']})")
    p.add_argument("--out", type=_results_folder, required=True, help="results folder (resumed if it exists)")
    p.add_argument("--measurements", type=measurement_source, default=d.get("measurements", "frontend"),
                   help="measurement source: frontend, frontend:FIELD=VALUE,... (FrontEndConfig fields, e.g. "
                        "frontend:merge_ramps=true), oracle, or oracle:correlation=RHO (the oracle's "
                        "noise AR(1) over frames, RHO in [0, 1)) (default %(default)s)")
    p.add_argument("--jobs", type=_at_most(MAX_JOBS, "one process and OpenGL context each"), default=None,
                   help=f"local worker processes, at most {MAX_JOBS} (default: all cores)")
    p.add_argument("--executor", choices=("local", "dask"), default="local", help="where episodes run")
    p.add_argument("--scheduler", default=None, help="dask scheduler address (tcp://host:8786); default a local cluster")
    p.add_argument("--root-seed", type=non_negative_int, default=0, help="root SeedSequence entropy (default 0)")
    p.add_argument("--max-steps", type=positive_int, default=d.get("max_steps"), help="cap on env steps per episode")
    p.add_argument("--retry-failed", action="store_true", help="rerun episodes recorded as failed")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


class _VersionAction(argparse.Action):
    """``--version``: the running code as a results folder's ``batches.jsonl`` names it
    (``scenarios.provenance.describe_code``), read only when asked (git takes ~20 ms)."""

    def __init__(self, option_strings: Sequence[str], dest: str = argparse.SUPPRESS,
                 default: Any = argparse.SUPPRESS, help: str | None = None) -> None:
        super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any,
                 option_string: str | None = None) -> None:
        from scenarios.provenance import code_identity, describe_code

        print(describe_code(code_identity()))
        parser.exit()


def build_parser() -> argparse.ArgumentParser:
    """The ``bearing-slam`` parser with its subcommands (``COMMANDS``)."""
    parser = _Parser(prog="bearing-slam", description="Particle-filter bearing-only SLAM: batches, reports, ablations.")
    parser.add_argument("--version", action=_VersionAction,
                        help="print the version, git commit and code digest of this install, and exit")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    run = sub.add_parser("run", help="run a batch of scored episodes")
    run.add_argument("--scenarios", type=_csv_list, required=True, help="comma-separated scenario names (built-in, or variants such as Office-images-x8) or .toml files")
    run.add_argument("--filters", type=_csv_list, default=["standard", "modified"],
                     help="comma-separated filter names (default standard,modified; see bearing-slam list)")
    run.add_argument("--set", dest="overrides", type=_assignment, action="append", default=[], metavar="FIELD=VALUE",
                     help="filter-config override for every episode (repeatable)")
    add_batch_arguments(run)

    rep = sub.add_parser("report", help="write DIR/report.md and plots from a results folder")
    rep.add_argument("dir", type=Path)
    rep.add_argument("--reference", action="append", default=None, metavar="FILTER",
                     help="filter the paired-differences table compares the others against (repeatable: "
                          "one table each; default: the first filter name in alphabetical order)")
    rep.add_argument("--paired", type=_paired_fields, default=None, metavar="FIELD,...",
                     help="scores of the paired-differences table (default: position RMSE, final position "
                          "error, landmark RMSE, map precision, association accuracy, ESS, diversity (mean and "
                          "final), ancestry depth, spread)")
    rep.add_argument("--with", dest="also", type=Path, action="append", default=[], metavar="DIR",
                     help="another results folder whose episodes join DIR's, to pair filters run into "
                          "different folders (repeatable; the report is written into DIR)")
    rep.add_argument("--by-seed", action="store_true",
                     help="paired intervals over seeds (each the mean of its worlds' pairs), not over episodes: "
                          "the worlds of one seed share its noise")

    vid = sub.add_parser("video", help="export one episode as an MP4")
    vid.add_argument("args", nargs=argparse.REMAINDER, help="arguments of scenarios.video")

    abl = sub.add_parser("ablate", help="the paper's claims, one modification off at a time")
    from scenarios.ablation import add_ablation_arguments

    add_ablation_arguments(abl)

    cmp_ = sub.add_parser("compare", help="standard PF, modified PF, FastSLAM 2.0 and the GTSAM smoother")
    cmp_.add_argument("args", nargs=argparse.REMAINDER, help="arguments of scenarios.compare")

    lst = sub.add_parser("list", help="the scenario names, filters and measurement sources a batch can use")
    lst.add_argument("--fields", action="store_true",
                     help="instead: every --set field, its value in each preset and in FastSLAM 2.0")
    return parser


# ------------------------------------------------------------------------ validation


def validate_scenarios(names: Sequence[str], results: Path | None = None) -> None:
    """Each scenario loads and its textures build (a gray range that cannot honour
    ``texture.min_contrast`` fails only there): a bad one is a usage error, naming its
    file, before any episode. ``results``: the batch's results folder, whose relative
    scenario files not found from here are said to be named from the folder its batch
    ran in (``result_store.check_scenario_file_here``)."""
    from scenarios.result_store import check_scenario_file_here
    from scenarios.schema import scenario_file, scenario_for

    for name in names:
        try:
            if results is not None:
                check_scenario_file_here(name, results)
            source = scenario_file(name)
            _check_textures(scenario_for(name), None if source is None else str(source))
        except ValueError as exc:
            raise UsageError(str(exc)) from None


def validate_source(source: str, scenarios: Sequence[str]) -> None:
    """A front-end source's ``FrontEndConfig`` builds a ``FrontEnd`` for each scenario's
    camera (a ``column_sigma_px`` too small for the camera fails only there): otherwise a
    usage error before any episode, not a failure of every one."""
    from filter.vision import FrontEnd
    from scenarios.runner import frontend_config, parse_source
    from scenarios.schema import scenario_for

    if parse_source(source)[0] != "frontend":
        return
    config = frontend_config(source)
    for name in scenarios:
        try:
            FrontEnd(scenario_for(name).camera.model, config)
        except ValueError as exc:
            raise UsageError(f"--measurements {source}, for the camera of {name}: {exc}") from None


@functools.lru_cache(maxsize=64)
def _check_textures(scenario: Any, source: str | None) -> None:
    """``build_textures`` once per scenario content (commands check the same ones often)."""
    from envs.textures import build_textures

    build_textures(scenario, source)


def validate_filter_names(filters: Sequence[str]) -> None:
    """Each of ``filters`` is a built-in filter name or a ``module:function`` reference."""
    from filter.config import did_you_mean
    from scenarios.runner import FILTER_VARIANTS, is_factory_reference

    for name in filters:
        if name not in FILTER_VARIANTS and not is_factory_reference(name):
            raise UsageError(f"unknown filter {name!r}{did_you_mean(name, FILTER_VARIANTS)}; "
                             f"choose one of {', '.join(sorted(FILTER_VARIANTS))}, "
                             f"or module:function, a filter factory of your own")


def validate_filters(filters: Sequence[str], particles: int, overrides: Sequence[tuple[str, str]]) -> None:
    """Unknown filter names, factories that do not import, ``--set`` fields and values
    fail here, before any episode (a factory of your own reads ``--set`` itself:
    ``check_factories`` builds it once to check them)."""
    from filter.references import is_reference
    from scenarios.runner import FILTER_VARIANTS, filter_config, is_factory_reference, load_filter_factory

    validate_filter_names(filters)
    names = [n for n, _ in overrides]
    if len(set(names)) != len(names):
        raise UsageError(f"--set gives a field twice: {', '.join(sorted(names))}")
    if "n_particles" in names:
        raise UsageError("set the particle count with --particles, not --set n_particles=...")
    for name in filters:
        try:
            if is_factory_reference(name):
                load_filter_factory(name)
            else:
                filter_config(name, particles, overrides)
        except (ValueError, TypeError) as exc:
            message = f"filter {name!r}: {exc}" if name in FILTER_VARIANTS else str(exc)
            if str(exc).startswith("unknown ") and _held_by_another(name, filters, names):
                # A field of another filter of the batch (FastSLAM 2.0's, say), not a typo.
                message += ("; --set applies to every filter of the batch: run the filters that have the field "
                            "in a batch of their own (bearing-slam list --fields lists each filter's fields)")
            raise UsageError(message) from None
    resampling = dict(overrides).get("resampling", "")
    if is_reference(resampling):
        _check_resampler(resampling, particles)


def _check_resampler(reference: str, particles: int) -> None:
    """Call a ``--set resampling=module:function`` resampler once, on ``particles``
    uniform weights, so that one that returns no ``(N,)`` ancestors fails here and not
    in every episode."""
    import numpy as np

    from filter.resampling import load_resampler

    try:
        load_resampler(reference)(np.full(particles, 1.0 / particles), np.random.default_rng(0))
    except Exception as exc:  # whatever the resampler raises, named with it
        raise UsageError(f"--set resampling={reference}, called once on {particles} uniform weights: "
                         f"{type(exc).__name__}: {exc}") from None


def validate_template_widths(
    filters: Sequence[str], particles: int, overrides: Sequence[tuple[str, str]], source: str
) -> None:
    """A built-in filter that compares appearance templates (the gate, or ``w^Q``) must
    expect them as wide as the measurement source cuts them (``FrontEndConfig.
    template_width_px``, which the oracle follows too): otherwise every episode fails at
    its first detection. Run after ``validate_filters`` and on a valid ``source``."""
    from scenarios.runner import FILTER_VARIANTS, filter_config, frontend_config

    width = frontend_config(source).template_width_px
    for name in filters:
        if name not in FILTER_VARIANTS:
            continue
        config = filter_config(name, particles, overrides)
        if (config.appearance_gate or getattr(config, "quality_exponent", False)) and config.template_width_px != width:
            raise UsageError(
                f"filter {name!r} expects templates {config.template_width_px} px wide (template_width_px), but "
                f"--measurements {source} cuts them {width} px wide: give both the same width, "
                f"--set template_width_px=W with --measurements frontend:template_width_px=W "
                "(the oracle's are the front-end's default width)"
            )


def _config_fields(name: str) -> set[str]:
    """The ``--set`` fields of the built-in filter ``name`` (its config class's fields)."""
    from scenarios.runner import config_class

    return {f.name for f in dataclasses.fields(config_class(name))}


def _held_by_another(name: str, filters: Sequence[str], fields: Sequence[str]) -> bool:
    """Whether a ``--set`` field that filter ``name`` lacks may belong to another filter of
    the batch: a built-in one has it, or a factory of your own is there (it reads ``--set``
    itself). ``False`` for a field no filter of the batch has (a misspelling, most likely)."""
    from scenarios.runner import FILTER_VARIANTS

    if name not in FILTER_VARIANTS:
        return False
    lacking = [f for f in fields if f not in _config_fields(name)]
    others = [o for o in filters if o != name]
    return any(o not in FILTER_VARIANTS or any(f in _config_fields(o) for f in lacking) for o in others)


def validate_particle_counts(filters: Sequence[str], flag: str, counts: Sequence[int]) -> None:
    """Each particle count of ``flag`` must suit every one of ``filters`` (the particle
    filters need at least 10), so that a command whose batches fix their own filters
    (``ablate``, ``compare``) fails here and not with every episode recorded as failed."""
    for n in counts:
        try:
            validate_filters(filters, n, ())
        except UsageError as exc:
            raise UsageError(f"{flag} {n}: {exc}") from None


def _check_executor(args: argparse.Namespace) -> None:
    if args.scheduler and args.executor != "dask":
        raise UsageError("--scheduler needs --executor dask")
    if args.scheduler and args.jobs is not None:
        raise UsageError("--jobs sets this machine's worker processes; a --scheduler's workers are its own (drop --jobs)")
    if args.scheduler and not re.fullmatch(r"[a-z][a-z0-9+]*://[^\s/]+:\d+/?", args.scheduler):
        raise UsageError(f"--scheduler must be an address such as tcp://HOST:8786, got {args.scheduler!r}")
    if args.executor == "dask":
        try:
            import dask.distributed  # noqa: F401
        except ImportError:
            raise UsageError("--executor dask needs the optional dask extra: pip install 'bearing-slam[dask]'") from None


# -------------------------------------------------------------------------- commands


def check_factories(filters: Sequence[str], scenario: str, particles: int, overrides: Sequence[tuple[str, str]]) -> None:
    """Build each ``module:function`` filter of ``filters`` once, for ``scenario``, so that
    what its factory refuses (a ``--set`` field it does not know, ...) or returns in place
    of a filter fails here as a usage error and not in every episode; so does a filter of
    another particle count than ``particles`` (the runner tracks ancestry and records N
    by it), and one whose ``diagnostics()`` lacks a key of
    ``filter.interface.REQUIRED_DIAGNOSTICS`` (the episode would run to its end, then
    fail when it is logged)."""
    import numpy as np

    from scenarios.runner import EpisodeSpec, checked_episode_filter, is_factory_reference, make_filter
    from scenarios.schema import scenario_for

    factories = [name for name in filters if is_factory_reference(name)]
    world = scenario_for(scenario) if factories else None
    for name in factories:
        spec = EpisodeSpec(scenario=scenario, filter=name, particles=particles, overrides=tuple(overrides))
        try:
            checked_episode_filter(make_filter(spec, world, world.camera.model, np.random.default_rng(0)), particles)
        except Exception as exc:  # whatever the factory or its filter raises, named with it
            raise UsageError(f"filter {name!r}, built once for {scenario}: {type(exc).__name__}: {exc}") from None


def _check_run(args: argparse.Namespace) -> None:
    validate_scenarios(args.scenarios, args.out)
    validate_source(args.measurements, args.scenarios)
    validate_filters(args.filters, args.particles, args.overrides)
    validate_template_widths(args.filters, args.particles, args.overrides, args.measurements)
    check_factories(args.filters, args.scenarios[0], args.particles, args.overrides)
    _check_executor(args)


def _check_ablate(args: argparse.Namespace) -> None:
    """Also resolves ``args.poor_images_scenarios`` (``run_ablation`` expects it resolved)."""
    from scenarios.ablation import ABLATION_FILTERS, LOW_N_FILTERS, POOR_IMAGES_FILTERS, poor_images_scenarios

    validate_scenarios(args.scenarios)
    try:
        args.poor_images_scenarios = poor_images_scenarios(args.scenarios, args.poor_images_scenarios)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    validate_scenarios(args.poor_images_scenarios)
    validate_source(args.measurements, [*args.scenarios, *args.poor_images_scenarios])
    validate_particle_counts(ABLATION_FILTERS + POOR_IMAGES_FILTERS, "--particles", [args.particles])
    validate_particle_counts(LOW_N_FILTERS, "--low-particles", [args.low_particles])
    if args.low_particles >= args.particles:
        # Claim 7 is about fewer particles than the main batch's: otherwise its test would
        # be judged on a batch that is not low-N.
        raise UsageError(f"--low-particles {args.low_particles} must be below --particles {args.particles} "
                         "(claim 7's batch is the low-N one)")
    validate_template_widths(ABLATION_FILTERS + POOR_IMAGES_FILTERS, args.particles, (), args.measurements)
    _check_executor(args)


def check_arguments(argv: Sequence[str]) -> argparse.Namespace:
    """Parse a command line (``argv`` without the program name) and make every check of
    its arguments its command makes before any work starts: scenario and filter names,
    ``--set`` fields and values, the executor and the extras it needs. Results folders
    are read (and a missing one refused) only when the command runs, but for the scenario
    digests of ``run``'s ``--out`` when a relative scenario file is not found here
    (``validate_scenarios``). What ``main`` runs; nothing is written.

    Returns:
        The parsed arguments; ``command`` names the subcommand.

    Raises:
        UsageError: a bad argument (``ValueError`` from ``video``'s own parser).
    """
    argv = list(argv)
    if argv and argv[0] in PASSTHROUGH:
        # These parse their own options (argparse's REMAINDER cannot start with one).
        args = PASSTHROUGH[argv[0]](argv[1:])
        args.command = argv[0]
        return args
    args = build_parser().parse_args(argv)
    CHECKS.get(args.command, lambda _: None)(args)
    return args


def cmd_run(args: argparse.Namespace) -> int:
    """The ``run`` subcommand: run the batch, print the score table; returns 0."""
    from scenarios.batch import BatchSpec, run_batch, score_table
    from scenarios.result_store import recorded_episodes

    batch = BatchSpec(
        scenarios=tuple(args.scenarios),
        filters=tuple(args.filters),
        seeds=args.seeds,
        particles=args.particles,
        source=args.measurements,
        overrides=tuple(args.overrides),
        root_seed=args.root_seed,
        max_steps=args.max_steps,
    )
    records = run_batch(batch, args.out, jobs=args.jobs, executor=args.executor, scheduler=args.scheduler,
                        progress=not args.no_progress, retry_failed=args.retry_failed,
                        command=getattr(args, "command_line", None))
    print(score_table(records))
    print(f"\n{run_summary(records, args.out, recorded_episodes(args.out))}; "
          f"rows in {args.out / 'episodes.csv'}; report: bearing-slam report {args.out}")
    return 0


def run_summary(records: Sequence[dict[str, Any]], out: Path, held: int) -> str:
    """What a batch of ``records`` left in ``out``, which holds ``held`` episodes in all:
    ``"4 episodes in DIR (0 failed)"``, or, when the folder holds other batches' episodes
    too, ``"this batch: 1 episode (0 failed); DIR holds 5 in all"`` (so that the batch's
    count is not read as the folder's)."""
    failed = sum(1 for r in records if r.get("status") != "ok")
    counted = f"{len(records)} episode{'' if len(records) == 1 else 's'}"
    if held == len(records):
        return f"{counted} in {out} ({failed} failed)"
    return f"this batch: {counted} ({failed} failed); {out} holds {held} in all"


def cmd_report(args: argparse.Namespace) -> int:
    """The ``report`` subcommand: write ``report.md`` and print its path; returns 0."""
    from scenarios.report import write_report

    for folder in (args.dir, *args.also):
        if not folder.is_dir():
            what = "is not a folder" if folder.exists() else "does not exist"
            raise UsageError(f"results folder {folder} {what}")
    print(write_report(args.dir, reference=args.reference, paired_fields=args.paired, by_seed=args.by_seed,
                       also=args.also))
    return 0


def cmd_video(args: argparse.Namespace) -> int:
    """The ``video`` subcommand (``scenarios.video.run_video``); returns the exit status."""
    from scenarios.video import run_video

    return int(run_video(args) or 0)


def cmd_ablate(args: argparse.Namespace) -> int:
    """The ``ablate`` subcommand (``scenarios.ablation.run_ablation``); returns the exit status."""
    from scenarios.ablation import run_ablation

    return run_ablation(args)


def cmd_compare(args: argparse.Namespace) -> int:
    """The ``compare`` subcommand (``scenarios.compare.run_compare``); returns the exit status."""
    from scenarios.compare import run_compare

    return int(run_compare(args) or 0)


def _video_arguments(argv: Sequence[str]) -> argparse.Namespace:
    from scenarios.video import video_arguments

    return video_arguments(argv)


def _compare_arguments(argv: Sequence[str]) -> argparse.Namespace:
    from scenarios.compare import compare_arguments

    return compare_arguments(argv)


def cmd_list(args: argparse.Namespace) -> int:
    """The ``list`` subcommand: print the names (or, with ``--fields``, the fields); returns 0."""
    print(field_listing() if args.fields else listing())
    return 0


def field_listing() -> str:
    """Every ``--set`` field with its value in the standard and modified presets (the
    particle filters') and in ``FastSlam2Config``, and every front-end field of
    ``--measurements frontend:FIELD=VALUE`` with its default, read from the configs
    themselves."""
    import dataclasses

    from filter.config import FilterConfig
    from filter.fastslam2 import FastSlam2Config
    from filter.vision import FrontEndConfig

    def text(value: Any) -> str:  # as --set spells it
        return str(value).lower() if isinstance(value, bool) else str(value)

    presets = (FilterConfig.standard(), FilterConfig.modified())
    pf = {f.name: [getattr(c, f.name) for c in presets] for f in dataclasses.fields(FilterConfig) if f.name != "n_particles"}
    fs = {f.name: [getattr(FastSlam2Config(), f.name)] for f in dataclasses.fields(FastSlam2Config) if f.name != "n_particles"}
    fe = {f.name: [getattr(FrontEndConfig(), f.name)] for f in dataclasses.fields(FrontEndConfig)}
    width = max(len(name) for name in (*pf, *fs, *fe))

    def rows(values: dict[str, list[Any]]) -> list[str]:
        return [f"  {name:<{width}} " + " ".join(f"{text(v):<14}" for v in vs).rstrip() for name, vs in values.items()]

    return "\n".join([
        "particle-filter fields (--set FIELD=VALUE; filter.config.FilterConfig documents each):",
        f"  {'field':<{width}} {'standard':<14} modified",
        *rows(pf),
        "FastSLAM 2.0 fields (filter.fastslam2.FastSlam2Config):",
        *rows(fs),
        "(the particle count is --particles; the runner sets the odometry noise from the scenario)",
        "front-end fields (--measurements frontend:FIELD=VALUE,...; filter.vision.FrontEndConfig;"
        " ramp_floor and max_ramp_px only with merge_ramps=true):",
        *rows(fe),
    ])


_PRESETS = {
    "standard": "the paper's standard PF (section 3.1)",
    "modified": "Kwok & Rad's modified PF (sections 4-7)",
    "fastslam2": "FastSLAM 2.0, a reference (per-particle landmark EKFs)",
}


def _flat(tree: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """A scenario dump as ``{"noise.pixel_std": 2.0, ...}``."""
    out: dict[str, Any] = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            out.update(_flat(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def _change(field: str, old: Any, new: Any) -> str:
    if isinstance(old, (list, tuple)):
        return f"{field} {len(old)} -> {len(new)} points"
    return f"{field} {old:g} -> {new:g}"


def listing() -> str:
    """What ``--scenarios``, ``--filters`` and ``--measurements`` accept, read from the
    scenario files and ``FILTER_VARIANTS`` (so it cannot go stale)."""
    from scenarios.runner import FILTER_VARIANTS, SOURCES
    from scenarios.schema import BUILTIN_NAMES, VARIANT_NAMES, builtin_scenario

    lines = ["scenarios (--scenarios NAME, or a .toml file):"]
    for name in BUILTIN_NAMES:
        s = builtin_scenario(name)
        lines.append(f"  {name:<15} {s.description}")
    kinds: dict[str, list[str]] = {}
    for name in VARIANT_NAMES:
        base, kind = name.split("-", 1)
        kinds.setdefault(kind, []).append(base)
    lines.append("variants (--scenarios <World>-<kind>, e.g. Office-images-x8):")
    for kind, bases in kinds.items():
        old = _flat(builtin_scenario(bases[0]).model_dump(exclude={"name", "description"}))
        new = _flat(builtin_scenario(f"{bases[0]}-{kind}").model_dump(exclude={"name", "description"}))
        changes = ", ".join(_change(f, old[f], new[f]) for f in old if new[f] != old[f])
        worlds = "every world" if bases == sorted(BUILTIN_NAMES) else ", ".join(bases)
        lines.append(f"  {kind:<15} {worlds}; in {bases[0]}: {changes}")
    lines.append("filters (--filters NAME):")
    for name, (preset, overrides) in FILTER_VARIANTS.items():
        with_ = ", ".join(f"{k}={v}" for k, v in overrides.items())
        detail = f"{preset} with {with_}" if overrides else _PRESETS[preset]
        lines.append(f"  {name:<27} {detail}")
    lines.append(f"  {'MODULE:FUNCTION':<27} a filter of your own: its factory (spec, scenario, camera, rng) -> filter")
    lines.append("measurements (--measurements SOURCE):")
    lines.append(f"  {', '.join(SOURCES)}, oracle:correlation=RHO (RHO in [0, 1)), or frontend:FIELD=VALUE,... "
                 "(FrontEndConfig fields, e.g. frontend:merge_ramps=true for motion-blurred images)")
    return "\n".join(lines)


COMMANDS = {"run": cmd_run, "report": cmd_report, "video": cmd_video, "ablate": cmd_ablate, "compare": cmd_compare,
            "list": cmd_list}
#: Subcommands whose own parsers (``scenarios.video``, ``scenarios.compare``) read the rest.
PASSTHROUGH = {"video": _video_arguments, "compare": _compare_arguments}
#: Subcommands that run a batch into ``--out``, which the same command resumes.
RESUMABLE = {"run", "ablate", "compare"}
#: What ``check_arguments`` checks after parsing, per subcommand (beyond argparse's own).
CHECKS = {"run": _check_run, "ablate": _check_ablate}


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text or type(exc).__name__


def _out_option(exc: BaseException, args: argparse.Namespace | None) -> str:
    """``"argument --out: "`` when ``exc`` is the ``OSError`` of making the command's
    ``--out`` (that path, or a folder above it, could not be made), so that it reads as
    the other ``--out`` errors do; ``""`` otherwise (a file written inside it, say)."""
    out = getattr(args, "out", None)
    if not isinstance(exc, OSError) or not isinstance(exc.filename, (str, bytes)) or not isinstance(out, Path):
        return ""
    return "argument --out: " if Path(os.fsdecode(exc.filename)) in (out, *out.parents) else ""


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    argv = list(sys.argv[1:] if argv is None else argv)
    args = None
    try:
        args = check_arguments(argv)
        args.command_line = shlex.join(["bearing-slam", *argv])  # for the folder's batches.jsonl
        return COMMANDS[args.command](args)
    except UsageError as exc:
        print(f"bearing-slam: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_USAGE
    except BrokenPipeError:
        # Whoever read stdout has stopped (`bearing-slam list | head -1`): nothing to report.
        # Python's own flush of stdout at exit would fail again; point stdout at devnull.
        try:
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        except (OSError, ValueError):  # no file descriptor behind stdout
            pass
        return EXIT_BROKEN_PIPE
    except (ValueError, TypeError, OSError, RuntimeError) as exc:
        # Bad input found after parsing (a malformed results folder, a missing extra, an
        # --out that is a file or not writable): the messages name the file or field, so
        # one line is enough.
        print(f"bearing-slam: error: {_out_option(exc, args)}{_one_line(exc)}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        # Only a batch resumes; a video or a report is made again from the start.
        resumes = args is not None and args.command in RESUMABLE
        print("bearing-slam: interrupted" + ("; run the same command again to resume" if resumes else ""),
              file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":  # ``python -m scenarios.cli``, as ``python -m scenarios``
    # Run the imported module's main, not this __main__ copy's: the commands that import
    # scenarios.cli (compare, video) raise its UsageError, which this copy's main would
    # not know as its own.
    from scenarios.cli import main as imported_main

    sys.exit(imported_main())
