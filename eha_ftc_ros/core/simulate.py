"""The offline closed loop: the one place that wires the core together.

Per sample k (t_k = k T), exactly the order the lockstep node graph uses:

    plant state x_k -> sensors (healthy) -> faults (faulted readings y_k)
    -> UIO.correct(y_k) -> residual gate alpha_k -> Controller.step -> u_k
    -> UIO.predict(u_k) -> plant advances to x_{k+1} with u_k held.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from . import metrics
from .controller import Controller, ControllerParams, ReferenceParams, load_controller_config
from .estimator import FaultEstimator, MonitorParams, ResidualGateParams
from .faults import SENSOR_NAMES, FaultSet
from .params import ConfigError, PlantConfig, PlantParams, load_plant_config, load_yaml
from .plant import Plant, equilibrium
from .sensors import SensorSuite
from .synthesis import Design, EstimatorConfig, build_design, check_gains, load_estimator_config, load_gains

SCENARIO_KEYS = {"name", "description", "duration_s", "reference", "faults", "sensor_noise",
                 "plant_overrides", "estimator", "controller_mode", "windows_s"}
#: keys of a scenario's ``reference:`` (ReferenceParams) and ``estimator:`` (the estimator file and
#: gains file under the config dir, plus EstimatorConfig overrides)
REFERENCE_KEYS = tuple(f.name for f in dataclasses.fields(ReferenceParams))
PLANT_FIELDS = {f.name for f in dataclasses.fields(PlantParams)}
ESTIMATOR_OVERRIDE_KEYS = ("file", "gains") + tuple(f.name for f in dataclasses.fields(EstimatorConfig))


def package_config_dir() -> Path:
    """config/ of the source tree, or share/eha_ftc_ros/config of an install."""
    here = Path(__file__).resolve().parents[2] / "config"
    if here.is_dir():
        return here
    try:
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory("eha_ftc_ros")) / "config"
    except Exception:  # noqa: BLE001 - no ament index: fall back to the source path
        return here


@dataclass
class Scenario:
    name: str
    duration_s: float
    reference: ReferenceParams
    faults: list
    sensor_noise: dict
    plant_overrides: dict
    estimator: dict               # overrides of measured_outputs/faulty_sensors/design and gains path
    controller_mode: str
    windows_s: list
    path: Path | None = None

    @classmethod
    def from_yaml(cls, path: str | Path) -> "Scenario":
        path = Path(path)
        return cls.from_dict(load_yaml(path, f"scenario {path}"), path)

    @classmethod
    def from_dict(cls, doc: Any, path: str | Path | None = None) -> "Scenario":
        """A scenario from its YAML mapping (validated; errors name ``path`` or the scenario)."""
        where = str(path) if path is not None else str(doc.get("name", "(unnamed)") if isinstance(doc, dict) else "(unnamed)")
        path = Path(path) if path is not None else None
        if not isinstance(doc, dict):
            raise ConfigError(f"scenario {where}: expected a mapping")
        unknown = sorted(set(doc) - SCENARIO_KEYS)
        if unknown:
            raise ConfigError(f"scenario {where}: unknown key(s) {unknown}")
        for key, kind in (("faults", list), ("sensor_noise", dict), ("plant_overrides", dict), ("estimator", dict),
                          ("reference", dict), ("windows_s", list)):
            v = doc.get(key)  # the wrong type was "'int' object is not iterable" and the like
            if (v is not None or key == "windows_s" and key in doc) and not isinstance(v, kind):
                raise ConfigError(f"scenario {where}: {key} must be a {'list' if kind is list else 'mapping'}"
                                  f"{' of [start_s, end_s] pairs' if key == 'windows_s' else ''}, got {v!r}")
        from .faults import MAX_FAULTS
        if isinstance(doc.get("faults"), list) and len(doc["faults"]) > MAX_FAULTS:
            raise ConfigError(f"scenario {where}: {len(doc['faults'])} faults, at most {MAX_FAULTS}")
        w = doc.get("windows_s")
        if isinstance(w, list):
            for i, x in enumerate(w):
                if not isinstance(x, (list, tuple)):
                    raise ConfigError(f"scenario {where}: windows_s[{i}] must be a [start_s, end_s] pair, got {x!r}")
        unknown = sorted(set(doc.get("plant_overrides") or {}) - PLANT_FIELDS)
        if unknown:  # was the dataclass's TypeError, or an AttributeError traceback for {scale: s}
            raise ConfigError(f"scenario {where}: unknown plant parameter(s) {unknown} in plant_overrides "
                              "(the names are those of config/eha_params.yaml)")
        for key, known in (("reference", REFERENCE_KEYS), ("estimator", ESTIMATOR_OVERRIDE_KEYS)):
            for k in doc.get(key) or {}:  # a mapping (checked above) or absent
                if k not in known:
                    raise ConfigError(f"scenario {where}: unknown key {k!r} in {key} (known: {', '.join(known)})")
        est = doc.get("estimator") or {}
        for k in ("file", "gains"):  # file names in the config directory (a number was a TypeError)
            if k in est and not (isinstance(est[k], str) and est[k].strip()):
                raise ConfigError(f"scenario {where}: estimator.{k} must be a file name in the config "
                                  f"directory, got {est[k]!r}")
        for k in ("measured_outputs", "faulty_sensors"):
            if k in est:
                from .synthesis import check_sensor_list
                try:
                    check_sensor_list(f"estimator.{k}", est[k])
                except ConfigError as exc:
                    raise ConfigError(f"scenario {where}: {exc}") from None
        def real(key, v):  # float() took true as 1 s and '2' as 2 s
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                from .params import yaml_float_hint
                raise ConfigError(f"scenario {where}: {key} must be a number, got {v!r}{yaml_float_hint(v)}")
            return float(v)
        name = doc.get("name")  # name: with no value is YAML null ("None" as a name before)
        if name is not None and (isinstance(name, bool) or not isinstance(name, (str, int, float))):
            raise ConfigError(f"scenario {where}: name must be a string, got {name!r}")
        duration = real("duration_s", doc.get("duration_s", 25.0))
        windows = [[real(f"windows_s[{i}] = {w!r}: each bound", x) for x in w] for i, w in enumerate(doc.get("windows_s", metrics.PAPER_WINDOWS_S))]
        try:
            sc = cls(name=str(name if name is not None else (path.stem if path else "scenario")), duration_s=duration,
                     reference=ReferenceParams(**(doc.get("reference") or {})), faults=list(doc.get("faults") or []),
                     sensor_noise=dict(doc.get("sensor_noise") or {}),
                     plant_overrides=dict(doc.get("plant_overrides") or {}),
                     estimator=dict(doc.get("estimator") or {}),
                     controller_mode=str(doc.get("controller_mode", "pressure")),
                     windows_s=windows,
                     path=path)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"scenario {where}: {exc}") from None
        if not (math.isfinite(sc.duration_s) and 0 < sc.duration_s <= 3600):
            raise ConfigError(f"scenario {where}: duration_s must be in (0, 3600], got {sc.duration_s}")
        try:
            FaultSet.from_specs(sc.faults)        # validate now, with a clear message
            SensorSuite.from_dict(sc.sensor_noise)
        except ConfigError as exc:
            raise ConfigError(f"scenario {where}: {exc}") from None
        try:
            sc.windows_s = metrics.check_windows(sc.windows_s)
        except ConfigError as exc:
            raise ConfigError(f"scenario {where}: windows_s: {exc}") from None
        for i, (lo, hi) in enumerate(sc.windows_s):  # a window past the run would be n/a or cut short
            if not (0.0 <= lo and hi <= sc.duration_s * (1 + 1e-12)):
                raise ConfigError(f"scenario {where}: windows_s[{i}] = [{lo:g}, {hi:g}] is not inside the run "
                                  f"[0, duration_s = {sc.duration_s:g}]"
                                  + ("" if "windows_s" in doc else " (the default paper windows; set windows_s)"))
        return sc


@dataclass
class Setup:
    """Everything a run needs, resolved from the config files (shared by simulate and the nodes)."""

    plant_cfg: PlantConfig            # the estimator's / controller's model
    true_plant: PlantParams           # the simulated plant (model + scenario overrides)
    design: Design
    gains: dict
    gate_params: ResidualGateParams
    ctrl_params: ControllerParams
    scenario: Scenario
    monitor_params: MonitorParams | None = None

    def fault_estimator(self) -> FaultEstimator:
        """A fresh estimator (observer, baseline, gate, monitor) for this setup."""
        return FaultEstimator(self.design, self.gains["K"], self.gate_params, self.monitor_params,
                              self.plant_cfg.sample_period_s)


def gains_file_for(scenario: Scenario, config_dir: str | Path | None = None) -> Path:
    """The gains file a scenario uses (``estimator.gains``, default uio_gains.yaml)."""
    cdir = Path(config_dir) if config_dir else package_config_dir()
    return cdir / scenario.estimator.get("gains", "uio_gains.yaml")


def load_setup(scenario: Scenario, config_dir: str | Path | None = None, gains: dict | None = None,
               gains_source: str = "estimator parameters") -> Setup:
    """Resolve a scenario against the config files.  ``gains``: the estimator's ros__parameters
    (e.g. from ``--params-file uio_gains.yaml``) to use instead of the scenario's gains file;
    they are checked against the configuration exactly as a file is."""
    cdir = Path(config_dir) if config_dir else package_config_dir()
    plant_cfg = load_plant_config(cdir / "eha_params.yaml")
    est_over = dict(scenario.estimator)
    est_file = cdir / est_over.pop("file", "estimator.yaml")
    gains_file = cdir / est_over.pop("gains", "uio_gains.yaml")
    est = load_estimator_config(est_file, **est_over)
    design = build_design(plant_cfg, est)
    if gains is None:
        gains = load_gains(gains_file, design)
        where = str(gains_file)
    else:
        gains = check_gains(gains, design, gains_source)
        where = gains_source
    gate = gate_params_from(gains, where)
    monitor = monitor_params_from(gains, where)
    ctrl, _ = load_controller_config(cdir / "controller.yaml")
    ctrl = ControllerParams(**{**ctrl.__dict__, "mode": scenario.controller_mode})
    try:
        true_plant = plant_cfg.plant.replace(**scenario_overrides(plant_cfg.plant, scenario.plant_overrides))
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"scenario {scenario.name}: plant_overrides: {exc}") from None
    check_reference(scenario, true_plant, plant_cfg.sample_period_s)
    check_duration_samples(scenario, plant_cfg.sample_period_s)
    check_window_samples(scenario, plant_cfg.sample_period_s)
    check_fault_samples(scenario, plant_cfg.sample_period_s)
    return Setup(plant_cfg, true_plant, design, gains, gate, ctrl, scenario, monitor)


def check_duration_samples(scenario: Scenario, T: float) -> None:
    """Refuse a duration that is not a whole number of samples: the run has the samples t_k = k T,
    k = 0 .. round(duration_s / T), so 2.0006 s at 1 ms ran to t = 2.001 s, past the run's end and its
    last window, and a fault at 2.0006 s was counted as missed."""
    n = scenario.duration_s / T
    if abs(n - round(n)) > 1e-6 or round(n) < 1:
        lo, hi = math.floor(n) * T, math.ceil(n) * T
        raise ConfigError(f"scenario {scenario.name}: duration_s = {scenario.duration_s:g} is not a whole number "
                          f"of samples (T = {T:g} s): use " + (f"{lo:g} or {hi:g}" if lo > 0 else f"{hi:g}"))


def check_fault_samples(scenario: Scenario, T: float) -> None:
    """Refuse, with one line, a fault that is active at no sample of the run (t_k = k T, k = 0 ..
    round(duration_s / T)): an onset after the run, a zero duration, a span between two samples.
    Such a scenario ran fault-free and was reported 'missed n/a (no fault)'."""
    n_last = int(round(scenario.duration_s / T))
    for i, f in enumerate(FaultSet.from_specs(scenario.faults).faults):
        k = max(0, math.ceil(f.onset_s / T))
        while k * T < f.onset_s:          # t_k = k * T exactly as run() computes it
            k += 1
        while k > 0 and (k - 1) * T >= f.onset_s:
            k -= 1
        if k > n_last or not f.is_active(k * T):
            raise ConfigError(f"scenario {scenario.name}: faults[{i}] ({f.kind} on {f.sensor}, onset_s = {f.onset_s:g}, "
                              f"duration_s = {f.end_s - f.onset_s:g}) is active at no sample of the run "
                              f"[0, {scenario.duration_s:g}] s (sample period {T:g} s)")


def check_window_samples(scenario: Scenario, T: float) -> None:
    """Refuse, with one line, an evaluation window without a sample (lo <= k T < hi; the last
    window includes hi): its row was 'n/a n/a n/a' in the table and null in results.json."""
    ws = scenario.windows_s
    for i, (lo, hi) in enumerate(ws):
        k0 = math.ceil(lo / T - 1e-9)
        last = i == len(ws) - 1
        if not (k0 * T < hi - 1e-12 * T or (last and k0 * T <= hi + 1e-9 * T)):
            raise ConfigError(f"scenario {scenario.name}: windows_s[{i}] = [{lo:g}, {hi:g}] holds no sample "
                              f"(sample period {T:g} s)")


def pump_limited_speed_m_s(p: PlantParams) -> float:
    """The fastest steady piston speed the pump can drive: its largest flow over the head area
    (the head chamber's flow is the pump's in both directions)."""
    return p.pump_displacement_m3_per_rad * p.pump_speed_limit_rad_s / p.area_head_m2


def check_reference(scenario: Scenario, plant: PlantParams, T: float | None = None) -> None:
    """Refuse, with one line, a reference the simulated plant cannot follow from t = 0: a peak speed
    |A w| at or beyond the pump-limited speed (the run starts in the steady state moving at
    v_ref(0) = A w, which does not exist there: the run died with a RuntimeError traceback from the
    root finder), or any other reference without a steady state at t = 0; and, with the sample
    period ``T``, a frequency at or above Nyquist (pi / T): sampled, it is another, aliased signal
    (a 1-um reference at 10^4 rad/s gave 8-12 mm errors and 18 observer resets)."""
    r = scenario.reference
    if T is not None and abs(r.frequency_rad_s) >= math.pi / T:
        raise ConfigError(f"scenario {scenario.name}: reference frequency_rad_s = {r.frequency_rad_s:g} is at or "
                          f"above the Nyquist frequency pi / T = {math.pi / T:.1f} rad/s of the {T:g}-s sample "
                          "period: the sampled reference would be aliased")
    v_peak = abs(r.amplitude_m * r.frequency_rad_s)
    v_max = pump_limited_speed_m_s(plant)
    if v_peak >= v_max:
        raise ConfigError(f"scenario {scenario.name}: reference peak speed |amplitude_m x frequency_rad_s| = "
                          f"{v_peak * 1e3:.1f} mm/s is not below the plant's pump-limited speed {v_max * 1e3:.1f} mm/s "
                          "(pump displacement x speed limit / head area); the declared envelope is "
                          "config/envelope.yaml max_speed_m_s")
    xr0, vr0, _, _ = r.at(0.0)
    try:
        equilibrium(plant, xr0, vr0)
    except RuntimeError as exc:
        raise ConfigError(f"scenario {scenario.name}: the plant has no steady state on the reference at t = 0 "
                          f"(x = {xr0 * 1e3:.1f} mm, v = {vr0 * 1e3:.1f} mm/s): {str(exc).splitlines()[0]}") from None


def with_model(setup: Setup, model: PlantParams, rebuild_estimator: bool = True) -> Setup:
    """The setup with another plant *model*.  For the estimator (``rebuild_estimator``) the design is
    rebuilt and the gains are checked against it again (they carry the hash of the model they were
    made for); the controller only needs the model itself."""
    if model == setup.plant_cfg.plant:
        return setup
    plant_cfg = PlantConfig(model, setup.plant_cfg.sample_period_s)
    if not rebuild_estimator:
        return dataclasses.replace(setup, plant_cfg=plant_cfg)
    design = build_design(plant_cfg, setup.design.est)
    gains = check_gains(setup.gains, design, "gains (with the plant model set by parameters)")
    return dataclasses.replace(setup, plant_cfg=plant_cfg, design=design, gains=gains)


def scenario_overrides(p: PlantParams, over: dict) -> dict:
    """plant_overrides entries are absolute values, or ``{scale: s}`` relative to the model."""
    out = {}
    for k, v in over.items():
        if isinstance(v, dict) and set(v) == {"scale"}:
            scale = v["scale"]
            if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not math.isfinite(scale):
                raise ValueError(f"{k}: scale must be a finite number, got {v['scale']!r}")
            out[k] = getattr(p, k) * scale
        else:
            out[k] = v
    return out


def _gains_block(gains: dict, key: str, cls, where: str):
    """``cls(**gains[key])`` with one-line errors naming the gains source and the block."""
    g = gains.get(key)
    if not isinstance(g, dict):
        raise ConfigError(f"{where}: no {key} block (regenerate the gains with synthesize_gains)")
    try:
        return cls(**g)
    except TypeError as exc:
        raise ConfigError(f"{where}: {key}: {exc}") from None


def gate_params_from(gains: dict, where: str) -> ResidualGateParams:
    return _gains_block(gains, "residual_gate", ResidualGateParams, where)


def monitor_params_from(gains: dict, where: str) -> MonitorParams:
    return _gains_block(gains, "monitor", MonitorParams, where)


@dataclass
class RunLog:
    t: np.ndarray
    x: np.ndarray          # (N, 4) true state
    x_ref: np.ndarray
    y: np.ndarray          # (N, 3) readings after faults
    healthy: np.ndarray    # (N, 3) readings before faults
    xhat: np.ndarray       # (N, 4)
    fhat: np.ndarray       # (N, q)
    f_true: np.ndarray     # (N, q) injected fault on each faulty-channel sensor
    residual: np.ndarray   # (N, p)
    alpha: np.ndarray      # (N, q)
    u: np.ndarray
    faulty_sensors: tuple
    measured: tuple
    ftc: bool
    resets: int | None = 0  # observer resets by the divergence monitor (None: unknown, a bag without /diagnostics)
    clipped: int = 0       # estimate entries projected onto the physical box
    innovation: np.ndarray | None = None  # (N, p) prior innovation y - Cbar xbar^- (the monitor watches it)

    def to_npz(self, path: Path) -> None:
        np.savez_compressed(path, **{k: v for k, v in self.__dict__.items() if isinstance(v, np.ndarray)})


def initial_state(setup: Setup) -> np.ndarray:
    """The plant's state at t = 0: the steady state moving along the reference (x_ref(0), v_ref(0))."""
    xr0, vr0, _, _ = setup.scenario.reference.at(0.0)
    return equilibrium(setup.true_plant, xr0, vr0)


