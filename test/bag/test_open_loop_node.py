"""Open-loop replay through a fresh estimator *node* (``replay --open-loop --node``): the bag's
recorded /eha/sensors/all and /eha/pump/command are fed, sample by sample, to a new
``estimator_node`` process on its own ROS domain, and its estimates are compared with the
recorded ones.

- with the gains of the recording the node's estimates equal the recorded ones exactly;
- with other gains (``synthesize_gains --bandwidth 12``: another config hash) the node accepts
  them (scenario copy with the gains' design settings), the differences are nonzero
  and reported (table, JSON, PNG), and equal the offline path's;
- a bag without /eha/sensors/all: the combined message is built from /eha/sensors/*;
- bad input (gains of another sensor configuration, a bag without the pump commands):
  exit 2, a clear message, nothing written.

The recorded run is the session fixture of conftest.py, shared with test_bag_run.py.
"""
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))
from graph_util import next_domain  # noqa: E402
os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="roslog_open_loop_node_"))



def env_for(domain):
    """The environment run_scenario gives its node processes (domain, PYTHONPATH, logs)."""
    from eha_ftc_ros.cli.run_scenario import node_env
    return node_env(domain)


def run_cli(module, args, timeout=120):
    return subprocess.run([sys.executable, "-m", module] + [str(a) for a in args], cwd=str(REPO),
                          env=env_for(next_domain()), capture_output=True, text=True, timeout=timeout)


def test_node_same_gains_is_exactly_zero(run, n_samples):
    from eha_ftc_ros.cli.open_loop import open_loop_node
    rep, log, new = open_loop_node(run / "bags" / "ftc", domain_id=next_domain())
    assert rep["samples"] == n_samples
    assert rep["estimator"].startswith("estimator node")
    assert rep["node"]["samples_fed"] == n_samples
    assert rep["node"]["inputs"] == ["/eha/sensors/all", "/eha/pump/command"]
    assert rep["node"]["estimator_overrides"] == {}
    assert rep["max_abs_difference_whole_run"] == 0.0
    assert all(v["max_abs"] == 0.0 and v["rms"] == 0.0 for v in rep["differences"].values())
    assert rep["node"]["max_abs_difference_vs_offline"] == 0.0
    E = np.load(run / "logs" / "ftc" / "estimator.npz")  # the recording estimator's own log
    for k in ("xhat", "fhat", "alpha", "residual"):
        np.testing.assert_array_equal(new[k], getattr(log, k))
        np.testing.assert_array_equal(new[k], E[k])
    assert rep["recorded"] == rep["replayed"]
    assert rep["replayed"]["detection_delay_s"] is not None


def test_node_other_gains_table_json_plot(run, work, other_gains, n_samples):
    from eha_ftc_ros.cli.open_loop import open_loop
    out = work / "open_loop_node_other"
    r = run_cli("eha_ftc_ros.cli.replay", ["--open-loop", "--node", run / "bags" / "ftc", "--gains", other_gains,
                                           "--out", out, "--domain-id", next_domain()])
    assert r.returncode == 0, r.stderr + r.stdout
    rep = json.loads((out / "open_loop.json").read_text())
    assert rep["estimator"].startswith("estimator node")
    assert rep["node"]["estimator_overrides"] == {"fault_bandwidth_hz": 12.0}
    assert rep["node"]["samples_fed"] == n_samples
    d = rep["differences"]
    assert d["fault_estimate_rod_pressure_pa"]["max_abs"] > 0 and d["fault_estimate_rod_pressure_pa"]["rms"] > 0
    assert d["state_position_m"]["max_abs"] > 0
    assert rep["max_abs_difference_whole_run"] > 0
    assert rep["replayed"]["detection_delay_s"] is not None
    # the node computes exactly what the core estimator computes offline with these gains
    assert rep["node"]["max_abs_difference_vs_offline"] == 0.0
    off, _log, off_new = open_loop(run / "bags" / "ftc", other_gains)
    assert rep["differences"] == off["differences"]
    assert rep["replayed"] == off["replayed"]
    with np.load(out / "open_loop.npz") as z:
        for k in ("xhat", "fhat", "alpha", "residual"):
            np.testing.assert_array_equal(z[f"new_{k}"], off_new[k])
    assert "max |diff|" in r.stdout and "detection delay" in r.stdout and "estimator node" in r.stdout
    assert "node vs offline core estimator, max |diff|: 0" in r.stdout
    assert (out / "open_loop.png").stat().st_size > 10_000
    assert sorted(p.name for p in out.iterdir()) == ["open_loop.json", "open_loop.npz", "open_loop.png",
                                                     "open_loop.txt"]


def _copy_bag(src: Path, dst: Path, drop=()):
    """A copy of a bag without the topics ``drop`` (attachments and custom_data kept)."""
    from eha_ftc_ros.bag.reader import BagReader
    from eha_ftc_ros.bag.writer import BagWriter
    r = BagReader(src)
    topics = {t: ty for t, ty in r.topics().items() if t not in drop}
    with BagWriter(dst, custom_data=(r.metadata or {}).get("custom_data")) as w:
        for t, ty in topics.items():
            w.add_topic(t, ty, r.channel_metadata(t).get("offered_qos_profiles"))
        for t, _ty, log_ns, data in r.messages(list(topics)):
            w.write(t, data, log_ns)
        for name, data in r.attachments().items():
            w.add_attachment(name, data)
    return dst


def test_node_builds_sensors_all_from_per_sensor_topics(run, work):
    from eha_ftc_ros.bag.reader import BagReader
    from eha_ftc_ros.cli.open_loop import open_loop_node
    bag = _copy_bag(run / "bags" / "ftc", work / "no_sensors_all", drop=("/eha/sensors/all", "/eha/sensors/raw/all"))
    assert "/eha/sensors/all" not in BagReader(bag).topics()
    rep, log, new = open_loop_node(bag, domain_id=next_domain())
    assert rep["node"]["inputs"][0].startswith("/eha/sensors/{position,head_pressure,rod_pressure}")
    assert rep["max_abs_difference_whole_run"] == 0.0
    for k in ("xhat", "fhat", "alpha", "residual"):
        np.testing.assert_array_equal(new[k], getattr(log, k))


def test_node_bad_input_clear_error_nothing_written(run, work):
    head_gains = REPO / "config" / "uio_gains_head.yaml"  # gains for another sensor configuration
    out = work / "bad_gains_out"
    r = run_cli("eha_ftc_ros.cli.replay", ["--open-loop", "--node", run / "bags" / "ftc", "--gains", head_gains,
                                           "--out", out])
    assert r.returncode == 2, r.stderr
    assert "replay: error:" in r.stderr and ("faulty_sensors" in r.stderr or "measured_outputs" in r.stderr)
    assert not out.exists() and not list(work.glob(".bad_gains_out.*"))
    bag = _copy_bag(run / "bags" / "ftc", work / "no_command", drop=("/eha/pump/command",))
    out = work / "no_command_out"
    r = run_cli("eha_ftc_ros.cli.replay", ["--open-loop", "--node", bag, "--out", out])
    assert r.returncode == 2, r.stderr
    assert "/eha/pump/command" in r.stderr
    assert not out.exists()
