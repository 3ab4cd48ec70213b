"""The package's Fast DDS profile (config/fastdds_profiles.xml): when it is applied, and what it does.

Fast DDS reads its profiles once per process, when the first participant is created, so the
writer and the reader run in processes of their own (this one may have initialised rclpy already).
"""
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

from graph_util import next_domain
from eha_ftc_ros.cli.run_scenario import node_env
from eha_ftc_ros.nodes import runtime

REPO = Path(__file__).resolve().parents[2]
USER_VARS = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE", "SKIP_DEFAULT_XML")

READER = textwrap.dedent("""
    import rclpy, sys, time
    from std_msgs.msg import Int64
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    rclpy.init()
    n = rclpy.create_node("profile_reader")
    n.create_subscription(Int64, "probe", lambda m: None, QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    t_end = time.monotonic() + 60
    while time.monotonic() < t_end:
        rclpy.spin_once(n, timeout_sec=0.1)
""")

WRITER = textwrap.dedent("""
    import json, sys, time
    from eha_ftc_ros.nodes import runtime
    runtime.init([])            # what every node does: applies the profile, then rclpy.init
    import rclpy
    from rclpy.duration import Duration
    from std_msgs.msg import Int64
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    n = rclpy.create_node("profile_writer")
    pub = n.create_publisher(Int64, "probe", QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    t_end = time.monotonic() + 30
    while pub.get_subscription_count() < 1 and time.monotonic() < t_end:
        time.sleep(0.05)
    time.sleep(0.5)
    waits = []
    for i in range(7):          # the end of a run: every sample delivered, the writer waits for the acks
        pub.publish(Int64(data=i))
        t0 = time.monotonic()
        ok = pub.wait_for_all_acked(Duration(seconds=10))
        waits.append(time.monotonic() - t0 if ok else 99.0)
        time.sleep(0.2)
    print(json.dumps({"profile": __import__("os").environ.get("FASTRTPS_DEFAULT_PROFILES_FILE"), "waits": waits}))
""")


def _clean_env(monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    for k in USER_VARS:
        monkeypatch.delenv(k, raising=False)


def test_applied_unless_the_user_chose_a_profile(tmp_path, monkeypatch):
    _clean_env(monkeypatch, tmp_path)
    path = runtime.dds_profile_path()
    assert path == REPO / "config" / "fastdds_profiles.xml"
    assert node_env(7)["FASTRTPS_DEFAULT_PROFILES_FILE"] == str(path)    # run_scenario's children
    for k, v in (("FASTRTPS_DEFAULT_PROFILES_FILE", "/mine.xml"), ("FASTDDS_DEFAULT_PROFILES_FILE", "/mine.xml"),
                 ("SKIP_DEFAULT_XML", "1")):
        env = {k: v}
        assert runtime.apply_dds_profile(env) is None and env == {k: v}   # the user's choice stands
    env = {}     # replay --fast: its own shipped profile (it used to write a temp file per call, never removed)
    fast = runtime.apply_dds_profile(env, name=runtime.DDS_PROFILE_FAST_REPLAY)
    assert fast == REPO / "config" / "fastdds_replay_fast.xml" and env == {"FASTRTPS_DEFAULT_PROFILES_FILE": str(fast)}
    (tmp_path / "DEFAULT_FASTRTPS_PROFILES.xml").write_text("<profiles/>")  # Fast DDS loads it by itself
    env = {}
    assert runtime.apply_dds_profile(env) is None and env == {}
    assert runtime.apply_dds_profile(env, name=runtime.DDS_PROFILE_FAST_REPLAY) is None and env == {}


def test_replay_fast_profile_parses(tmp_path, monkeypatch):
    """Fast DDS reads config/fastdds_replay_fast.xml without a parser error (a malformed profile
    is only an error line on stdout, and the participant falls back to the defaults)."""
    _clean_env(monkeypatch, tmp_path)
    env = dict(os.environ, ROS_DOMAIN_ID=str(next_domain()), PYTHONPATH=str(REPO),
               FASTRTPS_DEFAULT_PROFILES_FILE=str(REPO / "config" / "fastdds_replay_fast.xml"))
    code = ("import rclpy; from std_msgs.msg import Int64; rclpy.init(); n = rclpy.create_node('p'); "
            "n.create_publisher(Int64, 'probe', 10); n.destroy_node(); rclpy.shutdown(); print('ok')")
    bad = tmp_path / "bad.xml"           # the check can fail: a broken profile is reported on stderr
    bad.write_text((REPO / "config" / "fastdds_replay_fast.xml").read_text().replace("<sec>0</sec>", "<sec>z</sec>"))
    outs = [subprocess.run([sys.executable, "-c", code], env=e, capture_output=True, text=True, timeout=60)
            for e in (env, {**env, "FASTRTPS_DEFAULT_PROFILES_FILE": str(bad)})]
    good, broken = (o.stdout + o.stderr for o in outs)
    assert outs[0].returncode == 0 and outs[0].stdout.strip() == "ok", good[-2000:]
    assert "XMLPARSER" not in good, good[-2000:]
    assert "XMLPARSER" in broken and "heartbeatPeriod" in broken, broken[-2000:]


def test_a_writer_is_acknowledged_within_its_heartbeat_period(tmp_path, monkeypatch):
    """A node's writer waits for its readers' acknowledgements at the end of a run.  A reader
    acknowledges only in answer to a heartbeat: with Fast DDS's default period (3 s) each of these
    waits took 2.8-3.0 s (SKIP_DEFAULT_XML=1), with the profile's 100 ms 0.1 s at most."""
    _clean_env(monkeypatch, tmp_path)
    env = dict(os.environ, ROS_DOMAIN_ID=str(next_domain()), PYTHONPATH=str(REPO))
    env.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None)
    reader = subprocess.Popen([sys.executable, "-c", READER], env={**env, "SKIP_DEFAULT_XML": "1"},
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        out = subprocess.run([sys.executable, "-c", WRITER], env=env, capture_output=True, text=True, timeout=120)
    finally:
        reader.kill()
        reader.wait()
    assert out.returncode == 0, out.stderr[-2000:]
    # the profile parses (Fast DDS logs a parser error on stdout: checking stderr alone could not fail)
    assert "XMLPARSER" not in out.stdout + out.stderr, (out.stdout + out.stderr)[-2000:]
    res = json.loads(out.stdout.strip().splitlines()[-1])
    assert res["profile"] == str(REPO / "config" / "fastdds_profiles.xml")
    waits = sorted(res["waits"])
    assert waits[3] < 0.5, waits
    assert waits[-1] < 5.0, waits
