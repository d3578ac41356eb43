"""Batch studies: Monte-Carlo runs of plan + closed loop as Dask tasks (what `vsplan batch` calls).

```
config (config) --make_run(config, i), pure (sampling)--> scenario of run i
  --execute / run_one on a Dask worker (run)--> one result row
  --as_completed on the client--> DIR/results.csv, one flushed row per finished run (table)
  --> DIR/summary.md, summary.csv, summary.json, rates.png, distributions.png (report)
```

Runs go to a dask.distributed LocalCluster (one single-threaded worker process per core) unless a
scheduler address or a Client is given. A folder remembers its config's hash (DIR/batch.json):
running again resumes, doing only the runs missing from results.csv; another config is refused.
One batch at a time writes a folder (DIR/batch.lock, vsplan.batch.lock); a second is refused.
A run that kills its worker process is recorded as killed, and the LocalCluster gets its worker
back (also when Dask's nanny gave up on it), so the batch goes on on any number of workers.
Python API::

    from vsplan.batch import load_config, run_batch
    result = run_batch(load_config("fig2_montecarlo"), "out/mc")   # BatchResult
    result.summary["success"]["rate"], result.rows[0]["outcome"]
    rows = load_results("out/mc")                                  # the table, sorted by run_id
"""

from __future__ import annotations

import json
import logging
import os
import sys
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path

from vsplan.batch.config import BatchConfig
from vsplan.batch.lock import folder_lock
from vsplan.batch.run import (
    COLUMNS,
    RunFunction,
    complete_row,
    error_row,
    execute,
    killed_row,
    sampled_parameters,
)
from vsplan.batch.table import ResultTable
from vsplan.errors import VsplanError
from vsplan.fileformat import make_output_folder

__all__ = ["BatchResult", "dask_client", "load_results", "prepare_folder", "run_batch", "with_runs"]

STATE_FILE = "batch.json"
RESULTS_FILE = "results.csv"
#: How often the client checks that its LocalCluster has all its workers, seconds.
WORKER_CHECK_S = 2.0


@dataclass
class BatchResult:
    """What run_batch returns.

    Attributes:
        out_dir: the output folder.
        rows: every row of the table (this session's and earlier ones), sorted by run_id.
        summary: the summary dictionary (report.summarize), also in DIR/summary.json.
        ran: number of runs executed in this call (0 when everything was already done).
        wall_s: wall time of this call's runs (from submission to the last row), seconds.
        workers: number of workers used (0: in-process, no Dask).
    """

    out_dir: Path
    rows: list[dict]
    summary: dict
    ran: int
    wall_s: float
    workers: int


def run_batch(config: BatchConfig, out_dir: str | Path, *, scheduler: str | None = None,
              workers: int | None = None, client=None, progress: bool = True,
              run_fn: RunFunction | None = None, on_row: Callable[[dict], None] | None = None,
              report: bool = True) -> BatchResult:
    """Runs (or resumes) a batch and writes its table, summary and plots into out_dir.

    Args:
        config: the batch config (load_config / config_from_dict).
        out_dir: output folder (created); see docs/batch.md for its files.
        scheduler: address of an existing Dask scheduler (e.g. "tcp://scheduler-host:8786"); its
            workers need vsplan installed (and out_dir on a shared disk when keep_runs is set).
        workers: LocalCluster workers (default: the number of cores); 0 runs in this process
            without Dask (debugging, baselines).
        client: an existing dask.distributed Client (takes precedence over scheduler/workers).
        progress: show a tqdm progress bar on stderr.
        run_fn: the function run on the workers, run_fn(config, index, runs_dir) -> row
            (default run.run_one); for tests and custom studies.
        on_row: called on the client with each finished row, after it is written.
        report: write the summary and plots at the end.

    Raises:
        VsplanError: the folder holds another config's results, another batch is running in it,
            or the scheduler is unreachable.
        KeyboardInterrupt: after cancelling the runs in flight; finished rows stay in the table.
    """
    with folder_lock(make_output_folder(out_dir)):
        return _run_locked(config, prepare_folder(config, out_dir), scheduler, workers, client,
                           progress, run_fn, on_row, report)


