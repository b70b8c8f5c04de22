"""The result store of a Monte Carlo study: its folder, ``study.json`` and checked Parquet chunks.

A study folder holds ``study.json`` and ``chunks/runs-<first>-<last>.parquet``, each
chunk with its SHA-256 beside it and its schema version in its metadata (the layout
and the columns: :mod:`ahv_analysis.simulation.montecarlo`).  This module writes a
chunk (:func:`write_chunk`), reads the runs back (:func:`read_results`,
:func:`iter_results`, bounded memory), and sets aside a chunk that fails its checks.
pandas and pyarrow are imported by the functions that read and write chunks: a worker
imports this module for the column names alone.
"""

from __future__ import annotations

import json
import os
import warnings
from pathlib import Path
from collections.abc import Iterator, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from ahv_analysis._types import PathLike
from ahv_analysis.controllers.scenario import Scenario
from ahv_analysis.metrics import metric_columns
from ahv_analysis.model.parameters import PERTURBABLE_GROUPS, load_parameters
from ahv_analysis.outputs import atomic_path, atomic_write_text
from ahv_analysis.simulation.errors import MonteCarloError

if TYPE_CHECKING:
    import pandas as pd
    import pyarrow as pa

__all__ = ["CorruptChunkWarning", "read_study", "read_results", "iter_results",
           "result_columns", "write_chunk", "METRIC_COLUMNS", "TIMING_COLUMNS",
           "CHUNK_SCHEMA", "STUDY_FILE", "CHUNK_DIR"]

STUDY_FILE = "study.json"
CHUNK_DIR = "chunks"
#: Version of a chunk file's layout, in its Parquet schema metadata: a chunk of another
#: version is set aside and its runs flown again (1: issue 21, with a SHA-256 beside it).
CHUNK_SCHEMA = 1
_SCHEMA_KEY = b"ahv_analysis.chunk_schema"

# Run metrics kept per run, with the names of their Arrow types (None -> null): every
# metric of the metrics module with a column type (see its table).
METRIC_COLUMNS = metric_columns()
# A certificate's hypothesis checked on each run's trajectory, when the study is given a
# check (``run_check``: ahv_analysis.certify.hypothesis_trace.StudyCheck); else null.
HYPOTHESIS_COLUMNS = {"hypothesis_envelope": "string", "hypothesis_held": "bool_",
                      "hypothesis_broken": "string", "hypothesis_first_exit_s": "float64",
                      "hypothesis_first_exit_box": "string",
                      "hypothesis_first_exit_value": "float64",
                      "hypothesis_first_exit_limit": "float64",
                      "hypothesis_observed": "string",
                      "hypothesis_choked_at_s": "float64"}
# the columns a sound chunk of an earlier version may lack (they read as null): all of
# the hypothesis columns (before they existed), or only the ones added after them
_EARLIER_LACKS = (tuple(HYPOTHESIS_COLUMNS), ("hypothesis_choked_at_s",))
TIMING_COLUMNS = ("wall_time_s", "worker_rss_mb")


class CorruptChunkWarning(RuntimeWarning):
    """A chunk file that cannot be read was set aside; its runs count as missing."""


def result_columns(params: PathLike = "an2020-substitute") -> pa.Schema:
    """The Arrow schema of a result row for a parameter set (see the module table).

    Parameters
    ----------
    params : str or path-like
        Parameter set name or file, as in :attr:`Scenario.params`.

    Returns
    -------
    pyarrow.Schema
    """
    import pyarrow as pa

    fields = [("run", pa.int64()), ("seed", pa.int64()), ("status", pa.string()),
              ("stop_time_s", pa.float64()), ("stop_loop", pa.string()),
              ("diagnostic", pa.string())]
    keys = _perturbed_keys(params)
    fields += [(f"d_{k}", pa.float64()) for k in keys]
    for prefix in ("tv_amp_", "tv_freq_", "tv_phase_"):
        fields += [(f"{prefix}{k}", pa.float64()) for k in keys]
    fields += [(k, getattr(pa, t)()) for k, t in METRIC_COLUMNS.items()]
    fields += [(k, getattr(pa, t)()) for k, t in HYPOTHESIS_COLUMNS.items()]
    fields += [("engine", pa.string()), ("wall_time_s", pa.float64()),
               ("worker_rss_mb", pa.float64())]
    return pa.schema(fields)


