"""README and the pages it links to work as written: their commands are accepted, their
Python examples run and their links land.

The pages are ``DOC_PAGES``: README, ``scenarios/RESULTS.md`` (the studies' figures) and
``benchmarks/README.md``. Each ``bash`` block of them is run by bash itself with
``bearing-slam`` (and ``python``) replaced by shell functions that record their arguments
instead of running, so loops, variables and ``$(ls ...)`` expand exactly as they would
for a reader; the optional groups of the usage synopsis (``[--jobs N]``) are dropped
first. Every recorded command, and every complete inline one (``bearing-slam
<command> <argument>...``), must pass ``scenarios.cli.check_arguments``: the parsing and
every check of its arguments a command makes before it starts work (scenario and filter
names, ``--set`` fields and values; the results folders they name are not read). Every
benchmark command must name a script of ``benchmarks/`` whose ``--help`` lists its flags.
Nothing runs and nothing is written. The ``python`` blocks are executed as a reader would
paste them. Every relative link must name a page of the checkout and, with ``#anchor``,
one of its headings.
"""

from __future__ import annotations

import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from scenarios.cli import UsageError, check_arguments
from tests.optional_extras import needs_gtsam

ROOT = Path(__file__).resolve().parents[1]
#: The documentation pages, README first, by path from the checkout's root.
DOC_PAGES = ("README.md", "scenarios/RESULTS.md", "benchmarks/README.md")
PAGES = {path: (ROOT / path).read_text(encoding="utf-8") for path in DOC_PAGES}
#: Every page's text, one after another (a fenced block never spans two pages).
DOCS = "\n".join(PAGES.values())
BLOCKS = re.findall(r"^ *```(\w*)\n(.*?)^ *```", DOCS, flags=re.S | re.M)
#: An optional group of a usage synopsis, ``[--flag ...]``.
OPTIONAL_GROUP = re.compile(r"\s\[--[^\]]*\]")
UNIT, RECORD = "\x1f", "\x1e"
SHIMS = f"""
bearing-slam() {{ printf '%s{UNIT}' bearing-slam "$@" >> "$README_RECORD"; printf '{RECORD}' >> "$README_RECORD"; }}
python() {{ printf '%s{UNIT}' python "$@" >> "$README_RECORD"; printf '{RECORD}' >> "$README_RECORD"; }}
"""


def recorded_commands(script: str, record: Path) -> list[list[str]]:
    """The command lines (``bearing-slam`` or ``python`` first) bash runs for ``script``."""
    record.write_text("")
    bash = shutil.which("bash")
    assert bash, "bash is needed to expand the pages' shell blocks"
    done = subprocess.run(
        [bash, "-c", SHIMS + script], cwd=ROOT, env={"README_RECORD": str(record), "PATH": "/usr/bin:/bin"},
        capture_output=True, text=True, timeout=60,
    )
    assert done.returncode == 0, f"bash failed on a block of the pages:\n{script}\n{done.stderr}"
    return [cmd.split(UNIT)[:-1] for cmd in record.read_text().split(RECORD)[:-1]]


def shell_commands(tmp_path: Path, program: str = "bearing-slam") -> list[list[str]]:
    """The arguments of every ``program`` command the pages' bash blocks run."""
    commands = []
    for lang, body in BLOCKS:
        if lang == "bash":
            commands += recorded_commands(OPTIONAL_GROUP.sub("", body), tmp_path / "record")
    return [argv[1:] for argv in commands if argv[0] == program]


def inline_commands() -> list[list[str]]:
    """Inline ``bearing-slam ...`` spans of the prose that are whole commands (a bare
    ``bearing-slam report`` is a mention, not a command)."""
    prose = re.sub(r"```.*?```", "", DOCS, flags=re.S)
    spans = [shlex.split(span) for span in re.findall(r"`bearing-slam ([^`]+)`", prose)]
    return [argv for argv in spans if len(argv) > 1 or argv == ["list"]]


