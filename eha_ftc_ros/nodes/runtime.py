"""Running EHA nodes: the executor, start-up errors as one line, the spin loop, the end of a
lockstep run (logs written, publishers drained), clean shutdown.  ``run_node`` is the main() of
each single-node executable; ``run_nodes`` hosts several nodes in one process (the graph)."""
from __future__ import annotations

import os
import signal
import sys
import threading
from pathlib import Path

import numpy as np


class StartupError(RuntimeError):
    """A node cannot start (params file, parameters, gains): reported as one line, exit 1."""


def help_requested(args, prog: str, doc: str | None) -> bool:
    """``-h`` / ``--help`` among the arguments before ``--ros-args``: print ``prog``'s usage and
    ``doc`` (its module docstring: what it does, its parameters) to stdout and return True, so
    main() exits 0 before anything starts (rclpy would ignore the flag and run the node)."""
    argv = list(sys.argv[1:] if args is None else args)
    if "--ros-args" in argv:
        argv = argv[:argv.index("--ros-args")]
    if not any(a in ("-h", "--help") for a in argv):
        return False
    print(f"usage: {prog} [--ros-args [-p NAME:=VALUE ...] [--params-file FILE] [-r FROM:=TO ...]]\n\n"
          f"{(doc or '').strip()}\n\n"
          f"Parameters of a running node: ros2 param list / ros2 param describe (see docs/interfaces.md).")
    return True


def make_executor(context=None):
    """EventsExecutor (fast) if available, else SingleThreadedExecutor; spin with spin_once loops."""
    try:
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    except Exception:  # noqa: BLE001
        from rclpy.executors import SingleThreadedExecutor
        return SingleThreadedExecutor(context=context)


def check_params_files(args) -> None:
    """Every ``--params-file FILE`` of the ROS arguments exists, is readable and parses as YAML
    with a mapping at the top (rcl would give a 16-line RCLError instead)."""
    import yaml
    argv = list(sys.argv[1:] if args is None else args)
    for i, a in enumerate(argv):
        if a == "--params-file":
            if i + 1 >= len(argv):
                raise StartupError("--params-file needs a file name")
            path = Path(argv[i + 1])
            try:
                doc = yaml.safe_load(path.read_text())
            except OSError as exc:
                raise StartupError(f"params file {path}: {exc.strerror or exc}") from None
            except yaml.YAMLError as exc:
                from ..core.params import yaml_problem
                raise StartupError(f"params file {path}: not valid YAML: {yaml_problem(exc)}") from None
            if not isinstance(doc, dict):
                raise StartupError(f"params file {path}: expected 'node_name: {{ros__parameters: ...}}' sections")


#: the package's Fast DDS profile (config/fastdds_profiles.xml says why and what it sets)
DDS_PROFILE = "fastdds_profiles.xml"
#: replay's fast mode: a 5-ms heartbeat (config/fastdds_replay_fast.xml)
DDS_PROFILE_FAST_REPLAY = "fastdds_replay_fast.xml"
#: environment variables with which a user chooses a Fast DDS profile file themselves
DDS_PROFILE_VARS = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")


def user_chose_dds_profile(env) -> bool:
    """The user chose Fast DDS's profile (or none) in ``env``: a profiles-file variable set,
    SKIP_DEFAULT_XML=1, or a DEFAULT_FASTRTPS_PROFILES.xml in the working directory (Fast DDS
    loads that one by itself)."""
    return any(env.get(k) for k in DDS_PROFILE_VARS) or env.get("SKIP_DEFAULT_XML") == "1" \
        or Path("DEFAULT_FASTRTPS_PROFILES.xml").is_file()


def dds_profile_path(name: str = DDS_PROFILE):
    """config/``name`` of the source tree, else of the install (share/eha_ftc_ros/config);
    None when neither has it (a plain wheel install without the ament index)."""
    here = Path(__file__).resolve().parents[2] / "config" / name
    if here.is_file():
        return here
    try:
        from ament_index_python.packages import get_package_share_directory
        p = Path(get_package_share_directory("eha_ftc_ros")) / "config" / name
        return p if p.is_file() else None
    except Exception:  # noqa: BLE001 - no ament index, or the package is not in it
        return None


