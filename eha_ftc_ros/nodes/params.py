"""Parameter declaration of the EHA nodes: common parameters, the estimator's gains, the
physical parameters ``plant.<name>``, and the Setup they resolve to.

Dynamic (take effect at once): ``diagnostics_period_samples`` (every node), the plant's
``watchdog_samples``, the controller's ``ftc_enabled`` and ``estimate_timeout_samples``, the
estimator's ``input_timeout_samples``, the fault injector's fault fields and
``injection_enabled``.  Everything else is read-only (set at start with ``-p`` or
``--params-file``); ``ros2 param set`` on it is refused.
"""
from __future__ import annotations

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType)
from rclpy.exceptions import ParameterException
from rclpy.parameter import Parameter

from ..core.simulate import Scenario, Setup, load_setup, package_config_dir
from .fault_params import a_type

MODES = ("lockstep", "realtime")


T = ParameterType


def default_scenario() -> str:
    return str(package_config_dir() / "scenarios" / "paper.yaml")


def declare(node, name, value, description, *, ptype=None, int_range=None, float_range=None,
            read_only=False, dynamic=False):
    """declare_parameter with a ParameterDescriptor (description, type, range)."""
    d = ParameterDescriptor(description=description, read_only=read_only, dynamic_typing=dynamic)
    if ptype is not None:
        d.type = ptype
    if int_range is not None:
        d.integer_range = [IntegerRange(from_value=int_range[0], to_value=int_range[1], step=1)]
    if float_range is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float(float_range[0]),
                                                     to_value=float(float_range[1]), step=0.0)]
    try:
        return node.declare_parameter(name, value, d).value
    except ParameterException as exc:  # a -p / params-file value the descriptor refuses
        raise ValueError(declare_problem(name, exc, int_range if int_range is not None else float_range)) from None


def declare_problem(name: str, exc: Exception, allowed=None) -> str:
    """One line for a start-up value of parameter ``name`` that its descriptor refuses: rclpy's
    own read "Invalid parameter value (0.0) for parameter. Reason: Parameter rate_hz out of range
    Min: 1.0, Max: 20000.0, value: 0.0: rate_hz"."""
    import re
    text = str(exc)
    if text.endswith(f": {name}"):
        text = text[:-len(name) - 2]
    m = re.match(r"Invalid parameter value \((.*)\) for parameter\. Reason: ", text)
    if m and allowed is not None:
        return f"parameter {name}: {m.group(1)} is outside [{allowed[0]:g}, {allowed[1]:g}]"
    m = re.match(r"Trying to set parameter '[^']*' to '(.*)' of type '(\w+)', expecting type '(\w+)'", text)
    if m:
        return f"parameter {name}: {m.group(1)!r} is {a_type(m.group(2))}, expected {a_type(m.group(3))}"
    return f"parameter {name}: {text}"


def on_dynamic(node, setters: dict) -> None:
    """After a successful set of parameter ``name`` (type and range already checked by its
    descriptor), call ``setters[name](value)``: the new value takes effect at once."""
    def post(params):
        for prm in params:
            f = setters.get(prm.name)
            if f is not None:
                f(prm.value)
    node.add_post_set_parameters_callback(post)


def declare_common(node) -> dict:
    """scenario, config_dir, mode, log_path, exit_at_end; returns their values."""
    p = {
        "scenario": declare(node, "scenario", default_scenario(), "scenario YAML (reference, faults, duration)",
                            ptype=T.PARAMETER_STRING, read_only=True),
        "config_dir": declare(node, "config_dir", str(package_config_dir()),
                              "directory of eha_params/estimator/controller/uio_gains.yaml",
                              ptype=T.PARAMETER_STRING, read_only=True),
        "mode": declare(node, "mode", "lockstep", "lockstep (plant waits for each command) or realtime",
                        ptype=T.PARAMETER_STRING, read_only=True),
        "log_path": declare(node, "log_path", "", "lockstep: write this node's samples to this .npz at the end",
                            ptype=T.PARAMETER_STRING, read_only=True),
        "exit_at_end": declare(node, "exit_at_end", True, "lockstep: stop the node after the last sample",
                               ptype=T.PARAMETER_BOOL, read_only=True),
        "diagnostics_period_samples": declare(node, "diagnostics_period_samples", 100,
                                              "publish /diagnostics every this many samples (dynamic)",
                                              ptype=T.PARAMETER_INTEGER, int_range=(1, 1000000)),
    }
    on_dynamic(node, {"diagnostics_period_samples": lambda v: p.__setitem__("diagnostics_period_samples", v)})
    if p["mode"] not in MODES:
        raise ValueError(f"parameter mode must be one of {MODES}, got {p['mode']!r}")
    # use_sim_time is left to the user, in lockstep too: a node takes every time it uses from the
    # sample stamps (t_k = k T), never from its ROS clock, so sim time changes nothing but the clock
    # tools read -- and costs a /clock callback per node per sample (a third of the four-process
    # graph's CPU, docs/interfaces.md "Performance")
    return p


