"""Run a campaign on dask.distributed: a LocalCluster (one single-threaded worker process per core)
or an existing cluster by scheduler address.  Runs are batched into tasks; each finished batch is
written as a Parquet part at once, so a kill loses only the batches in flight and ``resume`` skips
every run already recorded.
"""
from __future__ import annotations

import contextlib
import logging
import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from ..params import ConfigError
from .run import run_batch
from .spec import CampaignSpec
from .store import ResultDir


class SchedulerError(ConfigError):
    """The Dask scheduler cannot be reached."""


@dataclass
class CampaignStats:
    runs_total: int
    runs_done_before: int
    runs_run: int
    failures: int              # of the runs run now: status diverged or error
    failures_total: int        # of every run in the table
    wall_s: float
    run_wall_sum_s: float      # sum of the runs' own wall times
    startup_s: float           # connecting / starting the cluster
    compute_s: float           # cluster ready to last result (submission included)
    workers: int
    batch_size: int
    tasks: int


@contextlib.contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None, timeout_s: float = 10.0):
    """A distributed.Client: to ``scheduler`` (tcp://host:port or a scheduler JSON file), or to a new
    LocalCluster of ``workers`` processes (default: one per core), 1 thread each, dashboard on a free port."""
    from distributed import Client, LocalCluster
    logging.getLogger("distributed").setLevel(logging.ERROR)
    if scheduler:
        try:
            if scheduler.endswith(".json") and Path(scheduler).is_file():
                client = Client(scheduler_file=scheduler, timeout=f"{timeout_s}s")
            else:
                client = Client(scheduler, timeout=f"{timeout_s}s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise SchedulerError(f"cannot reach the Dask scheduler {scheduler!r}: {' '.join(str(exc).split())[:200]}") from None
        try:
            try:
                client.wait_for_workers(1, timeout=max(timeout_s, 30.0))
            except (TimeoutError, OSError):
                raise SchedulerError(f"the Dask scheduler {scheduler!r} has no workers (waited {max(timeout_s, 30.0):g} s)") from None
            yield client
        finally:
            client.close()
        return
    n = workers or os.cpu_count() or 1
    # numpy/BLAS threads per worker: one, so that n workers use n cores
    env = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    os.environ.update({k: os.environ.get(k, v) for k, v in env.items()})
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                           silence_logs=logging.ERROR)
    client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


def default_batch_size(n_runs: int, n_workers: int) -> int:
    """Runs per task: at least ~8 tasks per worker, at most 4 runs (~1-2 s): a Dask task costs a few
    ms, so small tasks keep the overhead < 1 % and the idle tail at the end of a campaign short."""
    return max(1, min(4, math.ceil(n_runs / max(1, 8 * n_workers))))


def run_campaign(spec: CampaignSpec, out: str | Path, scheduler: str | None = None, workers: int | None = None,
                 resume: bool = False, batch_size: int | None = None, progress: bool = True,
                 max_runs: int | None = None, scheduler_timeout_s: float = 10.0) -> CampaignStats:
    """Run every run of ``spec`` not yet in ``out`` and write the table; returns the statistics.
    ``max_runs``: stop after that many new runs (the table is still consolidated)."""
    rd = ResultDir(out)
    rd.check(spec, resume)
    # the setup every run shares (the spec's estimator and controller mode): gains that do not belong to
    # the configuration are refused once, here, instead of as an error row for every run
    from ..simulate import Scenario
    from .run import setup_for
    setup_for(Scenario.from_dict(spec.scenario_doc(0)), spec.config_dir)
    done = rd.done_indices()
    todo = [i for i in range(spec.runs) if i not in done]
    if max_runs is not None:
        todo = todo[:max_runs]
    design = spec.design() if spec.method != "random" else None
    t0 = time.perf_counter()
    failures, run_sum, n_run = 0, 0.0, 0
    with dask_client(scheduler, workers, scheduler_timeout_s) as client:
        rd.start(spec, resume)  # claimed only once the cluster is there (an unreachable scheduler left the claim)
        t_up = time.perf_counter()
        n_workers = max(1, len(client.scheduler_info().get("workers", {})) or (workers or 1))
        bs = batch_size or spec.batch_size or default_batch_size(len(todo), n_workers)
        from distributed import as_completed
        from tqdm import tqdm
        bar = tqdm(total=spec.runs, initial=len(done), unit="run", desc=spec.name, disable=not progress,
                   file=sys.stderr, dynamic_ncols=True, smoothing=0.1)
        doc_f = client.scatter(spec.doc, broadcast=True) if todo else None
        futures, meta = [], {}
        for k in range(0, len(todo), bs):
            idx = todo[k:k + bs]
            items = [(i, design[i] if design is not None else spec.point(i)) for i in idx]
            fut = client.submit(run_batch, doc_f, spec.config_dir_arg, items, pure=False,
                                key=f"campaign-{spec.name}-{idx[0]}-{len(idx)}-{os.getpid()}-{int(t0)}")
            futures.append(fut)
            meta[fut.key] = idx
        try:
            for fut in as_completed(futures):
                try:
                    rows = fut.result()
                except Exception as exc:  # noqa: BLE001 - a lost worker: record its runs as errors
                    msg = " ".join(f"task failed: {type(exc).__name__}: {exc}".split())[:500]
                    rows = [error_row(spec, i, msg) for i in meta[fut.key]]
                rd.write_part(spec, rows)
                failures += sum(r["status"] != "ok" for r in rows)
                run_sum += sum(r["wall_time_s"] or 0.0 for r in rows)
                n_run += len(rows)
                bar.update(len(rows))
                bar.set_postfix(failures=failures, refresh=False)
                fut.release()
            t_end = time.perf_counter()
        finally:
            bar.close()
            for f in futures:
                f.cancel()
    wall = time.perf_counter() - t0
    table = rd.consolidate(spec)
    not_ok = sum(s != "ok" for s in table.column("status").to_pylist())
    return CampaignStats(spec.runs, len(done), n_run, failures, not_ok, wall, run_sum, t_up - t0, t_end - t_up,
                         n_workers, bs, len(futures))


def error_row(spec: CampaignSpec, index: int, message: str) -> dict:
    """The row of a run whose task was lost (worker died): status error, no metrics."""
    from .run import columns
    from .spec import run_seed
    row = {c: None for c, _ in columns(spec)}
    row.update({"index": index, "seed": run_seed(spec.seed, index), "status": "error", "message": message,
                "wall_time_s": 0.0})
    row.update(spec.point(index))
    return row