def apply_dds_profile(env=None, name: str = DDS_PROFILE):
    """Point Fast DDS at the package's profile ``name`` (config/) in ``env`` (default os.environ:
    call it before the process's first rclpy.init, when Fast DDS reads its profiles), unless the
    user chose one (user_chose_dds_profile).  Returns the profile's path, or None when nothing was set."""
    env = os.environ if env is None else env
    if user_chose_dds_profile(env):
        return None
    path = dds_profile_path(name)
    if path is not None:
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(path)
    return path


#: set by SIGINT / SIGTERM (see init): the spin loop ends, nodes finish, the recorder closes its bag
STOP = threading.Event()


#: set by a second SIGINT / SIGTERM: the shutdown stops waiting for acknowledgements (Ctrl-C twice,
#: or ros2 launch's SIGTERM after its SIGINT, ends a shutdown that waits for a dead reader)
HURRY = threading.Event()


def _on_signal(signum, frame) -> None:
    if STOP.is_set():
        HURRY.set()
    STOP.set()


def own_signals() -> None:
    """From here on SIGINT / SIGTERM only set STOP: rclpy's handlers, which init leaves installed
    so that a signal during start-up still ends the process, are removed.  The context then stays
    valid until the spin loop has ended and the nodes are finished.  rclpy's handler shut it down
    at once while a timer or an intra-process delivery could still be publishing: Ctrl-C on a
    realtime graph printed "[FATAL] Exception in 'timers' callback: Failed to publish: publisher's
    context is invalid" and a traceback, counted a "rejected input", and every line logged after it
    ended in "Failed to publish log message to rosout"."""
    if threading.current_thread() is not threading.main_thread():
        return
    from rclpy.signals import uninstall_signal_handlers
    try:
        uninstall_signal_handlers()
    except Exception:  # noqa: BLE001 - none installed
        pass
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _on_signal)


def dump_stacks_on_sigusr1() -> None:
    """``kill -USR1 PID`` writes every thread's Python stack to the process's stderr and the
    process goes on: where a node that does not end is waiting (its spin loop, the wait for
    acknowledgements, or the shutdown of the ROS context), without a debugger."""
    import faulthandler
    try:
        faulthandler.register(signal.SIGUSR1, all_threads=True)
    except (AttributeError, ValueError, OSError):  # no SIGUSR1 (Windows), or stderr has no file descriptor
        pass


#: a process whose nodes are finished (logs written, bag closed) exits within this time, whatever
#: its teardown waits for: see exit_guard
EXIT_GUARD_S = 10.0

#: the first words of exit_guard's line (run_scenario looks for them in the node logs)
EXIT_GUARD_MARK = "did not exit within"


def exit_guard(code: int, prog: str, seconds: float | None = None) -> None:
    """Arm the exit guard of a process whose work is done (its logs written, its bag closed): if it
    is still alive ``seconds`` (default EXIT_GUARD_S) from now -- the DDS teardown (destroying the
    entities, rclpy's shutdown, the interpreter's exit) waits for something that does not come --
    it writes one line and every thread's stack to stderr and ends with ``code``.  The guard is a
    daemon thread, which needs the GIL; if a native call holds it, faulthandler (a C thread)
    writes the stacks and ends the process with exit code 1 ``seconds`` later.  Only for a process's
    main: the guard is never disarmed."""
    import faulthandler
    seconds = EXIT_GUARD_S if seconds is None else float(seconds)

    def fire():
        try:
            sys.stdout.flush()
            sys.stderr.write(f"{prog}: the process {EXIT_GUARD_MARK} {seconds:g} s of its work's end (its ROS "
                             f"teardown waits); it exits with code {code}; where each thread waits:\n")
            sys.stderr.flush()
            faulthandler.dump_traceback(all_threads=True)
        finally:
            os._exit(code)

    t = threading.Timer(seconds, fire)
    t.daemon = True
    t.start()
    try:
        faulthandler.dump_traceback_later(2 * seconds, exit=True)
    except (ValueError, OSError, RuntimeError):  # stderr has no file descriptor
        pass


