"""Open-loop replay: the estimator re-run on a bag's recorded readings and commands.

Two engines give the same report (``replay --open-loop`` and ``replay --open-loop --node``):

* :func:`open_loop` -- offline, no ROS graph: the core FaultEstimator the estimator node runs;
* :func:`open_loop_node` -- a fresh estimator node process (:mod:`.processes`), fed sample by
  sample in lockstep over its own ROS domain.

:func:`run_open_loop` writes DIR/open_loop.json, .txt, .npz and .png (see :mod:`.replay`).
"""
from __future__ import annotations

import math
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

__all__ = ["compare_estimates", "estimator_inputs", "load_other_gains", "offline_estimates",
           "open_loop", "open_loop_node", "open_loop_plot", "open_loop_table", "run_open_loop"]


def load_other_gains(setup, gains):
    """(design, gains) for a gains file made with other design settings than the recording's
    (e.g. ``synthesize_gains --bandwidth 5``): the design settings are taken from the file's
    certificate (``certificate.design``); the model and the sensors must match."""
    from ..core.params import ConfigError, read_ros_params
    from ..core.synthesis import EstimatorConfig, GainsError, build_design, check_gains
    path = Path(gains)
    if not path.is_file():
        raise ConfigError(f"gains file {str(path)!r} not found")
    sec = read_ros_params(path, "estimator")
    try:
        return setup.design, check_gains(sec, setup.design, str(path))
    except GainsError as first:
        est = setup.design.est
        for k in ("measured_outputs", "faulty_sensors"):
            if k in sec and tuple(sec[k]) != tuple(getattr(est, k)):
                raise ConfigError(f"{path}: gains are for {k} {list(sec[k])}, the recording used "
                                  f"{list(getattr(est, k))}") from None
        design_sec = (sec.get("certificate") or {}).get("design")
        if not isinstance(design_sec, dict):
            raise first from None
        try:
            other = EstimatorConfig.from_params({"measured_outputs": est.measured_outputs,
                                                 "faulty_sensors": est.faulty_sensors, "design": design_sec})
            design = build_design(setup.plant_cfg, other)
            return design, check_gains(sec, design, str(path))
        except (GainsError, ConfigError):
            raise first from None


def offline_estimates(log, design, K, gate_p, T, monitor_p=None):
    """The core FaultEstimator (what the estimator node runs) on a RunLog's readings and commands:
    dict xhat/fhat/alpha/residual."""
    from ..core.estimator import FaultEstimator
    from ..core.faults import SENSOR_NAMES
    est = design.est
    fe = FaultEstimator(design, K, gate_p, monitor_p, T)
    meas_idx = [SENSOR_NAMES.index(s) for s in est.measured_outputs]
    n = len(log.t)
    q, p = len(est.faulty_sensors), len(est.measured_outputs)
    new = {"xhat": np.zeros((n, 4)), "fhat": np.zeros((n, q)), "alpha": np.zeros((n, q)),
           "residual": np.zeros((n, p))}
    for k in range(n):
        e = fe.correct([log.y[k, i] for i in meas_idx])
        new["xhat"][k], new["fhat"][k], new["residual"][k], new["alpha"][k] = e.xhat, e.fhat, e.residual, e.alpha
        fe.predict(log.u[k])
    return new


