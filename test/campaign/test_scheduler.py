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


@pytest.fixture
def cluster(tmp_path):
    dask = _dask_cli()
    if dask is None:
        pytest.fail("the dask command (package distributed) is not installed")
    sfile = tmp_path / "scheduler.json"
    env = child_env()
    procs = [subprocess.Popen(dask + ["scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                                      "--scheduler-file", str(sfile)], env=env, cwd=tmp_path,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)]
    try:
        deadline = time.monotonic() + 60
        while not (sfile.exists() and sfile.stat().st_size > 0):
            assert time.monotonic() < deadline, "the scheduler did not start"
            time.sleep(0.1)
        address = json.loads(sfile.read_text())["address"]
        procs.append(subprocess.Popen(dask + ["worker", address, "--nworkers", "1", "--nthreads", "1",
                                              "--no-dashboard"], env=env, cwd=tmp_path,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True))
        yield address
    finally:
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