def init(args=None, context=None):
    """rclpy.init with the params files checked first, the package's Fast DDS profile applied
    (apply_dds_profile) and rcl errors as one line.

    SIGINT / SIGTERM set STOP instead of raising KeyboardInterrupt: an exception raised at an
    arbitrary line of a callback could cut a recorder's chunk or a node's log in half.  rclpy's
    handler, installed on top, still shuts the context down (and chains to this one) during
    start-up; ``own_signals`` removes it once the nodes spin."""
    import rclpy
    os.environ.setdefault("ROS_LOG_DIR", os.path.join(os.environ.get("HOME") or "/tmp", ".ros", "log"))
    check_params_files(args)
    apply_dds_profile()
    if context is None and threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, _on_signal)
        dump_stacks_on_sigusr1()
    try:
        rclpy.init(args=args, context=context)
    except Exception as exc:  # noqa: BLE001 - RCLError: rcl's multi-line message
        first = " ".join(str(exc).split())
        raise StartupError(f"ROS initialisation failed: {first[:300]}") from None


def save_lockstep_log(node, **arrays) -> None:
    """A lockstep node's finish(): write its samples to ``log_path`` once (finish may run twice:
    at the last sample and at shutdown)."""
    if node.lockstep and not node.logged and node.p["log_path"]:
        node.logged = True
        save_npz(node.p["log_path"], **arrays)


def save_npz(path: str, **arrays) -> None:
    if not path:
        return
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    tmp = str(path) + ".tmp.npz"
    np.savez(tmp, **arrays)
    os.replace(tmp, path)


#: end of a lockstep run: how long, in all, the publishers wait for their readers to acknowledge
#: everything before the process exits (returns as soon as they have).  What a reader has not
#: received when its publisher's process exits is lost.  A DDS reader holds at most 5000 unread
#: samples per topic (Fast DDS's default resource limit, whatever the depth); the rest, and any
#: sample dropped on the way, is re-sent only after the writer's next heartbeat (every 3 s), so
#: a recorder that is behind needs more than one period.  Bounded, so a reader that died (still matched until its lease
#: expires) does not hold the node forever; below run_scenario's 30-s stall timeout.
END_ACK_TIMEOUT_S = 15.0
#: the same wait when the node was stopped (SIGINT/SIGTERM) before its run was done
STOP_ACK_TIMEOUT_S = 2.0


def wait_acked(nodes, timeout_s: float) -> list:
    """Wait until every publisher of ``nodes`` has had all its messages acknowledged by its
    (reliable) readers, at most ``timeout_s`` in all; returns the topics still unacknowledged."""
    import time
    from rclpy.duration import Duration
    t_end = time.monotonic() + max(0.0, timeout_s)
    late = []
    for n in nodes:
        for pub in n.publishers:
            try:
                while True:  # in slices, so that a second signal (HURRY) ends the wait
                    left = 0.0 if HURRY.is_set() else max(0.0, min(0.1, t_end - time.monotonic()))  # 0: no wait
                    if pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))):
                        break
                    if HURRY.is_set() or time.monotonic() >= t_end:
                        late.append(pub.topic_name)
                        break
            except Exception:  # noqa: BLE001 - context shut down
                pass
    return late


#: how often the graph is searched for a second node of a hosted node's name
NAME_CHECK_PERIOD_S = 1.0


def name_clash(nodes) -> list:
    """Fully qualified names of ``nodes`` that another node of the domain also has (ROS 2 does
    not refuse a second ``/fault_injector``: the two then mix their messages and split the
    parameter and service requests).  Each clashing node's Guard gets ``name_clash`` (its
    diagnostics go to ERROR) and logs it once; cleared when the other one is gone.  Not a
    refusal: a node restarted after a crash sees its dead predecessor until the DDS lease
    expires."""
    if not nodes:
        return []
    try:
        names = nodes[0].get_node_names_and_namespaces()
    except Exception:  # noqa: BLE001 - context shutting down
        return []
    out = []
    for n in nodes:
        me = (n.get_name(), n.get_namespace())
        fq = (me[1].rstrip("/") + "/" + me[0])
        clash = names.count(me) > 1
        holder = getattr(n, "guard", n)  # the Guard folds it into the diagnostics; a node without one keeps it itself
        was = getattr(holder, "name_clash", "")
        msg = ""
        if clash:
            out.append(fq)
            dom = n.context.get_domain_id()
            msg = (f"another node named {fq} is running in ROS_DOMAIN_ID={dom}: the two mix their messages "
                   "and parameters; stop one, or start it in its own namespace (--ros-args -r __ns:=/NAME)")
            if not was:
                n.get_logger().error(msg)
        elif was:
            n.get_logger().info(f"the other node named {fq} is gone")
        holder.name_clash = msg
    return out


