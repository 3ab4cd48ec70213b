"""run_scenario: run a scenario through the ROS 2 node graph (plant, fault_injector, estimator,
controller, lockstep), without and with FTC; print the Table 1/2 analogue, write results.json
(same schema and values as ``simulate``) and the figures.

``--deployment composed`` (default): the four nodes and the recorder in one ``graph`` process (one
executor; the recorder taps the nodes' publishers); ``--deployment processes``: four node processes
and the recorder as a fifth, all over DDS.  ``--jobs 2`` (the default for lockstep on 2 or more
CPUs) runs the two runs side by side, each on a domain of its own.  Progress
(samples, steps/s, ETA) is shown while a run goes; a run whose loop makes no progress for
``--stall-timeout`` seconds is stopped with an error that names the node(s) that stopped.

Each node writes its samples to an .npz at the end of the run (parameter log_path); the logs
are merged into core.simulate.RunLog objects, so results_for gives exactly simulate's numbers.

Each run is recorded (unless --no-record) by the recorder (``record``) into a
rosbag2 MCAP bag directory: DIR/bags/no_ftc/ (metadata.yaml + no_ftc_0.mcap) and
DIR/bags/ftc/. The plant starts sample 0 only when the recorder reports that it has
subscribed to, and matched, every topic of the graph (the recorder's ready_topic and the
plant's wait_for_subscribers), so the bag holds every message of the run. The bag's log
times are the samples' header stamps (t_k = k T), and it carries the scenario and config
YAML as attachments, so ``analyze DIR/bags`` needs nothing else.
"""
from __future__ import annotations

import argparse
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ..bag.errors import BagError
from ..interfaces import topics as TP
from . import options as opts

NODES = ("plant", "fault_injector", "estimator", "controller")
RECORDER = "recorder"
GRAPH = "graph"
DEPLOYMENTS = ("composed", "processes")
READY_TOPIC = TP.resolve(TP.RECORDER_READY)
#: realtime: samples run past the scenario's last one before the graph is stopped (diagnostics lag)
REALTIME_TAIL = 300
#: at the end of a run, the recorder records until every sample topic has every sample, at most
#: this long (its stop_timeout_s); then it closes the bag short and says which topics are
RECORDER_STOP_TIMEOUT_S = 20.0
#: the recorder's exit code for a bag closed short of its expected counts (record_node.EXIT_INCOMPLETE)
EXIT_INCOMPLETE = 3


def clear_previous_run(out: Path) -> list:
    """Remove what an earlier run_scenario wrote into ``out`` (results.json, the runs' no_ftc.npz and
    ftc.npz, its bags, its figures' PNGs, its node logs), so a run that records or plots nothing
    does not leave the old bags or figures beside its new results, and a run interrupted in its FTC
    half does not leave the previous run's ftc.npz beside the new no_ftc.npz.  Nothing else is
    touched.  Returns what went."""
    out = Path(out)
    gone = []
    for name in ("results.json", "no_ftc.npz", "ftc.npz"):
        if (out / name).is_file():
            (out / name).unlink()
            gone.append(name)
    for sub in ("bags", "logs"):
        for tag in ("no_ftc", "ftc"):
            d = out / sub / tag
            if d.is_dir() and (sub == "logs" or (d / "metadata.yaml").exists() or not any(d.iterdir())):
                shutil.rmtree(d)
                gone.append(f"{sub}/{tag}")
    pngs = sorted((out / "figures").glob("*.png")) if (out / "figures").is_dir() else []
    for f in pngs:
        f.unlink()
    if pngs:
        gone.append(f"{len(pngs)} figures")
    return gone


def graph_record_topics(setup) -> list:
    """(fully qualified name, role) of every topic the lockstep graph publishes (what a run records)."""
    return [(TP.resolve(t.name), t.role) for t in TP.graph_topics(setup.design.est.faulty_sensors)
            if t.name != TP.PUMP_APPLIED]  # realtime only


def expected_topics(setup, topics=None) -> list:
    """The recorder's expect_topics (``topic:count`` = matched publishers; /diagnostics: the four
    nodes + the recorder): every topic the lockstep graph publishes, or the subset ``topics``
    (see select_topics)."""
    return [f"{name}:5" if role == "diagnostics" else name for name, role in graph_record_topics(setup)
            if topics is None or name in topics]


def select_topics(setup, names, mode: str = "lockstep"):
    """``--topics``: the fully qualified names of ``names`` (as ``ros2 topic list`` shows them, with or
    without the leading '/'), checked against the graph's topics; a realtime run also records the
    topics its results are read from.  Returns (topics, added): ``added`` = those not asked for.
    Raises ValueError naming an unknown topic."""
    from ..bag.runlog import RUNLOG_TOPICS
    known = [name for name, _ in graph_record_topics(setup)]
    chosen = []
    for n in names:
        full = TP.resolve(n)
        if full not in known:
            raise ValueError(f"--topics: {n!r} is not a topic of the graph (one of: {', '.join(known)})")
        if full not in chosen:
            chosen.append(full)
    added = [t for t in RUNLOG_TOPICS if t not in chosen] if mode == "realtime" else []
    return chosen + added, added