def _run_locked(config: BatchConfig, out: Path, scheduler, workers, client, progress, run_fn,
                on_row, report) -> BatchResult:
    """run_batch's work, in a folder that this process has locked."""
    table = ResultTable(out / RESULTS_FILE, COLUMNS)
    done = {row["run_id"] for row in table.read()}
    pending = [i for i in range(config.runs) if i not in done]
    runs_dir = str(out / "runs") if config.keep_runs else None
    start = time.perf_counter()
    used = 0
    if pending:
        with table, _progress_bar(config, len(done), progress) as bar:
            def record(row: dict) -> None:
                table.append(row)
                bar.update(row)
                if on_row is not None:
                    on_row(row)
            if workers == 0 and client is None and scheduler is None:
                for index in pending:
                    record(execute(config, index, run_fn, runs_dir))
            else:
                with dask_client(scheduler, workers, client) as dask:
                    used = len(dask.nthreads())
                    _run_on_dask(dask, config, pending, run_fn, runs_dir, record)
                    used = max(used, len(dask.nthreads()))  # workers reopened meanwhile count
    wall = time.perf_counter() - start
    rows = [row for row in table.read() if row["run_id"] < config.runs]
    summary = {}
    if report:
        from vsplan.batch.plots import write_figures
        from vsplan.batch.report import write_report

        summary = write_report(config, rows, out, table.damaged_lines)
        write_figures(config, summary, rows, out)
    return BatchResult(out, rows, summary, len(pending), wall, used)


def load_results(out_dir: str | Path) -> list[dict]:
    """The rows of a batch folder's results.csv, typed and sorted by run_id (complete rows only;
    damaged lines are skipped, see vsplan.batch.table).

    Raises:
        VsplanError: the folder has no results.csv.
    """
    path = Path(out_dir) / RESULTS_FILE
    if not path.exists():
        raise VsplanError(f"'{out_dir}' has no {RESULTS_FILE}")
    return ResultTable(path, COLUMNS).read()


def prepare_folder(config: BatchConfig, out_dir: str | Path) -> Path:
    """Creates out_dir and records the config and its hash, or checks that they match.

    Raises:
        VsplanError: the folder holds results of a different config.
    """
    out = make_output_folder(out_dir)
    state = out / STATE_FILE
    digest = config.config_hash()
    if state.exists():
        try:
            previous = json.loads(state.read_text()).get("config_hash")
        except (OSError, ValueError, AttributeError):
            previous = None
        if previous != digest:
            raise VsplanError(f"'{out}' holds results of another batch config (hash {previous}, this "
                              f"config {digest}): use a new output folder, or delete it to start over")
    elif (out / RESULTS_FILE).exists():
        raise VsplanError(f"'{out}' has a {RESULTS_FILE} but no {STATE_FILE}: use a new output folder")
    from vsplan import __version__

    state.write_text(json.dumps({"format": 1, "config_hash": digest, "vsplan_version": __version__,
                                 "config": config.to_dict()}, indent=2) + "\n")
    return out


@contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None, client=None) -> Iterator:
    """A dask.distributed Client: the given one, one connected to `scheduler`, or one on a new
    LocalCluster of `workers` single-threaded worker processes (default: one per core), its
    HTTP server (dashboard) on a free port and the workers' profiler off. Closes what it opened."""
    if client is not None:
        yield client
        return
    from dask.distributed import Client, LocalCluster

    if scheduler:
        try:
            opened = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as error:
            raise VsplanError(f"cannot connect to the Dask scheduler at '{scheduler}': {error}") from None
        try:
            yield opened
        finally:
            opened.close()
        return
    import dask

    n = workers if workers else (os.cpu_count() or 1)
    # The workers' statistical profiler (for the dashboard) costs about 5-10 % of a planning task.
    with dask.config.set({"distributed.worker.profile.enabled": False}), \
            LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                         silence_logs=logging.CRITICAL) as cluster, Client(cluster) as opened:
        yield opened