def run(setup: Setup, ftc: bool, gate_calibration: bool = False) -> RunLog:
    """Simulate the scenario once, with FTC on or off."""
    sc = setup.scenario
    T = setup.plant_cfg.sample_period_s
    n = int(round(sc.duration_s / T)) + 1
    est = setup.design.est
    meas_idx = [SENSOR_NAMES.index(s) for s in est.measured_outputs]
    fidx = [SENSOR_NAMES.index(s) for s in est.faulty_sensors]
    plant = Plant(setup.true_plant, T, x0=initial_state(setup))
    sensors = SensorSuite.from_dict(sc.sensor_noise)
    faults = FaultSet.from_specs([] if gate_calibration else sc.faults)
    fe = setup.fault_estimator()
    ctrl = Controller(setup.plant_cfg.plant, ControllerParams(**{**setup.ctrl_params.__dict__, "ftc_enabled": ftc}),
                      sc.reference, T, est.faulty_sensors)
    q, p = len(fidx), len(meas_idx)
    L = {k: np.zeros((n, m)) for k, m in (("x", 4), ("y", 3), ("h", 3), ("xh", 4), ("fh", q), ("ft", q),
                                          ("r", p), ("al", q), ("nu", p))}
    t_arr, xr, u_arr = np.zeros(n), np.zeros(n), np.zeros(n)
    Lx, Ly, Lh, Lxh, Lfh, Lr, Lal, Lnu = L["x"], L["y"], L["h"], L["xh"], L["fh"], L["r"], L["al"], L["nu"]
    for k in range(n):
        t = k * T
        x = plant.x
        healthy = sensors.measure(x[0], x[2], x[3])
        y = faults.apply_array(t, healthy)
        e = fe.correct([y[i] for i in meas_idx])
        u = ctrl.step(t, y, e.fhat, e.alpha)
        fe.predict(u)
        t_arr[k], xr[k], u_arr[k] = t, ctrl.last["x_ref_m"], u
        Lx[k] = x
        Ly[k] = y
        Lh[k] = healthy
        Lxh[k] = e.xhat
        Lfh[k] = e.fhat
        Lr[k] = e.residual
        Lal[k] = e.alpha
        Lnu[k] = fe.uio.innovation
        if k < n - 1:
            plant.step(u)
    L["ft"][:] = Ly[:, fidx] - Lh[:, fidx]   # injected fault = faulted - healthy
    return RunLog(t=t_arr, x=L["x"], x_ref=xr, y=L["y"], healthy=L["h"], xhat=L["xh"], fhat=L["fh"],
                  f_true=L["ft"], residual=L["r"], innovation=L["nu"], alpha=L["al"], u=u_arr,
                  faulty_sensors=tuple(est.faulty_sensors), measured=tuple(est.measured_outputs), ftc=ftc,
                  resets=fe.resets, clipped=fe.uio.clipped)


