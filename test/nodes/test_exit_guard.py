"""runtime.exit_guard: a process whose work is done ends within a bounded time, whatever its
teardown waits for, says so on stderr with every thread's stack, and keeps its exit code.

Twice a node process (the fault injector of a four-process run, the flight-computer graph of
the mixed deployment) did the last sample of its run and never exited; the runner then failed
the run as stalled. Each case runs in a process of its own: the guard is never disarmed.
"""
import subprocess
import sys
import textwrap
import time
from pathlib import Path

from graph_util import next_domain
from eha_ftc_ros.cli.run_scenario import node_env
from eha_ftc_ros.nodes.runtime import EXIT_GUARD_MARK

REPO = Path(__file__).resolve().parents[2]


def _run(code: str, timeout_s: float = 60.0, env=None):
    t0 = time.monotonic()
    r = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], cwd=str(REPO), capture_output=True,
                       text=True, timeout=timeout_s, env=env)
    return r, time.monotonic() - t0


def test_a_teardown_that_waits_ends_with_the_runs_exit_code_and_the_stacks():
    r, wall = _run("""
        import time
        from eha_ftc_ros.nodes import runtime
        runtime.exit_guard(3, "fault_injector", 0.5)
        def teardown_that_waits():
            time.sleep(120)
        teardown_that_waits()
    """)
    assert r.returncode == 3, r.stderr
    assert wall < 30.0  # 0.5 s and a Python start-up, on a loaded machine
    assert f"fault_injector: the process {EXIT_GUARD_MARK} 0.5 s" in r.stderr
    assert "it exits with code 3" in r.stderr
    assert "teardown_that_waits" in r.stderr  # where the main thread waited
    assert "Timeout" not in r.stderr          # the C backstop was not needed


def test_a_native_call_that_holds_the_gil_is_ended_by_the_c_backstop():
    # catastrophic backtracking: re holds the GIL for longer than the test's life, so the Python
    # guard thread cannot run; faulthandler's own thread ends the process (code 1)
    r, wall = _run("""
        import re
        from eha_ftc_ros.nodes import runtime
        runtime.exit_guard(0, "graph", 0.5)
        re.match(r"(a+)+$", "a" * 64 + "b")
    """)
    assert r.returncode == 1, r.stderr
    assert wall < 30.0
    assert "Timeout (0:00:01)!" in r.stderr
    assert "<module>" in r.stderr             # the stack of the thread that held the GIL


def test_a_process_that_exits_is_not_touched():
    r, wall = _run("""
        import sys
        from eha_ftc_ros.nodes import runtime
        runtime.exit_guard(0, "plant", 5.0)
        sys.exit(4)
    """)
    assert r.returncode == 4
    assert wall < 5.0 + 20.0 and EXIT_GUARD_MARK not in r.stderr


def test_run_nodes_arms_it_once_its_nodes_are_finished():
    """A real rclpy process through runtime.run_nodes: the node is done at once, writes its log
    (finish), and its destruction waits for ever. The process ends with code 0 after the guard's
    time, the log was written first, and the line names the program."""
    r, wall = _run("""
        import sys, time
        from rclpy.node import Node
        from eha_ftc_ros.nodes import runtime
        runtime.EXIT_GUARD_S = 1.0

        class Stuck(Node):
            def __init__(self):
                super().__init__("stuck_teardown")
                self.done = True

            def finish(self):
                print("log written", flush=True)

            def destroy_node(self):
                time.sleep(120)

        sys.exit(runtime.run_nodes([Stuck], [], prog="stuck"))
    """, timeout_s=90.0, env=node_env(next_domain()))
    assert r.returncode == 0, r.stderr
    assert "log written" in r.stdout
    assert f"stuck: the process {EXIT_GUARD_MARK} 1 s" in r.stderr
    assert "destroy_node" in r.stderr
    assert wall < 60.0


def test_run_scenario_names_a_process_its_guard_ended(tmp_path):
    """The line the guard writes into a node's log is the warning run_scenario prints for a run
    that was otherwise good: the program, the time, and the log with the stacks."""
    from eha_ftc_ros.cli.run_scenario import exit_guard_lines
    r, _ = _run("""
        import time
        from eha_ftc_ros.nodes import runtime
        runtime.exit_guard(0, "estimator", 0.5)
        time.sleep(120)
    """)
    assert r.returncode == 0
    (tmp_path / "estimator.log").write_text("[INFO] [estimator]: ready\n" + r.stderr)
    (tmp_path / "plant.log").write_text("[INFO] [plant]: ready\n[INFO] [plant]: run done\n")
    assert exit_guard_lines(tmp_path) == [
        f"estimator: the process {EXIT_GUARD_MARK} 0.5 s of its work's end (its ROS teardown waits) "
        f"(stacks in {tmp_path / 'estimator.log'})"]
