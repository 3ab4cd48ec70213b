"""controller: faulted readings + /eha/estimate/alpha (fault estimate, alpha) -> core.controller.Controller
-> /eha/pump/command and /eha/reference, both stamped with the sample time they belong to."""
from __future__ import annotations

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from sensor_msgs.msg import FluidPressure, JointState

from ..core.controller import Controller, ControllerParams
from . import common as c


class ControllerNode(Node):
    def __init__(self, **kw):
        super().__init__("controller", **kw)
        self.p = c.declare_common(self)
        self.ftc = c.declare(self, "ftc_enabled", True, "subtract alpha x fault estimate from the faulty sensors",
                             ptype=c.T.PARAMETER_BOOL, read_only=True)
        s = self.setup = c.load(self.p)
        self.st = c.Stamper(s.plant_cfg.sample_period_s)
        self.n = c.n_samples(s)
        est = s.design.est
        self.ctrl = Controller(s.plant_cfg.plant, ControllerParams(**{**s.ctrl_params.__dict__, "ftc_enabled": self.ftc}),
                               s.scenario.reference, self.st.T, est.faulty_sensors)
        self.lockstep = self.p["mode"] == "lockstep"
        self.done = False
        self.logged = False
        self.k = 0
        self.buf = {}
        self.last_u = 0.0
        if self.lockstep:
            self.L_xr = np.zeros(self.n)
            self.L_u = np.zeros(self.n)
        P = self.create_publisher
        self.pub_cmd = P(JointState, "/eha/pump/command", c.QOS)
        self.pub_ref = P(JointState, "/eha/reference", c.QOS)
        self.pub_diag = P(DiagnosticArray, "/diagnostics", c.DIAG_QOS)
        S = self.create_subscription
        self.subs = [S(JointState, "/eha/sensors/position", lambda m: self.on_in(m, 0, m.position[0]), c.QOS),
                     S(FluidPressure, "/eha/sensors/head_pressure", lambda m: self.on_in(m, 1, m.fluid_pressure), c.QOS),
                     S(FluidPressure, "/eha/sensors/rod_pressure", lambda m: self.on_in(m, 2, m.fluid_pressure), c.QOS),
                     S(JointState, "/eha/estimate/alpha", lambda m: self.on_in(m, 3, (m.effort, m.position)), c.QOS)]
        self.m_cmd = JointState(name=["pump"])
        self.m_ref = JointState(name=["piston"])
        for m in (self.m_cmd, self.m_ref):
            m.header.frame_id = c.FRAME_ID

    def on_in(self, msg, i, value):
        k = self.st.k_of(msg.header.stamp)
        if k < self.k:
            return
        b = self.buf.get(k)
        if b is None:
            b = self.buf[k] = [None, None, None, None, 0]
        b[i] = value
        b[4] += 1
        if b[4] < 4:
            return
        if self.lockstep:
            while self.k in self.buf and self.buf[self.k][4] == 4:
                self.step(self.k, self.buf.pop(self.k))
        else:
            self.buf = {j: v for j, v in self.buf.items() if j > k}
            self.step(k, b)

    def step(self, k, b):
        t = k * self.st.T
        fhat, alpha = b[3]
        u = self.ctrl.step(t, (b[0], b[1], b[2]), fhat, alpha)
        self.last_u = u
        st = self.st
        m = self.m_cmd
        st.set(m.header, k)
        m.velocity = [u]
        self.pub_cmd.publish(m)
        last = self.ctrl.last
        if self.pub_ref.get_subscription_count():
            m = self.m_ref
            st.set(m.header, k)
            m.position, m.velocity = [last["x_ref_m"]], [last["v_ref_m_s"]]
            self.pub_ref.publish(m)
        if self.lockstep and k < self.n:
            self.L_xr[k] = last["x_ref_m"]
            self.L_u[k] = u
        self.k = k + 1
        if k % self.p["diagnostics_period_samples"] == 0:
            d = DiagnosticArray()
            st.set(d.header, k)
            d.status = [c.status("eha/controller", DiagnosticStatus.OK, f"{self.ctrl.params.mode} control, "
                                 f"FTC {'on' if self.ftc else 'off'}", {
                                     "mode": self.ctrl.params.mode, "ftc_enabled": self.ftc, "pump_command_rad_s": u,
                                     "x_ref_m": last["x_ref_m"], "force_ref_n": last["force_ref_n"],
                                     "force_meas_n": last["force_meas_n"]})]
            self.pub_diag.publish(d)
        if self.lockstep and k >= self.n - 1:
            self.finish()
            self.done = self.p["exit_at_end"]

    def finish(self):
        if self.lockstep and not self.logged and self.p["log_path"]:
            self.logged = True
            c.save_npz(self.p["log_path"], x_ref=self.L_xr, u=self.L_u)


def main(args=None):
    return c.run_node(ControllerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
