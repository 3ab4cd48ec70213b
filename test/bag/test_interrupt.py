"""Ctrl-C (SIGINT) during analyze and synthesize_gains: one line and exit 130, nothing written.

analyze used to say 'analyze: error: cannot deserialize a sensor_msgs/msg/FluidPressure message on
... Unable to convert function return value to a Python type!' (exit 2: a Ctrl-C inside rclpy's
deserializer reads as a damaged bag), and synthesize_gains printed the solver's traceback."""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _env():
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _catches(pid: int, sig) -> bool:
    """The process ``pid`` has a handler for ``sig`` (SigCgt of /proc/PID/status)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("SigCgt:"):
            return bool(int(line.split()[1], 16) >> (int(sig) - 1) & 1)
    return False


def _interrupt(proc, ready, timeout=180.0, after_s=1.0, send=True):
    """SIGINT to ``proc`` once ``ready()`` holds (then ``after_s`` more), and its (rc, stderr);
    ``send`` False: only the wait."""
    t0 = time.monotonic()
    while not ready():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() - t0 < timeout, "never got ready"
        time.sleep(0.05)
    time.sleep(after_s)
    assert proc.poll() is None, "finished before the interrupt: the test needs a longer job"
    if not send:
        return None
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    return proc.returncode, err


def test_ctrl_c_during_analyze_is_an_interrupt_not_a_damaged_bag(tmp_path):
    out = tmp_path / "from_bag"
    proc = subprocess.Popen([sys.executable, "-m", "eha_ftc_ros.cli.analyze", str(ROOT / "bags" / "paper_ftc"),
                             "--out", str(out)], cwd=tmp_path, env=_env(), text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    # the staging directory beside --out appears when the bag is being read (17 MB: seconds)
    rc, err = _interrupt(proc, lambda: any(tmp_path.glob(".from_bag.analyze.*")))
    assert rc == 130, err
    assert err.strip().splitlines() == [f"analyze: interrupted, nothing written to {out}"], err
    assert not out.exists() and not any(tmp_path.glob(".from_bag.*"))


def test_ctrl_c_during_synthesize_gains_is_one_line(tmp_path):
    out = tmp_path / "g.yaml"
    proc = subprocess.Popen([sys.executable, "-m", "eha_ftc_ros.cli.synthesize_gains", "--runs", "40",
                             "--out", str(out)], cwd=tmp_path, env=_env(), text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    seen = []

    def ready():   # the observability summary is printed, the LMI solve (seconds) starts
        line = proc.stdout.readline()
        seen.append(line)
        return line.startswith("  disturbance decoupling")
    rc, err = _interrupt(proc, ready)
    assert rc == 130, err
    assert "Traceback" not in err and err.strip().splitlines()[-1] == f"synthesize_gains: interrupted, {out} not written", err
    assert not out.exists()


_DECODE_AND_INTERRUPT = """
import os, signal, sys, threading
from eha_ftc_ros.bag.reader import BagReader
from eha_ftc_ros.bag.errors import BagError
r = BagReader(sys.argv[1])
n = 0
try:
    for m in r.decoded(ordered=False):
        n += 1
        if n == 1000:   # decoding steadily: interrupt 0.3 s later, wherever it is
            threading.Timer(0.3, lambda: os.kill(os.getpid(), signal.SIGINT)).start()
    print('finished')
except BagError as e:
    print('BagError', e)
except KeyboardInterrupt:
    print('KeyboardInterrupt')
