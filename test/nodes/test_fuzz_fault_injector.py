"""The fault injector's parameter door through its real services (#8 items 2, 3, 4, 7; #9 fuzzing).

A FaultInjectorNode runs alone on an executor (own Context and domain) in realtime mode; the test's
client node publishes raw sensor samples to it, reads the faulted samples back, and talks to it
only through the services a user's ``ros2 param set`` / ``ros2 service call`` reach.
``benchmarks/soak.py`` runs the same fuzz property with >= 5,000 cases.
"""
from __future__ import annotations

import math
import time

import pytest
from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import DescribeParameters, GetParameters, SetParameters, SetParametersAtomically
from std_srvs.srv import Trigger

from eha_ftc_ros.core import faults as F
from graph_util import next_domain, temp_scenario

NODE = "/fault_injector"
SENSORS = F.SENSOR_NAMES
FIELDS = ("kind",) + F.FIELD_NAMES
ALL_PARAMS = ["injection_enabled"] + [f"faults.{s}.{f}" for s in SENSORS for f in FIELDS]
REPLY_S = 2.0
HEALTHY = (0.01, 8.0e5, 3.0e5)       # a raw reading inside every sensor range (m, Pa, Pa)


def pval(v) -> ParameterValue:
    """A ParameterValue as ros2cli builds it from a Python value."""
    T = ParameterType
    if isinstance(v, bool):
        return ParameterValue(type=T.PARAMETER_BOOL, bool_value=v)
    if isinstance(v, int):
        return ParameterValue(type=T.PARAMETER_INTEGER, integer_value=v)
    if isinstance(v, float):
        return ParameterValue(type=T.PARAMETER_DOUBLE, double_value=v)
    if isinstance(v, str):
        return ParameterValue(type=T.PARAMETER_STRING, string_value=v)
    if isinstance(v, list) and all(isinstance(x, bool) for x in v) and v:
        return ParameterValue(type=T.PARAMETER_BOOL_ARRAY, bool_array_value=v)
    if isinstance(v, list) and all(isinstance(x, int) for x in v) and v:
        return ParameterValue(type=T.PARAMETER_INTEGER_ARRAY, integer_array_value=v)
    if isinstance(v, list) and all(isinstance(x, str) for x in v) and v:
        return ParameterValue(type=T.PARAMETER_STRING_ARRAY, string_array_value=v)
    if isinstance(v, list):
        return ParameterValue(type=T.PARAMETER_DOUBLE_ARRAY, double_array_value=[float(x) for x in v])
    return ParameterValue(type=T.PARAMETER_NOT_SET)


def value_of(pv: ParameterValue):
    """Python value of a ParameterValue (None = NOT_SET), arrays as lists."""
    T = ParameterType
    return {T.PARAMETER_NOT_SET: lambda: None, T.PARAMETER_BOOL: lambda: pv.bool_value,
            T.PARAMETER_INTEGER: lambda: pv.integer_value, T.PARAMETER_DOUBLE: lambda: pv.double_value,
            T.PARAMETER_STRING: lambda: pv.string_value,
            T.PARAMETER_DOUBLE_ARRAY: lambda: list(pv.double_array_value),
            T.PARAMETER_INTEGER_ARRAY: lambda: list(pv.integer_array_value),
            T.PARAMETER_BOOL_ARRAY: lambda: list(pv.bool_array_value),
            T.PARAMETER_STRING_ARRAY: lambda: list(pv.string_array_value),
            T.PARAMETER_BYTE_ARRAY: lambda: list(pv.byte_array_value)}[pv.type]()


def same(a, b) -> bool:
    """Equality that treats NaN as equal to NaN (a stored NaN would be a state change too)."""
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    return a == b


