"""The core install works without the optional extras (``gtsam``, ``dask``, ``test``):
every module of ``envs``, ``filter`` and ``scenarios`` imports, a batch runs and scores,
and a command that needs a missing extra says which one. CI installs every extra, so
this is checked in a fresh interpreter where importing them fails."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

# Run in a child interpreter: the extras must be missing from the first import on.
SCRIPT = textwrap.dedent("""
    import importlib, pkgutil, sys
    for name in ("gtsam", "dask", "distributed", "pytest"):
        sys.modules[name] = None  # import NAME raises ImportError
    import envs, filter, scenarios
    for package in (envs, filter, scenarios):
        for info in pkgutil.walk_packages(package.__path__, package.__name__ + "."):
            if info.name != "scenarios.__main__":  # it runs the command line
                importlib.import_module(info.name)
    from scenarios.batch import BatchSpec, run_batch
    [record] = run_batch(BatchSpec(scenarios=("Office",), filters=("modified",), seeds=1, particles=20,
                                   max_steps=3), sys.argv[1], jobs=1, progress=False)
    assert record["status"] == "ok", record["error"]
    assert record["steps"] == 3 and record["position_rmse_m"] >= 0.0
    from scenarios.cli import main
    sys.exit(main(["run", "--scenarios", "Office", "--executor", "dask", "--out", sys.argv[1] + "/dask"]))
""")


def test_the_core_install_runs_a_batch_and_names_a_missing_extra(tmp_path: Path) -> None:
    done = subprocess.run([sys.executable, "-c", SCRIPT, str(tmp_path)], cwd=ROOT, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 2, done.stderr  # the usage error of --executor dask, after the batch ran
    assert "--executor dask needs the optional dask extra: pip install 'bearing-slam[dask]'" in done.stderr
    assert not (tmp_path / "dask").exists()