def spin(ex, nodes, ok, bus=None) -> None:
    """spin_once until every node is done (lockstep end) or ``ok()`` is False, then let the
    publishers deliver what they hold (a lockstep reader, or the recorder, may still be behind):
    see END_ACK_TIMEOUT_S.  ``bus``: the nodes' LocalBus; while it has deliveries waiting, the
    loop alternates one executor event (without waiting) with one batch of deliveries."""
    import gc
    import time
    gc.freeze()  # the objects built so far are never collected: cheaper collections in the loop
    if bus is not None:
        bus.driven_by_loop()
    t_check = time.monotonic() + NAME_CHECK_PERIOD_S
    while ok() and not STOP.is_set() and not all(getattr(n, "done", False) for n in nodes):
        if time.monotonic() >= t_check:
            t_check = time.monotonic() + NAME_CHECK_PERIOD_S
            name_clash(nodes)
        if bus is not None and bus.has_work():
            ex.spin_once(timeout_sec=0.0)
            bus.drain_batch()
        else:
            ex.spin_once(timeout_sec=0.1)
    done = all(getattr(n, "done", False) for n in nodes)
    t0 = time.monotonic()
    late = wait_acked(nodes, END_ACK_TIMEOUT_S if done else STOP_ACK_TIMEOUT_S)
    if late and nodes:
        try:
            nodes[0].get_logger().warning(
                f"{len(late)} publisher(s) not acknowledged by every reader after "
                f"{time.monotonic() - t0:.1f} s (a reader is slow or gone; what it lacks is lost): "
                + ", ".join(sorted(set(late))))
        except Exception:  # noqa: BLE001
            pass


def shutdown(ex, nodes, started: bool = True, guard=None) -> None:
    """Finish (logs, bag) and destroy the nodes.  ``started`` False (a start-up error before the
    loop ran): no node writes its log or reports a run, and a hosted recorder removes its bag, so
    the failed command leaves nothing behind and can be run again as it is once fixed.
    ``guard``: (exit code, prog) of a process's main: exit_guard is armed once the nodes are
    finished, before their ROS entities are destroyed."""
    import rclpy
    for n in nodes:
        try:
            if started:
                n.finish()
            elif hasattr(n, "discard"):
                n.discard()
        except Exception:  # noqa: BLE001
            pass
    if guard is not None:
        exit_guard(*guard)
    if ex is not None:  # release the nodes from the executor before destroying them
        try:
            ex.shutdown(timeout_sec=1.0)
        except Exception:  # noqa: BLE001
            pass
    for n in nodes:
        n.destroy_node()
    if rclpy.ok():
        rclpy.try_shutdown()


def since_process_start() -> float:
    """Seconds since this process started (Linux /proc; nan elsewhere)."""
    try:
        start = int(Path("/proc/self/stat").read_text().rsplit(")", 1)[1].split()[19]) / os.sysconf("SC_CLK_TCK")
        return float(Path("/proc/uptime").read_text().split()[0]) - start
    except (OSError, ValueError, IndexError):
        return float("nan")


def attach_bus(bus, nodes) -> None:
    """Every node is built: route the bus's subscriptions, give it its kick timer (steady clock,
    so /clock never delays delivery) and tell it which nodes are hosted here."""
    from rclpy.clock import Clock, ClockType

    from ..interfaces.topics import consumers_of
    for n in nodes:
        bus.host(n.get_namespace(), n.get_name())
    kick = nodes[0].create_timer(1e-6, bus.on_kick, clock=Clock(clock_type=ClockType.STEADY_TIME), autostart=False)
    bus.finalize(kick, consumers_of)
    for n in nodes:  # drain right after every callback that may have published
        for ent in list(n.timers) + list(n.subscriptions) + list(n.services):
            if ent is not kick and not hasattr(ent.callback, "__wrapped__"):
                ent.callback = bus.wrap(ent.callback)


def ros_arg_values(argv, flags) -> list:
    """The values that follow one of ``flags`` (``-p``, ``--param``) inside ``--ros-args`` in ``argv``."""
    out, inside, argv = [], False, list(argv or [])
    for i, a in enumerate(argv):
        if a == "--ros-args":
            inside = True
        elif a == "--":
            inside = False
        elif inside and a in flags and i + 1 < len(argv):
            out.append(argv[i + 1])
    return out


