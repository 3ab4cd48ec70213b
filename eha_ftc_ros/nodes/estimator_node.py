"""estimator: faulted readings -> core.estimator.FaultEstimator.correct; command -> FaultEstimator.predict.

Sample k is acted on when its reading y_k and the command of the sample before, u_{k-1}, are
there (core.joiner.SampleJoiner): predict with u_{k-1}, correct with y_k (``observe``, the only
place that calls core.estimator), publish /eha/estimate/alpha first (the controller waits for it
in lockstep), then the on-demand estimates and, every diagnostics_period_samples, /diagnostics.
Lockstep predicts as soon as u_{k-1} is there (it comes a plant and a fault-injector hop before
y_k): only the correct is left between y_k and alpha_k, the loop's critical path.  The same
calls in the same order as predicting at y_k, so the same numbers.
Lockstep takes the commands from /eha/pump/command; realtime from /eha/pump/applied, the
command the plant really applied (0 while its watchdog tripped), so the model sees the real
input for every sample.  Realtime also watches its inputs: WARN "inputs silent" after
input_timeout_samples samples without a new reading.
"""
from __future__ import annotations

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from sensor_msgs.msg import FluidPressure, JointState

from ..core.faults import SENSOR_NAMES
from ..core.joiner import SampleJoiner
from ..core.simulate import warm_up
from ..core.watchdog import Watchdog
from ..interfaces import topics as TP
from . import params as c
from . import runtime
from . import wire as W
from .guard import Guard, status

#: realtime: at most this many skipped samples are caught up (newest reading, applied commands)
MAX_CATCH_UP = 20
MAX_STATS = 600_000  # realtime samples kept for log_path (10 min at 1 kHz)


