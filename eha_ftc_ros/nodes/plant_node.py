"""plant: the simulated EHA (core.plant.Plant + core.sensors.SensorSuite), owner of the clock.

Lockstep: publish the raw readings (+ /clock, truth) of sample k, wait for /eha/pump/command
stamped t_k, apply it, advance to k+1.  Realtime: a wall timer at rate_hz; each tick applies the
command stamped for the sample published last (else the newest one held; 0 after
watchdog_samples samples without a fresh command), advances, publishes /eha/pump/applied of
that interval and the next sample.
"""
from __future__ import annotations

import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Vector3Stamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, JointState

from ..core.joiner import SampleJoiner
from ..core.params import ConfigError
from ..core.plant import Plant
from ..core.sensors import SensorSuite
from ..core.simulate import initial_state, warm_up
from ..core.timing import RateMonitor
from ..core.watchdog import Watchdog
from ..interfaces import cdr
from ..interfaces import topics as TP
from . import params as c
from . import runtime
from . import wire as W
from .guard import BadInput, Guard, status

MAX_STATS = 600_000  # realtime timing samples kept for log_path (10 min at 1 kHz)
SIM_TIME_REFUSED = ("use_sim_time: the plant is the source of /clock and cannot run on it (its timers "
                    "would wait for the clock it publishes: the loop froze); set use_sim_time on the other nodes only")


