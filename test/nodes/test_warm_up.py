"""numba compiles a kernel at its first call (1.6 s for the plant's and the estimator's kernels
without a cache, measured): a realtime plant or estimator that compiled inside its loop stalled
its first samples (on the first run after an install, `inputs silent: no new reading for 267
samples`) and again at the gate's arming.  core.simulate.warm_up runs them before the loop.

In processes of their own: this one may have called the kernels already.
"""
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

from graph_util import next_domain

REPO = Path(__file__).resolve().parents[2]

KERNELS = textwrap.dedent("""
    from eha_ftc_ros.core import estimator as E, plant as P
    KERNELS = {"correct": E._correct_kernel, "predict": E._predict_kernel, "gate": E._gate_rel_kernel,
               "plant": P.rk4_step}
    def compiled():
        return {k: len(f.signatures) for k, f in KERNELS.items()}
""")

CORE = KERNELS + textwrap.dedent("""
    import json
    from eha_ftc_ros.core import simulate as S
    setup = S.load_setup(S.Scenario.from_yaml(sys_argv_scenario))
    before = compiled()
    S.warm_up(setup)
    print(json.dumps({"before": before, "after": compiled(), "duration_s": setup.scenario.duration_s,
                      "faults": len(setup.scenario.faults)}))
""")

NODES = KERNELS + textwrap.dedent("""
    import json
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter
    from eha_ftc_ros.nodes.estimator_node import EstimatorNode
    from eha_ftc_ros.nodes.plant_node import PlantNode
    out = {}
    for mode in ("lockstep", "realtime"):
        ctx = Context()
        rclpy.init(context=ctx)
        ps = [Parameter("scenario", value=sys_argv_scenario), Parameter("mode", value=mode)]
        est = EstimatorNode(context=ctx, parameter_overrides=ps)
        out[mode + " estimator"] = compiled()
        plant = PlantNode(context=ctx, parameter_overrides=ps)   # no spin: only construction
        out[mode + " plant"] = compiled()
        est.destroy_node(), plant.destroy_node()
        rclpy.try_shutdown(context=ctx)
    print(json.dumps(out))
""")


def _run(code):
    scenario = str(REPO / "config" / "scenarios" / "paper.yaml")
    env = dict(os.environ, PYTHONPATH=str(REPO), ROS_DOMAIN_ID=str(next_domain()))
    r = subprocess.run([sys.executable, "-c", f"sys_argv_scenario = {scenario!r}\n" + code], env=env,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_warm_up_compiles_every_kernel_and_leaves_the_setup_alone():
    res = _run(CORE)
    assert set(res["before"].values()) == {0}, res      # lazily compiled: nothing before the first call
    assert all(v >= 1 for v in res["after"].values()), res
    assert res["duration_s"] == 25.0 and res["faults"] > 0, res   # the caller's scenario unchanged


def test_realtime_plant_and_estimator_warm_up_when_built():
    """Realtime: every kernel is compiled once the estimator (its three) and then the plant
    (rk4_step) are built, before any sample.  Lockstep waits for its inputs anyway: no warm-up."""
    res = _run(NODES)
    assert set(res["lockstep estimator"].values()) == {0} and set(res["lockstep plant"].values()) == {0}, res
    assert all(v >= 1 for v in res["realtime estimator"].values()), res
