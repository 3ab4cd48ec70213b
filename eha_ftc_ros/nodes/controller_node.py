"""controller: faulted readings + /eha/estimate/alpha (fault estimate, alpha) -> core.controller.Controller
-> /eha/pump/command and /eha/reference, both stamped with the sample time they belong to.

Lockstep: sample k is acted on when its reading and its estimate are there (core.joiner).
Realtime: acts on each newest reading at once, with the newest estimate (normally of the previous
sample: the estimator is then off the critical path); stale readings are dropped.  When the
newest estimate is more than estimate_timeout_samples older than the reading, the controller
falls back to the raw readings (alpha = 0) and reports WARN "estimator silent"; it recovers
when estimates resume.  ftc_enabled and estimate_timeout_samples are dynamic."""
from __future__ import annotations

import math

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from sensor_msgs.msg import JointState

from ..core.controller import Controller, ControllerParams
from ..core.joiner import SampleJoiner
from ..core.watchdog import Watchdog
from ..interfaces import topics as TP
from . import params as c
from . import runtime
from . import wire as W
from .guard import BadInput, Guard, status


class ControllerNode(Node):
    def __init__(self, bus=None, **kw):
        self.bus = bus  # nodes.bus.LocalBus when hosted in a graph process with intra-process delivery
        super().__init__("controller", **kw)
        self.p = c.declare_common(self)
        self.ftc = c.declare(self, "ftc_enabled", True, "subtract alpha x fault estimate from the faulty sensors "
                             "(dynamic)", ptype=c.T.PARAMETER_BOOL)
        self.silent = Watchdog(c.declare(self, "estimate_timeout_samples", 20, "realtime: an estimate older than "
                                         "this many samples = estimator silent, alpha = 0 (dynamic)",
                                         ptype=c.T.PARAMETER_INTEGER, int_range=(1, 100000)))
        s = self.setup = c.declare_plant_params(self, c.load(self.p), true_plant=False)
        self.st = W.Stamper(s.plant_cfg.sample_period_s)
        self.n = c.n_samples(s)
        self.faulty = tuple(s.design.est.faulty_sensors)
        self.ctrl = Controller(s.plant_cfg.plant, ControllerParams(**{**s.ctrl_params.__dict__, "ftc_enabled": self.ftc}),
                               s.scenario.reference, self.st.T, self.faulty)
        c.on_dynamic(self, {"ftc_enabled": self.set_ftc, "estimate_timeout_samples": self.silent.set_limit})
        self.lockstep = self.p["mode"] == "lockstep"
        self.guard = Guard(self, lambda: self.publish_diag(self.k, self.last_u))
        self.done = self.logged = False
        self.k = 0
        self.last_u = 0.0
        self.no_est = ([0.0] * len(self.faulty), [0.0] * len(self.faulty))
        self.join = SampleJoiner({"y": 0, "est": 0 if self.lockstep else None}, lockstep=self.lockstep,
                                 redo_newest=True, default=self.no_est,  # realtime: a re-sent sample is redone
                                 **W.realtime_clock(self, on_restart=self.ctrl.reset))  # the control law restarts too
        if self.lockstep:
            self.L_xr, self.L_u = np.zeros(self.n), np.zeros(self.n)
        P, q = W.senders(self), W.data_qos(self.p["mode"])
        self.pub_cmd = W.PumpOut(P(JointState, TP.PUMP_COMMAND, q), self.st)
        self.od = W.OnDemand([W.JointOut(P(JointState, TP.REFERENCE, q), self.st, ("piston",), 1, 1)])
        self.pub_diag = self.create_publisher(DiagnosticArray, TP.DIAGNOSTICS, W.DIAG_QOS)
        self.subs = [W.vec3_subscription(self, self.guard, self.st, TP.SENSORS_ALL, self.on_y, q),
                     W.joint_subscription(self, self.guard, self.st, TP.ESTIMATE_ALPHA, self.faulty,
                                          ("effort", "position"), self.on_alpha, q)]

    def set_ftc(self, on: bool):
        self.ftc = self.ctrl.ftc_enabled = bool(on)

    def on_y(self, k, y):
        W.check_reading(y)
        for k, v in self.join.put("y", k, y):
            self.step(k, v["y"], v["est"])

    def on_alpha(self, k, est):
        fhat, alpha = est
        if any(not 0.0 <= a <= 1.0 for a in alpha):
            raise BadInput(f"alpha {alpha} outside [0, 1]")
        if any(not abs(f) <= W.FAULT_FULL_SCALE for f in fhat):
            raise BadInput(f"fault estimate {fhat} outside the sensor full scale +-{W.FAULT_FULL_SCALE:g}")
        for k, v in self.join.put("est", k, (fhat, alpha)):
            self.step(k, v["y"], v["est"])

    def step(self, k, y, est):
        fhat, alpha = est
        if not self.lockstep:  # liveness of the estimate stream
            if self.silent.check_age(self.join.held_age("est", k)):
                if self.silent.tripped:
                    self.get_logger().warning(f"estimator silent: newest estimate {self.silent.since} samples old, "
                                              "raw readings, alpha = 0")
                else:
                    self.get_logger().info("estimator resumed: compensation back on")
                self.publish_diag(k, self.last_u)
            if self.silent.tripped:
                fhat, alpha = self.no_est
        u = self.last_u = self.ctrl.step(k * self.st.T, y, fhat, alpha)
        if not math.isfinite(u):
            u = self.last_u = 0.0
        self.pub_cmd.publish(k, u)
        last = self.ctrl.last
        if self.od.due(k):
            self.od.refresh()
        if self.od.on[0]:
            self.od.pubs[0].publish(k, (last["x_ref_m"],), (last["v_ref_m_s"],))
        if self.lockstep and k < self.n:
            self.L_xr[k], self.L_u[k] = last["x_ref_m"], u
        self.k = k + 1
        self.ctrl.prepare(self.k * self.st.T)  # the next sample's feedforward, while the others work
        if k % self.p["diagnostics_period_samples"] == 0:
            W.periodic_diag(self, self.publish_diag, k, u)
        if self.lockstep and k >= self.n - 1:
            self.finish()
            self.done = self.p["exit_at_end"]

    def publish_diag(self, k, u):
        last = self.ctrl.last
        d = DiagnosticArray()
        self.st.set(d.header, k)
        msg = f"{self.ctrl.params.mode} control, FTC {'on' if self.ftc else 'off'}"
        lvl = DiagnosticStatus.OK
        if self.silent.tripped:
            lvl, msg = DiagnosticStatus.WARN, f"estimator silent ({self.silent.since} samples): raw readings, alpha = 0; " + msg
        lvl, msg, vals = self.guard.status(lvl, msg, {
            "sample": k, "mode": self.ctrl.params.mode, "ftc_enabled": self.ftc, "pump_command_rad_s": u,
            "estimator": "silent" if self.silent.tripped else "ok",
            **{key: last.get(key, "n/a") for key in ("x_ref_m", "force_ref_n", "force_meas_n")}})  # n/a: no step yet
        d.status = [status("eha/controller", lvl, msg, vals, namespace=self.get_namespace())]
        self.pub_diag.publish(d)

    def finish(self):
        runtime.save_lockstep_log(self, x_ref=self.L_xr, u=self.L_u)


def main(args=None):
    return runtime.run_node(ControllerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