"""


def test_ctrl_c_while_decoding_a_bag_raises_keyboardinterrupt_not_bagerror():
    """Most of the decoding time is inside rclpy's deserialize_message, where pybind reports a
    SIGINT as TypeError caused by the KeyboardInterrupt; BagReader.decoded turned it into BagError
    'cannot deserialize ...' (3 of 5 tries before the fix).  Six tries, every one an interrupt."""
    for _ in range(6):
        p = subprocess.run([sys.executable, "-c", _DECODE_AND_INTERRUPT, str(ROOT / "bags" / "paper_ftc")],
                           env=_env(), text=True, capture_output=True, timeout=300)
        assert p.stdout.strip() == "KeyboardInterrupt", p.stdout + p.stderr


def test_ctrl_c_during_simulate_is_one_line(tmp_path):
    sc = tmp_path / "long.yaml"   # 200 s: the runs take seconds whatever the machine
    sc.write_text("name: long\nduration_s: 200.0\nwindows_s: [[0.0, 200.0]]\n"
                  "faults: [{kind: bias, sensor: rod_pressure, onset_s: 1.0, magnitude: 6000.0}]\n")
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "eha_ftc_ros.cli.simulate", str(sc), "--out", str(out)],
                            cwd=tmp_path, env=_env(), text=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    rc, err = _interrupt(proc, out.is_dir, after_s=0.5)     # --out is made once the setup is loaded
    assert rc == 130, err
    assert err.strip().splitlines() == [f"simulate: interrupted, nothing written to {out}"], err
    assert list(out.iterdir()) == []


def test_ctrl_c_during_bag_recover_is_one_line_and_leaves_no_destination(tmp_path):
    src = tmp_path / "killed"
    src.mkdir()
    with open(ROOT / "bags" / "paper_ftc" / "paper_ftc_0.mcap", "rb") as f:   # no footer: a killed recording
        (src / "killed_0.mcap").write_bytes(f.read(16_000_000))
    dst = tmp_path / "recovered"
    proc = subprocess.Popen([sys.executable, "-m", "eha_ftc_ros.bag.recover", "recover", str(src), str(dst)],
                            cwd=tmp_path, env=_env(), text=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    rc, err = _interrupt(proc, dst.is_dir, after_s=0.2)     # the writer has made dst and is copying chunks
    assert rc == 130, err
    assert err.strip().splitlines() == [f"bag: interrupted, {dst} not written"], err
    assert not dst.exists()


def test_ctrl_c_while_replay_fast_waits_for_subscribers(tmp_path):
    """--fast first waits for a subscriber on every topic; Ctrl-C there only set a flag, and the
    wait ran on to its timeout: 'replay: error: no matched subscriber within 30 s', exit 2."""
    from graph_util import next_domain
    logs = tmp_path / "roslog"
    logs.mkdir()
    env = dict(_env(), ROS_DOMAIN_ID=str(next_domain()), ROS_LOG_DIR=str(logs))
    proc = subprocess.Popen([sys.executable, "-m", "eha_ftc_ros.cli.replay", str(ROOT / "bags" / "paper_ftc"),
                             "--fast", "--wait-timeout", "120"], cwd=tmp_path, env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    t0 = time.monotonic()
    rc, err = _interrupt(proc, lambda: any(logs.rglob("*")))   # rclpy.init has made its log file
    assert rc == 130, err
    assert err.strip().splitlines()[-1] == "replay: interrupted", err
    assert time.monotonic() - t0 < 100     # well before the 120-s wait would have ended


def test_replay_at_a_slow_rate_stops_at_once_on_sigint_and_sigterm(tmp_path):
    """At --rate 1e-6 the 1-ms gaps of the bag are 1000 s of wall time: the wait for the next message
    looked at no signal, so SIGINT ended replay only once that message was due, and SIGTERM never."""
    sys.path.insert(0, str(ROOT / "test" / "nodes"))
    from graph_util import next_domain
    for sig, code in ((signal.SIGINT, 130), (signal.SIGTERM, 143)):
        env = dict(_env(), ROS_DOMAIN_ID=str(next_domain()))
        proc = subprocess.Popen([sys.executable, "-m", "eha_ftc_ros.cli.replay", str(ROOT / "bags" / "paper_ftc"),
                                 "--rate", "1e-6"], cwd=tmp_path, env=env, text=True,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        _interrupt(proc, lambda: _catches(proc.pid, signal.SIGTERM), after_s=2.0, send=False)
        # its handlers are in, it has published the first message and waits for the second (~1000 s away)
        t0 = time.monotonic()
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=60)
        assert time.monotonic() - t0 < 20.0
        assert proc.returncode == code, err
        assert "(1 pass, interrupted)" in out and "Traceback" not in err, out + err