class Door:
    """The injector alone, a client node, and helpers that use only its services and topics."""

    def __init__(self, tmp_path):
        import rclpy
        from geometry_msgs.msg import Vector3Stamped
        from rclpy.context import Context
        from rclpy.node import Node
        from rclpy.parameter import Parameter

        from eha_ftc_ros.nodes import common as c
        from eha_ftc_ros.nodes.fault_injector_node import FaultInjectorNode

        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=next_domain())
        sc = temp_scenario(tmp_path, duration_s=3600.0, faults=[])
        self.inj = FaultInjectorNode(context=self.ctx, parameter_overrides=[
            Parameter("scenario", value=str(sc)), Parameter("mode", value="realtime")])
        self.T = self.inj.st.T
        self.cli = Node("door_client", context=self.ctx)
        self.ex = c.make_executor(self.ctx)
        self.ex.add_node(self.inj)
        self.ex.add_node(self.cli)
        self.pub = self.cli.create_publisher(Vector3Stamped, c.RAW_ALL, c.RT_QOS)
        self.out = {}
        self.cli.create_subscription(Vector3Stamped, c.SENSORS_ALL, self._on_out, c.RT_QOS)
        self.st = c.Stamper(self.T)
        self.k = 0
        self.msg = Vector3Stamped()
        self.msg.header.frame_id = c.FRAME_ID
        self.clients = {}
        self.deaths = self.timeouts = 0
        t_end = time.monotonic() + 20.0
        while (self.pub.get_subscription_count() == 0 or self.inj.pub_all.pub.get_subscription_count() == 0) \
                and time.monotonic() < t_end:
            self.ex.spin_once(timeout_sec=0.05)

    def _on_out(self, m):
        k = (m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec + self.st.half) // self.st.T_ns
        self.out[k] = (m.vector.x, m.vector.y, m.vector.z)

    def close(self):
        import rclpy
        for n in (self.inj, self.cli):
            self.ex.remove_node(n)
            n.destroy_node()
        self.ex.shutdown()
        rclpy.try_shutdown(context=self.ctx)

    # --- services ----------------------------------------------------------------------------
    def call(self, srv_type, name, req, timeout=REPLY_S):
        """The reply of a service call, or None after ``timeout`` s (counted in self.timeouts)."""
        cli = self.clients.get(name)
        if cli is None:
            cli = self.clients[name] = self.cli.create_client(srv_type, name)
            cli.wait_for_service(timeout_sec=10.0)
        fut = cli.call_async(req)
        t_end = time.monotonic() + timeout
        while not fut.done() and time.monotonic() < t_end:
            self.ex.spin_once(timeout_sec=0.01)
        if not fut.done():
            self.timeouts += 1
            cli.remove_pending_request(fut)
            return None
        return fut.result()

    def set_atomically(self, params):
        """``params``: [(name, python value)] -> SetParametersResult (None on timeout)."""
        req = SetParametersAtomically.Request(parameters=[ParameterMsg(name=n, value=pval(v)) for n, v in params])
        r = self.call(SetParametersAtomically, f"{NODE}/set_parameters_atomically", req)
        return None if r is None else r.result

    def set_one(self, name, value):
        """As ``ros2 param set``: the non-atomic service with one parameter."""
        req = SetParameters.Request(parameters=[ParameterMsg(name=name, value=pval(value))])
        r = self.call(SetParameters, f"{NODE}/set_parameters", req)
        return None if r is None else r.results[0]

    def get(self, names=ALL_PARAMS) -> dict:
        r = self.call(GetParameters, f"{NODE}/get_parameters", GetParameters.Request(names=list(names)))
        assert r is not None and len(r.values) == len(names), "get_parameters failed"
        return {n: value_of(v) for n, v in zip(names, r.values)}

    def describe(self, names):
        r = self.call(DescribeParameters, f"{NODE}/describe_parameters", DescribeParameters.Request(names=names))
        return {d.name: d for d in r.descriptors}

    def clear(self):
        return self.call(Trigger, f"{NODE}/clear", Trigger.Request())

    # --- samples -----------------------------------------------------------------------------
    def sample(self, raw=HEALTHY, timeout=REPLY_S):
        """Publish raw sample k, return the injector's faulted output for it (None on timeout)."""
        k = self.k
        self.k += 1
        self.st.set(self.msg.header, k)
        self.msg.vector.x, self.msg.vector.y, self.msg.vector.z = raw
        self.pub.publish(self.msg)
        t_end = time.monotonic() + timeout
        while k not in self.out and time.monotonic() < t_end:
            self.ex.spin_once(timeout_sec=0.01)
        return self.out.pop(k, None)

    def injected(self, n):
        """The injected fault (output - healthy) of the next ``n`` samples, one tuple per sample."""
        out = []
        for _ in range(n):
            y = self.sample()
            assert y is not None, "no output sample"
            out.append(tuple(a - b for a, b in zip(y, HEALTHY)))
        return out


@pytest.fixture(scope="module")
def door(tmp_path_factory):
    d = Door(tmp_path_factory.mktemp("door"))
    assert d.sample() is not None, "the injector does not answer samples"
    yield d
    d.close()


