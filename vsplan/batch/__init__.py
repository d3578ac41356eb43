"""Monte-Carlo studies of plan + closed loop on dask.distributed (docs/batch.md).

Layers, each depending only on the ones above it:

    config     the batch config file: schema, validation, shipped configs
    sampling   run i's scenario and parameters from SeedSequence(seed, (i, j))
    table      results.csv: typed columns, append per finished row, resume
    run        one task on a worker: sample, plan, closed loop -> one row
    stats      rates with Wilson intervals, quantiles, groups of the varied parameters
    report     summary.md/.csv/.json and the terminal summary (uses stats)
    plots      rates.png, distributions.png as Figure objects (uses stats)
    lock       one writer per output folder (batch.lock)
    runner     the batch: folder, lock, Dask client, killed workers, progress bar, resume

Only the CLI and scripts import this package; the planner and the simulator know nothing of it.
"""

from vsplan.batch.config import BatchConfig, config_from_dict, load_config, shipped_configs
from vsplan.batch.runner import BatchResult, dask_client, load_results, run_batch, with_runs

__all__ = ["BatchConfig", "BatchResult", "config_from_dict", "dask_client", "load_config",
           "load_results", "run_batch", "shipped_configs", "with_runs"]