def read_study(out_dir: PathLike) -> dict[str, Any]:
    """The ``study.json`` of a study folder (``MonteCarloError`` if there is none).

    Parameters
    ----------
    out_dir : str or os.PathLike
        The folder of a Monte Carlo study.

    Returns
    -------
    dict
        The content of its ``study.json`` (see ``docs/guide-monte-carlo.md``).
    """
    path = Path(out_dir) / STUDY_FILE
    if not path.is_file():
        raise MonteCarloError(f"out_dir = {str(out_dir)!r} holds no {STUDY_FILE}: "
                              "not a Monte Carlo study folder")
    try:
        study = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise MonteCarloError(f"{str(path)!r} cannot be read ({exc}); the study folder "
                              "is damaged") from exc
    if not isinstance(study, dict):
        raise MonteCarloError(f"{str(path)!r} is not a study (a JSON object expected)")
    return study


def read_results(out_dir: PathLike, columns: Sequence[str] | None = None) -> pd.DataFrame:
    """Every run written in a study folder, one row per run, sorted by ``run``.

    A run found in more than one chunk file (possible only if files were copied in
    by hand) is kept once, from the first file in name order.  The whole table is in
    memory: a report over a study of any size reads it chunk by chunk instead
    (:func:`iter_results`).

    Parameters
    ----------
    out_dir : path-like
        The study folder.
    columns : list of str, optional
        Read only these columns of each chunk file (``run`` is always read), so that
        a large study's table holds only what the caller needs.

    Returns
    -------
    pandas.DataFrame
        Columns of :func:`result_columns` (or ``columns``); empty when nothing was
        written yet.
    """
    import pandas as pd

    frames = list(iter_results(out_dir, columns))
    if not frames:
        empty = result_columns(_study_params(out_dir)).empty_table().to_pandas()
        return empty if columns is None else empty[["run"] + [c for c in columns
                                                              if c != "run"]]
    frame = pd.concat(frames, ignore_index=True)
    return frame.sort_values("run", kind="stable").reset_index(drop=True)


def iter_results(out_dir: PathLike,
                 columns: Sequence[str] | None = None) -> Iterator[pd.DataFrame]:
    """The runs of a study folder, one chunk file at a time (bounded memory).

    Yields one ``pandas.DataFrame`` per sound chunk file, in file-name order (the
    chunks hold disjoint ranges of runs, named by their first run, so this is the
    order of the runs), each sorted by ``run``; a run already yielded from an earlier
    file is dropped.  A chunk is read only when its bytes match the SHA-256 recorded
    beside it, its schema version is :data:`CHUNK_SCHEMA` and its columns are the
    study's (:func:`result_columns`); any other is set aside
    (``<name>.corrupt-<n>``, :class:`CorruptChunkWarning`) and its runs count as
    missing, so a resume flies them again.

    Parameters
    ----------
    out_dir : path-like
        The study folder.
    columns : list of str, optional
        Read only these columns (``run`` is always read).
    """
    if columns is not None:
        columns = ["run"] + [c for c in columns if c != "run"]
    folder = Path(out_dir) / CHUNK_DIR
    files = sorted(folder.glob("runs-*.parquet")) if folder.is_dir() else []
    if not files:
        return
    import pyarrow as pa
    import pyarrow.parquet as pq

    schema = result_columns(_study_params(out_dir))
    seen = np.zeros(0, dtype=bool)   # one flag per run index: the runs yielded so far
    for f in files:
        data, problem = _checked_chunk(f, schema)
        if problem is None:
            try:
                chunk = pq.ParquetFile(pa.BufferReader(data))
                present = set(chunk.schema_arrow.names)
                frame = chunk.read(columns=None if columns is None else
                                   [c for c in columns if c in present]).to_pandas()
                # a chunk from before the hypothesis columns: they read as null
                for name in HYPOTHESIS_COLUMNS:
                    if name not in present and (columns is None or name in columns):
                        frame[name] = None
            except Exception as exc:    # pyarrow raises ArrowInvalid, OSError, ...
                problem = f"cannot be read ({type(exc).__name__}: " \
                    f"{' '.join(str(exc).split())[:200]})"
        if problem is not None:
            _set_aside(f, problem)
            continue
        runs = frame["run"].to_numpy(dtype=np.int64)
        if runs.size and runs.max() >= seen.size:
            seen = np.concatenate([seen, np.zeros(int(runs.max()) + 1 - seen.size,
                                                  dtype=bool)])
        fresh = ~seen[runs]
        # a run twice in one file is kept once too (its first row)
        fresh &= ~_repeated(runs)
        seen[runs[fresh]] = True
        if not fresh.all():
            frame = frame[fresh]
        yield frame.sort_values("run", kind="stable").reset_index(drop=True)


def _repeated(values: np.ndarray) -> np.ndarray:
    """``True`` where a value already occurred earlier in the 1-D array ``values``."""
    _, first = np.unique(values, return_index=True)
    out = np.ones(values.size, dtype=bool)
    out[first] = False
    return out