def reset(door):
    r = door.set_atomically([("injection_enabled", True)])
    assert r is not None and r.successful, r
    assert door.clear().success
    door.sample()


# ------------------------------------------------------------------------------------------------
# #8 item 2: every field is validated when it is set, also with no kind active; typed fields
# ------------------------------------------------------------------------------------------------
BAD_FIELDS = [
    ("faults.rod_pressure.magnitude", math.nan, ["faults.rod_pressure.magnitude", "nan", "range"]),
    ("faults.rod_pressure.magnitude", "nan", ["faults.rod_pressure.magnitude", ".nan", "expected a double"]),
    ("faults.rod_pressure.duration_s", -1.0, ["faults.rod_pressure.duration_s", "-1.0", ">= 0"]),
    ("faults.rod_pressure.magnitude", "lots", ["faults.rod_pressure.magnitude", "'lots'", "expected a double"]),
    # ranges that ROS descriptors carry are refused by rclpy itself (its reason names min, max, value)
    ("faults.rod_pressure.magnitude", 1e308, ["faults.rod_pressure.magnitude", "1e+308", "Max: 50000000.0"]),
    ("faults.rod_pressure.samples", 2 ** 63 - 1, ["faults.rod_pressure.samples", "9223372036854775807", "Max: 1000"]),
    ("faults.rod_pressure.mean_on_s", 1e-12, ["mean_on_s", "1e-12", "[0.001, 3600]"]),
    ("faults.position.gain", 1e308, ["faults.position.gain", "Max: 10.0"]),
    ("faults.position.magnitude", 0.2, ["faults.position.magnitude", "Max: 0.14"]),
    ("faults.rod_pressure.rate", 1e308, ["faults.rod_pressure.rate", "outside its range"]),
    ("faults.head_pressure.points", [0.0, 1.0, 1.0], ["points", "even length"]),
]


@pytest.mark.parametrize("name, value, words", BAD_FIELDS)
def test_fields_are_validated_when_set_without_a_kind(door, name, value, words):
    reset(door)
    before = door.get()
    assert before[name.rsplit(".", 1)[0] + ".kind"] == ""
    for r in (door.set_one(name, value), door.set_atomically([(name, value)])):
        assert r is not None and not r.successful
        for w in words:
            assert w in r.reason, (w, r.reason)
    assert door.get() == before or all(same(before[k], v) for k, v in door.get().items())


def test_fields_are_typed_and_unset_means_default(door):
    reset(door)
    d = door.describe(["faults.rod_pressure.magnitude", "faults.rod_pressure.samples",
                       "faults.rod_pressure.points", "faults.rod_pressure.kind"])
    assert d["faults.rod_pressure.magnitude"].type == ParameterType.PARAMETER_DOUBLE
    assert d["faults.rod_pressure.samples"].type == ParameterType.PARAMETER_INTEGER
    assert d["faults.rod_pressure.points"].type == ParameterType.PARAMETER_DOUBLE_ARRAY
    assert d["faults.rod_pressure.kind"].type == ParameterType.PARAMETER_STRING
    assert "range" in d["faults.rod_pressure.magnitude"].description
    fr = d["faults.rod_pressure.magnitude"].floating_point_range[0]
    assert (fr.from_value, fr.to_value) == (-F.fault_size_limit("rod_pressure"), F.fault_size_limit("rod_pressure"))
    ir = d["faults.rod_pressure.samples"].integer_range[0]
    assert (ir.from_value, ir.to_value) == (1, F.MAX_DELAY_SAMPLES)
    # unset reads NOT_SET and the kind's default applies (noise: seed 0, uniform)
    assert door.get(["faults.rod_pressure.seed"])["faults.rod_pressure.seed"] is None
    # an integer for a double field is taken as a double (ros2 param set ... magnitude 600)
    r = door.set_one("faults.rod_pressure.magnitude", 600)
    assert r.successful, r.reason
    assert door.get(["faults.rod_pressure.magnitude"])["faults.rod_pressure.magnitude"] == 600.0
    r = door.set_one("faults.rod_pressure.kind", "noise")
    assert r.successful, r.reason
    door.sample()
    inj = [v[2] for v in door.injected(200)]
    assert max(abs(v) for v in inj) <= 600.0 and max(abs(v) for v in inj) > 500.0
    spec = [f.spec for f in door.inj.faults.faults][0]
    assert spec["seed"] == 0 and spec["distribution"] == "uniform"


