"""fault_injector: raw sensor readings -> core.faults.FaultSet -> faulted readings + injected.

Faults are parameters ``faults.<sensor>.<field>`` (kind, name, onset_s, duration_s and the
kind's fields, see core.faults), set atomically (``ros2 param set`` / set_parameters_atomically);
``~/clear`` removes every fault, ``~/start_scenario`` starts the ``faults:`` of a YAML file now.
"""
from __future__ import annotations

import math

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import FluidPressure, JointState
from std_srvs.srv import Trigger

from ..core import faults as F
from ..core.params import ConfigError
from . import common as c

SENSORS = F.SENSOR_NAMES
KIND_FIELDS = {k: tuple(v) for k, v in F.KIND_FIELDS.items()}  # the per-kind field list
FIELDS = ("name", "onset_s", "duration_s") + tuple(dict.fromkeys(f for v in KIND_FIELDS.values() for f in v))
NONE_KINDS = ("", "none")


class FaultInjectorNode(Node):
    def __init__(self, **kw):
        super().__init__("fault_injector", **kw)
        self.p = c.declare_common(self)
        self.enabled = c.declare(self, "injection_enabled", True, "accept fault changes (false: reject them)",
                                 dynamic=True)
        self.scenario_faults_path = c.declare(self, "scenario_faults", "",
                                              "YAML with a faults: list for ~/start_scenario ('' = the scenario)",
                                              ptype=c.T.PARAMETER_STRING)
        for s in SENSORS:
            c.declare(self, f"faults.{s}.kind", "", f"fault kind on {s}: '' (none) or one of {', '.join(F.FAULT_KINDS)}",
                      dynamic=True)
            for f in FIELDS:
                c.declare(self, f"faults.{s}.{f}", None, f"fault field {f} on {s} (see core.faults; points = "
                          "flat [t0, v0, t1, v1, ...]; unset = default)", dynamic=True)
        s = self.setup = c.load(self.p)
        self.st = c.Stamper(s.plant_cfg.sample_period_s)
        self.n = c.n_samples(s)
        self.lockstep = self.p["mode"] == "lockstep"
        self.scenario_list = [F.make_fault(x) for x in s.scenario.faults] if self.lockstep else []
        self.param_faults = {x: None for x in SENSORS}
        self.pending = {}
        self.pending_scenario = None
        self.faults = F.FaultSet(self.scenario_list)
        self.next_k = 0
        self.done = False
        self.logged = False
        self.buf = {}
        self.last_inj = (0.0, 0.0, 0.0)
        if self.lockstep:
            self.L_h = np.zeros((self.n, 3))
            self.L_y = np.zeros((self.n, 3))
        self.add_on_set_parameters_callback(self.on_set)

        P = self.create_publisher
        self.pub_y = [P(JointState, "/eha/sensors/position", c.QOS),
                      P(FluidPressure, "/eha/sensors/head_pressure", c.QOS),
                      P(FluidPressure, "/eha/sensors/rod_pressure", c.QOS)]
        self.pub_inj = [P(JointState, "/eha/fault/injected/position", c.QOS),
                        P(FluidPressure, "/eha/fault/injected/head_pressure", c.QOS),
                        P(FluidPressure, "/eha/fault/injected/rod_pressure", c.QOS)]
        self.pub_diag = P(DiagnosticArray, "/diagnostics", c.DIAG_QOS)
        self.subs = [self.create_subscription(JointState, "/eha/sensors/raw/position",
                                              lambda m: self.on_raw(m, 0, m.position[0]), c.QOS)]
        for i in (1, 2):
            self.subs.append(self.create_subscription(
                FluidPressure, f"/eha/sensors/raw/{SENSORS[i]}",
                lambda m, i=i: self.on_raw(m, i, m.fluid_pressure), c.QOS))
        self.srv_clear = self.create_service(Trigger, "~/clear", self.on_clear)
        self.srv_start = self.create_service(Trigger, "~/start_scenario", self.on_start_scenario)
        self.m_y = [JointState(name=["piston"]), FluidPressure(), FluidPressure()]
        self.m_i = [JointState(name=["piston"]), FluidPressure(), FluidPressure()]
        for m in self.m_y + self.m_i:
            m.header.frame_id = c.FRAME_ID

    # ------------------------------------------------------------------ samples
    def on_raw(self, msg, i, value):
        k = self.st.k_of(msg.header.stamp)
        if k < self.next_k:
            return
        b = self.buf.get(k)
        if b is None:
            b = self.buf[k] = [None, None, None, 0]
        b[i] = value
        b[3] += 1
        if b[3] < 3:
            return
        if self.lockstep:
            while self.next_k in self.buf and self.buf[self.next_k][3] == 3:
                self.process(self.next_k, self.buf.pop(self.next_k))
        else:
            for old in [j for j in self.buf if j <= k]:
                b2 = self.buf.pop(old)
                if old == k:
                    self.process(k, b2)

    def process(self, k, b):
        if self.pending or self.pending_scenario is not None:
            self.apply_pending()
        t = k * self.st.T
        h = (b[0], b[1], b[2])
        y = self.faults.apply_array(t, h)
        st = self.st
        m = self.m_y[0]
        st.set(m.header, k)
        m.position = [y[0]]
        self.pub_y[0].publish(m)
        for i in (1, 2):
            m = self.m_y[i]
            st.set(m.header, k)
            m.fluid_pressure = y[i]
            self.pub_y[i].publish(m)
        inj = (y[0] - h[0], y[1] - h[1], y[2] - h[2])
        self.last_inj = inj
        for i in (0, 1, 2):
            if self.pub_inj[i].get_subscription_count():
                m = self.m_i[i]
                st.set(m.header, k)
                if i == 0:
                    m.position = [inj[0]]
                else:
                    m.fluid_pressure = inj[i]
                self.pub_inj[i].publish(m)
        if self.lockstep and k < self.n:
            self.L_h[k] = h
            self.L_y[k] = y
        self.next_k = k + 1
        if k % self.p["diagnostics_period_samples"] == 0:
            self.publish_diag(k)
        if self.lockstep and k >= self.n - 1:
            self.finish()
            self.done = self.p["exit_at_end"]

    def publish_diag(self, k):
        t = k * self.st.T
        active = self.faults.active_sensors(t)
        d = DiagnosticArray()
        self.st.set(d.header, k)
        d.status = [c.status("eha/fault_injector", DiagnosticStatus.WARN if active else DiagnosticStatus.OK,
                             f"fault active on {', '.join(active)}" if active else "no active fault", {
                                 "injection_enabled": self.enabled, "faults": len(self.faults),
                                 "active_sensors": ",".join(active),
                                 **{f"injected_{s}": v for s, v in zip(SENSORS, self.last_inj)}})]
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

    def on_set(self, params):
        enabled = self.enabled
        touched = {}
        for prm in params:
            if prm.name == "injection_enabled":
                if not isinstance(prm.value, bool):
                    return SetParametersResult(successful=False, reason="injection_enabled must be a bool")
                enabled = prm.value
            elif prm.name.startswith("faults."):
                _, sensor, field = prm.name.split(".", 2)
                if prm.type_ == Parameter.Type.NOT_SET:
                    return SetParametersResult(successful=False, reason=f"{prm.name}: cannot unset a fault "
                                               "field; set faults.<sensor>.kind to '' to remove the fault")
                touched.setdefault(sensor, {})[field] = prm.value
        if not touched:
            self.enabled = enabled
            return SetParametersResult(successful=True)
        if not enabled:
            return SetParametersResult(successful=False, reason="fault injection is disabled (injection_enabled "
                                       "is false): request rejected")
        new = {}
        for sensor, req in touched.items():
            try:
                new[sensor] = self.build(sensor, req)
            except (ConfigError, ValueError, TypeError) as exc:
                return SetParametersResult(successful=False, reason=f"faults.{sensor}: {exc}")
        self.enabled = enabled
        self.pending.update(new)
        return SetParametersResult(successful=True)

    def build(self, sensor, req):
        def val(f):
            return req[f] if f in req else self.get_parameter(f"faults.{sensor}.{f}").value
        kind = val("kind")
        if kind is None or (isinstance(kind, str) and kind.strip().lower() in NONE_KINDS):
            return None
        if kind not in KIND_FIELDS:
            raise ConfigError(f"unknown kind {kind!r} (one of {', '.join(F.FAULT_KINDS)})")
        spec = {"kind": kind, "sensor": sensor}
        for f in ("name", "duration_s") + KIND_FIELDS[kind]:
            v = val(f)
            if v is None:
                continue
            if isinstance(v, float) and math.isnan(v):
                raise ConfigError(f"{f} must be finite, got nan")
            if f == "points":
                v = list(v)
                if len(v) % 2 or not v:
                    raise ConfigError("points must be a flat list [t0, v0, t1, v1, ...] of even length")
                v = [[v[i], v[i + 1]] for i in range(0, len(v), 2)]
            elif f == "max_abs" and v == 0:
                v = None
            spec[f] = v
        onset = val("onset_s")
        if onset is not None and not (isinstance(onset, (int, float)) and not isinstance(onset, bool)
                                      and math.isfinite(onset)):
            raise ConfigError(f"onset_s must be a finite number, got {onset!r}")
        spec["onset_s"] = max(self.now_s(), float(onset if onset is not None else 0.0))
        return F.make_fault(spec)

    def on_clear(self, req, resp):
        if not self.enabled:
            resp.success, resp.message = False, "fault injection is disabled (injection_enabled is false)"
            return resp
        r = self.set_parameters_atomically([Parameter(f"faults.{s}.kind", value="") for s in SENSORS])
        self.pending_scenario = []
        self.pending.update({s: None for s in SENSORS})
        resp.success, resp.message = r.successful, "all faults removed from the next sample" if r.successful else r.reason
        return resp

    def on_start_scenario(self, req, resp):
        if not self.enabled:
            resp.success, resp.message = False, "fault injection is disabled (injection_enabled is false)"
            return resp
        path = self.get_parameter("scenario_faults").value or self.p["scenario"]
        try:
            t0 = self.now_s()
            specs = F.FaultSet.from_yaml(path).specs()
            faults = [F.make_fault({**sp, "onset_s": sp["onset_s"] + t0}) for sp in specs]
        except (ConfigError, ValueError, OSError) as exc:
            resp.success, resp.message = False, str(exc)
            return resp
        self.pending_scenario = faults
        resp.success, resp.message = True, f"{len(faults)} fault(s) from {path}, onsets relative to t = {t0:.6f} s"
        return resp

    def finish(self):
        if self.lockstep and not self.logged and self.p["log_path"]:
            self.logged = True
            c.save_npz(self.p["log_path"], healthy=self.L_h, y=self.L_y)


def main(args=None):
    return c.run_node(FaultInjectorNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
