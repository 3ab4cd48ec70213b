"""estimator: faulted readings -> core.estimator.UIO.correct + ResidualGate; command -> UIO.predict.

Publishes /eha/estimate/alpha first (the controller waits for it), then the state estimate,
the fault estimates, the residual and, every diagnostics_period_samples, /diagnostics.
"""
from __future__ import annotations

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from sensor_msgs.msg import FluidPressure, JointState

from ..core.estimator import UIO, ResidualGate
from ..core.faults import SENSOR_NAMES
from . import common as c


class EstimatorNode(Node):
    def __init__(self, **kw):
        super().__init__("estimator", **kw)
        self.p = c.declare_common(self)
        s = self.setup = c.load(self.p)
        est = s.design.est
        self.measured = tuple(est.measured_outputs)
        self.faulty = tuple(est.faulty_sensors)
        self.gate_idx = [self.measured.index(x) for x in self.faulty]
        self.st = c.Stamper(s.plant_cfg.sample_period_s)
        self.n = c.n_samples(s)
        self.uio = UIO(s.design, s.gains["K"])
        self.gate = ResidualGate(s.gate_params, self.st.T)
        self.lockstep = self.p["mode"] == "lockstep"
        self.done = False
        self.logged = False
        self.k = 0                 # next sample to correct (lockstep)
        self.corrected = -1        # last corrected sample awaiting predict (-1: none)
        self.last_u = 0.0
        self.meas = {}
        self.cmds = {}
        self.last = (np.zeros(4), np.zeros(len(self.faulty)), np.zeros(len(self.measured)), np.zeros(len(self.faulty)))
        p, q = len(self.measured), len(self.faulty)
        if self.lockstep:
            self.L = {"xhat": np.zeros((self.n, 4)), "fhat": np.zeros((self.n, q)),
                      "residual": np.zeros((self.n, p)), "alpha": np.zeros((self.n, q))}

        P = self.create_publisher
        self.pub_alpha = P(JointState, "/eha/estimate/alpha", c.QOS)
        self.pub_js = P(JointState, "/eha/estimate/joint_state", c.QOS)
        self.pub_press = [P(FluidPressure, "/eha/estimate/head_pressure", c.QOS),
                          P(FluidPressure, "/eha/estimate/rod_pressure", c.QOS)]
        self.pub_fault = [P(FluidPressure, f"/eha/estimate/fault/{x}", c.QOS) for x in self.faulty]
        self.pub_res = P(JointState, "/eha/estimate/residual", c.QOS)
        self.pub_diag = P(DiagnosticArray, "/diagnostics", c.DIAG_QOS)
        self.subs = []
        for j, name in enumerate(self.measured):
            if name == "position":
                cb = (lambda m, j=j: self.on_meas(m, j, m.position[0]))
                self.subs.append(self.create_subscription(JointState, "/eha/sensors/position", cb, c.QOS))
            else:
                cb = (lambda m, j=j: self.on_meas(m, j, m.fluid_pressure))
                self.subs.append(self.create_subscription(FluidPressure, f"/eha/sensors/{name}", cb, c.QOS))
        self.sub_cmd = self.create_subscription(JointState, "/eha/pump/command", self.on_command, c.QOS)
        self.m_alpha = JointState(name=list(self.faulty))
        self.m_js = JointState(name=["piston"])
        self.m_res = JointState(name=list(self.measured))
        self.m_press = [FluidPressure(), FluidPressure()]
        self.m_fault = [FluidPressure() for _ in self.faulty]
        for m in [self.m_alpha, self.m_js, self.m_res] + self.m_press + self.m_fault:
            m.header.frame_id = c.FRAME_ID

    def on_meas(self, msg, j, value):
        k = self.st.k_of(msg.header.stamp)
        b = self.meas.get(k)
        if b is None:
            b = self.meas[k] = [None] * len(self.measured) + [0]
        b[j] = value
        b[-1] += 1
        if b[-1] == len(self.measured):
            self.advance(k)

    def on_command(self, msg):
        k = self.st.k_of(msg.header.stamp)
        self.cmds[k] = msg.velocity[0]
        self.advance(k)

    def advance(self, k_new):
        if self.lockstep:
            while True:
                if self.corrected < 0:
                    b = self.meas.get(self.k)
                    if b is None or b[-1] < len(self.measured):
                        return
                    del self.meas[self.k]
                    self.correct(self.k, b)
                elif self.corrected in self.cmds:
                    self.uio.predict(self.cmds.pop(self.corrected))
                    self.corrected = -1
                    self.k += 1
                    if self.k >= self.n:
                        self.finish()
                        self.done = self.p["exit_at_end"]
                        return
                else:
                    return
        # realtime: newest complete measurement wins; a missing command is replaced by the last one
        if self.corrected >= 0 and self.corrected in self.cmds:
            self.last_u = self.cmds[self.corrected]
            self.uio.predict(self.last_u)
            self.corrected = -1
        b = self.meas.get(k_new)
        if b is not None and b[-1] == len(self.measured) and k_new >= self.k:
            if self.corrected >= 0:
                self.uio.predict(self.last_u)
            self.correct(k_new, b)
            self.k = k_new + 1
            self.meas = {i: v for i, v in self.meas.items() if i > k_new}
            self.cmds = {i: v for i, v in self.cmds.items() if i >= k_new}

    def correct(self, k, b):
        xhat, fhat, r = self.uio.correct(b[:-1])
        alpha = self.gate.step(r[self.gate_idx])
        self.corrected = k
        st = self.st
        m = self.m_alpha
        st.set(m.header, k)
        m.position = alpha.tolist()
        m.effort = fhat.tolist()
        self.pub_alpha.publish(m)
        if self.pub_js.get_subscription_count():
            m = self.m_js
            st.set(m.header, k)
            m.position, m.velocity = [float(xhat[0])], [float(xhat[1])]
            self.pub_js.publish(m)
        for i in (0, 1):
            if self.pub_press[i].get_subscription_count():
                m = self.m_press[i]
                st.set(m.header, k)
                m.fluid_pressure = float(xhat[2 + i])
                self.pub_press[i].publish(m)
        for j, pub in enumerate(self.pub_fault):
            if pub.get_subscription_count():
                m = self.m_fault[j]
                st.set(m.header, k)
                m.fluid_pressure = float(fhat[j])
                pub.publish(m)
        if self.pub_res.get_subscription_count():
            m = self.m_res
            st.set(m.header, k)
            m.effort = r.tolist()
            self.pub_res.publish(m)
        if self.lockstep and k < self.n:
            L = self.L
            L["xhat"][k], L["fhat"][k], L["residual"][k], L["alpha"][k] = xhat, fhat, r, alpha
        self.last = (xhat, fhat, r, alpha)
        if k % self.p["diagnostics_period_samples"] == 0:
            self.publish_diag(k)

    def publish_diag(self, k):
        xhat, fhat, r, alpha = self.last
        det = self.gate.detected
        sens = [s for s, d in zip(self.faulty, det) if d]
        d = DiagnosticArray()
        self.st.set(d.header, k)
        vals = {"fault_detected": bool(sens), "sensor": ",".join(sens)}
        for j, s in enumerate(self.faulty):
            vals[f"fault_estimate_{s}"] = float(fhat[j])
            vals[f"alpha_{s}"] = float(alpha[j])
        for j, s in enumerate(self.measured):
            vals[f"residual_{s}"] = float(r[j])
        msg = (f"fault detected on {', '.join(sens)}: " + ", ".join(
            f"{s} {float(fhat[j]):.1f}, alpha {float(alpha[j]):.2f}" for j, s in enumerate(self.faulty) if det[j])) \
            if sens else "no fault detected"
        d.status = [c.status("eha/estimator", DiagnosticStatus.WARN if sens else DiagnosticStatus.OK, msg, vals)]
        self.pub_diag.publish(d)

    def finish(self):
        if self.lockstep and not self.logged and self.p["log_path"]:
            self.logged = True
            c.save_npz(self.p["log_path"], **self.L)


def main(args=None):
    return c.run_node(EstimatorNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
