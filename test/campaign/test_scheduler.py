"""--scheduler: the same campaign on a `dask scheduler` + `dask worker` started here on localhost."""
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest
import yaml

from eha_ftc_ros.cli.campaign import main
from eha_ftc_ros.core.campaign.run import run_one
from eha_ftc_ros.core.campaign.spec import CampaignSpec

from campaign_util import ROOT, SMOKE, child_env


def _dask_cli():
    exe = Path(sys.executable).with_name("dask")
    return [str(exe)] if exe.exists() else ([shutil.which("dask")] if shutil.which("dask") else None)


def _start(procs, args, tmp_path):
    procs.append(subprocess.Popen(args, env=child_env(), cwd=tmp_path, stdout=subprocess.DEVNULL,
                                  stderr=subprocess.DEVNULL, start_new_session=True))
    return procs[-1]


def _start_scheduler(procs, tmp_path) -> str:
    dask = _dask_cli()
    if dask is None:
        pytest.fail("the dask command (package distributed) is not installed")
    sfile = tmp_path / "scheduler.json"
    _start(procs, dask + ["scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                          "--scheduler-file", str(sfile)], tmp_path)
    deadline = time.monotonic() + 60
    while not (sfile.exists() and sfile.stat().st_size > 0):
        assert time.monotonic() < deadline, "the scheduler did not start"
        time.sleep(0.1)
    return json.loads(sfile.read_text())["address"]


def _start_worker(procs, address, tmp_path, nanny=True):
    return _start(procs, _dask_cli() + ["worker", address, "--nworkers", "1", "--nthreads", "1", "--no-dashboard"]
                  + ([] if nanny else ["--no-nanny"]), tmp_path)


def _stop(procs):
    for p in reversed(procs):
        try:
            os.killpg(p.pid, signal.SIGTERM)
        except ProcessLookupError:
            pass
    for p in procs:
        try:
            p.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()


@pytest.fixture
def cluster(tmp_path):
    procs = []
    try:
        address = _start_scheduler(procs, tmp_path)
        _start_worker(procs, address, tmp_path)
        yield address
    finally:
        _stop(procs)


def test_campaign_on_an_external_scheduler(cluster, tmp_path):
    doc = yaml.safe_load(SMOKE.read_text())
    doc.update(name="sched", sampling={"method": "grid"},
               axes={"fault.kind": {"values": ["bias", "ramp", "none"]}})
    doc.pop("uncertainty")
    p = tmp_path / "sched.yaml"
    p.write_text(yaml.safe_dump(doc))
    out = tmp_path / "out"
    rc = main([str(p), "--out", str(out), "--scheduler", cluster, "--no-progress", "--no-report"])
    assert rc == 0
    rows = pq.read_table(out / "runs.parquet").to_pylist()
    assert [r["index"] for r in rows] == [0, 1, 2] and all(r["status"] == "ok" for r in rows)
    spec = CampaignSpec(doc)
    for r in rows:   # the remote worker computed exactly what this process computes
        here = run_one(spec, r["index"])
        assert {k: v for k, v in here.items() if k != "wall_time_s"} == {k: v for k, v in r.items() if k != "wall_time_s"}


def test_losing_every_worker_stops_with_one_line_and_resume_finishes(tmp_path):
    """The only worker killed mid-campaign: before, every task not yet run failed at once ("already
    forgotten": the scattered spec died with the worker) and was recorded as an error row that
    --resume never ran again (exit 1, 'N failed').  Now: one line after --worker-timeout, exit 2, the
    finished batches kept, and --resume with a new worker gives every row, equal to run_one."""
    doc = yaml.safe_load(SMOKE.read_text())
    doc.update(name="lost", sampling={"method": "lhs", "runs": 12})
    p = tmp_path / "lost.yaml"
    p.write_text(yaml.safe_dump(doc))
    out = tmp_path / "out"
    procs = []
    try:
        address = _start_scheduler(procs, tmp_path)
        worker = _start_worker(procs, address, tmp_path, nanny=False)
        cmd = [sys.executable, "-m", "eha_ftc_ros.cli.campaign", str(p), "--out", str(out), "--scheduler", address,
               "--batch-size", "1", "--worker-timeout", "3", "--no-progress", "--no-report"]
        camp = subprocess.Popen(cmd, env=child_env(), cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True)
        deadline = time.monotonic() + 240
        while not list((out / "parts").glob("*.parquet")):
            assert camp.poll() is None, camp.communicate()
            assert time.monotonic() < deadline, "no batch finished in time"
            time.sleep(0.05)
        os.killpg(worker.pid, signal.SIGKILL)
        stdout, stderr = camp.communicate(timeout=120)
        lines = stderr.strip().splitlines()
        assert camp.returncode == 2 and len(lines) == 1 and "no Dask worker left" in lines[0], (stdout, stderr)
        parts = [r for x in (out / "parts").glob("*.parquet") for r in pq.read_table(x).to_pylist()]
        assert 1 <= len(parts) < 12 and all(r["status"] == "ok" for r in parts)
        _start_worker(procs, address, tmp_path)
        r = subprocess.run(cmd[:-4] + ["--resume", "--no-progress", "--no-report"], env=child_env(), cwd=ROOT,
                           capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr
    finally:
        _stop(procs)
    rows = pq.read_table(out / "runs.parquet").to_pylist()
    assert [r["index"] for r in rows] == list(range(12)) and all(r["status"] == "ok" for r in rows)
    spec = CampaignSpec.from_yaml(p)   # the file's axis order (safe_dump sorts the keys): the LHS columns
    for r in rows[::5]:
        here = run_one(spec, r["index"])
        assert {k: (v, r[k]) for k, v in here.items() if k != "wall_time_s" and v != r[k]} == {}