PIECEWISE_LINEAR_KINDS = ("paper_eq39", "bias", "ramp", "piecewise")


def fault_change_times(fault_specs) -> list | None:
    """Times after which the fault-estimate error is not scored (50 ms): None = detect the slope
    changes of a piecewise-linear fault from the signal; for faults that follow the signal (stuck,
    gain, noise, dropout, delay) the onset and end of each fault."""
    if all(f.get("kind") in PIECEWISE_LINEAR_KINDS for f in fault_specs):
        return None
    out = []
    for f in fault_specs:
        on = float(f.get("onset_s", 0.0))
        out.append(on)
        dur = f.get("duration_s")
        if dur is not None and math.isfinite(float(dur)):
            out.append(on + float(dur))
    return sorted(out)


#: after a fault's effect ends, alpha may take this long to release before a detection counts as a false alarm
RECOVERY_S = 1.0


def recovery_samples(log: RunLog) -> int:
    """RECOVERY_S in samples of the run: two active spans closer than this are one fault episode."""
    T = float(log.t[1] - log.t[0]) if log.t.size > 1 else 1.0
    return int(round(RECOVERY_S / T))


def fault_masks(log: RunLog, settle_s: float, fault_specs=()) -> tuple[np.ndarray, np.ndarray]:
    """(active, fault_free) sample masks of a run; ``active`` is (3, N), one row per sensor
    (SENSOR_NAMES order), so that the faults of one sensor make episodes of their own
    (metrics.detection_summary): a detected fault on one sensor no longer hid a missed one on
    another that started less than RECOVERY_S after it.

    active: a fault on the sensor has an effect (injected fault != 0, relative to the channel's
    own peak), or a signal-following fault (stuck, gain, noise, dropout, delay) of the sensor is
    inside its window.  A fault on a sensor that the configuration does not estimate (a head-side fault with
    the default rod-side estimator) is a fault all the same: it cannot raise alpha, so it is a
    missed detection, not 'no fault' (before, the report said 'missed n/a (no fault)' for a 6 kPa
    head-side bias that moved the piston by 0.99 mm, and counted its samples as fault-free).
    fault_free: the estimator is armed (t >= settle_s), no fault is active, and the last active
    sample is more than RECOVERY_S ago: where alpha > 0 is a false alarm.
    """
    from .faults import SENSOR_NAMES
    t = log.t
    inj = log.y - log.healthy            # (N, 3): the injected fault on every sensor
    if inj.size:
        scale = np.max(np.abs(inj), axis=0)
        by_sensor = (np.abs(inj) > 1e-9 * np.maximum(scale, 1e-30)).T.copy()
    else:
        by_sensor = np.zeros((len(SENSOR_NAMES), t.size), dtype=bool)
    for f in fault_specs:
        if f.get("kind") not in PIECEWISE_LINEAR_KINDS:
            on = float(f.get("onset_s", 0.0))
            dur = f.get("duration_s")
            end = on + float(dur) if dur is not None else math.inf
            by_sensor[SENSOR_NAMES.index(f["sensor"])] |= (t >= on) & (t < end)
    active = np.any(by_sensor, axis=0)
    recovering = np.zeros(t.shape, dtype=bool)
    idx = np.nonzero(active)[0]
    if idx.size:
        T = float(t[1] - t[0]) if t.size > 1 else 1.0
        n_rec = int(round(RECOVERY_S / T))
        last = np.full(t.shape, -10 ** 9)
        last[idx] = idx
        last = np.maximum.accumulate(last)
        recovering = (np.arange(t.size) - last <= n_rec) & (last >= 0) & ~active
    fault_free = (t >= settle_s) & ~active & ~recovering
    return by_sensor, fault_free