def assert_accepted(commands: list[list[str]]) -> None:
    refused = []
    for argv in commands:
        try:
            check_arguments(argv)
        except (UsageError, ValueError) as exc:
            refused.append(f"bearing-slam {shlex.join(argv)}\n    {exc}")
    assert not refused, "commands of the pages the CLI refuses:\n" + "\n".join(refused)


def python_blocks() -> dict[str, str]:
    """The pages' ``python`` blocks by the heading of the section they are in."""
    blocks: dict[str, str] = {}
    heading, fence, body = "", None, []
    for line in DOCS.splitlines(keepends=True):
        if fence is None and line.lstrip().startswith("```"):
            fence, body = line.lstrip()[3:].strip(), []
        elif fence is not None and line.lstrip().startswith("```"):
            if fence == "python":
                assert heading not in blocks, f"two python blocks under {heading!r}"
                blocks[heading] = "".join(body)
            fence = None
        elif fence is not None:
            body.append(line)
        elif line.startswith("#"):  # a heading only outside the code blocks
            heading = line.lstrip("#").strip()
    return blocks


def test_readme_has_the_blocks_this_test_reads() -> None:
    langs = [lang for lang, _ in BLOCKS]
    assert langs.count("bash") >= 15, langs
    assert set(python_blocks()) == {
        "The environment", "The filters", HOOKED_EPISODE, OWN_FILTER, OWN_RESAMPLER,
        "Long runs — the standard PF's map fails, its position does not"
    }, python_blocks().keys()


OWN_FILTER = "Your own filter"
OWN_RESAMPLER = "Your own resampler"
HOOKED_EPISODE = "The runner's episode, with a hook on each step"