def bag_attachments(scenario: Path, config_dir) -> list:
    """NAME=PATH entries: the scenario and the config YAML (what analyze needs)."""
    from ..core.simulate import package_config_dir
    cdir = Path(config_dir) if config_dir else package_config_dir()
    items = [f"scenario.yaml={Path(scenario).resolve()}"]
    items += [f"config/{f.name}={f.resolve()}" for f in sorted(cdir.glob("*.yaml"))]
    return items


def recorder_command(params: dict, console_scripts: bool = False) -> list:
    exe = ["record"] if console_scripts else [sys.executable, "-m", "eha_ftc_ros.bag.record_node"]
    return exe + _ros_args(params)


def _ros_args(params: dict) -> list:
    """``--ros-args`` for a node; the key ``params_file`` becomes ``--params-file FILE``."""
    args = ["--ros-args"]
    params = dict(params)
    if params.get("params_file"):
        args += ["--params-file", str(params.pop("params_file"))]
    params.pop("params_file", None)
    for k, v in params.items():
        v = str(v).lower() if isinstance(v, bool) else str(v)
        args += ["-p", f"{k}:={v}"]
    return args
REPO_ROOT = Path(__file__).resolve().parents[2]


def node_env(domain_id: int) -> dict:
    env = os.environ.copy()
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="roslog_run_scenario_"))
    env["PYTHONUNBUFFERED"] = "1"
    from ..nodes.runtime import apply_dds_profile
    apply_dds_profile(env)  # the nodes' and the recorder's Fast DDS profile (config/fastdds_profiles.xml)
    if (REPO_ROOT / "eha_ftc_ros").is_dir():  # running from the source tree: children import it too
        env["PYTHONPATH"] = os.pathsep.join([str(REPO_ROOT)] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    return env


def node_command(name: str, params: dict, console_scripts: bool = False) -> list:
    exe = [name] if console_scripts else [sys.executable, "-m", f"eha_ftc_ros.nodes.{name}_node"]
    return exe + _ros_args(params)


def graph_params_file(params_of: dict, path: Path) -> Path:
    """One params file with a section per node (what ``graph --params-file`` reads); a node's
    ``params_file`` (the estimator's gains) is merged into its section."""
    import yaml
    doc = {}
    for name, params in params_of.items():
        section = RECORDER if name == "record" else name  # the graph's record entry is the node "recorder"
        params = dict(params)
        sec = {}
        if params.get("params_file"):
            gains = yaml.safe_load(Path(params["params_file"]).read_text()) or {}
            for key in (name, "/" + name, "/**"):
                sec.update((gains.get(key) or {}).get("ros__parameters", {}))
        params.pop("params_file", None)
        sec.update(params)
        doc[section] = {"ros__parameters": sec}
    doc[GRAPH] = {"ros__parameters": {"nodes": list(params_of)}}
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def graph_command(params_file: Path, console_scripts: bool = False) -> list:
    exe = [GRAPH] if console_scripts else [sys.executable, "-m", "eha_ftc_ros.nodes.graph"]
    return exe + ["--ros-args", "--params-file", str(params_file)]


def ask_for_stacks(procs, wait_s: float = 1.0) -> None:
    """Ask each Popen of ``procs`` still running for its threads' Python stacks (SIGUSR1: the
    nodes, the graph and the recorder write them to their stderr, runtime.dump_stacks_on_sigusr1),
    and give them ``wait_s`` to write."""
    alive = [p for p in procs if p.poll() is None]
    for p in alive:
        try:
            os.kill(p.pid, signal.SIGUSR1)
        except ProcessLookupError:
            pass
    if alive:
        time.sleep(wait_s)


class Graph:
    """The node processes (and the recorder), each in its own process group (terminate, then
    kill).  ``deployment`` "processes": one process per node; "composed": one ``graph``
    process hosting every node of ``params_of``."""

    def __init__(self, params_of: dict, domain_id: int, log_dir: Path, console_scripts=False,
                 recorder_params=None, deployment: str = "processes"):
        if deployment not in DEPLOYMENTS:
            raise ValueError(f"deployment must be one of {DEPLOYMENTS}, got {deployment!r}")
        self.procs = {}
        self.recorder = None
        self.stopping = False
        self.deployment = deployment
        env = node_env(domain_id)
        log_dir.mkdir(parents=True, exist_ok=True)
        if recorder_params is not None and deployment == "composed":
            params_of = {**params_of, "record": recorder_params}  # hosted in the graph, fed by taps
        elif recorder_params is not None:
            out = open(log_dir / f"{RECORDER}.log", "w")
            self.recorder = (subprocess.Popen(recorder_command(recorder_params, console_scripts), env=env,
                                              stdout=out, stderr=subprocess.STDOUT, start_new_session=True), out)
        if deployment == "composed":
            cmd = {GRAPH: graph_command(graph_params_file(params_of, log_dir / "graph_params.yaml"),
                                        console_scripts)}
        else:
            cmd = {name: node_command(name, params_of[name], console_scripts) for name in NODES if name in params_of}
        for name, argv in cmd.items():
            out = open(log_dir / f"{name}.log", "w")
            self.procs[name] = (subprocess.Popen(argv, env=env, stdout=out, stderr=subprocess.STDOUT,
                                                 start_new_session=True), out)

    def begin_stop_recorder(self) -> None:
        """SIGINT the recorder: it records until the bag has every sample, drains and closes the
        bag (``recorder_exit`` tells when it has)."""
        if self.recorder is not None and self.recorder[0].poll() is None:
            try:
                os.killpg(self.recorder[0].pid, signal.SIGINT)
            except ProcessLookupError:
                pass

    def recorder_exit(self, give_up: bool = False):
        """After begin_stop_recorder: "running" while the recorder closes its bag, else its exit
        code (EXIT_INCOMPLETE: the bag is short; 0 without a recorder); ``give_up``: kill a
        recorder still running, and return None."""
        if self.recorder is None:
            return 0
        p, out = self.recorder
        if p.poll() is None and not give_up:
            return "running"
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
            out.close()
            return None
        out.close()
        return p.returncode

    def interrupt(self, timeout_s: float = 30.0) -> dict:
        """SIGINT every node process (a realtime run's end: each closes cleanly, an in-graph
        recorder closes its bag), wait for them; their exit codes (killed: None)."""
        self._signal_running(signal.SIGINT)
        t_end = time.monotonic() + timeout_s
        codes = {}
        for n, (p, _) in self.procs.items():
            try:
                codes[n] = p.wait(max(0.0, t_end - time.monotonic()))
            except subprocess.TimeoutExpired:
                codes[n] = None
        return {n: (0 if c in (0, -signal.SIGINT, 130) else c) for n, c in codes.items()}

    def poll(self) -> dict:
        """Exit code (None = running) of every node process, plus the recorder's if it failed."""
        codes = {n: p.poll() for n, (p, _) in self.procs.items()}
        if self.recorder is not None and self.recorder[0].poll() not in (None, 0):
            codes[RECORDER] = self.recorder[0].poll()
        return codes

    def wait(self, timeout_s: float) -> dict:
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end:
            if self.recorder is not None and self.recorder[0].poll() not in (None, 0):
                return {**{n: p.poll() for n, (p, _) in self.procs.items()},
                        RECORDER: self.recorder[0].poll()}
            codes = {n: p.poll() for n, (p, _) in self.procs.items()}
            if all(c is not None for c in codes.values()):
                return codes
            if any(c not in (None, 0) for c in codes.values()):
                return codes  # one failed: the others would wait forever
            time.sleep(0.05)
        return {n: p.poll() for n, (p, _) in self.procs.items()}

    def begin_stop(self) -> None:
        """SIGTERM every process still running, without waiting (stop() waits, then kills):
        several graphs stopped together all get their signal before any wait.  Once: a second
        SIGTERM would cut the nodes' wait for acknowledgements short (runtime.HURRY)."""
        if self.stopping:
            return
        self.stopping = True
        if self.recorder is not None:
            self.procs[RECORDER] = self.recorder
            self.recorder = None
        self._signal_running(signal.SIGTERM)

    def stop(self, grace_s: float = 3.0) -> None:
        self.begin_stop()
        rec = self.procs.get(RECORDER)
        if rec is not None and rec[0].poll() is None:
            # a second signal: the recorder closes the bag with what it has, without waiting
            # for the expected counts (the run is being torn down)
            time.sleep(0.2)
            try:
                os.killpg(rec[0].pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
        t_end = time.monotonic() + grace_s
        for p, _ in self.procs.values():
            try:
                p.wait(max(0.0, t_end - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
        self._signal_running(signal.SIGKILL)
        for p, out in self.procs.values():
            p.wait()
            out.close()

    def dump_stacks(self, wait_s: float = 1.0) -> None:
        """ask_for_stacks of every process of the graph still running.  Before a stalled run is
        stopped (a process that had not yet installed the handler just ends: it was about to be
        stopped anyway)."""
        ask_for_stacks([p for p, _ in list(self.procs.values()) + ([self.recorder] if self.recorder else [])],
                       wait_s)

    def _signal_running(self, sig) -> None:
        """Send ``sig`` to the process group of every process still running."""
        for p, _ in self.procs.values():
            if p.poll() is None:
                try:
                    os.killpg(p.pid, sig)
                except ProcessLookupError:
                    pass


def merge_logs(setup, log_dir: Path, ftc: bool):
    from ..core.faults import SENSOR_NAMES
    from ..core.simulate import RunLog
    P = np.load(log_dir / "plant.npz")
    I = np.load(log_dir / "fault_injector.npz")
    E = np.load(log_dir / "estimator.npz")
    C = np.load(log_dir / "controller.npz")
    est = setup.design.est
    fidx = [SENSOR_NAMES.index(s) for s in est.faulty_sensors]
    y, h = I["y"], I["healthy"]
    f_true = np.stack([y[:, i] - h[:, i] for i in fidx], axis=1) if fidx else np.zeros((len(y), 0))
    return RunLog(t=P["t"], x=P["x"], x_ref=C["x_ref"], y=y, healthy=h, xhat=E["xhat"], fhat=E["fhat"],
                  f_true=f_true, residual=E["residual"], alpha=E["alpha"], u=C["u"],
                  faulty_sensors=tuple(est.faulty_sensors), measured=tuple(est.measured_outputs), ftc=ftc,
                  resets=int(E["resets"]))


def exit_guard_lines(work: Path) -> list:
    """One line for each process of the run in ``work`` that its exit guard ended (runtime.exit_guard:
    its work was done, its ROS teardown did not end), naming the log that holds its stacks."""
    from ..nodes.runtime import EXIT_GUARD_MARK
    out = []
    for log in sorted(Path(work).glob("*.log")):
        line = next((ln for ln in log.read_text(errors="replace").splitlines() if EXIT_GUARD_MARK in ln), "")
        if line:
            out.append(f"{line.split(';')[0]} (stacks in {log})")
    return out


class GraphRun:
    """One run through the graph (see run_graph), driven by ``tick()``, so that several runs can go
    at once from one thread (run_graphs): a lockstep tick does not block for longer than its spin
    while the run goes (the recorder's close is polled); a realtime run's stop (up to 30 s) and the
    close of a run that is over (up to ~3 s, then kill) do block."""

    def __init__(self, scenario: Path, setup, ftc: bool, domain_id: int, work: Path, config_dir=None,
                 console_scripts=False, timeout_s=None, bag_dir=None, deployment="composed",
                 stall_timeout_s=30.0, progress=None, start_timeout_s=180.0, mode="lockstep", topics=None):
        if mode not in ("lockstep", "realtime"):
            raise ValueError(f"mode must be lockstep or realtime, got {mode!r}")
        if mode == "realtime" and bag_dir is None:
            raise ValueError("a realtime run is read back from its bag: recording cannot be switched off")
        self.setup, self.ftc, self.domain_id, self.work = setup, ftc, domain_id, work
        self.tag = "ftc" if ftc else "no_ftc"
        self.realtime = realtime = mode == "realtime"
        self.timeout_s, self.stall_timeout_s, self.start_timeout_s = timeout_s, stall_timeout_s, start_timeout_s
        self.progress = progress
        common = {"scenario": str(scenario), "mode": mode}
        if config_dir:
            common["config_dir"] = str(config_dir)
        params = {n: {**common, "log_path": str(work / f"{n}.npz")} for n in NODES}
        params["controller"]["ftc_enabled"] = ftc
        # the estimator takes its gains as ROS parameters, exactly as `ros2 run ... --params-file` does
        from ..core.simulate import gains_file_for
        params["estimator"]["params_file"] = str(gains_file_for(setup.scenario, config_dir))
        if realtime:
            params["plant"]["rate_hz"] = 1.0 / setup.plant_cfg.sample_period_s
            params["fault_injector"]["faults_from_scenario"] = True
        for n in NODES:
            (work / f"{n}.npz").unlink(missing_ok=True)
        from ..nodes.params import n_samples
        self.n_run = n_run = n_samples(setup)
        rec = None
        self.bag_dir = bag_dir
        if bag_dir is not None:
            self.bag_dir = bag_dir = Path(bag_dir)
            if bag_dir.exists():
                shutil.rmtree(bag_dir)
            bag_dir.parent.mkdir(parents=True, exist_ok=True)
            tag = self.tag
            rec = {"output": str(bag_dir), "log_time": "header", "expect_topics": expected_topics(setup, topics),
                   "ready_topic": READY_TOPIC, "attachments": bag_attachments(scenario, config_dir),
                   "custom_data": [f"run={tag}", f"ftc_enabled={str(ftc).lower()}",
                                   f"scenario={setup.scenario.name}", f"mode={mode}"],
                   "use_sim_time": False}
            if topics is not None:
                rec["topics"] = list(topics)
            if deployment != "composed" and not realtime:
                # a recorder process, a lockstep run: one message per sample on every sample topic.
                # At the stop the recorder waits for them all (it is slower than the graph and can
                # still be behind when the node processes exit).  (The in-graph recorder of the
                # composed graph is fed by taps as the nodes publish, and has no such stop.)
                rec.update(expect_samples=n_run, stop_timeout_s=RECORDER_STOP_TIMEOUT_S)
            params["plant"]["wait_for_subscribers"] = [f"{READY_TOPIC}:1"]
        self.recorded = rec is not None
        from .progress import MONITOR_READY_TOPIC, Monitor
        # the plant starts sample 0 once the progress monitor listens too: a short run on a loaded machine
        # was over before the monitor had matched, and printed no progress (and could not see a stall)
        params["plant"]["wait_for_subscribers"] = params["plant"].get("wait_for_subscribers", []) + [
            f"{MONITOR_READY_TOPIC}:1"]
        self.t0 = time.monotonic()
        self.wall = None
        self.k = -1                  # the newest sample the graph reported (-1: none yet)
        self.incomplete = ""
        self.stalled = None
        self.codes = {}
        self.t_recorder_end = None   # the recorder was asked to close its bag: give up at this time
        self.mon = self.g = None
        self.mon = Monitor(domain_id, setup.plant_cfg.sample_period_s)
        try:
            self.g = Graph(params, domain_id, work, console_scripts, recorder_params=rec, deployment=deployment)
        except BaseException:
            self.close()
            raise
        self.active = True

    def tick(self, spin_s: float = 0.2) -> bool:
        """Look at the run once (its progress monitor spins up to ``spin_s``); False once it is
        over (ended, failed or stalled: then the processes are stopped, see result())."""
        if not self.active:
            return False
        try:
            if self.t_recorder_end is not None:  # the loop is over: the recorder closes its bag
                code = self.g.recorder_exit(give_up=time.monotonic() > self.t_recorder_end)
                if code == "running":
                    time.sleep(min(spin_s, 0.05))
                    return True
                self.codes[RECORDER] = code
                if code == EXIT_INCOMPLETE:  # the run is fine, its bag is not complete
                    self.codes[RECORDER] = 0
                    lines = (self.work / f"{RECORDER}.log").read_text().splitlines()
                    self.incomplete = next((ln for ln in lines if "bag incomplete" in ln), "bag incomplete")
                self.close()
                return False
            codes = self.codes = self.g.poll()
            running = [n for n, c in codes.items() if c is None]
            over = not running or any(c not in (None, 0) for c in codes.values())
            if not over:
                self.mon.spin(spin_s)
                k = self.k = self.mon.sample()
                if self.progress is not None and k >= 0:
                    self.progress.update(min(k, self.n_run - 1))
                if self.realtime and k >= self.n_run - 1 + REALTIME_TAIL:  # past the scenario's end: stop, close the bag
                    self.codes = self.g.interrupt()
                    over = True
                else:
                    limit = self.stall_timeout_s if k >= 0 else self.start_timeout_s
                    if self.mon.stalled_for() > limit:
                        where = self.mon.laggard() if k >= 0 else "the graph never reported sample 0"
                        self.stalled = (f"no sample progress for {self.mon.stalled_for():.0f} s (stall timeout "
                                        f"{limit:g} s): stopped at {where}; still running: {', '.join(running)} "
                                        f"(ROS_DOMAIN_ID={self.domain_id}: inspect with "
                                        f"`ROS_DOMAIN_ID={self.domain_id} ros2 node list`)")
                        self.g.dump_stacks()  # where each process still running waits: into its log
                        over = True
                    elif self.timeout_s and time.monotonic() - self.t0 > self.timeout_s:
                        self.stalled = f"run took longer than --timeout {self.timeout_s:g} s (at sample {k})"
                        over = True
            if not over:
                return True
            if self.stalled is None and self.recorded and all(c == 0 for c in self.codes.values()):
                self.g.begin_stop_recorder()
                self.t_recorder_end = time.monotonic() + RECORDER_STOP_TIMEOUT_S + 30.0
                return True
            self.close()
            return False
        except BaseException:
            self.begin_close()  # the caller closes (run_graphs: every run signalled before any waits)
            raise

    def begin_close(self) -> None:
        """Signal the run's processes to stop, without waiting (close() waits and kills)."""
        if self.wall is None:
            self.wall = time.monotonic() - self.t0
        self.active = False
        if self.g is not None:
            self.g.begin_stop()

    def close(self) -> None:
        """Stop what still runs (idempotent); the run's wall time is taken here."""
        self.begin_close()
        if self.g is not None:
            self.g.stop()
        if self.mon is not None:
            self.mon.close()
        if self.progress is not None:
            self.progress.close()
        self.g = self.mon = self.progress = None

    def failure(self) -> str:
        """'' for a run that ended well, else the error (with the tails of the nodes' logs)."""
        bad = {n: c for n, c in self.codes.items() if c != 0}
        if not (self.stalled or bad):
            return ""
        work = self.work
        names = [n for n in bad if (work / f"{n}.log").exists()] or [
            n for n in (GRAPH, *NODES) if (work / f"{n}.log").exists()]
        if self.stalled and RECORDER not in names and (work / f"{RECORDER}.log").exists():
            names.append(RECORDER)  # a plant waiting for the recorder's ready topic: say why
        tails = "\n".join(f"--- {n} ---\n" + (work / f"{n}.log").read_text()[-2500:] for n in names)
        head = self.stalled or f"node(s) failed: {bad}"
        bag_dir = self.bag_dir
        if bag_dir is not None and (bad.get(RECORDER) or 0) < 0 and any(Path(bag_dir).glob("*.mcap")) \
                and not (Path(bag_dir) / "metadata.yaml").exists():  # killed: its chunks are in the file
            from ..bag.reader import truncated_hint
            head += f"; the recorder was killed by signal {-bad[RECORDER]}: {truncated_hint(bag_dir)}"
        return f"{head}\n{tails}"

    def result(self):
        """(RunLog, wall seconds) of a run that is over; RuntimeError if it failed."""
        if self.active:
            raise RuntimeError("the run is still going")
        err = self.failure()
        if err:
            raise RuntimeError(err)
        if self.incomplete:
            print(f"run_scenario: warning: {self.bag_dir}: {self.incomplete.split('recorder]: ', 1)[-1]}",
                  file=sys.stderr)
        for line in exit_guard_lines(self.work):
            print(f"run_scenario: warning: the {self.tag} run: {line}", file=sys.stderr)
        if self.realtime:
            from ..bag.runlog import open_bag, runlog_from_bag
            return runlog_from_bag(open_bag(self.bag_dir), self.setup, self.ftc, strict=False), self.wall
        return merge_logs(self.setup, self.work, self.ftc), self.wall


def run_graph(scenario: Path, setup, ftc: bool, domain_id: int, work: Path, config_dir=None,
              console_scripts=False, timeout_s=None, bag_dir=None, deployment="composed",
              stall_timeout_s=30.0, progress=None, start_timeout_s=180.0, mode="lockstep", topics=None):
    """One lockstep run through the graph; returns (RunLog, wall seconds).

    ``bag_dir``: record the run into this bag directory (replaced if it exists) with the
    recorder as its own process; the plant starts only when the recorder is ready.
    ``topics``: record only these (fully qualified names, see select_topics); default every topic.
    ``progress``: a Progress to update; the run fails when the loop makes no progress for
    ``stall_timeout_s`` (``start_timeout_s`` before the first sample); ``timeout_s``: an
    optional hard limit on the whole run.

    ``mode`` "realtime": the plant's wall timer at 1/T drives the loop, the injector applies the
    scenario's faults at their scenario times, and the run is stopped (SIGINT, the bag closed)
    once the plant has passed the scenario's last sample; the RunLog then comes from the bag
    (``bag_dir`` is required); ``realtime_timing_of(work, setup)`` gives the loop's timing."""
    r = GraphRun(scenario, setup, ftc, domain_id, work, config_dir, console_scripts, timeout_s, bag_dir,
                 deployment, stall_timeout_s, progress, start_timeout_s, mode, topics)
    try:
        while r.tick():
            pass
    finally:
        close_all([r])
    return r.result()


def close_all(runs: list) -> None:
    """Stop every run: all signalled first, then each waited for (and killed if it must be), with
    run_scenario's SIGINT / SIGTERM held meanwhile (progress.SHIELD; raised once all are stopped):
    a second Ctrl-C during the wait for the first run used to end the cleanup before the second
    run was even signalled, and left its graph running."""
    from .progress import SHIELD
    with SHIELD.hold():
        for r in runs:
            r.begin_close()
        for r in runs:
            r.close()


def run_graphs(runs: list, progress=None) -> list:
    """Drive several GraphRuns (each on its own domain) to their ends at once; ``progress``: one
    Progress over all of them (samples done, summed).  The first run that fails stops the others
    and its error is raised (RuntimeError, "the ftc run: ..."); otherwise [(RunLog, wall seconds),
    ...] in order."""
    try:
        while True:
            going = [r.tick(0.1) for r in runs if r.active]
            failed = next(((r, err) for r in runs if not r.active and (err := r.failure())), None)  # (run, error)
            if failed is not None:
                break
            if progress is not None and any(r.k >= 0 or not r.active for r in runs):  # from the first sample on
                progress.update(sum(r.n_run if not r.active else max(0, min(r.k, r.n_run - 1)) for r in runs))
            if not any(going):
                break
        if failed is not None:
            close_all(runs)
            raise RuntimeError(f"the {failed[0].tag} run: {failed[1]}")
    finally:
        close_all(runs)
        if progress is not None:
            progress.close()
    return [r.result() for r in runs]


def realtime_timing_of(work: Path, setup) -> dict:
    """core.timing figures of a realtime run's plant log (run_graph's ``work`` directory)."""
    from ..core.timing import realtime_timing
    return realtime_timing(np.load(work / "plant.npz"), 1.0 / setup.plant_cfg.sample_period_s)


@opts.pipe_safe
def main(argv=None) -> int:
    from ..core.simulate import Scenario, load_setup, package_config_dir
    ap = opts.Parser(prog="run_scenario", description=__doc__,
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scenario", nargs="?", default=str(package_config_dir() / "scenarios" / "paper.yaml"))
    ap.add_argument("--out", default=None,
                    help="output directory (default: results/<the scenario file's name>, e.g. results/paper_noise)")
    ap.add_argument("--domain-id", type=opts.domain_id, default=None,
                    help=f"ROS_DOMAIN_ID, 0-{opts.DOMAIN_ID_MAX} (default: a random one in 1-101 that no other "
                         "eha_ftc_ros run holds, not the environment's; a given id held by another run is refused; "
                         "a given id makes --jobs 1 the default; with --jobs 2 it is the no-FTC run's)")
    ap.add_argument("--config-dir", default=None, help="config directory (default: the package's config/)")
    ap.add_argument("--console-scripts", action="store_true",
                    help="start the nodes as console scripts (plant, ...) instead of python -m")
    ap.add_argument("--no-figures", action="store_true")
    ap.add_argument("--deployment", choices=DEPLOYMENTS, default="composed",
                    help="composed: the four nodes in one graph process (default); processes: one each")
    ap.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep",
                    help="lockstep (default: every sample waits for its command, results equal simulate) or "
                         "realtime (the plant's 1/T wall timer; results from the recorded bags)")
    ap.add_argument("--stall-timeout", type=opts.positive_float, default=30.0,
                    help="seconds without sample progress before a run is stopped as stalled (default 30)")
    ap.add_argument("--timeout", type=opts.positive_float, default=None,
                    help="optional hard limit in seconds per run (with --jobs 2 each run is slower than alone)")
    ap.add_argument("--jobs", type=int, choices=(1, 2), default=None,
                    help="runs at once: 2 runs the no-FTC and the FTC run side by side, each on its own domain "
                         "(the default for lockstep on a machine with 2 or more CPUs); 1 runs them one after "
                         "the other (the default for realtime, whose runs must not share the CPU, and with "
                         "--domain-id)")
    ap.add_argument("--no-record", action="store_true",
                    help="do not record the runs (default: DIR/bags/no_ftc and DIR/bags/ftc)")
    ap.add_argument("--topics", nargs="+", metavar="TOPIC", default=None,
                    help="record only these topics (e.g. /eha/sensors/all /eha/pump/command /diagnostics); "
                         "default every topic of the graph. Realtime runs also record the topics their "
                         "results are read from; `analyze` needs those too")
    args = ap.parse_args(argv)
    if args.mode == "realtime" and args.no_record:
        print("run_scenario: error: --mode realtime reads its results from the bags: drop --no-record",
              file=sys.stderr)
        return 2
    try:
        sc = Scenario.from_yaml(args.scenario)
        setup = load_setup(sc, args.config_dir)
    except Exception as exc:  # noqa: BLE001
        print(f"run_scenario: error: {exc}", file=sys.stderr)
        return 2
    if args.jobs == 2 and args.mode == "realtime":
        print("run_scenario: error: --mode realtime runs keep wall time and must not share the CPU: "
              "drop --jobs 2", file=sys.stderr)
        return 2
    jobs = args.jobs or default_jobs(args.mode, args.domain_id)
    topics = None
    if args.topics is not None:
        if args.no_record:
            print("run_scenario: error: --topics selects what is recorded: drop --no-record", file=sys.stderr)
            return 2
        try:
            topics, added = select_topics(setup, args.topics, args.mode)
        except ValueError as exc:
            print(f"run_scenario: error: {exc}", file=sys.stderr)
            return 2
        from ..bag.runlog import RUNLOG_TOPICS
        print(f"recording {len(topics)} topic(s): {' '.join(topics)}"
              + (f" ({len(added)} added: realtime results are read from them)" if added else ""))
        lacking = [t for t in RUNLOG_TOPICS if t not in topics]
        if lacking:
            print(f"note: `analyze` cannot rebuild these runs from their bags: {len(lacking)} topic(s) it needs "
                  f"are not recorded ({' '.join(lacking)})")
    import contextlib

    from .domains import DomainInUse, claim_domain
    with contextlib.ExitStack() as held:
        try:  # before --out is touched: a refused run changes nothing
            claims = [held.enter_context(claim_domain(args.domain_id))]
            if jobs == 2:  # the second run on a domain of its own (a given --domain-id is the first run's)
                claims.append(held.enter_context(claim_domain(None, exclude=(claims[0].id,))))
        except DomainInUse as exc:
            print(f"run_scenario: error: {exc}", file=sys.stderr)
            return 2
        return _run(args, sc, setup, topics, [c.id for c in claims])


def default_jobs(mode: str, domain_id) -> int:
    """2 runs at once for lockstep on a machine with 2 or more usable CPUs: a composed lockstep run
    keeps about one CPU busy, so the second CPU nearly halves the job (README main job, measured:
    docs/interfaces.md "run_scenario"); 1 for realtime (its timing is the point) and when the user
    gave the run a --domain-id."""
    if mode == "realtime" or domain_id is not None:
        return 1
    try:
        cpus = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cpus = os.cpu_count() or 1
    return 2 if cpus >= 2 else 1


def _run(args, sc, setup, topics, domains: list) -> int:
    """main() after its checks: the two runs on the claimed ``domains`` (one: one after the other
    on it; two: side by side, one each), the table, the files."""
    from ..core import metrics
    from ..core.simulate import results_for
    from .analyze import default_out, prepare_out_dir
    try:
        out = prepare_out_dir(default_out(args.scenario, args.out), "run_scenario")
    except ValueError as exc:
        print(f"run_scenario: error: {exc}", file=sys.stderr)
        return 2
    removed = clear_previous_run(out)  # every option checked: a refused run changes nothing
    if removed:
        print(f"replacing the previous run in {out} ({', '.join(removed)})")
    # the domain is claimed (domains.claim_domain) for as long as this run uses it

    got = {"signal": signal.SIGINT}

    from .progress import SHIELD

    def on_term(signum, frame):  # SIGINT and SIGTERM: KeyboardInterrupt, never from inside rclpy's spin
        got["signal"] = signum
        SHIELD.interrupt(signum)
    old = {sig: signal.signal(sig, on_term) for sig in (signal.SIGINT, signal.SIGTERM)}

    def restore():
        for sig, handler in old.items():
            signal.signal(sig, handler)
    logs = {}
    from ..nodes.params import n_samples
    from .progress import Progress
    tags = ("no_ftc", "ftc")
    n_all = n_samples(setup)

    def bag_of(tag):
        return None if args.no_record else out / "bags" / tag

    def start(tag, domain, progress):
        try:
            return GraphRun(Path(args.scenario).resolve(), setup, tag == "ftc", domain, out / "logs" / tag,
                            args.config_dir, args.console_scripts, args.timeout, bag_dir=bag_of(tag),
                            deployment=args.deployment, stall_timeout_s=args.stall_timeout, progress=progress,
                            mode=args.mode, topics=topics)
        except (OSError, ValueError, RuntimeError) as exc:  # a process or a file that cannot be made
            raise RuntimeError(f"the {tag} run could not start: {' '.join(str(exc).split())}") from None

    def report(tag, domain, log, wall, beside=""):
        n = len(log.t)
        bag = bag_of(tag)
        print(f"{tag}: {n} samples in {wall:.1f} s through the node graph ({args.deployment}, {args.mode}, "
              f"domain {domain}{beside})" + (f", recorded to {bag}" if bag else ""))
        if args.mode == "realtime":
            from ..core.timing import format_timing
            print(f"{tag}: realtime loop: {format_timing(realtime_timing_of(out / 'logs' / tag, setup))}")
            if n < n_all:
                print(f"{tag}: WARNING only {n} of {n_all} samples are complete on every recorded "
                      "topic; the metrics use those")
        log.to_npz(out / f"{tag}.npz")
        logs[tag] = log

    try:
        if len(domains) == 2:
            runs = []
            try:
                for tag, domain in zip(tags, domains):
                    runs.append(start(tag, domain, None))
            except BaseException:  # the first run is going: stop it
                close_all(runs)
                raise
            done = run_graphs(runs, Progress(" + ".join(tags), 2 * n_all))
            for tag, domain, (log, wall) in zip(tags, domains, done):
                report(tag, domain, log, wall, beside=", beside the " + ("ftc" if tag == "no_ftc" else "no_ftc") + " run")
        else:
            for tag in tags:
                r = start(tag, domains[0], Progress(tag, n_all))
                log, wall = run_graphs([r])[0]
                report(tag, domains[0], log, wall)
    except KeyboardInterrupt:
        restore()
        print("run_scenario: interrupted, nodes stopped", file=sys.stderr)
        return 128 + got["signal"]  # the shell's convention: 130 for SIGINT, 143 for SIGTERM
    except (RuntimeError, BagError) as exc:  # BagError: a realtime run read back from its bag
        restore()
        print(f"run_scenario: error: {exc}", file=sys.stderr)
        return 1
    except BaseException:
        restore()
        raise
    path = None
    try:  # the signals still end it with one line and their code while it writes the results and figures
        res = results_for(setup, logs["no_ftc"], logs["ftc"])
        print(metrics.format_table(res))
        path = metrics.write_results(out / "results.json", res)
        print(f"wrote {path}")
        if not args.no_figures:
            try:
                from ..core.figures import make_figures
            except ImportError:
                make_figures = None
            if make_figures is not None:
                figs = make_figures(logs["no_ftc"], logs["ftc"], out / "figures", sc.name)
                print(f"wrote {len(figs)} figures to {out / 'figures'}")
    except KeyboardInterrupt:
        print("run_scenario: interrupted " + (f"while writing the figures ({path} is complete)" if path else
                                               f"before results.json was written (the runs are in {out})"),
              file=sys.stderr)
        return 128 + got["signal"]
    finally:
        restore()
    return 0


if __name__ == "__main__":
    sys.exit(main())
