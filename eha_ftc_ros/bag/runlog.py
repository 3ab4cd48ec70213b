"""Rebuild a ``core.simulate.RunLog`` (and its Setup) from a recorded run bag, offline.

No ROS graph is needed: messages are deserialised with ``rclpy.serialization`` only (no
DDS). Samples are keyed by ``header.stamp`` (t_k = k T), not by log time, so the result
does not depend on the order in which the recorder received them.

Topics used (docs/interfaces.md):

================================  ===========================================
RunLog field                      topic
================================  ===========================================
x[:, 0], x[:, 1]                  /eha/truth/joint_state position, velocity
x[:, 2], x[:, 3]                  /eha/truth/head_pressure, /eha/truth/rod_pressure
y                                 /eha/sensors/{position,head_pressure,rod_pressure}
healthy                           /eha/sensors/raw/{...}
x_ref                             /eha/reference position
xhat                              /eha/estimate/joint_state + estimate/{head,rod}_pressure
fhat, alpha                       /eha/estimate/alpha effort, position
residual                          /eha/estimate/residual effort
u                                 /eha/pump/command velocity
f_true                            y - healthy on the faulty sensors (as run_scenario does)
================================  ===========================================

A namespaced actuator's bag (the graph's ``actuators``, ``-r __ns:=/left_aileron``: its recorder
writes ``/left_aileron/eha/...``) is read the same way: the namespace is found from the topics
(:func:`run_namespace`), or given when a bag holds several actuators.
"""
from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Dict, Iterable, List, Optional, Tuple

import numpy as np

from .errors import BagError
from .reader import BagReader

SENSORS = ("position", "head_pressure", "rod_pressure")

# topic -> list of (column name, extractor) ; extractor(msg) -> float
_FIELDS = {
    "/eha/truth/joint_state": (("x0", lambda m: m.position[0]), ("x1", lambda m: m.velocity[0])),
    "/eha/truth/head_pressure": (("x2", lambda m: m.fluid_pressure),),
    "/eha/truth/rod_pressure": (("x3", lambda m: m.fluid_pressure),),
    "/eha/sensors/position": (("y0", lambda m: m.position[0]),),
    "/eha/sensors/head_pressure": (("y1", lambda m: m.fluid_pressure),),
    "/eha/sensors/rod_pressure": (("y2", lambda m: m.fluid_pressure),),
    "/eha/sensors/raw/position": (("h0", lambda m: m.position[0]),),
    "/eha/sensors/raw/head_pressure": (("h1", lambda m: m.fluid_pressure),),
    "/eha/sensors/raw/rod_pressure": (("h2", lambda m: m.fluid_pressure),),
    "/eha/reference": (("xr", lambda m: m.position[0]),),
    "/eha/estimate/joint_state": (("xh0", lambda m: m.position[0]), ("xh1", lambda m: m.velocity[0])),
    "/eha/estimate/head_pressure": (("xh2", lambda m: m.fluid_pressure),),
    "/eha/estimate/rod_pressure": (("xh3", lambda m: m.fluid_pressure),),
    "/eha/estimate/alpha": (("alpha", lambda m: tuple(m.position)), ("fhat", lambda m: tuple(m.effort))),
    "/eha/estimate/residual": (("residual", lambda m: tuple(m.effort)),),
    "/eha/pump/command": (("u", lambda m: m.velocity[0]),),
}
RUNLOG_TOPICS = tuple(_FIELDS)


def run_namespace(reader: BagReader, namespace: Optional[str] = None) -> str:
    """The namespace of the run in the bag: '' for ``/eha/...``, '/left_aileron' for
    ``/left_aileron/eha/...``.  ``namespace`` given: that one (BagError if the bag lacks its
    topics); else the only namespace that has every RUNLOG topic, BagError if several have."""
    have = reader.topics()
    if namespace is not None:
        ns = "/" + namespace.strip("/") if namespace.strip("/") else ""
        missing = [ns + t for t in RUNLOG_TOPICS if ns + t not in have]
        if missing:
            found = _namespaces(have)
            raise BagError(f"bag {str(reader.path)!r} lacks topic(s) {missing} of namespace {ns or '/'!r} "
                           f"(its runs: {', '.join(repr(n or '/') for n in found) or 'none complete'})")
        return ns
    found = _namespaces(have)
    if len(found) == 1:
        return found[0]
    if len(found) > 1:
        raise BagError(f"bag {str(reader.path)!r} holds the runs of {len(found)} actuators "
                       f"({', '.join(repr(n or '/') for n in found)}): pass --namespace NS")
    partial = sorted({t[:-len(s)] for t in have for s in RUNLOG_TOPICS if t.endswith(s)})
    ns = partial[0] if len(partial) == 1 else ""
    missing = [ns + t for t in RUNLOG_TOPICS if ns + t not in have]
    raise BagError(f"bag {str(reader.path)!r} lacks topic(s) {missing} needed to rebuild the run "
                   f"(record every {ns}/eha/** topic, e.g. with run_scenario)")


