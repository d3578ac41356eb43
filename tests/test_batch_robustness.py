"""A batch that never hangs and never computes a run twice: runs that kill their worker
on a 1-worker cluster, a second writer refused by the folder lock, a damaged results.csv, a run
that raises SystemExit (Drake's DRAKE_DEMAND) in the client process."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import cloudpickle
import pytest

from vsplan.batch import config_from_dict, dask_client, run_batch
from vsplan.batch.lock import LOCK_FILE, folder_lock
from vsplan.batch.run import COLUMN_NAMES
from vsplan.batch.sampling import make_run
from vsplan.errors import VsplanError

# Test run functions below are sent to the workers by value (they are not importable there).
cloudpickle.register_pickle_by_value(sys.modules[__name__])

PLANNING = {"format": 1, "name": "planning", "base": "fig2_free", "runs": 6, "seed": 5,
            "closed_loop": False}
KILLERS = (1, 2, 3)


def _cheap_row(config, index, runs_dir=None):
    """A run function that does not plan: the sampled parameters and a fake outcome."""
    return {**make_run(config, index).parameters, "outcome": "certified", "certified": True}


def _exits_on_four(config, index, runs_dir=None):
    if index == 4:  # what a DRAKE_DEMAND failure raises in Python
        raise SystemExit("Failure at constraint.h:72 in Constraint(): condition failed.")
    return _cheap_row(config, index)


def _kills_or_exits(config, index, runs_dir=None):
    if index in KILLERS:
        os._exit(3)  # the worker process dies (as CSDP's exit() can do, Drake issue 16732)
    return _exits_on_four(config, index)


def test_runs_that_kill_the_only_worker_are_recorded_as_killed(tmp_path):
    """Three runs in a row kill the one worker: Dask's nanny can give up restarting it (then the
    batch waited forever); the batch gets its worker back, records them and finishes."""
    with dask_client(workers=1) as client:
        result = run_batch(config_from_dict(PLANNING), tmp_path / "b", client=client,
                           progress=False, run_fn=_kills_or_exits)
    rows = result.rows
    assert [r["run_id"] for r in rows] == list(range(6))
    assert [r["failure_kind"] for r in rows] == [None, "killed", "killed", "killed", "SystemExit", None]
    assert [r["outcome"] for r in rows] == ["certified"] + ["error"] * 4 + ["certified"]
    assert rows[4]["reason"] == "SystemExit: Failure at constraint.h:72 in Constraint(): condition failed."
    assert rows[2]["noise_seed"] == make_run(config_from_dict(PLANNING), 2).parameters["noise_seed"]
    groups = {g["label"]: g["runs"] for g in result.summary["failures"]}
    assert groups == {"error: worker process killed": 3, "error: SystemExit": 1}


def test_a_cluster_whose_nanny_was_given_up_gets_its_worker_back(tmp_path):
    """What distributed.deploy.SpecCluster does to a nanny that failed to restart its worker
    (close it, forget it), done by hand before the batch: the batch reopens the worker."""
    with dask_client(workers=1) as client:
        cluster = client.cluster
        (name, nanny), = cluster.workers.items()
        cluster.sync(nanny.close)
        del cluster.workers[name]
        assert not client.nthreads()
        result = run_batch(config_from_dict(PLANNING), tmp_path / "b", client=client,
                           progress=False, run_fn=_cheap_row, report=False)
        assert len(client.nthreads()) == 1
    assert [r["outcome"] for r in result.rows] == ["certified"] * 6 and result.workers == 1


def test_a_run_raising_system_exit_in_this_process_is_recorded(tmp_path):
    config = config_from_dict(PLANNING)
    rows = run_batch(config, tmp_path / "b", workers=0, progress=False, run_fn=_exits_on_four).rows
    assert [r["outcome"] for r in rows] == ["certified"] * 4 + ["error", "certified"]


def test_a_second_writer_is_refused_and_a_stale_lock_is_taken_over(tmp_path):
    out = tmp_path / "b"
    out.mkdir()
    holder = subprocess.Popen([sys.executable, "-c", textwrap.dedent(f"""
        import sys, time
        from vsplan.batch.lock import folder_lock
        with folder_lock({str(out)!r}):
            print("locked", flush=True)
            sys.stdin.read()
    """)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
        env={**os.environ, "PYTHONPATH": os.getcwd()})
    try:
        assert holder.stdout.readline() == "locked\n"
        with pytest.raises(VsplanError) as error:
            run_batch(config_from_dict(PLANNING), out, workers=0, progress=False, run_fn=_cheap_row)
        assert str(error.value) == (f"'{out}' is in use by another vsplan batch (pid {holder.pid}): wait for it "
                           "to finish, or use another output folder")
        assert not (out / "results.csv").exists()  # nothing was computed or written
    finally:
        holder.communicate("")
    # the holder is gone: its lock went with it; a lock file naming a dead pid is taken over
    (out / LOCK_FILE).write_text("999999\n")
    result = run_batch(config_from_dict(PLANNING), out, workers=0, progress=False, run_fn=_cheap_row)
    assert result.ran == 6
    with folder_lock(out):  # released after the batch
        assert (out / LOCK_FILE).read_text() == f"{os.getpid()}\n"


def test_the_cli_refuses_a_second_writer_in_one_line(tmp_path, capsys):
    from vsplan.cli import main

    config = tmp_path / "small.yaml"
    config.write_text("format: 1\nbase: fig2_free\nruns: 2\nseed: 2\nclosed_loop: false\n")
    out = tmp_path / "out"
    out.mkdir()
    with folder_lock(out):
        assert main(["batch", str(config), "-o", str(out), "--workers", "0", "-q"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("vsplan: error: ") and "in use by another vsplan batch" in err
    assert err.count("\n") == 1


def test_a_damaged_table_is_skipped_reported_and_its_runs_redone(tmp_path, capsys):
    from vsplan.cli import main

    config = tmp_path / "small.yaml"
    config.write_text("format: 1\nbase: fig2_free\nruns: 3\nseed: 2\nclosed_loop: false\n")
    out = tmp_path / "out"
    assert main(["batch", str(config), "-o", str(out), "--workers", "0", "-q"]) == 0
    table = out / "results.csv"
    lines = table.read_text().splitlines()
    assert lines[0].split(",") == COLUMN_NAMES and len(lines) == 4
    garbage = "1,certified," + ",".join(["not a number"] * (len(COLUMN_NAMES) - 3))
    # line 2: a second header; line 3: run 1 as garbage; line 4: run 0; line 5: bytes of run 2
    table.write_bytes(("\n".join([lines[0], lines[0], garbage, lines[1]]) + "\n").encode()
                      + b"2,\xff\xfe," + b"x," * 5 + b"\n")
    assert main(["batch", str(config), "-o", str(out), "--workers", "0"]) == 0
    printed = capsys.readouterr().out
    assert "3 of 3 runs (2 runs now" in printed
    assert "results.csv: skipped 3 damaged lines (2, 3, 5); their runs count as missing" in printed
    from vsplan.batch import load_results

    assert [r["run_id"] for r in load_results(out)] == [0, 1, 2]
    assert all(r["outcome"] == "certified" for r in load_results(out))


def test_an_unreadable_table_is_a_one_line_error(tmp_path):
    from vsplan.batch import load_results

    (tmp_path / "results.csv").mkdir()
    with pytest.raises(VsplanError) as error:
        load_results(tmp_path)
    assert str(error.value) == f"cannot read '{tmp_path / 'results.csv'}': Is a directory"