class EstimatorNode(c.UnsetReadsNotSet, Node):
    def __init__(self, bus=None, **kw):
        self.bus = bus  # nodes.bus.LocalBus when hosted in a graph process with intra-process delivery
        super().__init__("estimator", **kw)
        self.p = c.declare_common(self)
        self.silent = Watchdog(c.declare(self, "input_timeout_samples", 250, "realtime: no new reading for this many "
                                         "sample periods = inputs silent, WARN (dynamic)",
                                         ptype=c.T.PARAMETER_INTEGER, int_range=(1, 100000)))
        c.on_dynamic(self, {"input_timeout_samples": self.silent.set_limit})
        gains = c.declare_gains(self)  # from --params-file config/uio_gains.yaml, else config_dir's file
        s = self.setup = c.declare_plant_params(self, c.load(self.p, gains), true_plant=False, estimator=True)
        self.get_logger().info("gains: " + ("--params-file (hash %s...)" % gains["certificate"]["config_hash"][:12]
                                           if gains else "scenario's gains file in config_dir"))
        est = s.design.est
        self.measured, self.faulty = tuple(est.measured_outputs), tuple(est.faulty_sensors)
        self.idx = [SENSOR_NAMES.index(x) for x in self.measured]
        self.st = W.Stamper(s.plant_cfg.sample_period_s)
        self.n = c.n_samples(s)
        self.fe = s.fault_estimator()   # observer, baseline, gate, divergence monitor (core)
        self.lockstep = self.p["mode"] == "lockstep"
        if not self.lockstep:
            warm_up(s)  # numba compiles at first call: not in the loop's first samples, nor at arming
        self.guard = Guard(self, lambda: self.publish_diag(self.k))
        self.done = self.logged = False
        self.k = 0                 # next sample to correct
        self.resets = self.caught_up = 0
        self.reset_seen = False  # a reset since the last /diagnostics: the next sample reports it
        self.join = SampleJoiner({"y": 0, "u": 1}, lockstep=self.lockstep, depth=256,
                                 **W.realtime_clock(self, on_restart=self.restart))
        self.corrected = False     # the observer holds a corrected sample awaiting predict
        self.predicted = -1        # lockstep: the sample whose predict was made when its command came
        p, q = len(self.measured), len(self.faulty)
        self.last = (np.zeros(4), np.zeros(q), np.zeros(p), np.zeros(q))
        if self.lockstep:
            self.L = {"xhat": np.zeros((self.n, 4)), "fhat": np.zeros((self.n, q)),
                      "residual": np.zeros((self.n, p)), "alpha": np.zeros((self.n, q))}

        P, Q = W.senders(self), W.data_qos(self.p["mode"])
        self.pub_alpha = W.JointOut(P(JointState, TP.ESTIMATE_ALPHA, Q), self.st, self.faulty, position=q, effort=q)
        st = self.st
        self.od = W.OnDemand([W.JointOut(P(JointState, TP.ESTIMATE_JOINT, Q), st, ("piston",), 1, 1),
                              W.FluidOut(P(FluidPressure, TP.ESTIMATE_PRESSURE["head_pressure"], Q), st),
                              W.FluidOut(P(FluidPressure, TP.ESTIMATE_PRESSURE["rod_pressure"], Q), st),
                              W.JointOut(P(JointState, TP.ESTIMATE_RESIDUAL, Q), st, self.measured, effort=p)]
                             + [W.FluidOut(P(FluidPressure, TP.ESTIMATE_FAULT[x], Q), st) for x in self.faulty])
        self.pub_diag = self.create_publisher(DiagnosticArray, TP.DIAGNOSTICS, W.DIAG_QOS)
        cmd_topic = TP.PUMP_COMMAND if self.lockstep else TP.PUMP_APPLIED
        S = W.stream_qos(self.p["mode"])  # realtime: every sample, none skipped
        self.subs = [W.vec3_subscription(self, self.guard, self.st, TP.SENSORS_ALL, self.on_meas, S),
                     W.pump_subscription(self, self.guard, self.st, cmd_topic, self.on_command, S)]
        self.S = {"k": [], "alpha": [], "fhat": [], "caught_up": []}  # realtime log (log_path)
        if not self.lockstep:
            import time
            # None until the loop runs: the nodes built after this one (a graph's) used to count as
            # silence ("inputs silent: no new reading for 270 samples" at every loaded start-up)
            self.clock, self.t_input = time.monotonic, None
            self.watch_timer = self.create_timer(0.05, self.watch_inputs)

    def watch_inputs(self):
        """Realtime liveness of the readings (wall time since the newest one, or since the loop's
        first watch, in sample periods)."""
        if self.t_input is None:
            self.t_input = self.clock()
        age = int((self.clock() - self.t_input) / self.st.T)
        if self.silent.check_age(age):
            if self.silent.tripped:
                self.get_logger().warning(f"inputs silent: no new reading for {age} samples")
            else:
                self.get_logger().info("inputs resumed")
            self.publish_diag(self.k)

    def on_meas(self, k, y3):
        W.check_reading(y3)
        if not self.lockstep:
            self.t_input = self.clock()
        self.act(self.join.put("y", k, [y3[i] for i in self.idx]))

    def on_command(self, k, u):
        ready = self.join.put("u", k, u)
        if self.lockstep and not ready and self.corrected and self.k == k + 1 < self.n and self.predicted != self.k:
            self.fe.predict(u)  # early: off the critical path (see the module doc); observe() skips it
            self.predicted = self.k
        self.act(ready)

    def restart(self):
        """Realtime: the plant restarted from sample 0 (the joiner's resync): so does the observer."""
        self.fe.reset()
        self.corrected, self.k, self.predicted = False, 0, -1

    def act(self, ready):
        for k, v in ready:
            if not self.lockstep and self.k < k <= self.k + MAX_CATCH_UP:
                # skipped samples (realtime): keep the observer in step with the commands really applied
                for j in range(self.k, k):
                    u = self.join.get("u", j - 1, v["u"]) if j > 0 else None
                    self.observe(j, v["y"], u)
                    self.caught_up += 1
            out = self.observe(k, v["y"], v["u"])
            self.publish(k, *out)
            self.k = k + 1
            if not self.lockstep and len(self.S["k"]) < MAX_STATS:
                S = self.S
                S["k"].append(k), S["alpha"].append(out[3].tolist()), S["fhat"].append(out[1].tolist())
                S["caught_up"].append(self.caught_up)
            if self.lockstep and self.k >= self.n:
                # the run is over with its last correct: the last command (u_{n-1}) is for no sample,
                # so the end does not wait for it (one message less that the end depends on)
                self.finish()
                self.done = self.p["exit_at_end"]

    def observe(self, k, y, u_prev):
        """The node's only calls into core.estimator: predict with u_{k-1} (None at k = 0), correct
        with y_k (the core's divergence monitor may restart the observer: reported here).
        Returns (xhat (4,), fhat (q,), residual (p,), alpha (q,))."""
        if u_prev is not None and self.corrected and self.predicted != k:  # (a late joiner starts with a correct)
            self.fe.predict(u_prev)
        e = self.fe.correct(y)
        self.corrected = True
        if e.reset:
            self.resets = self.fe.resets
            self.reset_seen = True
            self.guard.bad("estimator", self.fe.last_event)
        return e.xhat, e.fhat, e.residual, e.alpha

    def publish(self, k, xhat, fhat, r, alpha):
        self.pub_alpha.publish(k, position=alpha.tolist(), effort=fhat.tolist())
        if self.od.due(k):
            self.od.refresh()
        on, pubs = self.od.on, self.od.pubs
        for i, pub in enumerate(pubs):
            if on[i]:
                if i == 0:
                    pub.publish(k, (xhat[0],), (xhat[1],))
                elif i == 3:
                    pub.publish(k, effort=r.tolist())
                else:
                    pub.publish(k, xhat[1 + i] if i < 3 else fhat[i - 4])
        if self.lockstep and k < self.n:
            L = self.L
            L["xhat"][k], L["fhat"][k], L["residual"][k], L["alpha"][k] = xhat, fhat, r, alpha
        self.last = (xhat, fhat, r, alpha)
        if k % self.p["diagnostics_period_samples"] == 0 or self.reset_seen:
            # every reset is reported at its sample: a bag holds the run's count (bag.runlog)
            self.reset_seen = False
            W.periodic_diag(self, self.publish_diag, k)

    def publish_diag(self, k):
        xhat, fhat, r, alpha = self.last
        det = self.fe.gate.detected
        sens = [s for s, d in zip(self.faulty, det) if d]
        d = DiagnosticArray()
        self.st.set(d.header, k)
        vals = {"sample": k, "fault_detected": bool(sens), "sensor": ",".join(sens), "observer_resets": self.resets,
                "caught_up_samples": self.caught_up}
        for j, s in enumerate(self.faulty):
            vals[f"fault_estimate_{s}"], vals[f"alpha_{s}"] = float(fhat[j]), float(alpha[j])
        for j, s in enumerate(self.measured):
            vals[f"residual_{s}"] = float(r[j])
        msg = (f"fault detected on {', '.join(sens)}: " + ", ".join(
            f"{s} {float(fhat[j]):.1f}, alpha {float(alpha[j]):.2f}" for j, s in enumerate(self.faulty) if det[j])) \
            if sens else "no fault detected"
        lvl = DiagnosticStatus.WARN if sens else DiagnosticStatus.OK
        if self.silent.tripped:
            lvl, msg = DiagnosticStatus.WARN, f"inputs silent ({self.silent.since} samples); " + msg
        vals["inputs"] = "silent" if self.silent.tripped else "ok"
        lvl, msg, vals = self.guard.status(lvl, msg, vals)
        d.status = [status("eha/estimator", lvl, msg, vals, namespace=self.get_namespace())]
        self.pub_diag.publish(d)

    def finish(self):
        if self.lockstep:
            runtime.save_lockstep_log(self, **self.L, resets=np.array(self.fe.resets))
        elif not self.logged and self.p["log_path"]:  # realtime: per-sample alpha, f-hat, catch-ups
            self.logged = True
            runtime.save_npz(self.p["log_path"], **{k: np.array(v) for k, v in self.S.items()},
                             resets=np.array(self.resets))


def main(args=None):
    return runtime.run_node(EstimatorNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
