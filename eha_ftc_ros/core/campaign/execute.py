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
from ..progress import Progress
from .run import run_batch
from .spec import CampaignSpec
from .store import LOST_TASK, ResultDir  # LOST_TASK: rows of a lost task, run again by --resume


#: how often the client checks that the cluster still has workers while it waits for results (s)
WORKER_POLL_S = 2.0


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
    lost: int = 0              # of the runs run now: their task was lost (worker died); --resume runs them again


@contextlib.contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None, timeout_s: float = 10.0):
    """A distributed.Client: to ``scheduler`` (tcp://host:port or a scheduler JSON file), or to a new
    LocalCluster of ``workers`` processes (default: one per core), 1 thread each, dashboard on a free port."""
    from distributed import Client, LocalCluster
    logging.getLogger("distributed").setLevel(logging.ERROR)
    if scheduler:
        if scheduler.endswith(".json") and not Path(scheduler).is_file():   # was: "missing port number in address"
            raise SchedulerError(f"Dask scheduler file {scheduler!r} does not exist")
        try:
            if scheduler.endswith(".json"):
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
                 max_runs: int | None = None, scheduler_timeout_s: float = 10.0,
                 worker_wait_s: float | None = None) -> CampaignStats:
    """Run every run of ``spec`` not yet in ``out`` and write the table; returns the statistics.
    ``max_runs``: stop after that many new runs (the table is still consolidated).  When the cluster
    has had no worker for ``worker_wait_s`` (default 30 s), SchedulerError: the finished batches are
    kept for ``resume`` (before, the campaign waited for ever, or every task left failed at once)."""
    worker_wait_s = 30.0 if worker_wait_s is None else worker_wait_s
    rd = ResultDir(out)
    rd.check(spec, resume)
    # the setup every run shares (the spec's estimator and controller mode): gains that do not belong to
    # the configuration are refused once, here, instead of as an error row for every run
    from ..simulate import Scenario
    from .run import setup_for
    setup = setup_for(Scenario.from_dict(spec.scenario_doc(0)), spec.config_dir)
    arm = float(setup.gate_params.arm_after_s)
    if spec.duration_s <= arm:   # before: every fault 'missed' (detection 0 %), every false-alarm rate n/a
        raise ConfigError(f"base duration_s = {spec.duration_s:g} s ends before the residual gate arms "
                          f"(arm_after_s = {arm:g} s): no run could detect a fault or raise a false alarm")
    done = rd.done_indices()
    todo = [i for i in range(spec.runs) if i not in done]
    if max_runs is not None:
        todo = todo[:max_runs]
    design = spec.design() if spec.method != "random" else None
    t0 = time.perf_counter()
    if not todo:  # --resume of a finished campaign: no cluster to start (that alone took 5-10 s) for nothing
        rd.start(spec, resume)
        table = rd.consolidate(spec)
        not_ok = sum(s != "ok" for s in table.column("status").to_pylist())
        return CampaignStats(spec.runs, len(done), 0, 0, not_ok, time.perf_counter() - t0, 0.0, 0.0, 0.0, 0, 0, 0)
    failures, run_sum, n_run = 0, 0.0, 0
    with dask_client(scheduler, workers, scheduler_timeout_s) as client:
        rd.start(spec, resume)  # claimed only once the cluster is there (an unreachable scheduler left the claim)
        t_up = time.perf_counter()
        n_workers = max(1, len(client.scheduler_info().get("workers", {})) or (workers or 1))
        bs = batch_size or spec.batch_size or default_batch_size(len(todo), n_workers)
        from distributed import wait
        # a bar on a terminal; into a log or a pipe a line every 10 s and the last count (tqdm's
        # carriage-return updates piled up there into one line of thousands of characters)
        bar = Progress(spec.name, spec.runs, stream=sys.stderr, period_s=10.0, unit="runs", rate_unit="runs/s",
                       rate_digits=2, last_line=True) if progress else None
        if bar is not None:
            bar.update(len(done))  # the rate counts from here
        batches = [todo[k:k + bs] for k in range(0, len(todo), bs)]
        # submitted a few at a time (enough to keep every worker busy), not all at once: submitting every
        # task first, an 8-million-run grid showed no progress and no result after a minute.
        # The spec mapping goes with each task (a few kB): scattered once, it was lost with the last
        # worker that held it, and every task not yet run failed at once as "already forgotten".
        in_flight = max(64, 4 * n_workers)
        pending, meta, n_tasks, lost = set(), {}, 0, 0
        no_workers_since = None
        try:
            nxt = 0
            while nxt < len(batches) or pending:
                while nxt < len(batches) and len(pending) < in_flight:
                    idx = batches[nxt]
                    nxt += 1
                    items = [(i, design[i] if design is not None else spec.point(i)) for i in idx]
                    fut = client.submit(run_batch, spec.doc, spec.config_dir_arg, items, pure=False,
                                        key=f"campaign-{spec.name}-{idx[0]}-{len(idx)}-{os.getpid()}-{int(t0)}")
                    pending.add(fut)
                    meta[fut.key] = idx
                    n_tasks += 1
                try:
                    finished = wait(list(pending), timeout=WORKER_POLL_S, return_when="FIRST_COMPLETED").done
                except TimeoutError:
                    if client.scheduler_info().get("workers"):
                        no_workers_since = None
                        continue
                    no_workers_since = no_workers_since or time.perf_counter()
                    if time.perf_counter() - no_workers_since >= worker_wait_s:
                        raise SchedulerError(
                            f"no Dask worker left for {worker_wait_s:g} s ({n_run} runs of this session done): "
                            "the finished batches are kept; continue with --resume once there are workers") from None
                    continue
                for fut in finished:
                    pending.discard(fut)
                    try:
                        rows = fut.result()
                    except Exception as exc:  # noqa: BLE001 - a lost task (its worker died): --resume runs it again
                        msg = " ".join(f"{LOST_TASK}: {type(exc).__name__}: {exc}".split())[:500]
                        rows = [error_row(spec, i, msg) for i in meta[fut.key]]
                        lost += len(rows)
                    rd.write_part(spec, rows)
                    failures += sum(r["status"] != "ok" for r in rows)
                    run_sum += sum(r["wall_time_s"] or 0.0 for r in rows)
                    n_run += len(rows)
                    if bar is not None:
                        bar.update(len(done) + n_run, note=f"{failures} failed")
                    fut.release()
            t_end = time.perf_counter()
        finally:
            if bar is not None:
                bar.close()
            for f in pending:
                f.cancel()
    wall = time.perf_counter() - t0
    table = rd.consolidate(spec)
    not_ok = sum(s != "ok" for s in table.column("status").to_pylist())
    return CampaignStats(spec.runs, len(done), n_run, failures, not_ok, wall, run_sum, t_up - t0, t_end - t_up,
                         n_workers, bs, n_tasks, lost)


def error_row(spec: CampaignSpec, index: int, message: str) -> dict:
    """The row of a run whose task was lost (worker died): status error, no metrics."""
    from .run import columns
    from .spec import run_seed
    row = {c: None for c, _ in columns(spec)}
    row.update({"index": index, "seed": run_seed(spec.seed, index), "status": "error", "message": message,
                "wall_time_s": 0.0})
    row.update(spec.point(index))
    return row
