"""controller: faulted readings + /eha/estimate/alpha (fault estimate, alpha) -> core.controller.Controller
-> /eha/pump/command and /eha/reference, both stamped with the sample time they belong to.
Realtime: acts on each newest reading at once, with the newest estimate (normally of the previous
sample: the estimator is then off the critical path); stale readings are dropped."""
from __future__ import annotations

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from sensor_msgs.msg import JointState

from ..core.controller import Controller, ControllerParams
from . import common as c


class ControllerNode(Node):
    def __init__(self, **kw):
        super().__init__("controller", **kw)
        self.p = c.declare_common(self)
        self.ftc = c.declare(self, "ftc_enabled", True, "subtract alpha x fault estimate from the faulty sensors",
                             ptype=c.T.PARAMETER_BOOL, read_only=True)
        s = self.setup = c.declare_plant_params(self, c.load(self.p), true_plant=False)
        self.st = c.Stamper(s.plant_cfg.sample_period_s)
        self.n = c.n_samples(s)
        self.faulty = tuple(s.design.est.faulty_sensors)
        self.ctrl = Controller(s.plant_cfg.plant, ControllerParams(**{**s.ctrl_params.__dict__, "ftc_enabled": self.ftc}),
                               s.scenario.reference, self.st.T, self.faulty)
        self.lockstep = self.p["mode"] == "lockstep"
        self.guard = c.Guard(self, lambda: self.publish_diag(self.k, self.last_u))
        self.done = self.logged = False
        self.k = 0
        self.y, self.est = {}, {}
        self.last_u = 0.0
        self.no_est = ([0.0] * len(self.faulty), [0.0] * len(self.faulty))
        if self.lockstep:
            self.L_xr, self.L_u = np.zeros(self.n), np.zeros(self.n)
        P, q = self.create_publisher, c.data_qos(self.p["mode"])
        self.pub_cmd = c.PumpOut(P(JointState, "/eha/pump/command", q), self.st)
        self.od = c.OnDemand([P(JointState, "/eha/reference", q)])
        self.pub_diag = P(DiagnosticArray, "/diagnostics", c.DIAG_QOS)
        self.subs = [c.vec3_subscription(self, self.guard, self.st, c.SENSORS_ALL, self.on_y, q),
                     c.joint_subscription(self, self.guard, self.st, "/eha/estimate/alpha", self.faulty,
                                          ("effort", "position"), self.on_alpha, q)]
        self.m_ref = JointState(name=["piston"])
        self.m_ref.header.frame_id = c.FRAME_ID

    def on_y(self, k, y):
        self.put(self.y, k, y)

    def on_alpha(self, k, est):
        fhat, alpha = est
        if any(not 0.0 <= a <= 1.0 for a in alpha):
            raise c.BadInput(f"alpha {alpha} outside [0, 1]")
        self.put(self.est, k, (fhat, alpha))

    def put(self, buf, k, value):
        if k < self.k - (0 if self.lockstep else 1):  # realtime: a re-sent newest sample is redone
            return
        buf[k] = value
        if len(buf) > 64:  # one input stopped: forget its partner's oldest samples
            del buf[min(buf)]
        if self.lockstep:
            while self.k in self.y and self.k in self.est:
                self.step(self.k, self.y.pop(self.k), self.est.pop(self.k))
        elif buf is self.est:  # realtime: keep only the newest estimate
            self.est = {k: value}
        else:  # realtime: act on the newest reading with the newest estimate (normally of sample k - 1)
            self.y = {}
            self.step(k, value, self.est[max(self.est)] if self.est else self.no_est)

    def step(self, k, y, est):
        fhat, alpha = est
        u = self.last_u = self.ctrl.step(k * self.st.T, y, fhat, alpha)
        st = self.st
        self.pub_cmd.publish(k, u)
        last = self.ctrl.last
        if k < c.ON_DEMAND_REFRESH or k % c.ON_DEMAND_REFRESH == 0:
            self.od.refresh()
        if self.od.on[0]:
            m = self.m_ref
            st.set(m.header, k)
            m.position, m.velocity = [last["x_ref_m"]], [last["v_ref_m_s"]]
            self.od.pubs[0].publish(m)
        if self.lockstep and k < self.n:
            self.L_xr[k], self.L_u[k] = last["x_ref_m"], u
        self.k = k + 1
        if k % self.p["diagnostics_period_samples"] == 0:
            self.publish_diag(k, u)
        if self.lockstep and k >= self.n - 1:
            self.finish()
            self.done = self.p["exit_at_end"]

    def publish_diag(self, k, u):
        last = self.ctrl.last
        d = DiagnosticArray()
        self.st.set(d.header, k)
        lvl, msg, vals = self.guard.status(
            DiagnosticStatus.OK, f"{self.ctrl.params.mode} control, FTC {'on' if self.ftc else 'off'}",
            {"mode": self.ctrl.params.mode, "ftc_enabled": self.ftc, "pump_command_rad_s": u,
             **{key: last.get(key, float("nan")) for key in ("x_ref_m", "force_ref_n", "force_meas_n")}})
        d.status = [c.status("eha/controller", lvl, msg, vals)]
        self.pub_diag.publish(d)

    def finish(self):
        c.save_lockstep_log(self, x_ref=self.L_xr, u=self.L_u)


def main(args=None):
    return c.run_node(ControllerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