def _namespaces(have) -> List[str]:
    """Prefixes P for which the bag has every P + RUNLOG topic ('' first)."""
    suffix = RUNLOG_TOPICS[0]
    cands = sorted({t[:-len(suffix)] for t in have if t.endswith(suffix)})
    return [p for p in cands if all(p + t in have for t in RUNLOG_TOPICS)]


def stamp_ns(msg) -> int:
    st = msg.header.stamp
    return int(st.sec) * 1_000_000_000 + int(st.nanosec)


def open_bag(path) -> BagReader:
    """BagReader with the errors a user can act on (missing, truncated, not MCAP)."""
    return BagReader(path)


def bag_custom_data(reader: BagReader) -> Dict[str, str]:
    meta = reader.metadata or {}
    return dict(meta.get("custom_data") or {})


def bag_is_ftc(reader: BagReader, namespace: str = "") -> Optional[bool]:
    """FTC on/off from the bag's custom_data (``ftc_enabled``/``run``), or None if unknown;
    else from the diagnostics of the controller of ``namespace`` (run_namespace's form)."""
    cd = bag_custom_data(reader)
    if "ftc_enabled" in cd:
        return str(cd["ftc_enabled"]).lower() == "true"
    if cd.get("run") in ("ftc", "no_ftc"):
        return cd["run"] == "ftc"
    # fall back to the controller's diagnostics (values ftc_enabled)
    try:
        for _topic, _t, msg in reader.decoded("/diagnostics"):
            for st in msg.status:
                if st.name == _status_name(namespace, "eha/controller"):
                    for kv in st.values:
                        if kv.key == "ftc_enabled":
                            return kv.value.lower() == "true"
    except BagError:
        pass
    return None


def setup_from_bag(reader: BagReader, scenario: Optional[str] = None, config_dir: Optional[str] = None,
                   workdir: Optional[Path] = None):
    """(Setup, Scenario) for a bag: from ``scenario``/``config_dir`` if given, else from the
    scenario and config YAML the recorder attached (run_scenario attaches them)."""
    from ..core.simulate import Scenario, load_setup
    att = reader.attachments() if (scenario is None or config_dir is None) else {}
    work = Path(workdir or tempfile.mkdtemp(prefix="eha_bag_setup_"))
    work.mkdir(parents=True, exist_ok=True)
    attached = scenario is None
    if scenario is None:
        data = att.get("scenario.yaml")
        if data is None:
            raise BagError(f"bag {str(reader.path)!r} carries no scenario.yaml attachment (not "
                           "recorded by run_scenario?): pass --scenario SCENARIO.yaml")
        scenario = work / "scenario.yaml"
        scenario.write_bytes(data)
    if config_dir is None:
        cfg = {k[len("config/"):]: v for k, v in att.items() if k.startswith("config/")}
        if cfg:
            config_dir = work / "config"
            config_dir.mkdir(parents=True, exist_ok=True)
            for name, data in cfg.items():
                (config_dir / Path(name).name).write_bytes(data)
    sc = Scenario.from_yaml(scenario)
    name = bag_custom_data(reader).get("scenario")
    if attached and name:  # the run's name (a file without `name:` is named after its stem, not "scenario")
        sc.name = str(name)
    return load_setup(sc, config_dir), sc


#: messages between two calls of runlog_from_bag's ``progress``
PROGRESS_EVERY = 5000


def _collect(reader: BagReader, topics: Iterable[str], T_ns: int, namespace: str = "", progress=None
             ) -> Tuple[Dict[str, Dict[int, object]], List[str]]:
    """column -> {k: value} for the given topics (in ``namespace``); also the list of duplicate
    stamps seen.  ``progress(done, total)``: called every PROGRESS_EVERY messages and at the end."""
    cols: Dict[str, Dict[int, object]] = {}
    dup: List[str] = []
    topics = list(topics)
    half = T_ns // 2
    extract = {namespace + t: _FIELDS[t] for t in topics}
    for name in (c for t in topics for c, _ in _FIELDS[t]):
        cols[name] = {}
    counts = reader.counts()
    total = sum(counts.get(t, 0) for t in extract)
    done = 0
    for topic, _log, msg in reader.decoded(list(extract), ordered=False):  # keyed by stamp
        done += 1
        if progress is not None and done % PROGRESS_EVERY == 0:
            progress(done, total)
        k = (stamp_ns(msg) + half) // T_ns
        for name, fn in extract[topic]:
            col = cols[name]
            if k in col and len(dup) < 10:
                dup.append(f"{topic} k={k}")
            col[k] = fn(msg)
    if progress is not None:
        progress(done, total)
    return cols, dup