def own_filter_module(folder: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """README's example filter module, written to ``folder/my_filters.py`` and importable."""
    (folder / "my_filters.py").write_text(python_blocks()[OWN_FILTER])
    monkeypatch.syspath_prepend(str(folder))


def own_resampler_module(folder: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """README's example resampler module, written to ``folder/my_resamplers.py`` and importable."""
    (folder / "my_resamplers.py").write_text(python_blocks()[OWN_RESAMPLER])
    monkeypatch.syspath_prepend(str(folder))


#: Commands that need an optional extra: ``compare`` runs the GTSAM smoother and refuses
#: to start without it.
NEEDS_GTSAM = {"compare"}


def test_every_shell_command_in_readme_is_accepted(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # The commands that run README's own filter and resampler import them.
    own_filter_module(tmp_path, monkeypatch)
    own_resampler_module(tmp_path, monkeypatch)
    commands = shell_commands(tmp_path)
    # The Quick start's run, the loops' expansions and the synopsis' subcommands.
    assert ["run", "--scenarios", "Office", "--filters", "standard,modified", "--seeds", "2", "--particles", "200",
            "--out", "runs/quickstart"] in commands
    assert {argv[0] for argv in commands} == {"run", "report", "video", "ablate", "compare", "list", "--version"}
    assert len(commands) >= 60, len(commands)
    monkeypatch.chdir(ROOT)  # scenario files are given relative to the checkout
    # --version prints and exits while parsing (test_cli checks what it prints).
    assert_accepted([argv for argv in commands if argv[0] not in NEEDS_GTSAM | {"--version"}])


def compare_commands(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> list[list[str]]:
    """README's ``compare`` commands (shell blocks and inline), ready to check from the
    checkout (README's own filter module importable)."""
    own_filter_module(tmp_path, monkeypatch)
    commands = [argv for argv in shell_commands(tmp_path) + inline_commands() if argv[0] in NEEDS_GTSAM]
    assert len(commands) >= 5, commands
    monkeypatch.chdir(ROOT)
    return commands


@needs_gtsam
def test_every_compare_command_in_readme_is_accepted(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    assert_accepted(compare_commands(tmp_path, monkeypatch))


def test_without_the_gtsam_extra_readmes_compare_commands_are_refused_for_that_alone(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # compare looks for the extra after every other check of its arguments.
    commands = compare_commands(tmp_path, monkeypatch)
    monkeypatch.setitem(sys.modules, "gtsam", None)  # import gtsam raises ImportError
    for argv in commands:
        with pytest.raises(UsageError, match=r"^compare needs the optional gtsam extra"):
            check_arguments(argv)


def test_every_inline_command_in_readme_is_accepted(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    own_filter_module(tmp_path, monkeypatch)  # an inline command runs README's own filter too
    commands = inline_commands()
    assert len(commands) >= 6, commands
    monkeypatch.chdir(ROOT)
    assert_accepted([argv for argv in commands if argv[0] not in NEEDS_GTSAM])


def test_the_shims_record_what_bash_expands(tmp_path: Path) -> None:
    # The recorder itself: quoting, loops and an empty ${x:+...} come through as bash gives them.
    script = 'for x in "" b; do bearing-slam run "a b" ${x:+--set r=$x}; done\npython -m pytest && bearing-slam list'
    assert recorded_commands(script, tmp_path / "r") == [
        ["bearing-slam", "run", "a b"], ["bearing-slam", "run", "a b", "--set", "r=b"],
        ["python", "-m", "pytest"], ["bearing-slam", "list"]]


def test_check_arguments_rejects_what_main_rejects() -> None:
    with pytest.raises(UsageError, match="unknown filter 'modifed'"):
        check_arguments(["run", "--scenarios", "Office", "--filters", "modifed", "--out", "x"])
    with pytest.raises(UsageError, match="--out"):
        check_arguments(["run", "--scenarios", "Office"])


def test_readme_api_examples_run(monkeypatch: pytest.MonkeyPatch) -> None:
    blocks = python_blocks()
    monkeypatch.chdir(ROOT)
    namespace: dict = {}
    for heading in ("The environment", "The filters"):  # in order, as a reader pastes them
        exec(compile(blocks[heading], f"README.md ({heading})", "exec"), namespace)
    # What the examples' comments promise.
    obs = namespace["obs"]
    assert obs["strip"].shape == (32, 320) and obs["strip"].dtype.name == "uint8"
    assert obs["odometry"].shape == (2,) and obs["odometry"].dtype.name == "float32"
    est, n_landmarks = namespace["est"], namespace["est"].landmark_ids.size
    assert est.pose_mean.shape == (3,) and est.pose_cov.shape == (3, 3)
    assert n_landmarks > 0 and est.landmark_means.shape == (n_landmarks, 2)
    assert est.landmark_covs.shape == (n_landmarks, 2, 2)
    assert isinstance(namespace["depth"], int)
    assert {"ess_ratio", "unique_ancestor_ratio"} <= set(namespace["pf"].diagnostics())
    namespace["env"].close()


def test_readme_hooked_episode_example_runs_the_runners_episode(monkeypatch: pytest.MonkeyPatch) -> None:
    """Its comment promises a score and 31 hook calls (the reset frame and 30 steps), and
    the record is that of the same episode run without the hook."""
    from scenarios.runner import EpisodeSpec, run_episode
    from scenarios.scoring import COST_FIELDS

    namespace: dict = {}
    monkeypatch.chdir(ROOT)
    exec(compile(python_blocks()[HOOKED_EPISODE], f"README.md ({HOOKED_EPISODE})", "exec"), namespace)
    record, spreads = namespace["record"], namespace["spreads"]
    assert len(spreads) == 31 and all(np.isfinite(spreads))
    plain, _ = run_episode(EpisodeSpec(scenario="Office", filter="modified", particles=200, max_steps=30))
    assert {k: v for k, v in record.items() if k not in COST_FIELDS} == \
        {k: v for k, v in plain.items() if k not in COST_FIELDS}


def test_readme_log_reading_example_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    # The Long runs section reads episode logs of a results folder; here a two-episode one.
    from scenarios.batch import BatchSpec, run_batch

    folder = tmp_path / "runs" / "long-x4"
    run_batch(BatchSpec(scenarios=("Corridor",), filters=("standard",), seeds=2, particles=30, max_steps=12),
              folder, jobs=1, progress=False)
    monkeypatch.chdir(tmp_path)
    body = python_blocks()["Long runs — the standard PF's map fails, its position does not"]
    assert 'D = "runs/long-x4"' in body
    exec(compile(body, "scenarios/RESULTS.md (Long runs)", "exec"), {})
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[:3] for line in lines] == [["Corridor", "standard", "0"], ["Corridor", "standard", "1"]]


def test_readme_own_filter_runs_an_episode_under_its_name(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from filter.particle_filter import ParticleFilter
    from scenarios.runner import EpisodeSpec, make_filter, run_episode

    own_filter_module(tmp_path, monkeypatch)
    name = "my_filters:modified_fixed_pairs"
    assert any(["--filters", f"modified,{name}"] == argv[i : i + 2] for argv in shell_commands(tmp_path)
               for i in range(len(argv) - 1))
    built = []

    def spy(spec, scenario, camera, rng):
        built.append(make_filter(spec, scenario, camera, rng))
        return built[-1]

    spec = EpisodeSpec(scenario="Corridor", filter=name, particles=50, max_steps=10)
    record, _ = run_episode(spec, filter_factory=spy)
    assert record["status"] == "ok" and record["filter"] == name
    assert isinstance(built[0], ParticleFilter) and built[0].config.crossover_prob == 0.5  # min(0.5, 40 / 50)


def test_readme_own_resampler_keeps_ancestors_as_it_says_and_runs_an_episode(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from scenarios.runner import EpisodeSpec, run_episode

    own_resampler_module(tmp_path, monkeypatch)
    reference = "my_resamplers:metropolis"
    assert any(f"resampling={reference}" in argv for argv in shell_commands(tmp_path))
    from filter.references import import_callable

    metropolis = import_callable(reference, "resampler")  # README's module, written above

    rng = np.random.default_rng(4)
    # Mixed chains are unbiased: over 2000 draws of 100 steps each mean count lies within
    # 0.2 of N w (its standard error is below 0.04 on these weights).
    w = rng.dirichlet(np.full(100, 3.0))
    counts = np.array([np.bincount(metropolis(w, rng, iterations=100), minlength=100) for _ in range(2000)])
    assert counts.sum(axis=1).tolist() == [100] * 2000
    assert np.abs(counts.mean(axis=0) - 100 * w).max() < 0.2
    # Few steps keep particles as their own ancestors: on peaked weights, more distinct
    # ancestors the fewer the steps (about 52, 26 and 11 of 100).
    peaked = rng.dirichlet(np.full(100, 0.05))
    distinct = [np.mean([np.unique(metropolis(peaked, rng, iterations=k)).size for _ in range(100)])
                for k in (2, 10, 100)]
    assert distinct[0] > distinct[1] > distinct[2], distinct
    spec = EpisodeSpec(scenario="Corridor", filter="modified", particles=50, max_steps=10,
                       overrides={"resampling": reference})
    record, _ = run_episode(spec)
    assert record["status"] == "ok" and record["overrides"] == f"resampling={reference}"


def test_every_benchmark_command_in_readme_names_a_script_and_flags_it_has(tmp_path: Path) -> None:
    # Each script is asked for its --help once; the pages' flags must be among its options.
    prose = re.sub(r"```.*?```", "", DOCS, flags=re.S)
    # Inline spans name a script with or without `python benchmarks/` before it.
    names = "|".join(re.escape(p.name) for p in (ROOT / "benchmarks").glob("*.py"))
    spans = re.findall(rf"`(?:python )?(?:benchmarks/)?({names})((?: [^`]*)?)`", prose)
    inline = [[f"benchmarks/{name}", *shlex.split(args)] for name, args in spans]
    commands = [argv for argv in shell_commands(tmp_path, "python") if argv[0].startswith("benchmarks/")] + inline
    assert {argv[0] for argv in commands} >= {"benchmarks/filter_speed.py", "benchmarks/pair_resolution.py"}
    assert ["benchmarks/filter_speed.py", "--steps", "150", "--phases", "--scaling"] in commands
    helps: dict[str, str] = {}
    for argv in commands:
        script = ROOT / argv[0]
        assert script.is_file(), argv
        if argv[0] not in helps:
            done = subprocess.run([sys.executable, str(script), "--help"], cwd=ROOT, capture_output=True,
                                  text=True, timeout=120)
            assert done.returncode == 0, done.stderr
            helps[argv[0]] = done.stdout
        flags = [a.split("=")[0] for a in argv[1:] if a.startswith("--")]
        missing = [f for f in flags if not re.search(rf"(^|[\s,\[]){re.escape(f)}\b", helps[argv[0]])]
        assert not missing, f"{' '.join(argv)}: {missing} not in its --help"


def test_the_development_layout_names_every_module_and_benchmark_script() -> None:
    """The Development section's tree lists each benchmark script by file name; a new
    script left out of it went unnoticed (four were)."""
    layout = next(body for lang, body in BLOCKS if body.startswith("envs/"))
    listed = set(re.findall(r"\b(\w+\.py)\b", layout))
    assert listed == {p.name for p in (ROOT / "benchmarks").glob("*.py")}


def github_anchor(heading: str) -> str:
    """The anchor GitHub gives a heading: lower case, punctuation dropped (hyphens and
    underscores kept), each space a hyphen."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def anchors(text: str) -> set[str]:
    """The anchors of a page's headings (those outside its code blocks)."""
    prose = re.sub(r"^ *```.*?^ *```", "", text, flags=re.S | re.M)
    return {github_anchor(h) for h in re.findall(r"^#+ (.+)$", prose, flags=re.M)}


def test_github_anchor_is_githubs() -> None:
    assert github_anchor("Ablation — `bearing-slam ablate --out runs/ablation`") == \
        "ablation--bearing-slam-ablate---out-runsablation"
    assert github_anchor("Long runs — the standard PF's map fails, its position does not") == \
        "long-runs--the-standard-pfs-map-fails-its-position-does-not"


#: A link's destination: inline, ``[text](dest)`` or ``[text](<dest> "title")``, or a
#: reference definition, ``[ref]: dest``.
LINK = re.compile(r'\]\(\s*<?([^)\s>]+)>?(?:\s+"[^"]*")?\s*\)|^ {0,3}\[[^\]]+\]:\s*<?([^\s>]+)>?', re.M)


def link_targets(text: str) -> list[str]:
    """The destinations of the links of a page's prose (its code blocks left out)."""
    prose = re.sub(r"^ *```.*?^ *```", "", text, flags=re.S | re.M)
    return [inline or reference for inline, reference in LINK.findall(prose)]


def test_link_targets_reads_every_form_of_link() -> None:
    text = ('[a](x.md) [b](<y.md#h> "t") [c]( z.md "title" ) [d](https://e.org)\n'
            '[ref]: <r.md#s>\n```\n[e](in-code.md)\n```\n')
    assert link_targets(text) == ["x.md", "y.md#h", "z.md", "https://e.org", "r.md#s"]


def test_every_relative_link_names_a_page_and_one_of_its_headings() -> None:
    """A link into a page that moved, or to a heading that was renamed, fails here; and
    README links every other page, so none is left where no reader finds it."""
    broken, linked_pages = [], set()
    for path, text in PAGES.items():
        for target in link_targets(text):
            if re.match(r"[a-z]+:", target):  # https: and the like
                continue
            page, _, anchor = target.partition("#")
            resolved = ((ROOT / path).parent / page).resolve() if page else (ROOT / path).resolve()
            if resolved.is_dir() and not anchor:  # a folder's listing
                continue
            if not resolved.is_file() or (anchor and anchor not in anchors(resolved.read_text(encoding="utf-8"))):
                broken.append(f"{path}: {target}")
            elif path == "README.md" and page:
                linked_pages.add(resolved.relative_to(ROOT.resolve()).as_posix())
    assert not broken, "links to no page or no heading:\n" + "\n".join(broken)
    assert linked_pages >= set(DOC_PAGES[1:]), linked_pages