def run_summary(log: RunLog, windows, settle_s: float = 0.5, fault_specs=()) -> dict:
    """Metrics of one run; the fault-estimate error is taken after the observer's start-up
    transient (``settle_s``, the residual gate's arm_after_s).  Detection is alpha > 0: the delay
    is counted from the first active sample; detections in fault-free samples are false alarms."""
    out = metrics.run_metrics(log.t, log.x[:, 0], log.x_ref, windows)
    s = log.t >= settle_s
    bp = fault_change_times(list(fault_specs))
    # the slope changes are found on the whole run, then scored after settle_s: found on the scored part
    # only, a step at its first sample (a fault starting as the gate arms) is no change, and the
    # estimate's convergence after it was scored (5622 Pa for a 6 kPa bias at 0.5 s, 218 Pa at 0.55 s)
    ferr = [metrics.fault_estimate_max_error(log.t[s], log.f_true[s, j], log.fhat[s, j],
                                             breakpoints=metrics.slope_change_times(log.t, log.f_true[:, j])
                                             if bp is None else bp)
            for j in range(log.f_true.shape[1])]
    out["fault_estimate_max_error_pa"] = float(max(ferr)) if ferr else float("nan")
    err = log.fhat[s] - log.f_true[s]
    out["fault_estimate_rms_error_pa"] = float(np.sqrt(np.mean(err * err))) if err.size else float("nan")
    out["fault_peak_pa"] = float(np.max(np.abs(log.f_true))) if log.f_true.size else 0.0
    from .faults import SENSOR_NAMES
    active, fault_free = fault_masks(log, settle_s, fault_specs)
    detected = np.any(log.alpha > 0, axis=1)
    # each sensor's episodes are detected by its own alpha only; a sensor the configuration does not
    # estimate has none (another sensor's alarm raised meanwhile detected it before)
    own = np.zeros(active.shape, dtype=bool)
    for j, name in enumerate(log.faulty_sensors):
        own[SENSOR_NAMES.index(name)] = log.alpha[:, j] > 0
    gap = recovery_samples(log)
    out.update(metrics.detection_summary(log.t, active, own, gap))
    out["false_alarm_rate"] = metrics.false_alarm_rate(fault_free, detected)
    out["max_alpha"] = float(np.max(log.alpha)) if log.alpha.size else 0.0
    out["observer_resets"] = None if log.resets is None else int(log.resets)  # None: a bag without /diagnostics
    finite = bool(np.all(np.isfinite(log.x)) and np.all(np.isfinite(log.xhat)) and np.all(np.isfinite(log.fhat)))
    out["finite"] = finite
    return out