# ------------------------------------------------------------------------------------------------
# #8 item 3: changing one field of an active fault keeps its onset
# ------------------------------------------------------------------------------------------------
def test_changing_a_field_keeps_the_onset_and_setting_kind_rearms(door):
    reset(door)
    n = 300                                     # a 0.3 s bias (300 samples)
    r = door.set_atomically([("faults.rod_pressure.kind", "bias"), ("faults.rod_pressure.magnitude", 6000.0),
                             ("faults.rod_pressure.duration_s", n * door.T), ("faults.rod_pressure.onset_s", 0.0)])
    assert r.successful, r.reason
    first = door.injected(100)
    r = door.set_one("faults.rod_pressure.magnitude", 3000.0)
    assert r.successful, r.reason
    rest = door.injected(400)
    inj = [v[2] for v in first + rest]
    on = [i for i, v in enumerate(inj) if v != 0.0]
    assert on[0] == 0 and 3000.0 in inj and inj[on[-1]] == 3000.0
    assert len(on) == n, f"the bias ran {len(on)} samples instead of {n}"     # not extended by the change
    # setting the kind again re-arms it from now
    r = door.set_one("faults.rod_pressure.kind", "bias")
    assert r.successful, r.reason
    inj = [v[2] for v in door.injected(n + 50)]
    assert sum(v != 0.0 for v in inj) == n


# ------------------------------------------------------------------------------------------------
# #8 item 4: injection_enabled false removes the active faults; clear is always possible
# ------------------------------------------------------------------------------------------------
def test_disabling_injection_removes_active_faults_and_clear_always_works(door):
    reset(door)
    r = door.set_atomically([("faults.head_pressure.kind", "bias"), ("faults.head_pressure.magnitude", 1000.0)])
    assert r.successful, r.reason
    assert all(v[1] == 1000.0 for v in door.injected(20)[1:])
    r = door.set_one("injection_enabled", False)
    assert r.successful, r.reason
    assert all(v == (0.0, 0.0, 0.0) for v in door.injected(20)[1:])
    assert door.get(["faults.head_pressure.kind"])["faults.head_pressure.kind"] == ""
    r = door.set_one("faults.head_pressure.kind", "bias")
    assert not r.successful and "disabled" in r.reason
    res = door.clear()
    assert res.success, res.message
    assert door.set_one("faults.head_pressure.kind", "").successful    # removing is allowed
    r = door.set_one("injection_enabled", True)
    assert r.successful
    assert door.set_one("faults.head_pressure.kind", "bias").successful
    assert door.injected(5)[-1][1] == 1000.0


# ------------------------------------------------------------------------------------------------
# #8 item 7: an unknown sensor / field / parameter gets a reason that names it
# ------------------------------------------------------------------------------------------------
def test_unknown_sensor_field_and_parameter_are_named(door):
    reset(door)
    before = door.get()
    r = door.set_one("faults.flow.kind", "bias")                 # what ros2 param set sends
    assert not r.successful
    assert "faults.flow.kind" in r.reason and "position, head_pressure, rod_pressure" in r.reason
    r = door.set_atomically([("faults.rod_pressure.wobble", 1.0)])
    assert not r.successful and "wobble" in r.reason and "magnitude" in r.reason
    r = door.set_one("no_such_parameter", 1.0)
    assert not r.successful and "no_such_parameter" in r.reason
    assert door.get() == before
    # and nothing was declared by the refused requests
    assert "faults.flow.kind" not in door.inj._parameters


def test_every_parameter_service_answers_a_request_naming_unknown_parameters(door):
    """get_parameter_types naming an undeclared parameter raised TypeError in the executor (rclpy
    returns the Type enum, not its int, when undeclared parameters are allowed, as on the fault
    injector): the request stopped the node, and a composed graph with every node in it.  Each
    of the read services answers, and the node still injects."""
    from rcl_interfaces.srv import GetParameterTypes, ListParameters
    names = ["no_such_parameter", "", "faults.flow.kind", "injection_enabled"]
    r = door.call(GetParameterTypes, "/fault_injector/get_parameter_types", GetParameterTypes.Request(names=names))
    assert r is not None and list(r.types) == [ParameterType.PARAMETER_NOT_SET] * 3 + [ParameterType.PARAMETER_BOOL]
    assert door.call(GetParameters, "/fault_injector/get_parameters", GetParameters.Request(names=names)) is not None
    assert door.call(DescribeParameters, "/fault_injector/describe_parameters",
                     DescribeParameters.Request(names=names)) is not None
    r = door.call(ListParameters, "/fault_injector/list_parameters",
                  ListParameters.Request(prefixes=["", "x" * 1000], depth=2 ** 63 - 1))
    assert r is not None
    assert door.sample() is not None