class PlantNode(Node):
    def __init__(self, bus=None, **kw):
        self.bus = bus  # nodes.bus.LocalBus when hosted in a graph process with intra-process delivery
        super().__init__("plant", **kw)
        self.p = c.declare_common(self)
        if self.get_parameter("use_sim_time").value:
            raise ConfigError(SIM_TIME_REFUSED)
        self.add_on_set_parameters_callback(self._refuse_sim_time)
        self.rate_hz = c.declare(self, "rate_hz", 1000.0, "realtime: plant step rate (Hz)",
                                 ptype=c.T.PARAMETER_DOUBLE, float_range=(1.0, 20000.0), read_only=True)
        self.watchdog = Watchdog(c.declare(self, "watchdog_samples", 5,
                                           "realtime: samples without a fresh command before the pump is stopped "
                                           "(dynamic)", ptype=c.T.PARAMETER_INTEGER, int_range=(1, 100000)))
        self.wait_topics = c.subscriber_counts(c.declare(
            self, "wait_for_subscribers", [""], "lockstep: extra 'topic:count' subscriber counts to wait for before sample 0",
            ptype=c.T.PARAMETER_STRING_ARRAY, read_only=True))
        for topic, _ in self.wait_topics:
            try:
                self.resolve_topic_name(topic)
            except Exception as exc:  # noqa: BLE001 - RCLError: it raised in the start timer instead
                raise ValueError(f"parameter wait_for_subscribers: {topic!r} is not a topic name "
                                 f"({' '.join(str(exc).split())[:160]})") from None
        s = self.setup = c.declare_plant_params(self, c.load(self.p), true_plant=True)
        self.st = W.Stamper(s.plant_cfg.sample_period_s)
        self.plant = Plant(s.true_plant, self.st.T, x0=initial_state(s))
        self.sensors = SensorSuite.from_dict(s.scenario.sensor_noise)
        self.n = c.n_samples(s)
        self.lockstep = self.p["mode"] == "lockstep"
        if not self.lockstep:
            warm_up(s)  # numba compiles at first call: not in the loop's first samples
        self.guard = Guard(self, self.publish_diag)
        self.done = self.started = self.logged = False
        self.k = 0
        self.u = 0.0                  # newest valid command
        self.k_u = -1                 # its sample
        self.cmds = SampleJoiner(["u"], lockstep=self.lockstep, max_ahead=10 ** 12)  # ahead: checked against self.k
        c.on_dynamic(self, {"watchdog_samples": self.watchdog.set_limit})
        self.closed = self.lockstep   # realtime: the plant holds sample 0 until the first command arrives
        self.resends = 0              # realtime: ticks that re-sent the held sample 0
        self.L_x = np.zeros((self.n, 4)) if self.lockstep else None
        self.L_u = np.zeros(self.n) if self.lockstep else None
        self.S = {"k": [], "t_pub_ns": [], "t_cmd_ns": [], "applied": [], "fresh": []}
        self.t_pub = self.t_cmd = 0
        self.clock_on = True

        P, q = W.senders(self), W.data_qos(self.p["mode"])
        self.pub_all = W.Vec3Out(P(Vector3Stamped, TP.RAW_ALL, W.stream_qos(self.p["mode"])), self.st)
        self.pub_clock = P(Clock, TP.CLOCK, W.CLOCK_QOS)
        st, pist = self.st, ("piston",)
        self.od = W.OnDemand([W.JointOut(P(JointState, TP.RAW["position"], q), st, pist, position=1),
                              W.FluidOut(P(FluidPressure, TP.RAW["head_pressure"], q), st),
                              W.FluidOut(P(FluidPressure, TP.RAW["rod_pressure"], q), st),
                              W.JointOut(P(JointState, TP.TRUTH_JOINT, q), st, pist, 1, 1, 1),
                              W.FluidOut(P(FluidPressure, TP.TRUTH_PRESSURE["head_pressure"], q), st),
                              W.FluidOut(P(FluidPressure, TP.TRUTH_PRESSURE["rod_pressure"], q), st)]
                             # realtime only (lockstep applies exactly the command it took): no empty topic
                             + ([] if self.lockstep else [W.PumpOut(P(JointState, TP.PUMP_APPLIED, W.RT_STREAM_QOS), st)]))
        self.pub_diag = self.create_publisher(DiagnosticArray, TP.DIAGNOSTICS, W.DIAG_QOS)
        self.sub_cmd = W.pump_subscription(self, self.guard, self.st, TP.PUMP_COMMAND, self.on_command,
                                            W.command_qos(self.p["mode"]))
        if self.lockstep:
            self.start_timer = self.create_timer(0.02, self.try_start)
        else:
            self.started = True
            self.rate = RateMonitor(self.rate_hz)
            self.publish_sample()
            self.timer = self.create_timer(1.0 / self.rate_hz, self.on_tick)
        self.get_logger().info(f"plant: scenario {s.scenario.name}, mode {self.p['mode']}, T = {self.st.T} s")

    def _refuse_sim_time(self, params):
        bad = any(p.name == "use_sim_time" and p.value is True for p in params)
        return SetParametersResult(successful=not bad, reason=SIM_TIME_REFUSED if bad else "")

    # ------------------------------------------------------------------ lockstep
    def try_start(self):
        raw = self.pub_all.pub.get_subscription_count() > 0 or all(p.pub.get_subscription_count() for p in self.od.pubs[:3])
        if not raw or self.sub_cmd.get_publisher_count() < 1:
            return
        for topic, cnt in self.wait_topics:
            if self.count_subscribers(topic) < cnt:
                return
        self.start_timer.cancel()
        self.started = True
        self.t_start = time.monotonic()
        self.publish_sample()

    def on_command(self, k, u):
        if k > self.k:  # the plant's now: no command can be for a sample not yet published
            raise BadInput(f"command stamped for sample {k}, ahead of the plant's sample {self.k}")
        if not self.started:
            return
        for k, v in self.cmds.put("u", k, u):
            self.apply(k, v["u"])

    def apply(self, k, u):
        if not self.lockstep:
            self.closed = True
            self.watchdog.feed()
            if k == self.k and self.t_cmd == 0:
                self.t_cmd = time.perf_counter_ns()
            self.u, self.k_u = u, k
            return
        if self.done:
            return
        self.L_u[k] = self.u = u
        if k < self.n - 1:
            self.plant.step(u)
            self.k = k + 1
            self.publish_sample()
        else:
            self.finish()
            self.done = self.p["exit_at_end"]

    # ------------------------------------------------------------------ realtime
    def on_tick(self):
        if self.rate.tick(time.monotonic()):  # the loop fell below rate_hz (simulated time slows) or is back
            r = self.rate
            if r.behind:
                self.get_logger().warning(f"realtime: {r.achieved_hz:.0f} ticks/s over the last {r.window_s:g} s, "
                                          f"below rate_hz {self.rate_hz:g}: the simulated time falls behind the "
                                          f"wall clock ({r.missed} ticks missed so far; the machine is too busy)")
            else:
                self.get_logger().info(f"realtime: back on rate ({r.achieved_hz:.0f} ticks/s)")
            self.publish_diag()
        if not self.closed:  # re-send sample 0 (late joiners) until the loop is closed
            self.resends += 1
            self.publish_sample(resend=True)
            return
        if self.watchdog.tick():
            if self.watchdog.tripped:
                self.get_logger().error(f"watchdog: no pump command for {self.watchdog.since} samples, pump stopped")
            else:
                self.get_logger().info("watchdog: pump commands resumed")
            self.publish_diag()
        k, stale = self.k, self.watchdog.tripped
        u = 0.0 if stale else self.u
        fresh = self.k_u == k and not stale
        if len(self.S["k"]) < MAX_STATS:
            S = self.S
            S["k"].append(k), S["t_pub_ns"].append(self.t_pub), S["t_cmd_ns"].append(self.t_cmd)
            S["applied"].append(u), S["fresh"].append(fresh)
        x_prev = self.plant.x.copy()
        self.plant.step(u)
        if not np.isfinite(self.plant.x.sum()):  # never publish a non-finite state: keep the last valid one
            self.plant.x[:] = x_prev
            self.guard.bad("plant", f"non-finite state after applying {u!r} rad/s at sample {k}; state held")
        self.k = k + 1
        self.t_cmd = 0
        self.publish_sample()  # the critical message first, then the applied command of [t_k, t_k+1)
        if self.od.on[6]:
            self.od.pubs[6].publish(k, u)

    # ------------------------------------------------------------------ output
    def publish_sample(self, resend=False):
        """Publish sample k; ``resend``: the held sample 0 again (its diagnostics then come every
        diagnostics_period_samples re-sends, not at each one: k stays 0)."""
        k, st = self.k, self.st
        x = self.plant.x
        h = self.sensors.measure(x[0], x[2], x[3])
        self.t_pub = time.perf_counter_ns()
        self.pub_all.publish(k, h)
        if self.lockstep or self.clock_on:  # realtime: only while /clock has subscribers
            self.pub_clock.publish(cdr.encode_clock(k * st.T_ns))
        if self.lockstep:
            self.L_x[k] = x
        if self.od.due(k):
            self.od.refresh()
            self.clock_on = self.pub_clock.get_subscription_count() > 0
        on, pubs = self.od.on, self.od.pubs
        if on[0]:
            pubs[0].publish(k, position=(h[0],))
        for i, v in ((1, h[1]), (2, h[2]), (4, x[2]), (5, x[3])):
            if on[i]:
                pubs[i].publish(k, v)
        if on[3]:
            pubs[3].publish(k, (x[0],), (x[1],), (self.plant.load_force_n(),))
        if (self.resends if resend else k) % self.p["diagnostics_period_samples"] == 0:
            W.periodic_diag(self, self.publish_diag)

    def publish_diag(self):
        d = DiagnosticArray()
        self.st.set(d.header, self.k)
        if self.watchdog.tripped:
            lvl, msg = DiagnosticStatus.ERROR, "watchdog: no fresh pump command, pump stopped"
        elif not self.closed:
            lvl, msg = DiagnosticStatus.OK, "waiting for the first pump command (holding sample 0)"
        elif self.plant.contact:
            lvl, msg = DiagnosticStatus.WARN, f"running, piston at the {'+' if self.plant.contact > 0 else '-'} end stop"
        else:
            lvl, msg = DiagnosticStatus.OK, "running"
        vals = {"mode": self.p["mode"], "sample": self.k, "t_s": round(self.k * self.st.T, 9),
                "pump_command_rad_s": 0.0 if self.watchdog.tripped else self.u,
                "watchdog": "tripped" if self.watchdog.tripped else "ok", "samples_since_command": self.watchdog.since,
                "end_stop": self.plant.contact}
        rate = getattr(self, "rate", None)
        if rate is not None:  # realtime
            vals.update(rate_hz=self.rate_hz, achieved_rate_hz=round(rate.achieved_hz, 1), missed_ticks=rate.missed)
            if rate.behind and lvl < DiagnosticStatus.WARN:
                lvl, msg = DiagnosticStatus.WARN, f"{msg}; below rate_hz: {rate.achieved_hz:.0f} ticks/s"
        lvl, msg, vals = self.guard.status(lvl, msg, vals)
        d.status = [status("eha/plant", lvl, msg, vals, namespace=self.get_namespace())]
        self.pub_diag.publish(d)

    def finish(self):
        if self.logged:
            return
        self.logged = True
        if not self.lockstep:  # realtime timing of each tick, for benchmarks/graph_speed.py
            runtime.save_npz(self.p["log_path"], **{k: np.array(v) for k, v in self.S.items()})
            return
        wall = time.monotonic() - self.t_start if self.started else float("nan")
        if not self.started:  # no rate to report (it would be nan)
            self.get_logger().info("no sample was completed: the loop never started (its readers or "
                                   "wait_for_subscribers were never all matched)")
        elif self.k == 0:
            self.get_logger().info(f"no sample was completed in {wall:.3f} s (sample 0 was published, "
                                   "its command never came)")
        else:
            self.get_logger().info(f"{self.k + 1} samples in {wall:.3f} s: {(self.k + 1) / wall:.0f} steps/s")
        runtime.save_npz(self.p["log_path"], t=np.arange(self.n) * self.st.T, x=self.L_x, u_applied=self.L_u,
                   samples=np.array(self.k + 1), wall_s=np.array(wall))


def main(args=None):
    return runtime.run_node(PlantNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