def compare_estimates(bag, gains, log, setup, new, gate_p, engine="offline (core FaultEstimator)"):
    """The open-loop report: new estimates (dict xhat/fhat/alpha/residual) against the recorded ones."""
    from ..core.simulate import RunLog, run_summary
    est = setup.design.est
    settle = gate_p.arm_after_s
    s = log.t >= settle

    def stats(a, b):
        d = (a - b)[s] if s.any() else a - b
        return {"max_abs": float(np.max(np.abs(d))) if d.size else 0.0,
                "rms": float(np.sqrt(np.mean(d ** 2))) if d.size else 0.0}

    diffs = {}
    for j, name in enumerate(est.faulty_sensors):
        diffs[f"fault_estimate_{name}_pa"] = stats(new["fhat"][:, j], log.fhat[:, j])
        diffs[f"alpha_{name}"] = stats(new["alpha"][:, j], log.alpha[:, j])
    for j, name in enumerate(("position_m", "velocity_m_s", "head_pressure_pa", "rod_pressure_pa")):
        diffs[f"state_{name}"] = stats(new["xhat"][:, j], log.xhat[:, j])
    # the same difference over the whole run, start-up transient included: exactly 0 for same gains
    whole = max(float(np.max(np.abs(new[k] - getattr(log, k)))) if new[k].size else 0.0
                for k in ("xhat", "fhat", "alpha", "residual"))
    new_log = RunLog(**{**log.__dict__, "xhat": new["xhat"], "fhat": new["fhat"], "alpha": new["alpha"],
                        "residual": new["residual"]})
    faults = setup.scenario.faults  # as results_for scores the run (stuck, gain, ...: their onset and end)
    rec_m = run_summary(log, setup.scenario.windows_s, settle, faults)
    new_m = run_summary(new_log, setup.scenario.windows_s, settle, faults)
    return {
        "bag": str(bag), "gains": str(gains) if gains else "recorded (scenario config)",
        "estimator": engine,
        "samples": len(log.t), "compared_from_s": settle, "max_abs_difference_whole_run": whole,
        "differences": diffs,
        "recorded": {"detection_delay_s": rec_m["detection_delay_s"],
                     "fault_estimate_max_error_pa": rec_m["fault_estimate_max_error_pa"]},
        "replayed": {"detection_delay_s": new_m["detection_delay_s"],
                     "fault_estimate_max_error_pa": new_m["fault_estimate_max_error_pa"]},
    }


def open_loop(bag, gains=None, scenario=None, config_dir=None):
    """Re-run the FaultEstimator on a bag's recorded readings and commands.

    A realtime run's bag (custom_data mode=realtime: the plant re-sends sample 0 until the loop
    closes and runs past the scenario's end) is read as analyze reads it, the last message of a
    sample winning; every sample 0..n-1 must be there, since the estimator steps sample by sample.

    Returns (report dict, recorded RunLog, new estimates dict with xhat/fhat/alpha/residual).
    """
    from ..bag.errors import BagError
    from ..bag.runlog import bag_custom_data, load_run, open_bag
    from ..core.simulate import gate_params_from, monitor_params_from
    realtime = bag_custom_data(open_bag(bag)).get("mode") == "realtime"
    log, setup, _reader = load_run(bag, scenario, config_dir, strict=not realtime)
    n = int(round(setup.scenario.duration_s / setup.plant_cfg.sample_period_s)) + 1
    if len(log.t) != n:  # a realtime bag with gaps: the estimator cannot skip a sample
        raise BagError(f"bag {str(bag)!r} (a realtime run) has {len(log.t)} of the {n} samples on every "
                       "needed topic: open-loop replay needs every sample")
    design = setup.design
    if gains is not None:
        design, g = load_other_gains(setup, gains)
        gate_p, mon_p = gate_params_from(g, str(gains)), monitor_params_from(g, str(gains))
    else:
        g, gate_p, mon_p = setup.gains, setup.gate_params, setup.monitor_params
    new = offline_estimates(log, design, g["K"], gate_p, setup.plant_cfg.sample_period_s, mon_p)
    return compare_estimates(bag, gains, log, setup, new, gate_p), log, new


# --------------------------------------------------------------------------------------
# open loop through a fresh estimator node
# --------------------------------------------------------------------------------------