# ------------------------------------------------------------------------------------------------
# #9 fuzzing: random requests through the real services
# ------------------------------------------------------------------------------------------------
_floats = st.one_of(st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 1e-300, -0.0, 0.0, 1e-12,
                                     6000.0, 0.5, 2.0, 1e9]), st.floats(allow_nan=True, allow_infinity=True))
_ints = st.one_of(st.sampled_from([0, 1, -1, 2 ** 63 - 1, -2 ** 63, 1000, 1001, 20]), st.integers(-2 ** 63, 2 ** 63 - 1))
_strs = st.one_of(st.sampled_from(list(F.FAULT_KINDS) + ["", "none", "nan", ".nan", "inf", "uniform", "gaussian",
                                                          "hold", "zero", "wobble"]), st.text(max_size=12))
VALUES = st.one_of(_floats, _ints, _strs, st.booleans(),
                   st.lists(st.floats(-1e9, 1e9, allow_nan=False), min_size=0, max_size=8),
                   st.lists(_floats, min_size=1, max_size=6), st.lists(_ints, min_size=1, max_size=4))
NAMES = st.one_of(
    st.builds(lambda s, f: f"faults.{s}.{f}", st.sampled_from(SENSORS), st.sampled_from(FIELDS)),
    st.builds(lambda s, f: f"faults.{s}.{f}", st.sampled_from(["flow", "", "rod_pressure.x"]),
              st.sampled_from(FIELDS + ("bogus",))),
    st.sampled_from(["injection_enabled", "mode", "scenario", "diagnostics_period_samples", "undeclared"]))
#: a request: 1-4 parameters set atomically (or one at a time as ros2 param set does)
REQUESTS = st.tuples(st.lists(st.tuples(NAMES, VALUES), min_size=1, max_size=4), st.booleans())
#: bias towards well-formed fault requests so that accepted changes are exercised too
GOOD = st.builds(lambda s, kind, mag, dur: [(f"faults.{s}.kind", kind), (f"faults.{s}.magnitude", mag),
                                           (f"faults.{s}.gain", 1.5), (f"faults.{s}.rate", 10.0),
                                           (f"faults.{s}.samples", 5), (f"faults.{s}.mean_on_s", 0.01),
                                           (f"faults.{s}.mean_off_s", 0.02), (f"faults.{s}.duration_s", dur),
                                           (f"faults.{s}.points", [0.0, mag, 0.1, -mag])],
                 st.sampled_from(SENSORS), st.sampled_from(list(F.FAULT_KINDS) + [""]),
                 st.one_of(st.floats(-1e4, 1e4), st.floats(0.0, 1e-2)), st.sampled_from([math.inf, 0.05, 1.0]))
CASES = st.one_of(REQUESTS, st.tuples(GOOD, st.just(True)))


def fuzz_case(door, case, counts):
    """One fuzz case: the properties of #9 (reply <= 2 s, a reason on each refusal, no state change on a
    refusal, finite output within the sensor ranges after an accepted change, the node alive)."""
    params, atomic = case
    before = door.get()
    faults_before = [f.spec for f in door.inj.faults.faults] + [f.spec for f in door.inj.pending.values() if f]
    if atomic:
        results = [door.set_atomically(params)]
    else:
        results = [door.set_one(n, v) for n, v in params]
    counts["cases"] += 1
    assert all(r is not None for r in results), f"no reply within {REPLY_S} s to {params}"
    ok = [r.successful for r in results]
    counts["accepted"] += sum(ok)
    counts["refusals"] += len(ok) - sum(ok)
    for r in results:
        if not r.successful:
            assert r.reason.strip(), f"refusal without a reason: {params}"
    if atomic and not ok[0]:
        after = door.get()
        assert all(same(before[k], after[k]) for k in before), f"refused {params} changed the parameters"
        assert [f.spec for f in door.inj.faults.faults] + [f.spec for f in door.inj.pending.values() if f] \
            == faults_before, f"refused {params} changed the faults"
    for _ in range(3):
        y = door.sample()
        assert y is not None, f"no output sample after {params}"
        assert all(math.isfinite(v) for v in y), (params, y)
        assert all(F.in_range(s, v) for s, v in zip(SENSORS, y)), (params, y)