def _run_on_dask(client, config: BatchConfig, pending: list[int], run_fn, runs_dir,
                 record: Callable[[dict], None]) -> None:
    """Submits one task per pending run and records rows as they finish (as_completed).

    A run whose worker died (KilledWorker: Dask gave up after its allowed retries) may only have
    shared the worker with the run that killed it, so each such run gets one more try alone,
    after the others; if it kills that worker too, it is recorded as killed (run.killed_row).
    Meanwhile `_keep_workers` gives a LocalCluster back the workers whose nanny Dask gave up.
    """
    from dask.distributed import KilledWorker, as_completed

    # The config goes with every task (a few kB), not scattered: scattered data die with a worker.
    session = uuid.uuid4().hex[:8]  # fresh keys: a cancelled earlier session cannot collide
    futures = {client.submit(execute, config, i, run_fn, runs_dir, key=f"vsplan-run-{i}-{session}"): i
               for i in pending}
    killed = []
    with _keep_workers(client):
        try:
            for future in as_completed(list(futures)):
                index = futures.pop(future)
                try:
                    record(future.result())
                except KilledWorker:
                    killed.append(index)
                except Exception as error:  # the task could not run (e.g. its arguments did not arrive)
                    record(_task_error_row(config, index, error))
                future.release()
            for index in killed:
                future = client.submit(execute, config, index, run_fn, runs_dir,
                                       key=f"vsplan-run-{index}-{session}-alone")
                futures[future] = index
                try:
                    record(future.result())
                except KilledWorker:
                    record(killed_row(config, index))
                except Exception as error:
                    record(_task_error_row(config, index, error))
                futures.pop(future)
        finally:
            if futures:
                client.cancel(list(futures))


def _task_error_row(config: BatchConfig, index: int, error: Exception) -> dict:
    """The row of a task that Dask could not run (not a failing run: execute never raises)."""
    return complete_row({**sampled_parameters(config, index), **error_row(index, error)})


@contextmanager
def _keep_workers(client) -> Iterator[None]:
    """While the block runs, gives the client's LocalCluster (or any SpecCluster) back the
    workers it lost: when runs kill workers in quick succession, a nanny can fail to restart its
    worker and is closed after `distributed.deploy.lost-worker-timeout` (15 s); on a 1-worker
    cluster that left the batch waiting forever. A cluster reached by scheduler address is not
    managed here (its workers are its administrator's)."""
    cluster = getattr(client, "cluster", None)
    if cluster is None or not hasattr(cluster, "worker_spec"):
        yield
        return
    stop = threading.Event()

    def watch() -> None:
        while not stop.wait(WORKER_CHECK_S):
            if len(cluster.workers) < len(cluster.worker_spec):
                cluster.scale(len(cluster.worker_spec))  # reopens the missing workers

    thread = threading.Thread(target=watch, name="vsplan-keep-workers", daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join()


class _Bar:
    """tqdm bar with the running certified and success counts."""

    def __init__(self, config: BatchConfig, initial: int, enabled: bool):
        from tqdm import tqdm

        self._bar = tqdm(total=config.runs, initial=initial, desc=config.name, unit="run",
                         disable=not enabled, file=sys.stderr, dynamic_ncols=True)
        self._counts = {"certified": 0, "success": 0, "error": 0}

    def update(self, row: dict) -> None:
        self._counts["certified"] += bool(row.get("certified"))
        self._counts["success"] += bool(row.get("success"))
        self._counts["error"] += row.get("outcome") == "error"
        self._bar.set_postfix(self._counts, refresh=False)
        self._bar.update(1)

    def close(self) -> None:
        self._bar.close()


@contextmanager
def _progress_bar(config: BatchConfig, initial: int, enabled: bool) -> Iterator[_Bar]:
    bar = _Bar(config, initial, enabled)
    try:
        yield bar
    finally:
        bar.close()


def with_runs(config: BatchConfig, runs: int) -> BatchConfig:
    """The same config with another number of runs (same hash: results of the first
    min(N, runs) runs are shared)."""
    if runs < 1:
        raise VsplanError(f"'runs' must be an integer >= 1 (got {runs})")
    return replace(config, runs=runs)