def _stamp_k(data: bytes, cls, T_ns: int) -> int:
    """Sample index of a serialized stamped message (header first)."""
    import struct
    if data[:4] == b"\x00\x01\x00\x00":  # CDR little endian: header.stamp right after the encapsulation
        sec, nsec = struct.unpack_from("<iI", data, 4)
    else:
        from rclpy.serialization import deserialize_message
        st = deserialize_message(data, cls).header.stamp
        sec, nsec = st.sec, st.nanosec
    return (sec * 1_000_000_000 + nsec + T_ns // 2) // T_ns


def estimator_inputs(reader, log, T_ns: int, namespace: str = ""):
    """(sensors, commands, source): the serialized /eha/sensors/all and /eha/pump/command message of
    every sample 0..n-1 of ``log``, as recorded. Without /eha/sensors/all in the bag, the combined
    message is built from the per-sensor /eha/sensors/* readings (log.y) with the same stamps."""
    from geometry_msgs.msg import Vector3Stamped
    from sensor_msgs.msg import JointState

    from ..bag.errors import BagError
    from ..nodes import common as c
    n = len(log.t)
    have = reader.topics()

    def collect(topic, cls):
        out = {}
        for _t, _type, _log_ns, data in reader.messages(topic):
            k = _stamp_k(data, cls, T_ns)
            if k in out:
                raise BagError(f"bag {str(reader.path)!r}: several {topic} messages for sample {k}")
            out[k] = bytes(data)
        missing = [k for k in range(n) if k not in out]
        if missing:
            raise BagError(f"bag {str(reader.path)!r}: {topic} lacks {len(missing)} of the {n} samples "
                           f"(first {missing[:5]}); open-loop node replay needs a complete lockstep run")
        return [out[k] for k in range(n)]

    commands = collect(namespace + "/eha/pump/command", JointState)
    if namespace + c.SENSORS_ALL in have:  # a namespaced actuator's bag: its own topics
        return collect(namespace + c.SENSORS_ALL, Vector3Stamped), commands, namespace + c.SENSORS_ALL
    # build it: the Vec3Out encoding (CDR LE, frame_id "eha", stamp k T) of the per-sensor readings

    class _Sink:
        topic_name = c.SENSORS_ALL

        def publish(self, b):
            self.last = b
    sink = _Sink()
    out = c.Vec3Out(sink, c.Stamper(T_ns / 1e9))
    out.T_ns = T_ns
    sensors = []
    for k in range(n):  # a complete lockstep log: row k is sample k
        out.publish(k, [float(v) for v in log.y[k]])
        sensors.append(sink.last)
    return sensors, commands, namespace + "/eha/sensors/{position,head_pressure,rod_pressure} (combined)"


def open_loop_node(bag, gains=None, scenario=None, config_dir=None, domain_id=None, timeout_s=30.0,
                   check_offline=True, quiet=True):
    """Open-loop replay through a fresh ``estimator`` node process.

    Starts ``python -m eha_ftc_ros.nodes.estimator_node`` (lockstep, use_sim_time, the bag's
    scenario and config, the gains as ``--params-file``) on ``domain_id`` (default: random in
    1-101 that no other run holds, see domains.claim_domain), publishes the recorded estimator inputs sample by sample (k's /eha/sensors/all,
    wait for its /eha/estimate/alpha of k, k's /eha/pump/command, ...), and reads back the
    estimates the node logs to its ``log_path`` .npz when it exits after the last sample.

    Gains made with other design settings (e.g. ``synthesize_gains --bandwidth 5``) are accepted
    as in the offline path: the node gets a copy of the scenario whose ``estimator`` overrides set
    the gains' design settings (``certificate.design``), so its configuration hash matches.

    Returns (report dict, recorded RunLog, new estimates dict), like :func:`open_loop`.
    """
    import yaml

    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions
    from geometry_msgs.msg import Vector3Stamped
    from sensor_msgs.msg import JointState

    from ..bag.errors import BagError
    from ..bag.runlog import bag_custom_data, bag_is_ftc, open_bag, run_namespace, runlog_from_bag, setup_from_bag
    from ..core.params import ConfigError
    from ..core.simulate import gains_file_for, gate_params_from
    from ..nodes import common as c
    from .domains import claim_domain
    from .processes import start_node, stop_process

    work = Path(tempfile.mkdtemp(prefix="eha_open_loop_node_"))
    proc = claim = None
    try:
        reader = open_bag(bag)
        setup, sc = setup_from_bag(reader, scenario, config_dir, workdir=work / "bag")
        if config_dir is None and (work / "bag" / "config").is_dir():
            config_dir = work / "bag" / "config"
        scenario_path = Path(sc.path).resolve()
        ns = run_namespace(reader)
        if bag_custom_data(reader).get("mode") == "realtime":
            raise BagError(f"bag {str(bag)!r} is a realtime run's (samples re-sent, run past the end): "
                           "open-loop --node feeds a lockstep run's samples; replay --open-loop without "
                           "--node reads it")
        log = runlog_from_bag(reader, setup, bool(bag_is_ftc(reader, ns)), namespace=ns)
        T = setup.plant_cfg.sample_period_s
        T_ns = int(round(T * 1e9))
        n = len(log.t)
        if n != c.n_samples(setup):
            raise ConfigError(f"bag {str(bag)!r} has {n} samples, its scenario {c.n_samples(setup)}")
        over = {}
        if gains is not None:
            design, g = load_other_gains(setup, gains)
            gate_p = gate_params_from(g, str(gains))
            params_file = Path(gains).resolve()
            mine, theirs = setup.design.est.to_dict()["design"], design.est.to_dict()["design"]
            over = {k: v for k, v in theirs.items() if v != mine.get(k)}
            if over:  # the node builds its design from the scenario: give it the gains' design settings
                doc = yaml.safe_load(scenario_path.read_text()) or {}
                doc["estimator"] = {**(doc.get("estimator") or {}), **over}
                scenario_path = work / "scenario_for_gains.yaml"
                scenario_path.write_text(yaml.safe_dump(doc, sort_keys=False))
        else:
            design, g, gate_p = setup.design, setup.gains, setup.gate_params
            params_file = gains_file_for(setup.scenario, config_dir).resolve()
        sensors, commands, source = estimator_inputs(reader, log, T_ns, ns)

        claim = claim_domain(None if domain_id is None else int(domain_id))  # held until we return
        domain = claim.id
        npz = work / "estimator.npz"
        params = {"mode": "lockstep", "use_sim_time": True, "exit_at_end": True,
                  "scenario": str(scenario_path), "log_path": str(npz),
                  "params_file": str(params_file)}
        if config_dir is not None:
            params["config_dir"] = str(Path(config_dir).resolve())
        node_log = work / "estimator.log"
        proc = start_node("estimator", params, domain, node_log)

        def child_failed(what):
            time.sleep(0.2)
            text = node_log.read_text(errors="replace").strip().splitlines()
            tail = "\n".join(text[-15:])
            code = proc.poll()
            return (ConfigError if code not in (None, 0) else TimeoutError)(
                f"estimator node {what} (exit code {code}); its output:\n{tail}")

        ctx = Context()
        rclpy.init(args=[], context=ctx, domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
        ex = SingleThreadedExecutor(context=ctx)
        node = rclpy.create_node("open_loop_replay", context=ctx)
        ex.add_node(node)
        t_wall = time.monotonic()
        try:
            newest = {"k": -1}
            half = T_ns // 2
            import struct

            def on_alpha(b):
                if b[:4] == b"\x00\x01\x00\x00":
                    sec, nsec = struct.unpack_from("<iI", b, 4)
                else:
                    from rclpy.serialization import deserialize_message
                    st = deserialize_message(b, JointState).header.stamp
                    sec, nsec = st.sec, st.nanosec
                k = (sec * 1_000_000_000 + nsec + half) // T_ns
                if k > newest["k"]:
                    newest["k"] = k
            node.create_subscription(JointState, "/eha/estimate/alpha", on_alpha, c.QOS, raw=True)
            pub_y = node.create_publisher(Vector3Stamped, c.SENSORS_ALL, c.QOS)
            pub_u = node.create_publisher(JointState, "/eha/pump/command", c.QOS)
            # wait for the node: both its subscriptions matched and its alpha publisher discovered
            t_end = time.monotonic() + timeout_s
            while not (pub_y.get_subscription_count() and pub_u.get_subscription_count()
                       and node.count_publishers("/eha/estimate/alpha")):
                if proc.poll() is not None:
                    raise child_failed("exited before it subscribed")
                if time.monotonic() > t_end:
                    raise child_failed(f"did not subscribe to {c.SENSORS_ALL} and /eha/pump/command "
                                       f"within {timeout_s:g} s")
                ex.spin_once(timeout_sec=0.05)
            t_start = time.monotonic()
            for k in range(n):
                pub_y.publish(sensors[k])
                t_end = None
                while newest["k"] < k:
                    ex.spin_once(timeout_sec=0.05)
                    if newest["k"] >= k:
                        break
                    now = time.monotonic()
                    if t_end is None:
                        t_end = now + timeout_s
                    elif proc.poll() is not None:
                        raise child_failed(f"exited at sample {k} of {n}")
                    elif now > t_end:
                        raise child_failed(f"published no /eha/estimate/alpha for sample {k} within {timeout_s:g} s")
                pub_u.publish(commands[k])
            t_fed = time.monotonic()
            t_end = time.monotonic() + timeout_s
            while proc.poll() is None:  # it saves log_path and exits after the last sample
                if time.monotonic() > t_end:
                    raise child_failed(f"did not exit within {timeout_s:g} s after the last sample")
                ex.spin_once(timeout_sec=0.05)
        finally:
            ex.shutdown(timeout_sec=1.0)
            node.destroy_node()
            ctx.try_shutdown()
        if proc.returncode != 0 or not npz.is_file():
            raise child_failed("ended without writing its log")
        with np.load(npz) as L:
            new = {k: np.array(L[k]) for k in ("xhat", "fhat", "alpha", "residual")}
        for k, v in new.items():
            if len(v) != n:
                raise ConfigError(f"estimator node logged {len(v)} samples of {k}, expected {n}")
        rep = compare_estimates(bag, gains, log, setup, new, gate_p,
                                engine="estimator node (python -m eha_ftc_ros.nodes.estimator_node)")
        rep["node"] = {"domain_id": domain, "inputs": [source, ns + "/eha/pump/command"],
                       "params_file": str(params_file), "samples_fed": n,
                       "wall_s": round(time.monotonic() - t_wall, 3),
                       "samples_per_s": round(n / max(t_fed - t_start, 1e-9), 1),
                       "estimator_overrides": {k: float(v) for k, v in over.items()}}
        if check_offline:  # the node must compute exactly what the core estimator does offline
            off = offline_estimates(log, design, g["K"], gate_p, T)
            rep["node"]["max_abs_difference_vs_offline"] = max(
                float(np.max(np.abs(new[k] - off[k]))) if new[k].size else 0.0 for k in new)
        return rep, log, new
    finally:
        if proc is not None:
            stop_process(proc)
        if claim is not None:
            claim.release()
        shutil.rmtree(work, ignore_errors=True)


def open_loop_table(rep: dict) -> str:
    lines = [f"open-loop estimator replay of {rep['bag']} ({rep['samples']} samples), gains: {rep['gains']}",
             f"estimator: {rep.get('estimator', 'offline')}",
             f"differences new - recorded, from t >= {rep['compared_from_s']:g} s:",
             f"{'quantity':>34} | {'max |diff|':>12} {'RMS diff':>12}", "-" * 62]
    for k, v in rep["differences"].items():
        lines.append(f"{k:>34} | {v['max_abs']:12.5g} {v['rms']:12.5g}")
    lines.append("-" * 62)
    lines.append(f"max |diff| over the whole run (all estimates): {rep['max_abs_difference_whole_run']:.5g}")
    nd = rep.get("node")
    if nd:
        lines.append(f"node: domain {nd['domain_id']}, fed {nd['samples_fed']} samples of {' + '.join(nd['inputs'])} "
                     f"at {nd['samples_per_s']:g} samples/s")
        if "max_abs_difference_vs_offline" in nd:
            lines.append(f"node vs offline core estimator, max |diff|: {nd['max_abs_difference_vs_offline']:.5g}")

    def fmt(v, spec):
        return "n/a" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, spec)
    for tag in ("recorded", "replayed"):
        r = rep[tag]
        lines.append(f"{tag:>9}: detection delay {fmt(r['detection_delay_s'], '.3f')} s, "
                     f"fault estimate max error {fmt(r['fault_estimate_max_error_pa'], '.1f')} Pa")
    return "\n".join(lines)


def open_loop_plot(log, new, path: Path, title: str) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    t = log.t
    for j, name in enumerate(log.faulty_sensors):
        axes[0].plot(t, log.f_true[:, j], "g-", lw=1.4, label=f"injected ({name})")
        axes[0].plot(t, log.fhat[:, j], "b-", lw=1.0, label="recorded estimate")
        axes[0].plot(t, new["fhat"][:, j], "r--", lw=1.0, label="replayed estimate")
        axes[1].plot(t, new["fhat"][:, j] - log.fhat[:, j], "r-", lw=1.0, label=f"fault estimate ({name}) [Pa]")
        axes[2].plot(t, log.alpha[:, j], "b-", lw=1.0, label="recorded alpha")
        axes[2].plot(t, new["alpha"][:, j], "r--", lw=1.0, label="replayed alpha")
    axes[1].plot(t, (new["xhat"][:, 0] - log.xhat[:, 0]) * 1e6, "k-", lw=0.8, label="position estimate [um]")
    m = t >= 0.5
    for ax, arrs in ((axes[0], [log.f_true, log.fhat, new["fhat"]]),
                     (axes[1], [new["fhat"] - log.fhat, (new["xhat"][:, :1] - log.xhat[:, :1]) * 1e6])):
        if m.any():
            v = np.concatenate([np.ravel(a[m]) for a in arrs])
            lo, hi = float(np.min(v)), float(np.max(v))
            pad = 0.1 * max(hi - lo, 1e-9)
            ax.set_ylim(lo - pad, hi + pad)
    axes[0].set_ylabel("fault [Pa]")
    axes[1].set_ylabel("new - recorded [Pa; um]")
    axes[2].set_ylabel("alpha")
    axes[2].set_xlabel("time [s]")
    axes[0].set_title(title)
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def run_open_loop(args) -> int:
    import json
    from .analyze import publish_outputs, staging_dir, write_error
    out = Path(args.out)
    staging_dir(out, "replay").rmdir()  # fail on an unwritable --out before the work
    if args.gains:  # and on an unreadable gains file before the bag is read
        from ..core.params import read_ros_params
        read_ros_params(args.gains, "estimator")
    if args.node:
        rep, log, new = open_loop_node(args.bag, args.gains, args.scenario, args.config_dir,
                                       args.domain_id, args.wait_timeout)
    else:
        rep, log, new = open_loop(args.bag, args.gains, args.scenario, args.config_dir)
    tmp = staging_dir(out, "replay")
    try:
        from ..core.metrics import to_json_types
        (tmp / "open_loop.json").write_text(json.dumps(to_json_types(rep), indent=2, allow_nan=False) + "\n")
        text = open_loop_table(rep)
        (tmp / "open_loop.txt").write_text(text + "\n")
        np.savez_compressed(tmp / "open_loop.npz", t=log.t, **{f"new_{k}": v for k, v in new.items()},
                            rec_xhat=log.xhat, rec_fhat=log.fhat, rec_alpha=log.alpha, f_true=log.f_true)
        if not args.no_figures:
            open_loop_plot(log, new, tmp / "open_loop.png", f"open-loop replay{' (estimator node)' if args.node else ''}, "
                                                              f"gains: {Path(str(rep['gains'])).name}")
        publish_outputs(tmp, out)
    except OSError as err:
        shutil.rmtree(tmp, ignore_errors=True)
        raise write_error(out, err) from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    print(text)
    print(f"wrote {out / 'open_loop.json'}")
    return 0