#: estimator parameters that a gains file (synthesize_gains, ``--params-file``) sets: name -> (type, description)
GAIN_PARAMS = {
    "measured_outputs": (Parameter.Type.STRING_ARRAY, "sensors the gains were designed for"),
    "faulty_sensors": (Parameter.Type.STRING_ARRAY, "faultable sensors the gains were designed for"),
    "gains.K": (Parameter.Type.DOUBLE_ARRAY, "observer gain K, row-major, physical units"),
    "gains.K_rows": (Parameter.Type.INTEGER, "rows of K (n + q)"),
    "gains.K_cols": (Parameter.Type.INTEGER, "columns of K (p)"),
    "gains.K_scaled": (Parameter.Type.DOUBLE_ARRAY, "K in the LMI's scaled coordinates"),
    "certificate.config_hash": (Parameter.Type.STRING, "hash of the plant + estimator config of the gains"),
    "certificate.rho_N": (Parameter.Type.DOUBLE, "spectral radius of N certified by synthesize_gains"),
    "residual_gate.threshold_low": (Parameter.Type.DOUBLE_ARRAY, "alpha = 0 below this filtered |r| (per faulty sensor)"),
    "residual_gate.threshold_high": (Parameter.Type.DOUBLE_ARRAY, "alpha = 1 above this filtered |r|"),
    "residual_gate.filter_time_constant_s": (Parameter.Type.DOUBLE, "attack time constant of the |r| filter"),
    "residual_gate.release_time_constant_s": (Parameter.Type.DOUBLE, "release time constant of the |r| filter"),
    "residual_gate.arm_after_s": (Parameter.Type.DOUBLE, "alpha stays 0 for this long after start"),
    "residual_gate.baseline_window_s": (Parameter.Type.DOUBLE, "healthy baseline and noise level: this window before arming"),
    "residual_gate.noise_multiplier": (Parameter.Type.DOUBLE, "thresholds += this x fault_noise_gain x measured noise std"),
    "residual_gate.fault_noise_gain": (Parameter.Type.DOUBLE, "fault-estimate noise std per unit innovation std"),
    "monitor.innovation_bound": (Parameter.Type.DOUBLE_ARRAY, "divergence: healthy-channel innovation beyond this ..."),
    "monitor.samples": (Parameter.Type.INTEGER, "... for this many consecutive samples"),
}


def drop_dumped_unset(node, names) -> None:
    """Before ``names`` (parameters with a type but no value) are declared: an override that is
    the string 'null' is what ``ros2 param dump`` wrote for an unset one (rcl reads YAML's null back
    as that string), so it means unset, not a value of the wrong type that stops the node."""
    from .fault_params import is_dumped_unset
    over = getattr(node, "_parameter_overrides", {})  # rclpy's: -p, --params-file, parameter_overrides
    for name in names:
        q = over.get(name)
        if q is not None and is_dumped_unset(q.type_.name, q.value):
            del over[name]


def declare_gains(node) -> dict | None:
    """Declare the gains parameters; return them as the nested ros__parameters mapping of a gains
    file when ``--params-file uio_gains.yaml`` set them, or None (then the scenario's gains file
    under config_dir is used).  A dumped ``null`` is unset (drop_dumped_unset)."""
    drop_dumped_unset(node, GAIN_PARAMS)
    vals = {}
    for name, (ptype, doc) in GAIN_PARAMS.items():
        d = ParameterDescriptor(description=doc, read_only=True, type=ptype.value)
        vals[name] = node.declare_parameter(name, ptype, d).value
    if vals["gains.K"] is None:
        given = sorted(k for k, v in vals.items() if v is not None)
        if given:  # they were dropped without a word while `ros2 param get` showed them
            raise ValueError(f"gains parameter(s) {', '.join(given)} set without gains.K: the gains are taken "
                             "whole (--params-file with the file that synthesize_gains wrote, then -p to change "
                             "a value of it) or not at all (the scenario's gains file)")
        return None
    missing = [k for k, v in vals.items() if v is None and k != "gains.K_scaled"]
    if missing:
        raise ValueError(f"gains parameters incomplete (missing {missing}): pass the whole file "
                         "that synthesize_gains wrote with --params-file")
    out: dict = {}
    for name, v in vals.items():
        parts = name.split(".")
        tgt = out
        for part in parts[:-1]:
            tgt = tgt.setdefault(part, {})
        tgt[parts[-1]] = list(v) if isinstance(v, (list, tuple)) or hasattr(v, "tolist") else v
    return out