def _study_params(out_dir: PathLike) -> PathLike:
    study = Path(out_dir) / STUDY_FILE
    return read_study(out_dir)["scenario"]["params"] if study.is_file() \
        else Scenario.params


def _checksum_file(path: Path) -> Path:
    return path.with_name(path.name + ".sha256")


def _checked_chunk(path: Path, schema: pa.Schema) -> tuple[bytes | None, str | None]:
    """``(bytes, None)`` of a sound chunk, or ``(None, what is wrong with it)``."""
    import hashlib

    import pyarrow as pa
    import pyarrow.parquet as pq

    side = _checksum_file(path)
    try:
        recorded = side.read_text().split()[0]
    except (OSError, IndexError):
        return None, f"has no SHA-256 recorded beside it ({side.name})"
    try:
        data = path.read_bytes()
    except OSError as exc:
        return None, f"cannot be read ({exc.strerror or exc})"
    if hashlib.sha256(data).hexdigest() != recorded:
        return None, (f"does not match the SHA-256 recorded in {side.name} (its bytes "
                      "changed after it was written)")
    try:
        found = pq.read_schema(pa.BufferReader(data))
    except Exception as exc:        # pyarrow raises ArrowInvalid, OSError, ...
        return None, f"cannot be read ({type(exc).__name__}: {str(exc)[:200]})"
    version = (found.metadata or {}).get(_SCHEMA_KEY, b"").decode(errors="replace")
    if version != str(CHUNK_SCHEMA):
        return None, (f"has chunk schema version {version or 'none'!r}, not "
                      f"{str(CHUNK_SCHEMA)!r}")
    if not found.remove_metadata().equals(schema) and not any(
            found.remove_metadata().equals(_before_hypothesis(schema, lacks))
            for lacks in _EARLIER_LACKS):
        missing = [n for n in schema.names if n not in found.names]
        extra = [n for n in found.names if n not in schema.names]
        return None, ("does not have the study's columns (missing: "
                      f"{', '.join(missing[:5]) or 'none'}; not the study's: "
                      f"{', '.join(extra[:5]) or 'none'}; or of other types)")
    return data, None


def _before_hypothesis(schema: pa.Schema,
                       lacks: tuple[str, ...] = tuple(HYPOTHESIS_COLUMNS)) -> pa.Schema:
    """``schema`` as chunks written before the columns ``lacks`` existed had it.

    Such a chunk is sound: its runs were flown without a certificate's check (or
    before ``hypothesis_choked_at_s``), so the columns it lacks read as null (nothing a
    resume must fly again).
    """
    import pyarrow as pa

    return pa.schema([f for f in schema if f.name not in lacks])


def _set_aside(path: Path, problem: str) -> None:
    """Rename a chunk that fails its checks to ``<name>.corrupt-<n>`` (its checksum file
    too): its runs are then missing."""
    n = 0
    while (aside := path.with_name(f"{path.name}.corrupt-{n}")).exists():
        n += 1
    os.replace(path, aside)
    side = _checksum_file(path)
    if side.exists():
        os.replace(side, _checksum_file(aside))
    warnings.warn(f"chunk {path.name} {problem}; set aside as {aside.name}: its runs "
                  "count as missing and --resume flies them again",
                  CorruptChunkWarning, stacklevel=3)


def write_chunk(folder: PathLike, table: pa.Table) -> None:
    """Write one chunk of a study: ``runs-<first>-<last>.parquet`` and its SHA-256.

    ``table`` holds the rows (columns of :func:`result_columns`, sorted by ``run``);
    the file carries :data:`CHUNK_SCHEMA` in its schema metadata, and its checksum is
    renamed into place before the chunk, so a chunk present always has its own.
    """
    import hashlib

    import pyarrow.parquet as pq

    table = table.replace_schema_metadata({_SCHEMA_KEY: str(CHUNK_SCHEMA).encode()})
    runs = table.column("run")
    first, last = runs[0].as_py(), runs[-1].as_py()
    folder = Path(folder)
    final = folder / f"runs-{first:07d}-{last:07d}.parquet"
    with atomic_path(final) as tmp:
        pq.write_table(table, tmp)
        # The checksum first: a chunk in place always has its own beside it.
        digest = hashlib.sha256(tmp.read_bytes()).hexdigest()
        atomic_write_text(_checksum_file(final), f"{digest}  {final.name}\n")


def _perturbed_keys(params: PathLike) -> list[str]:
    pset = load_parameters(params)
    return [k for k, c in pset.coefficients.items() if c.group in PERTURBABLE_GROUPS]


def _write_json(path: Path, data: object) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, json.dumps(data, indent=2))