@settings(max_examples=200, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck),
          database=None)
@seed(8)
@given(case=CASES)
def test_fuzz_parameter_services(door, case):
    counts = FUZZ_COUNTS
    fuzz_case(door, case, counts)
    if counts["cases"] % 50 == 0:
        print(f"fuzz: {counts}")
    if not door.inj.enabled and counts["cases"] % 7 == 0:
        door.set_one("injection_enabled", True)     # keep most cases in the enabled state


FUZZ_COUNTS = {"cases": 0, "accepted": 0, "refusals": 0}


def test_fuzz_controller_and_estimator_parameter_services(tmp_path):
    """The controller's and estimator's parameters (mostly read-only today; diagnostics_period_samples
    is dynamic) through their real services: a reply within 2 s, a reason on each refusal, no change
    on a refusal, and both nodes still answer."""
    import rclpy
    from rcl_interfaces.srv import ListParameters
    from rclpy.context import Context
    from rclpy.node import Node
    from rclpy.parameter import Parameter

    from eha_ftc_ros.nodes import common as c
    from eha_ftc_ros.nodes.controller_node import ControllerNode
    from eha_ftc_ros.nodes.estimator_node import EstimatorNode

    ctx = Context()
    rclpy.init(context=ctx, domain_id=next_domain())
    sc = temp_scenario(tmp_path, duration_s=1.0, faults=[])
    over = [Parameter("scenario", value=str(sc)), Parameter("mode", value="realtime")]
    nodes = {"controller": ControllerNode(context=ctx, parameter_overrides=over),
             "estimator": EstimatorNode(context=ctx, parameter_overrides=over)}
    cli = Node("fuzz_client", context=ctx)
    ex = c.make_executor(ctx)
    for n in list(nodes.values()) + [cli]:
        ex.add_node(n)
    clients = {}
    counts = {"cases": 0, "refusals": 0, "accepted": 0}

    def call(srv, name, req):
        if name not in clients:
            clients[name] = cli.create_client(srv, name)
            assert clients[name].wait_for_service(timeout_sec=10.0), name
        fut = clients[name].call_async(req)
        t_end = time.monotonic() + REPLY_S
        while not fut.done() and time.monotonic() < t_end:
            ex.spin_once(timeout_sec=0.01)
        assert fut.done(), f"{name}: no reply within {REPLY_S} s"
        return fut.result()

    try:
        names = {n: sorted(call(ListParameters, f"/{n}/list_parameters", ListParameters.Request()).result.names)
                 for n in nodes}
        # a statically typed parameter without a value (the estimator's gains.* when no --params-file
        # set them) makes get_parameters answer nothing for the whole request: compare the others
        readable = {n: [p for p in names[n] if call(GetParameters, f"/{n}/get_parameters",
                                                    GetParameters.Request(names=[p])).values] for n in nodes}

        def get(n):
            r = call(GetParameters, f"/{n}/get_parameters", GetParameters.Request(names=readable[n]))
            assert len(r.values) == len(readable[n])
            return [value_of(v) for v in r.values]

        @settings(max_examples=120, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck),
                  database=None)
        @seed(11)
        @given(node=st.sampled_from(sorted(nodes)), data=st.data())
        def case(node, data):
            name = data.draw(st.one_of(st.sampled_from(names[node]), st.sampled_from(["bogus", "gains.X"])))
            value = data.draw(VALUES)
            before = get(node)
            req = SetParameters.Request(parameters=[ParameterMsg(name=name, value=pval(value))])
            r = call(SetParameters, f"/{node}/set_parameters", req).results[0]
            counts["cases"] += 1
            if r.successful:
                counts["accepted"] += 1
                return
            counts["refusals"] += 1
            assert r.reason.strip(), (name, value)
            after = get(node)
            assert all(same(a, b) for a, b in zip(before, after)), f"refused {name}={value!r} changed a parameter"

        case()
        print(f"\ncontroller/estimator fuzz: {counts}")
        assert counts["refusals"] > 50
    finally:
        for n in list(nodes.values()) + [cli]:
            ex.remove_node(n)
            n.destroy_node()
        ex.shutdown()
        rclpy.try_shutdown(context=ctx)
