"""Starting and stopping node processes for the CLIs (one implementation, run_scenario's).

A node runs as ``python -m eha_ftc_ros.nodes.<name>_node --ros-args ...`` in its own process
group and session, with the environment run_scenario gives its nodes (domain id, unbuffered
output, PYTHONPATH of the source tree, ROS_LOG_DIR), so it can be stopped with all its
children. Uses only ``run_scenario.node_command`` and ``run_scenario.node_env``.
"""
from __future__ import annotations

import os
import signal
import subprocess
from pathlib import Path

from .run_scenario import node_command, node_env

__all__ = ["start_node", "stop_process"]


def start_node(name: str, params: dict, domain_id: int, log_path: Path) -> subprocess.Popen:
    """Start node ``name`` (``plant``, ``estimator``, ...) with ROS parameters ``params``
    (the key ``params_file`` becomes ``--params-file``) on ``domain_id``; stdout and stderr go
    to ``log_path``. Returns the process (leader of its own process group)."""
    env = node_env(int(domain_id))
    with open(log_path, "w") as out:
        return subprocess.Popen(node_command(name, params), env=env, stdout=out,
                                stderr=subprocess.STDOUT, start_new_session=True)


def stop_process(proc: subprocess.Popen, timeout_s: float = 5.0) -> None:
    """SIGINT ``proc``'s process group, then SIGKILL after ``timeout_s`` seconds."""
    if proc.poll() is not None:
        return
    for sig, wait in ((signal.SIGINT, timeout_s), (signal.SIGKILL, 5.0)):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(wait)
            return
        except subprocess.TimeoutExpired:
            continue
