"""plant: the simulated EHA (core.plant.Plant + core.sensors.SensorSuite), owner of the clock.

Lockstep: publish /clock, raw sensors and truth for sample k, wait for /eha/pump/command
stamped t_k, apply it, advance to k+1.  Realtime: a wall timer at rate_hz applies the latest
command; the watchdog zeroes the pump after watchdog_samples samples without a fresh command.
"""
from __future__ import annotations

import time

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, JointState

from ..core.plant import Plant
from ..core.sensors import SensorSuite
from . import common as c


class PlantNode(Node):
    def __init__(self, **kw):
        super().__init__("plant", **kw)
        self.p = c.declare_common(self)
        self.rate_hz = c.declare(self, "rate_hz", 1000.0, "realtime: plant step rate (Hz)",
                                 ptype=c.T.PARAMETER_DOUBLE, float_range=(1.0, 20000.0), read_only=True)
        self.watchdog_samples = c.declare(self, "watchdog_samples", 5,
                                          "realtime: samples without a fresh command before the pump is stopped",
                                          ptype=c.T.PARAMETER_INTEGER, int_range=(1, 100000))
        self.wait_topics = c.declare(self, "wait_for_subscribers", [""],
                                     "lockstep: extra 'topic:count' subscriber counts to wait for before sample 0",
                                     ptype=c.T.PARAMETER_STRING_ARRAY, read_only=True)
        s = self.setup = c.load(self.p)
        sc = s.scenario
        self.st = c.Stamper(s.plant_cfg.sample_period_s)
        self.plant = Plant(s.true_plant, self.st.T, x0=c.initial_state(s))
        self.sensors = SensorSuite.from_dict(sc.sensor_noise)
        self.n = c.n_samples(s)
        self.lockstep = self.p["mode"] == "lockstep"
        self.done = False
        self.k = 0
        self.u = 0.0
        self.since_cmd = 0
        self.watchdog_tripped = False
        self.started = False
        self.logged = False
        self.L_x = np.zeros((self.n, 4)) if self.lockstep else None
        self.L_u = np.zeros(self.n) if self.lockstep else None

        P = self.create_publisher
        self.pub_clock = P(Clock, "/clock", c.CLOCK_QOS)
        self.pub_raw = [P(JointState, "/eha/sensors/raw/position", c.QOS),
                        P(FluidPressure, "/eha/sensors/raw/head_pressure", c.QOS),
                        P(FluidPressure, "/eha/sensors/raw/rod_pressure", c.QOS)]
        self.pub_truth = P(JointState, "/eha/truth/joint_state", c.QOS)
        self.pub_tp = [P(FluidPressure, "/eha/truth/head_pressure", c.QOS),
                       P(FluidPressure, "/eha/truth/rod_pressure", c.QOS)]
        self.pub_applied = P(JointState, "/eha/pump/applied", c.QOS)
        self.pub_diag = P(DiagnosticArray, "/diagnostics", c.DIAG_QOS)
        self.sub_cmd = self.create_subscription(JointState, "/eha/pump/command", self.on_command, c.QOS)

        self.m_clock = Clock()
        self.m_pos = JointState(name=["piston"])
        self.m_pos.header.frame_id = c.FRAME_ID
        self.m_press = [FluidPressure(), FluidPressure(), FluidPressure(), FluidPressure()]
        for m in self.m_press:
            m.header.frame_id = c.FRAME_ID
        self.m_truth = JointState(name=["piston"])
        self.m_truth.header.frame_id = c.FRAME_ID
        self.m_applied = JointState(name=["pump"])
        self.m_applied.header.frame_id = c.FRAME_ID
        if self.lockstep:
            self.start_timer = self.create_timer(0.02, self.try_start)
        else:
            self.started = True
            self.publish_sample(applied=0.0)
            self.timer = self.create_timer(1.0 / self.rate_hz, self.on_tick)
        self.get_logger().info(f"plant: scenario {sc.name}, mode {self.p['mode']}, T = {self.st.T} s")

    # ------------------------------------------------------------------ lockstep
    def try_start(self):
        if any(pub.get_subscription_count() < 1 for pub in self.pub_raw) or self.sub_cmd.get_publisher_count() < 1:
            return
        for item in self.wait_topics:
            if item:
                topic, _, cnt = item.rpartition(":")
                if self.count_subscribers(topic) < int(cnt):
                    return
        self.start_timer.cancel()
        self.started = True
        self.t_start = time.monotonic()
        self.publish_sample()

    def on_command(self, msg):
        if not self.started:
            return
        k = self.st.k_of(msg.header.stamp)
        u = msg.velocity[0]
        if not self.lockstep:
            self.u = u
            self.since_cmd = 0
            return
        if k != self.k or self.done:
            return
        self.L_u[k] = u
        self.u = u
        if k < self.n - 1:
            self.plant.step(u)
            self.k = k + 1
            self.publish_sample()
        else:
            self.finish()
            self.done = self.p["exit_at_end"]

    # ------------------------------------------------------------------ realtime
    def on_tick(self):
        self.since_cmd += 1
        stale = self.since_cmd > self.watchdog_samples
        if stale != self.watchdog_tripped:
            self.watchdog_tripped = stale
            if stale:
                self.get_logger().error(f"watchdog: no pump command for {self.since_cmd} samples, pump stopped")
            else:
                self.get_logger().info("watchdog: pump commands resumed")
            self.publish_diag()
        u = 0.0 if stale else self.u
        self.plant.step(u)
        self.k += 1
        self.publish_sample(applied=u)

    # ------------------------------------------------------------------ output
    def publish_sample(self, applied=None):
        k = self.k
        x = self.plant.x
        h = self.sensors.measure(x[0], x[2], x[3])
        if self.lockstep:
            self.L_x[k] = x
        st = self.st
        st.set_time(self.m_clock.clock, k)
        self.pub_clock.publish(self.m_clock)
        m = self.m_pos
        st.set(m.header, k)
        m.position = [h[0]]
        self.pub_raw[0].publish(m)
        for i in (1, 2):
            mp = self.m_press[i - 1]
            st.set(mp.header, k)
            mp.fluid_pressure = h[i]
            self.pub_raw[i].publish(mp)
        if self.pub_truth.get_subscription_count():
            t = self.m_truth
            st.set(t.header, k)
            t.position, t.velocity, t.effort = [x[0]], [x[1]], [self.plant.load_force_n()]
            self.pub_truth.publish(t)
        for i in (0, 1):
            if self.pub_tp[i].get_subscription_count():
                mp = self.m_press[2 + i]
                st.set(mp.header, k)
                mp.fluid_pressure = float(x[2 + i])
                self.pub_tp[i].publish(mp)
        if applied is not None and self.pub_applied.get_subscription_count():
            st.set(self.m_applied.header, k)
            self.m_applied.velocity = [applied]
            self.pub_applied.publish(self.m_applied)
        if k % self.p["diagnostics_period_samples"] == 0:
            self.publish_diag()

    def publish_diag(self):
        d = DiagnosticArray()
        self.st.set(d.header, self.k)
        if self.watchdog_tripped:
            lvl, msg = DiagnosticStatus.ERROR, "watchdog: no fresh pump command, pump stopped"
        else:
            lvl, msg = DiagnosticStatus.OK, "running"
        d.status = [c.status("eha/plant", lvl, msg, {
            "mode": self.p["mode"], "sample": self.k, "t_s": self.k * self.st.T,
            "pump_command_rad_s": 0.0 if self.watchdog_tripped else self.u,
            "watchdog": "tripped" if self.watchdog_tripped else "ok",
            "samples_since_command": self.since_cmd})]
        self.pub_diag.publish(d)

    def finish(self):
        if self.lockstep and not self.logged:
            self.logged = True
            wall = time.monotonic() - self.t_start if self.started else float("nan")
            self.get_logger().info(f"{self.k + 1} samples in {wall:.3f} s: {(self.k + 1) / wall:.0f} steps/s")
            c.save_npz(self.p["log_path"], t=np.arange(self.n) * self.st.T, x=self.L_x, u_applied=self.L_u,
                       samples=np.array(self.k + 1), wall_s=np.array(wall))


def main(args=None):
    return c.run_node(PlantNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