def load(p: dict, gains: dict | None = None) -> Setup:
    """Setup from the scenario and config_dir; ``gains`` (from declare_gains) overrides the
    scenario's gains file and must belong to the same configuration (hash, shape, rho(N))."""
    sc = Scenario.from_yaml(p["scenario"])
    if gains is not None:
        over = {k: tuple(gains[k]) for k in ("measured_outputs", "faulty_sensors")}
        mine = {k: tuple(sc.estimator.get(k, ())) or None for k in over}
        setup = load_setup(sc, p["config_dir"] or None, gains=gains, gains_source="--params-file gains")
        est = setup.design.est
        if (tuple(est.measured_outputs), tuple(est.faulty_sensors)) != (over["measured_outputs"], over["faulty_sensors"]):
            raise ValueError(f"gains are for measured={list(over['measured_outputs'])} faulty="
                             f"{list(over['faulty_sensors'])}, the scenario runs measured="
                             f"{list(est.measured_outputs)} faulty={list(est.faulty_sensors)} ({mine})")
        return setup
    return load_setup(sc, p["config_dir"] or None)


def declare_plant_params(node, setup: Setup, true_plant: bool, estimator: bool = False) -> Setup:
    """Declare every physical parameter as ``plant.<name>`` (description, unit in the name, range),
    defaulting to config/eha_params.yaml (plus the scenario's plant_overrides for the simulated
    plant).  Values set with ``-p`` or ``--params-file`` take effect: for the plant node they change
    the simulated plant; for the estimator and controller they change the model, and gains that
    were not made for that model are refused."""
    import dataclasses

    from ..core.params import ConfigError, PlantParams
    from ..core.simulate import with_model
    base = setup.true_plant if true_plant else setup.plant_cfg.plant
    vals = {}
    for f in dataclasses.fields(PlantParams):
        lo, hi = f.metadata["range"]
        v = getattr(base, f.name)
        if f.name == "substeps":
            vals[f.name] = declare(node, "plant." + f.name, int(v), f.metadata["doc"], ptype=T.PARAMETER_INTEGER,
                                   int_range=(int(lo), int(hi)), read_only=True)
        else:
            vals[f.name] = declare(node, "plant." + f.name, float(v), f.metadata["doc"], ptype=T.PARAMETER_DOUBLE,
                                   float_range=(lo, hi), read_only=True)
    try:
        params = PlantParams(**vals)
    except ConfigError as exc:
        raise ValueError(f"plant parameters: {exc}") from None
    if params == base:
        return setup
    if true_plant:
        return dataclasses.replace(setup, true_plant=params)
    return with_model(setup, params, rebuild_estimator=estimator)


def subscriber_counts(items) -> list:
    """The plant's ``wait_for_subscribers`` entries as [(topic, count)] (topics.topic_counts)."""
    from ..interfaces.topics import topic_counts
    return topic_counts(items, "wait_for_subscribers", "/eha_ftc_ros/recorder_ready:1")


def n_samples(setup: Setup) -> int:
    return int(round(setup.scenario.duration_s / setup.plant_cfg.sample_period_s)) + 1


class UnsetReadsNotSet:
    """Node mixin: a parameter declared with a type but no value reads NOT_SET instead of raising
    ParameterUninitializedException, so ``ros2 param get`` / ``dump`` work on it (rclpy's
    get_parameters service would otherwise answer nothing for the whole request)."""

    def get_parameter(self, name):
        from rclpy.exceptions import ParameterUninitializedException
        try:
            return super().get_parameter(name)
        except ParameterUninitializedException:
            return Parameter(name, Parameter.Type.NOT_SET, None)

