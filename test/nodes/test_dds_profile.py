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

from eha_ftc_ros.cli.options import random_domain_id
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
    (tmp_path / "DEFAULT_FASTRTPS_PROFILES.xml").write_text("<profiles/>")  # Fast DDS loads it by itself
    env = {}
    assert runtime.apply_dds_profile(env) is None and env == {}


def test_a_writer_is_acknowledged_within_its_heartbeat_period(tmp_path, monkeypatch):
    """A node's writer waits for its readers' acknowledgements at the end of a run.  A reader
    acknowledges only in answer to a heartbeat: with Fast DDS's default period (3 s) each of these
    waits took 2.8-3.0 s (SKIP_DEFAULT_XML=1), with the profile's 100 ms 0.1 s at most."""
    _clean_env(monkeypatch, tmp_path)
    env = dict(os.environ, ROS_DOMAIN_ID=str(random_domain_id()), PYTHONPATH=str(REPO))
    env.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None)
    reader = subprocess.Popen([sys.executable, "-c", READER], env={**env, "SKIP_DEFAULT_XML": "1"},
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        out = subprocess.run([sys.executable, "-c", WRITER], env=env, capture_output=True, text=True, timeout=120)
    finally:
        reader.kill()
        reader.wait()
    assert out.returncode == 0, out.stderr[-2000:]
    assert "XMLPARSER" not in out.stderr and "Error" not in out.stderr, out.stderr[-2000:]  # the profile parses
    res = json.loads(out.stdout.strip().splitlines()[-1])
    assert res["profile"] == str(REPO / "config" / "fastdds_profiles.xml")
    waits = sorted(res["waits"])
    assert waits[3] < 0.5, waits
    assert waits[-1] < 5.0, waits
