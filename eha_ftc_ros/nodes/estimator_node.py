"""estimator: faulted readings -> core.estimator.UIO.correct + ResidualGate; command -> UIO.predict.

Publishes /eha/estimate/alpha first (the controller waits for it in lockstep), then the on-demand
estimates and, every diagnostics_period_samples, /diagnostics.  Realtime: predicts with
/eha/pump/applied (the command the plant really applied; the last one when it is missing).
"""
from __future__ import annotations

import numpy as np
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
        gains = c.declare_gains(self)  # from --params-file config/uio_gains.yaml, else config_dir's file
        s = self.setup = c.declare_plant_params(self, c.load(self.p, gains), true_plant=False, estimator=True)
        self.get_logger().info("gains: " + ("--params-file (hash %s...)" % gains["certificate"]["config_hash"][:12]
                                           if gains else "scenario's gains file in config_dir"))
        est = s.design.est
        self.measured, self.faulty = tuple(est.measured_outputs), tuple(est.faulty_sensors)
        self.idx = [SENSOR_NAMES.index(x) for x in self.measured]
        self.gate_idx = [self.measured.index(x) for x in self.faulty]
        self.st = c.Stamper(s.plant_cfg.sample_period_s)
        self.n = c.n_samples(s)
        self.uio = UIO(s.design, s.gains["K"])
        self.gate = ResidualGate(s.gate_params, self.st.T)
        self.lockstep = self.p["mode"] == "lockstep"
        self.guard = c.Guard(self, lambda: self.publish_diag(self.k))
        self.done = self.logged = False
        self.k = 0                 # next sample to correct
        self.corrected = -1        # last corrected sample awaiting predict (-1: none)
        self.last_u = 0.0
        self.meas, self.cmds = {}, {}
        p, q = len(self.measured), len(self.faulty)
        self.last = (np.zeros(4), np.zeros(q), np.zeros(p), np.zeros(q))
        if self.lockstep:
            self.L = {"xhat": np.zeros((self.n, 4)), "fhat": np.zeros((self.n, q)),
                      "residual": np.zeros((self.n, p)), "alpha": np.zeros((self.n, q))}

        P, Q = self.create_publisher, c.data_qos(self.p["mode"])
        q = len(self.faulty)
        self.pub_alpha = c.JointOut(P(JointState, "/eha/estimate/alpha", Q), self.st, self.faulty, position=q, effort=q)
        self.od = c.OnDemand([P(JointState, "/eha/estimate/joint_state", Q),
                              P(FluidPressure, "/eha/estimate/head_pressure", Q),
                              P(FluidPressure, "/eha/estimate/rod_pressure", Q),
                              P(JointState, "/eha/estimate/residual", Q)]
                             + [P(FluidPressure, f"/eha/estimate/fault/{x}", Q) for x in self.faulty])
        self.pub_diag = P(DiagnosticArray, "/diagnostics", c.DIAG_QOS)
        self.subs = [c.vec3_subscription(self, self.guard, self.st, c.SENSORS_ALL, self.on_meas, Q)]
        if self.lockstep:
            self.subs.append(c.pump_subscription(self, self.guard, self.st, "/eha/pump/command", self.on_command, Q))
        else:  # the command the plant really applied (one reader less on the command topic)
            self.subs.append(c.pump_subscription(self, self.guard, self.st, "/eha/pump/applied", self.on_applied, Q))
        self.m_od = [JointState(name=["piston"]), FluidPressure(), FluidPressure(),
                     JointState(name=list(self.measured))] + [FluidPressure() for _ in self.faulty]
        for m in self.m_od:
            m.header.frame_id = c.FRAME_ID

    def on_meas(self, k, y3):
        if k < self.k - (0 if self.lockstep else 1):
            return
        y = [y3[i] for i in self.idx]
        if self.lockstep:
            self.meas[k] = y
            self.advance()
            return
        if k == self.k - 1:  # realtime: the plant re-sent its newest sample (loop not closed yet)
            self.pub_alpha.publish(k, position=self.last_alpha[1], effort=self.last_alpha[2])
            return
        if self.corrected >= 0:  # realtime: /eha/pump/applied of the corrected sample did not come
            self.uio.predict(self.last_u)
        for _ in range(min(k - self.k, 20)):  # missed samples: keep the observer in step (newest y, last u)
            self.uio.correct(y)
            self.uio.predict(self.last_u)
        self.correct(k, y)
        self.k = k + 1

    def on_command(self, k, u):
        if k >= self.k - 1:
            self.cmds[k] = u
            self.advance()

    def on_applied(self, k, u):
        self.last_u = u
        if k == self.corrected:
            self.uio.predict(u)
            self.corrected = -1

    def advance(self):
        """Lockstep: correct k once its reading is there, predict once its command is, k += 1."""
        while True:
            if self.corrected < 0:
                y = self.meas.pop(self.k, None)
                if y is None:
                    return
                self.correct(self.k, y)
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

    def correct(self, k, y):
        xhat, fhat, r = self.uio.correct(y)
        if not float(np.abs(r).max()) < c.DIVERGED:  # also catches nan
            self.uio.reset()  # diverged (e.g. a transient far outside the certified region): restart from y
            self.guard.bad("estimator", f"observer diverged at sample {k} (residual {r.tolist()}), reset")
            xhat, fhat, r = self.uio.correct(y)
        alpha = self.gate.step(r[self.gate_idx])
        self.corrected = k
        st = self.st
        self.last_alpha = (k, alpha.tolist(), fhat.tolist())
        self.pub_alpha.publish(k, position=self.last_alpha[1], effort=self.last_alpha[2])
        if k < c.ON_DEMAND_REFRESH or k % c.ON_DEMAND_REFRESH == 0:
            self.od.refresh()
        on, pubs, ms = self.od.on, self.od.pubs, self.m_od
        for i, pub in enumerate(pubs):
            if on[i]:
                mi = ms[i]
                st.set(mi.header, k)
                if i == 0:
                    mi.position, mi.velocity = [float(xhat[0])], [float(xhat[1])]
                elif i == 3:
                    mi.effort = r.tolist()
                else:
                    mi.fluid_pressure = float(xhat[1 + i]) if i < 3 else float(fhat[i - 4])
                pub.publish(mi)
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
            vals[f"fault_estimate_{s}"], vals[f"alpha_{s}"] = float(fhat[j]), float(alpha[j])
        for j, s in enumerate(self.measured):
            vals[f"residual_{s}"] = float(r[j])
        msg = (f"fault detected on {', '.join(sens)}: " + ", ".join(
            f"{s} {float(fhat[j]):.1f}, alpha {float(alpha[j]):.2f}" for j, s in enumerate(self.faulty) if det[j])) \
            if sens else "no fault detected"
        lvl, msg, vals = self.guard.status(DiagnosticStatus.WARN if sens else DiagnosticStatus.OK, msg, vals)
        d.status = [c.status("eha/estimator", lvl, msg, vals)]
        self.pub_diag.publish(d)

    def finish(self):
        if self.lockstep:
            c.save_lockstep_log(self, **self.L)


def main(args=None):
    return c.run_node(EstimatorNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
