"""Shared test set-up: figures render headless; notebooks run through one helper; the
fast path's shipped closed loops are compiled once per session, in parallel, before the
first test that flies them (once for all pytest-xdist workers: ``-n 2``)."""

import fcntl
import json
import os
import re
import time
from pathlib import Path
from types import SimpleNamespace

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"

# Test modules that fly the compiled fast path (every module that builds a FastSystem,
# runs engine="fast" or a command with --fast).
FAST_PATH_MODULES = {
    "test_actuators", "test_evidence", "test_fast_path", "test_faults", "test_metrics",
    "test_montecarlo", "test_montecarlo_notebook", "test_one_wiring", "test_readme",
    "test_robustness_map", "test_scale", "test_compare", "test_compile", "test_certify",
    "test_certify_hypothesis",
}


@pytest.fixture(scope="session", autouse=True)
def compiled_structures(request, tmp_path_factory):
    """The shipped closed-loop structures, compiled (or loaded) once for the session.

    Only when the session runs two modules of :data:`FAST_PATH_MODULES` or more (the
    suite, not one file): then every
    structure of :data:`ahv_analysis.simulation.fast.warm.STRUCTURES` is compiled into
    the cache in parallel processes (:func:`ahv_analysis.simulation.fast.warm.warm`),
    with its progress on the terminal, and each test process afterwards loads it.
    Structures the tests build themselves (a replaced block) compile at their first
    use, once per process (``compile_closed_loop`` keeps them).

    Under pytest-xdist the first worker to get here warms, without a progress line
    (a worker has no terminal); the others wait for it and read its records
    (:func:`_warm_once`), so two workers never compile one structure twice over.
    """
    stems = {Path(str(item.fspath)).stem for item in request.session.items}
    if len(stems & FAST_PATH_MODULES) < 2:
        return None     # one module (an edit-and-test loop): each compiles at first use
    from ahv_analysis.simulation.fast.warm import warm

    if hasattr(request.config, "workerinput"):          # a pytest-xdist worker
        # the session's folder, shared by its workers (each has its own below it)
        return _warm_once(tmp_path_factory.getbasetemp().parent / "warm.json", warm)
    capture = request.config.pluginmanager.getplugin("capturemanager")
    with capture.global_and_fixture_disabled():
        return warm()


def _warm_once(records, warm):
    """``warm()`` run by one process of those sharing ``records``' folder; its records.

    The first to take the lock (``fcntl.flock`` on ``<records>.lock``) warms and writes
    ``records``; each other, once it has the lock, reads them.  The wait has warm's
    own deadline for every structure.
    """
    from ahv_analysis.simulation.fast.warm import STRUCTURES, WARM_DEADLINE_S

    deadline = time.monotonic() + WARM_DEADLINE_S * len(STRUCTURES)
    with open(records.with_suffix(".lock"), "w") as lock:
        while True:
            try:
                fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() > deadline:
                    raise RuntimeError(f"another test process held {lock.name} past "
                                       "warm's deadline") from None
                time.sleep(0.2)
        try:
            if records.is_file():
                return json.loads(records.read_text())
            done = warm(progress=False)
            records.write_text(json.dumps(done))
            return done
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


@pytest.fixture
def run_notebook(monkeypatch, tmp_path):
    """Execute ``notebooks/<name>`` with nbclient and return what it printed and drew.

    The notebook must be committed without outputs and must run without an error
    cell.  ``env`` sets environment variables the notebook reads (short horizons).
    Returns a namespace with ``outputs``, ``text`` (stream output), ``data`` (all
    rich-output text joined), ``images`` (PNG outputs) and ``notebook``.
    """
    import nbformat
    from nbclient import NotebookClient

    def run(name, *, env=None, timeout=600):
        for key, value in (env or {}).items():
            monkeypatch.setenv(key, value)
        monkeypatch.setenv("MPLBACKEND", "Agg")
        nb = nbformat.read(NOTEBOOKS / name, as_version=4)
        assert all(not cell.get("outputs") for cell in nb.cells
                   if cell.cell_type == "code"), f"{name} is committed with outputs"
        NotebookClient(nb, timeout=timeout, kernel_name="python3",
                       resources={"metadata": {"path": str(tmp_path)}}).execute()
        outputs = [o for cell in nb.cells if cell.cell_type == "code" for o in cell.outputs]
        errors = [o for o in outputs if o.output_type == "error"]
        assert not errors, errors
        # No text progress in saved outputs (the progress helper is off in a kernel
        # without ipywidgets): no carriage-return redraws, no tqdm bars, no
        # "IProgress not found" warning.
        streams = "".join(o.get("text", "") for o in outputs if o.output_type == "stream")
        assert "\r" not in streams and not re.search(r"\d+%\|", streams) \
            and "IProgress" not in streams, streams[-2000:]
        return SimpleNamespace(
            notebook=nb, outputs=outputs,
            text="".join(o.get("text", "") for o in outputs if o.output_type == "stream"),
            data="".join(v for o in outputs for k, v in o.get("data", {}).items()
                         if k.startswith("text/")),
            images=[o for o in outputs if "image/png" in o.get("data", {})])

    return run
