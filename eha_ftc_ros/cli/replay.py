"""replay: play a recorded bag back onto the ROS graph, or re-run the estimator on it offline.

Publishing (a ``replay`` node; messages are published serialized, exactly the recorded CDR
bytes, on publishers of the recorded type with the recorded QoS)::

    replay BAG                              # original timing (log time)
    replay BAG --rate 0.5                   # half speed
    replay BAG --fast                       # as fast as possible, lockstep-safe (see below)
    replay BAG --topics /eha/sensors/rod_pressure /eha/pump/command
    replay BAG --remap /eha/pump/command:=/eha/pump/command_recorded
    replay BAG --start-offset 5.0 --loop --clock

``--fast``: publish in log-time order without sleeping; first wait until every publisher
has a matched subscriber (or the ``--wait-for TOPIC[:N]`` list), and keep the subscribers
from being overrun: every ``--ack-every`` distinct log times wait until all readers
acknowledged (reliable QoS), and with ``--pace-topic TOPIC`` stay at most ``--window``
samples (header stamps) ahead of the newest stamp received on that topic (e.g. the fresh
estimator's ``/eha/estimate/alpha``); a wait that times out (5 s; 30 s for the pace) is reported
on stderr at the end (``replay: warning: ... may have lost messages``). ``--clock`` publishes ``/clock`` = log time before
each new log time (the bag's own /clock is then not replayed).  Its writers heartbeat every
5 ms (config/fastdds_replay_fast.xml; the nodes' profile otherwise), unless the user chose a
Fast DDS profile: a reader acknowledges only in answer to a heartbeat, so that paces the waits.

Open-loop estimator (offline, no ROS graph; the core UIO and ResidualGate the estimator
node runs, on the recorded sensor readings and pump commands)::

    replay --open-loop BAG --out DIR [--gains other_gains.yaml] [--scenario S] [--config-dir D]

writes DIR/open_loop.json (max / RMS difference of the fault estimate and of each state
estimate against the recorded /eha/estimate/*, detection delays), DIR/open_loop.txt (the
table) and DIR/open_loop.png. With the gains of the recording the difference is exactly 0.

Open-loop through a fresh estimator node (the ROS node, not just its core)::

    replay --open-loop --node BAG --out DIR [--gains other_gains.yaml] [--domain-id N]

starts ``python -m eha_ftc_ros.nodes.estimator_node`` (lockstep, use_sim_time, the bag's
attached scenario and config, the gains as ``--params-file``) on its own ROS domain (default
a random one in 1-101 that no other eha_ftc_ros run holds), publishes the recorded /eha/sensors/all (built from the per-sensor
/eha/sensors/* when the bag lacks it) and /eha/pump/command sample by sample -- k's reading,
then wait for the node's /eha/estimate/alpha of k, then k's command -- so nothing is dropped,
and compares the estimates the node logs at its end with the recorded ones (same outputs as
above). Gains made with other design settings (synthesize_gains --bandwidth, ...) are given to the
node with a scenario copy whose estimator overrides carry the gains' design settings. ``--wait-timeout`` bounds the
node's start-up and each sample.

Exit codes: 0 ok, 2 bad input (missing / corrupt / truncated bag, topic not in the bag,
unknown type, bad gains), 130 interrupted (SIGINT; 143 for SIGTERM while it publishes). Outputs are written to a temporary directory
and moved into place only when complete.
"""
from __future__ import annotations

import argparse
import sys

from . import options as opts

# the tools live in their own modules; these names stay importable from here
from .open_loop import open_loop, open_loop_node, run_open_loop  # noqa: F401
from .player import Player, run_publish  # noqa: F401