def warm_up(setup: Setup) -> None:
    """Compile, or load from numba's cache, every kernel the plant and the estimator of ``setup``
    call, by running the closed loop on a copy of it just past the gate's arming (the gate's
    kernel is first called there).  numba compiles a kernel at its first call: a realtime node
    that does not warm up stalls its first samples (1.5 s on the first run after an install, while
    it compiles) and again at arming.  Fault-free, FTC on; changes nothing of ``setup``.  Once a
    process: numba compiles per argument types, which every setup shares (a graph's plant and
    estimator ran it twice)."""
    global _WARM
    if _WARM:
        return
    T = setup.plant_cfg.sample_period_s
    end = setup.gate_params.arm_after_s + 5 * T
    sc = dataclasses.replace(setup.scenario, duration_s=end, faults=[], windows_s=[[0.0, end]])
    run(dataclasses.replace(setup, scenario=sc), ftc=True)
    _WARM = True


#: warm_up has run in this process
_WARM = False


def baseline_warnings(setup: Setup) -> list[str]:
    """One line per fault of the scenario that is active during the estimator's healthy-baseline
    window [arm_after_s - baseline_window_s, arm_after_s): the estimator takes the mean fault
    estimate there for model error and subtracts it (docs/method.md, "Healthy baseline"), so such a
    fault is partly masked while it lasts and its end looks like a fault of the opposite sign.
    Measured: a 6000-Pa bias from 0.3 s was estimated as 2297 Pa, and as -3703 Pa after it ended.

    A piecewise-linear fault (paper_eq39, bias, ramp, piecewise) counts only where it injects
    something at a sample of that window: the paper's Eq. (39) profile starts at t = 0 but is 0 until
    4.95 s, and was flagged on the paper scenario itself (the README's main job printed the WARNING
    with nothing injected before 5 s).  Faults that follow the signal count over their whole window."""
    from .faults import make_fault
    gp = setup.gate_params
    lo, hi = gp.arm_after_s - gp.baseline_window_s, gp.arm_after_s
    T = setup.plant_cfg.sample_period_s
    k = np.arange(math.ceil(lo / T - 1e-9), math.ceil(hi / T - 1e-9))
    ts = k[(k * T >= lo - 1e-12) & (k * T < hi - 1e-12) & (k * T <= setup.scenario.duration_s + 1e-12)] * T
    out = []
    for i, f in enumerate(map(make_fault, setup.scenario.faults)):
        if not (f.onset_s < hi and f.end_s > lo):
            continue
        if f.kind in PIECEWISE_LINEAR_KINDS and not any(f.apply(float(t), 0.0, 0.0) != 0.0 for t in ts):
            continue
        out.append(f"fault {i + 1} ({f.kind} on {f.sensor}, from {f.onset_s:g} s) is active during the "
                   f"estimator's healthy-baseline window {lo:g}-{hi:g} s: it is taken for model error, so it is "
                   f"partly masked and its end looks like a fault of the opposite sign (faults must start at or "
                   f"after arm_after_s = {hi:g} s; docs/method.md, 'Healthy baseline')")
    return out


def results_for(setup: Setup, no_ftc: RunLog, ftc: RunLog) -> dict:
    sc = setup.scenario
    a = run_summary(no_ftc, sc.windows_s, setup.gate_params.arm_after_s, sc.faults)
    b = run_summary(ftc, sc.windows_s, setup.gate_params.arm_after_s, sc.faults)
    extra = {"faulty_sensors": list(ftc.faulty_sensors), "measured_outputs": list(ftc.measured),
             "controller_mode": sc.controller_mode, "duration_s": sc.duration_s,
             "warnings": baseline_warnings(setup),
             "certificate": {k: v for k, v in setup.gains.get("certificate", {}).items()
                             if isinstance(v, (int, float, str))}}
    return metrics.build_results(sc.name, setup.plant_cfg.sample_period_s, sc.windows_s, a, b, extra)
