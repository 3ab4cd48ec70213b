"""fault_injector: raw sensor readings -> core.faults.FaultSet -> faulted readings + injected.

Faults are parameters ``faults.<sensor>.<field>`` (kind, name, onset_s, duration_s and the
kind's fields, see core.faults and fault_params), set atomically (``ros2 param set`` /
set_parameters_atomically); ``~/clear`` removes every fault, ``~/start_scenario`` starts the
``faults:`` of a YAML file now.  Types, validation, onset and lock-out semantics: fault_params.
"""
from __future__ import annotations

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Vector3Stamped
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import FluidPressure, JointState
from std_srvs.srv import Trigger

from ..core import faults as F
from ..core.joiner import SampleJoiner
from ..core.params import ConfigError
from ..interfaces import topics as TP
from . import fault_params as FP
from . import params as c
from . import runtime
from . import wire as W
from .guard import Guard, status

SENSORS = FP.SENSORS


class FaultInjectorNode(c.UnsetReadsNotSet, Node):
    def __init__(self, bus=None, **kw):
        self.bus = bus  # nodes.bus.LocalBus when hosted in a graph process with intra-process delivery
        kw.setdefault("allow_undeclared_parameters", True)  # so that faults.flow.kind reaches on_set's reason
        super().__init__("fault_injector", **kw)
        self.p = c.declare_common(self)
        self.enabled = c.declare(self, "injection_enabled", True,
                                 "accept fault changes (false: lock-out, removes the active faults, refuses new ones)",
                                 dynamic=True)
        at_start = c.declare(self, "faults_from_scenario", False,
                             "realtime: apply the scenario's faults at their scenario times (t = k T from sample 0), "
                             "as lockstep always does; false: faults only by parameter or service",
                             ptype=c.T.PARAMETER_BOOL, read_only=True)
        sf = c.declare(self, "scenario_faults", "", "YAML with a faults: list for ~/start_scenario ('' = the scenario; "
                       "checked when set)", ptype=c.T.PARAMETER_STRING)
        if sf:
            try:
                FP.scenario_faults(sf, 0.0)
            except (ConfigError, ValueError) as exc:
                raise ConfigError(f"scenario_faults: {exc}") from None
        overrides = getattr(self, "_parameter_overrides", {})  # rclpy's: -p, --params-file, parameter_overrides
        start = FP.start_items([(n, q.type_.name, q.value) for n, q in overrides.items() if n.startswith("faults.")])
        for n in [n for n in overrides if n.startswith("faults.")]:
            del overrides[n]
        for n, t, v in start:
            overrides[n] = Parameter(n, Parameter.Type[t], v)
        for s in SENSORS:
            c.declare(self, f"faults.{s}.kind", "", f"fault kind on {s}: '' (none) or one of {', '.join(F.FAULT_KINDS)}",
                      ptype=c.T.PARAMETER_STRING)
            for f in FP.FIELDS:  # typed, without a value: unset = the core default (fault_params)
                t, rng = Parameter.Type[FP.FIELD_TYPES[f]], FP.ros_range(s, f)
                d = ParameterDescriptor(type=t.value, description=(
                    f"fault field {f} on {s}, range {F.field_range_text(s, f)} (see core.faults; points = "
                    "flat [t0, v0, t1, v1, ...]; unset = default)"))
                if rng is not None and t == Parameter.Type.INTEGER:
                    d.integer_range = [IntegerRange(from_value=rng[0], to_value=rng[1], step=1)]
                elif rng is not None:
                    d.floating_point_range = [FloatingPointRange(from_value=rng[0], to_value=rng[1], step=0.0)]
                self.declare_parameter(f"faults.{s}.{f}", t, d)
        s = self.setup = c.load(self.p)
        self.st = W.Stamper(s.plant_cfg.sample_period_s)
        self.n = c.n_samples(s)
        self.lockstep = self.p["mode"] == "lockstep"
        self.guard = Guard(self, lambda: self.publish_diag(self.next_k))
        self.scenario_list = [F.make_fault(x) for x in s.scenario.faults] if self.lockstep or at_start else []
        self.param_faults = {x: None for x in SENSORS}
        self.param_faults.update(FP.start_faults(start, self.enabled, self.st.T))  # -p / --params-file faults
        self.pending, self.pending_scenario = {}, None
        self.faults = F.FaultSet(self.scenario_list + [f for f in self.param_faults.values() if f is not None])
        if any(f is not None for f in self.param_faults.values()):
            self.get_logger().info(f"faults at start: {[f.spec for f in self.faults.faults]}")
        self.next_k = 0
        self.done = self.logged = False
        self.join = SampleJoiner(["raw"], lockstep=self.lockstep, redo_newest=True,  # realtime: redo a re-sent sample
                                 **W.realtime_clock(self))
        self.last_inj = (0.0, 0.0, 0.0)
        if self.lockstep:
            self.L_h, self.L_y = np.zeros((self.n, 3)), np.zeros((self.n, 3))
        self.add_pre_set_parameters_callback(self.pre_set)
        self.add_on_set_parameters_callback(self.on_set)

        P, q = W.senders(self), W.data_qos(self.p["mode"])
        self.pub_all = W.Vec3Out(P(Vector3Stamped, TP.SENSORS_ALL, W.stream_qos(self.p["mode"])), self.st)
        st, pist = self.st, ("piston",)
        self.od = W.OnDemand([W.JointOut(P(JointState, TP.FAULTED["position"], q), st, pist, position=1),
                              W.FluidOut(P(FluidPressure, TP.FAULTED["head_pressure"], q), st),
                              W.FluidOut(P(FluidPressure, TP.FAULTED["rod_pressure"], q), st),
                              W.JointOut(P(JointState, TP.INJECTED["position"], q), st, pist, position=1),
                              W.FluidOut(P(FluidPressure, TP.INJECTED["head_pressure"], q), st),
                              W.FluidOut(P(FluidPressure, TP.INJECTED["rod_pressure"], q), st)])
        self.pub_diag = self.create_publisher(DiagnosticArray, TP.DIAGNOSTICS, W.DIAG_QOS)
        self.sub = W.vec3_subscription(self, self.guard, self.st, TP.RAW_ALL, self.on_raw,
                                       W.stream_qos(self.p["mode"]))  # every sample: the estimator needs them all
        self.srv_clear = self.create_service(Trigger, "~/clear", self.on_clear)
        self.srv_start = self.create_service(Trigger, "~/start_scenario", self.on_start_scenario)

    def get_parameter_type(self, name):
        """rclpy returns the Parameter.Type enum, not its int, for an undeclared name when undeclared
        parameters are allowed (as here): its get_parameter_types service then raised TypeError in
        the executor and a request naming an unknown parameter stopped the node (the whole process:
        a composed graph with it).  The int, as for a declared one."""
        t = super().get_parameter_type(name)
        return t.value if isinstance(t, Parameter.Type) else t

    # ------------------------------------------------------------------ samples
    def on_raw(self, k, h):
        W.check_reading(h)
        n = self.join.resyncs + self.join.refuted
        ready = self.join.put("raw", k, h)
        if self.join.resyncs + self.join.refuted != n:  # realtime: time went back (the plant restarted from
            self.faults.reset()                          # sample 0, or a foreign jump ahead was undone)
        for k, v in ready:
            self.process(k, v["raw"])

    def process(self, k, h):
        if self.pending or self.pending_scenario is not None:
            self.apply_pending()
        y = self.faults.apply_array(k * self.st.T, h)
        self.pub_all.publish(k, y)
        inj = self.last_inj = (y[0] - h[0], y[1] - h[1], y[2] - h[2])
        if self.od.due(k):
            self.od.refresh()
        on, pubs = self.od.on, self.od.pubs
        for i in (0, 1, 2, 3, 4, 5):
            if on[i]:
                val = y[i] if i < 3 else inj[i - 3]
                if i % 3 == 0:
                    pubs[i].publish(k, position=(val,))
                else:
                    pubs[i].publish(k, val)
        if self.lockstep and k < self.n:
            self.L_h[k], self.L_y[k] = h, y
        self.next_k = k + 1
        if k % self.p["diagnostics_period_samples"] == 0:
            W.periodic_diag(self, self.publish_diag, k)
        if self.lockstep and k >= self.n - 1:
            self.finish()
            self.done = self.p["exit_at_end"]

    def publish_diag(self, k):
        active = self.faults.active_sensors(k * self.st.T)
        d = DiagnosticArray()
        self.st.set(d.header, k)
        lvl, msg, vals = self.guard.status(
            DiagnosticStatus.WARN if active else DiagnosticStatus.OK,
            f"fault active on {', '.join(active)}" if active else "no active fault",
            {"injection_enabled": self.enabled, "faults": len(self.faults), "active_sensors": ",".join(active),
             **{f"injected_{s}": v for s, v in zip(SENSORS, self.last_inj)}})
        d.status = [status("eha/fault_injector", lvl, msg, vals, namespace=self.get_namespace())]
        self.pub_diag.publish(d)

    # ------------------------------------------------------------------ fault changes
    def now_s(self):
        return self.next_k * self.st.T

    def apply_pending(self):
        if self.pending_scenario is not None:
            self.scenario_list, self.pending_scenario = self.pending_scenario, None
        self.param_faults.update(self.pending)
        self.pending = {}
        self.faults = F.FaultSet(self.scenario_list + [f for f in self.param_faults.values() if f is not None])
        self.get_logger().info(f"faults now: {[f.spec for f in self.faults.faults]}")

    def field_value(self, sensor, field):
        """Current value of faults.<sensor>.<field>, None while unset (= the core default)."""
        return self.get_parameter(f"faults.{sensor}.{field}").value

    def pre_set(self, params):
        kinds = {s: self.field_value(s, "kind") for s in SENSORS}
        return [Parameter(n, Parameter.Type[t], v) for n, t, v in FP.pre_set(
            [(p.name, p.type_.name, p.value) for p in params], self.enabled, kinds)]

    def on_set(self, params):
        try:
            for p in params:  # checked now, not at the service call
                if p.name == "scenario_faults" and p.type_ == Parameter.Type.STRING and p.value:
                    FP.scenario_faults(p.value, 0.0)
            enabled, touched = FP.parse_request(
                [(p.name, p.value, p.type_ == Parameter.Type.NOT_SET) for p in params], self.enabled,
                self.has_parameter, self.st.T)
            new = FP.build_request(touched, self.field_value, self.now_s(),
                                   {**self.param_faults, **self.pending}, self.st.T)
        except (ConfigError, ValueError, TypeError, OverflowError, OSError) as exc:
            return SetParametersResult(successful=False, reason=" ".join(str(exc).split()))
        except Exception as exc:  # noqa: BLE001 - out of a parameter callback it stops the process
            return SetParametersResult(successful=False, reason=f"{type(exc).__name__}: " + " ".join(str(exc).split()))
        if self.enabled and not enabled:  # lock-out: every active fault goes (pre_set cleared the kinds)
            self.pending_scenario = []
            new = {s: None for s in SENSORS}
        self.enabled = enabled
        self.pending.update(new)
        return SetParametersResult(successful=True)

    def on_clear(self, req, resp):  # always allowed, also while injection is disabled
        r = self.set_parameters_atomically([Parameter(f"faults.{s}.kind", value="") for s in SENSORS])
        self.pending_scenario = []
        self.pending.update({s: None for s in SENSORS})
        resp.success, resp.message = r.successful, "all faults removed from the next sample" if r.successful else r.reason
        return resp

    def on_start_scenario(self, req, resp):
        if not self.enabled:
            resp.success, resp.message = False, FP.DISABLED
            return resp
        path = self.get_parameter("scenario_faults").value or self.p["scenario"]
        try:
            t0 = self.now_s()
            self.pending_scenario = FP.scenario_faults(path, t0)
        except (ConfigError, ValueError, OSError) as exc:
            resp.success, resp.message = False, " ".join(str(exc).split())
            return resp
        except Exception as exc:  # noqa: BLE001 - out of a service callback it stops the process
            resp.success, resp.message = False, f"{type(exc).__name__}: " + " ".join(str(exc).split())
            return resp
        resp.success = True
        resp.message = f"{len(self.pending_scenario)} fault(s) from {path}, onsets relative to t = {t0:.6f} s"
        return resp

    def finish(self):
        runtime.save_lockstep_log(self, healthy=self.L_h, y=self.L_y)


def main(args=None):
    return runtime.run_node(FaultInjectorNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
