"""Helpers of the node tests: temp scenarios, an isolated rclpy context, the in-process graph."""
from __future__ import annotations

import collections
import os
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

REPO = Path(__file__).resolve().parents[2]
SCEN = REPO / "config" / "scenarios"
#: the domains this test process holds (domains.claim_domain); the oldest is given back when more
#: than this many are held: the tests of one process run one after another
_HELD = collections.deque()
KEEP_CLAIMS = 16


def next_domain() -> int:
    """A ROS_DOMAIN_ID no other eha_ftc_ros process on this machine holds (another test session,
    a run_scenario): claimed for this process, in 1-101 (the range of domains.claim_domain's
    random pick: above 101 Fast DDS ports can fall into Linux's ephemeral port range), never the
    environment's ROS_DOMAIN_ID. A child started on it (run_scenario --domain-id D) may use it."""
    from eha_ftc_ros.cli.domains import claim_domain
    claim = claim_domain()
    _HELD.append(claim)
    while len(_HELD) > KEEP_CLAIMS:
        _HELD.popleft().release()
    return claim.id


def temp_scenario(tmp: Path, base="paper.yaml", duration_s=2.0, **over) -> Path:
    doc = yaml.safe_load((SCEN / base).read_text())
    doc["duration_s"] = duration_s
    doc.update(over)
    if "windows_s" not in over:
        doc["windows_s"] = [[0.0, duration_s]]
    p = Path(tmp) / f"scenario_{doc.get('name', 'x')}_{duration_s}.yaml"
    p.write_text(yaml.safe_dump(doc))
    return p


class Graph:
    """The four nodes in one process on one executor (own context and domain)."""

    def __init__(self, scenario, ftc=True, extra_params=None, domain=None, extra_nodes=()):
        import rclpy
        from rclpy.context import Context
        from rclpy.parameter import Parameter

        from eha_ftc_ros.nodes import common as c
        from eha_ftc_ros.nodes.controller_node import ControllerNode
        from eha_ftc_ros.nodes.estimator_node import EstimatorNode
        from eha_ftc_ros.nodes.fault_injector_node import FaultInjectorNode
        from eha_ftc_ros.nodes.plant_node import PlantNode

        os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="roslog_nodes_"))
        self.domain = next_domain() if domain is None else domain
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=self.domain)
        base = [Parameter("scenario", value=str(scenario))]
        extra = extra_params or {}
        mk = lambda name, more=(): base + [Parameter(k, value=v) for k, v in {**extra.get(name, {}), **dict(more)}.items()]  # noqa: E731
        self.ex = c.make_executor(self.ctx)
        self.nodes = {}
        self.nodes["estimator"] = EstimatorNode(context=self.ctx, parameter_overrides=mk("estimator"))
        self.nodes["controller"] = ControllerNode(context=self.ctx,
                                                  parameter_overrides=mk("controller", {"ftc_enabled": ftc}))
        self.nodes["fault_injector"] = FaultInjectorNode(context=self.ctx, parameter_overrides=mk("fault_injector"))
        self.extra = [f(self.ctx) for f in extra_nodes]
        self.nodes["plant"] = PlantNode(context=self.ctx, parameter_overrides=mk("plant"))
        for n in list(self.nodes.values()) + [getattr(e, "node", e) for e in self.extra]:
            self.ex.add_node(n)

    def spin_until(self, cond, timeout=60.0):
        t_end = time.monotonic() + timeout
        while not cond():
            if time.monotonic() > t_end:
                raise TimeoutError("graph did not finish in time")
            self.ex.spin_once(timeout_sec=0.1)

    def done(self):
        return all(n.done for n in self.nodes.values())

    def close(self):
        import rclpy
        for n in list(self.nodes.values()) + [getattr(e, "node", e) for e in self.extra]:
            self.ex.remove_node(n)
            n.destroy_node()
        self.ex.shutdown()
        rclpy.try_shutdown(context=self.ctx)


class Collector:
    """Subscribes to topics (same QoS as the graph) and keeps (k, values) per topic."""

    def __init__(self, ctx, topics, name="collector"):
        from rclpy.node import Node
        from eha_ftc_ros.nodes import common as c
        from eha_ftc_ros.core.params import read_ros_params  # noqa: F401
        self.node = Node(name, context=ctx)
        self.data = {t: [] for t, _, _ in topics}
        self.st = None
        self.subs = []
        for topic, typ, get in topics:
            self.subs.append(self.node.create_subscription(
                typ, topic, lambda m, topic=topic, get=get: self.data[topic].append(
                    ((m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec), get(m))), c.QOS))

    def array(self, topic):
        d = sorted(self.data[topic])
        return np.array([s for s, _ in d], dtype=np.int64), np.array([v for _, v in d], dtype=float)