def runlog_from_bag(reader: BagReader, setup, ftc: bool, *, strict: bool = True,
                    namespace: Optional[str] = None, progress=None):
    """The RunLog of one recorded run (see the module docstring for the topics).

    ``progress(done, total)``: messages read so far (analyze shows it).
    ``strict``: every sample 0..n-1 of the scenario must be on every topic (a lockstep
    bag, one message per sample and topic); otherwise the samples 0..n-1 present on all
    topics are used, the last message of a sample winning (a realtime bag: the plant re-sends
    sample 0 until the loop closes; it runs on past the scenario's end until it is stopped,
    and those samples are not part of the run).
    """
    from ..core.faults import SENSOR_NAMES
    from ..core.simulate import RunLog
    est = setup.design.est
    T = setup.plant_cfg.sample_period_s
    T_ns = int(round(T * 1e9))
    ns = run_namespace(reader, namespace)
    cols, dup = _collect(reader, RUNLOG_TOPICS, T_ns, ns, progress)
    if dup and strict:
        raise BagError(f"bag {str(reader.path)!r} has several messages for one sample: {dup}")
    n = int(round(setup.scenario.duration_s / T)) + 1
    keys = None
    for name, col in cols.items():
        keys = set(col) if keys is None else keys & set(col)
    keys = sorted(k for k in (keys or []) if 0 <= k < n)
    if strict:
        want = list(range(n))
        every = sorted(set.intersection(*(set(c) for c in cols.values()))) if cols else []
        if every and every == list(range(len(every))) and len(every) != n:  # a complete run of another length
            raise BagError(f"bag {str(reader.path)!r} holds a complete run of {len(every)} samples "
                           f"({(len(every) - 1) * T:g} s), the scenario {setup.scenario.name!r} {n} "
                           f"({setup.scenario.duration_s:g} s): give the scenario it was recorded with")
        if keys != want:
            short = {name: n - len(col) for name, col in cols.items() if len(col) != n}
            raise BagError(f"bag {str(reader.path)!r} is not a complete lockstep run of {n} samples: "
                           f"missing samples per column {short} (pass strict=False / --partial)")
    if not keys:
        raise BagError(f"bag {str(reader.path)!r} has no sample present on every needed topic")
    ks = np.array(keys, dtype=np.int64)

    def col(name):
        c = cols[name]
        return np.array([c[k] for k in keys], dtype=float)

    x = np.stack([col("x0"), col("x1"), col("x2"), col("x3")], axis=1)
    y = np.stack([col("y0"), col("y1"), col("y2")], axis=1)
    h = np.stack([col("h0"), col("h1"), col("h2")], axis=1)
    xhat = np.stack([col("xh0"), col("xh1"), col("xh2"), col("xh3")], axis=1)
    q, p = len(est.faulty_sensors), len(est.measured_outputs)
    fhat, alpha, residual = col("fhat"), col("alpha"), col("residual")
    fhat, alpha, residual = fhat.reshape(len(keys), q), alpha.reshape(len(keys), q), residual.reshape(len(keys), p)
    fidx = [SENSOR_NAMES.index(s) for s in est.faulty_sensors]
    f_true = np.stack([y[:, i] - h[:, i] for i in fidx], axis=1) if fidx else np.zeros((len(keys), 0))
    return RunLog(t=ks * T, x=x, x_ref=col("xr"), y=y, healthy=h, xhat=xhat, fhat=fhat, f_true=f_true,
                  residual=residual, alpha=alpha, u=col("u"), faulty_sensors=tuple(est.faulty_sensors),
                  measured=tuple(est.measured_outputs), ftc=ftc,
                  resets=observer_resets(reader, ns, T_ns, int(ks[-1])))


def _status_name(namespace: str, node: str) -> str:
    """The DiagnosticStatus name of ``node`` (``eha/estimator``) in ``namespace`` (run_namespace's form)."""
    ns = namespace.strip("/")
    return f"{ns}/{node}" if ns else node


def observer_resets(reader: BagReader, namespace: str, T_ns: int, last_k: int) -> Optional[int]:
    """The estimator's observer resets up to sample ``last_k``: the largest ``observer_resets`` of
    its /diagnostics stamped at or before that sample (it reports every reset at its sample);
    None (unknown: null in results.json) for a bag without /diagnostics (a --topics subset),
    not a measured 0."""
    if not reader.counts().get("/diagnostics"):
        return None
    name, half, out = _status_name(namespace, "eha/estimator"), T_ns // 2, 0
    try:
        for _topic, _t, msg in reader.decoded("/diagnostics"):
            if (stamp_ns(msg) + half) // T_ns > last_k:
                continue
            for st in msg.status:
                if st.name == name:
                    for kv in st.values:
                        if kv.key == "observer_resets":
                            try:
                                out = max(out, int(kv.value))
                            except ValueError:
                                pass
    except BagError:  # no /diagnostics in the bag (a --topics subset)
        pass
    return out


def load_run(path, scenario=None, config_dir=None, strict=True, ftc: Optional[bool] = None,
             namespace: Optional[str] = None):
    """(RunLog, Setup, reader) of the bag at ``path``."""
    reader = open_bag(path)
    ns = run_namespace(reader, namespace)
    setup, _sc = setup_from_bag(reader, scenario, config_dir)
    if ftc is None:
        ftc = bag_is_ftc(reader, ns)
    return runlog_from_bag(reader, setup, bool(ftc), strict=strict, namespace=ns), setup, reader