def cli_param_names(argv) -> list:
    """The names given with ``-p NAME:=VALUE`` / ``--param`` inside ``--ros-args`` in ``argv``."""
    return [v.partition(":=")[0] for v in ros_arg_values(argv, ("-p", "--param"))]


#: the graph container's own parameters (read by its short-lived node 'graph')
GRAPH_PARAMS = ("nodes", "actuators", "intra_process")


def unknown_cli_params(argv, nodes, prefixed=False, own=()):
    """One line naming the first ``-p`` parameter that none of ``nodes`` declares, or None: rcl
    hands an undeclared one to no one, so a typo (``-p ftc_enable:=false``) ran the other way
    without a word.  ``prefixed`` (the graph): also ``NODE.param`` and ``ACTUATOR.NODE.param``."""
    import difflib
    for name in cli_param_names(argv):
        if name in own or any(n.has_parameter(name) for n in nodes):
            continue
        parts = name.split(".")
        if prefixed:
            alias = lambda x: "recorder" if x == "record" else x  # noqa: E731
            if any(n.get_name() == alias(parts[0]) and n.has_parameter(".".join(parts[1:])) for n in nodes):
                continue
            if len(parts) >= 3 and any(n.get_namespace().strip("/") == parts[0] and n.get_name() == alias(parts[1])
                                       and n.has_parameter(".".join(parts[2:])) for n in nodes):
                continue
        known = sorted({p for n in nodes for p in n._parameters} | set(own))
        close = difflib.get_close_matches(parts[-1], known, n=1)
        hosted = ", ".join(sorted({n.get_fully_qualified_name() for n in nodes}))
        return (f"parameter {name} (-p): no node here declares it ({hosted})"
                + (f"; did you mean {close[0]}?" if close else ""))
    return None


def run_nodes(factories, args=None, prog="graph", initialised=False, bus=None, doc=None) -> int:
    """Build nodes with ``factories`` (callables -> Node) after init, spin them on one executor
    until done or Ctrl-C.  ``bus``: the nodes.bus.LocalBus the factories gave the nodes.
    Start-up errors: one line on stderr, exit 1.  ``--help``: ``doc`` (see help_requested), exit 0."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    if not initialised and help_requested(args, prog, doc):
        return 0
    if not initialised:
        try:
            init(args)
        except StartupError as exc:
            print(f"{prog}: {exc}", file=sys.stderr)
            return 1
    nodes, ex, code, started = [], None, 0, False
    try:
        for f in factories:
            nodes.append(f())
        why = unknown_cli_params(sys.argv[1:] if args is None else args, nodes, prefixed=prog == "graph",
                                 own=GRAPH_PARAMS if prog == "graph" else ())
        if why:
            raise ValueError(why)
        modes = {n.get_fully_qualified_name(): n.get_parameter("mode").value for n in nodes if n.has_parameter("mode")}
        if len(set(modes.values())) > 1:  # a lockstep node waits for a sample a realtime one never stamps: a hang
            raise ValueError("the hosted nodes must run in one mode, got " + ", ".join(
                f"{k} {v}" for k, v in sorted(modes.items())) + ": set -p mode:=... for all of them")
        if bus is not None and nodes:
            attach_bus(bus, nodes)
        ex = make_executor()
        for n in nodes:
            ex.add_node(n)
        t = since_process_start()
        for n in nodes:
            n.get_logger().info(f"ready ({t:.2f} s after process start)")
        started = True
        own_signals()
        spin(ex, nodes, rclpy.ok, bus)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as exc:  # noqa: BLE001 - configuration errors: one line, exit 1
        if not STOP.is_set() and (not nodes or rclpy.ok()):  # else SIGINT/SIGTERM raced it: a normal end
            print(f"{prog}: {' '.join(str(exc).split())}", file=sys.stderr)
            code = 1
    finally:
        shutdown(ex, nodes, started, guard=(code if sys.exc_info()[0] is None else 1, prog))
    return code


def run_node(cls, args=None) -> int:
    """main() of a single-node executable (errors are prefixed with its name: PlantNode -> plant)."""
    import re
    prog = re.sub(r"(?<!^)(?=[A-Z])", "_", cls.__name__.removesuffix("Node")).lower()
    return run_nodes([cls], args, prog=prog, doc=sys.modules[cls.__module__].__doc__)