@opts.pipe_safe
def main(argv=None) -> int:
    ap = opts.Parser(prog="replay", description=__doc__,
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("bag", help="bag directory or .mcap file")
    ap.add_argument("--open-loop", action="store_true",
                    help="offline: re-run the estimator on the recorded readings and compare (needs --out)")
    ap.add_argument("--node", action="store_true",
                    help="open loop: feed the recorded inputs to a fresh estimator node process instead of "
                         "the offline core estimator")
    ap.add_argument("--domain-id", type=opts.domain_id, default=None,
                    help="open loop --node: ROS_DOMAIN_ID of the estimator node (default: a random "
                         "one in 1-101 that no other eha_ftc_ros run holds)")
    ap.add_argument("--gains", default=None, help="open loop: gains YAML (synthesize_gains output)")
    ap.add_argument("--scenario", default=None, help="open loop: scenario YAML (default: attached to the bag)")
    ap.add_argument("--config-dir", default=None, help="open loop: config dir (default: attached to the bag)")
    ap.add_argument("--out", default=None, help="open loop: output directory")
    ap.add_argument("--no-figures", action="store_true")
    ap.add_argument("--rate", type=opts.positive_float, default=1.0, help="playback rate factor (default 1)")
    ap.add_argument("--fast", action="store_true", help="as fast as possible, in log-time order, lockstep-safe")
    ap.add_argument("--topics", nargs="+", default=None, help="only these topics")
    ap.add_argument("--remap", nargs="+", default=None, metavar="OLD:=NEW", help="publish OLD on NEW")
    ap.add_argument("--start-offset", type=opts.nonneg_float, default=0.0, help="skip the first S seconds of the bag")
    ap.add_argument("--loop", action="store_true", help="play again and again (until Ctrl-C)")
    ap.add_argument("--loop-count", type=opts.nonneg_int, default=0, help="with --loop: stop after N passes (0 = never)")
    ap.add_argument("--clock", action="store_true", help="publish /clock from the log time")
    ap.add_argument("--wait-for", nargs="+", default=None, metavar="TOPIC[:N]",
                    help="wait for N matched subscribers on these topics before playing")
    ap.add_argument("--wait-timeout", type=opts.positive_float, default=30.0,
                    help="seconds to wait for subscribers (open loop --node: for the node's start-up and each sample)")
    ap.add_argument("--pace-topic", default=None, help="--fast: consumer topic whose stamps pace the replay")
    ap.add_argument("--window", type=opts.positive_int, default=100, help="--pace-topic: max samples ahead (default 100)")
    ap.add_argument("--ack-every", type=opts.nonneg_int, default=200,
                    help="--fast: wait for all readers' acks every N log times (0 = never)")
    ap.add_argument("--ros-args", dest="ros_args", nargs=argparse.REMAINDER, default=None)
    args = ap.parse_args(argv)
    # options of the other mode were ignored without a word (replay BAG --node --gains G published the bag)
    open_loop_only = [o for o, v in (("--node", args.node), ("--gains", args.gains), ("--scenario", args.scenario),
                                     ("--config-dir", args.config_dir), ("--out", args.out)) if v]
    if open_loop_only and not args.open_loop:
        ap.error(f"{', '.join(open_loop_only)}: only with --open-loop")
    if args.domain_id is not None and not args.node:
        ap.error("--domain-id: only with --open-loop --node (replay BAG publishes on ROS_DOMAIN_ID)")
    if args.loop_count and not args.loop:
        ap.error("--loop-count: only with --loop")
    from ..bag.errors import BagError
    from ..core.params import ConfigError
    from .domains import DomainInUse
    if args.ros_args is not None:
        args.ros_args = ["--ros-args"] + args.ros_args
    try:
        if args.open_loop:
            if not args.out:
                print("replay: error: --open-loop needs --out DIR", file=sys.stderr)
                return 2
            return run_open_loop(args)
        return run_publish(args)
    except (BagError, ConfigError, DomainInUse, ValueError, OSError, KeyError) as exc:
        print(f"replay: error: {exc}", file=sys.stderr)
        return 2
    except TimeoutError as exc:
        print(f"replay: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("replay: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
