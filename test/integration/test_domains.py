"""Exclusive ROS domains (eha_ftc_ros/cli/domains.py): two runs on one machine never share one.

Measured before the claims: two ``run_scenario --deployment processes --domain-id 51`` started
together mixed their messages; one stopped after a 30-s stall, the other's bag was short of 600
samples on 12 topics. The claims are real flocks in real processes here (no mocks).
"""
from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from eha_ftc_ros.cli import domains
from eha_ftc_ros.cli.domains import DomainInUse, claim_domain

REPO = Path(__file__).resolve().parents[2]

#: a child that claims a domain (argv: lock dir, id or "any"), prints it, and waits for stdin to close
HOLDER = textwrap.dedent("""
    import sys
    from pathlib import Path
    from eha_ftc_ros.cli import domains
    domains.LOCK_DIR = Path(sys.argv[1])
    c = domains.claim_domain(None if sys.argv[2] == "any" else int(sys.argv[2]))
    print(c.id, flush=True)
    sys.stdin.read()
""")


def _holder(lock_dir, domain="any"):
    p = subprocess.Popen([sys.executable, "-c", HOLDER, str(lock_dir), str(domain)], cwd=str(REPO),
                         env=dict(os.environ, PYTHONPATH=str(REPO)), stdin=subprocess.PIPE,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = p.stdout.readline()
    assert line.strip(), p.stderr.read()
    return p, int(line)


@pytest.fixture
def lock_dir(tmp_path, monkeypatch):
    monkeypatch.setattr(domains, "LOCK_DIR", tmp_path / "locks")
    return tmp_path / "locks"


def test_random_claims_cover_1_to_101_without_the_environments_and_never_twice(lock_dir, monkeypatch):
    """Above 101 Fast DDS ports can fall into Linux's ephemeral range; the environment's domain is
    the user's own graph. 100 claims held at once are 100 distinct ids, the 101st is refused."""
    monkeypatch.setenv("ROS_DOMAIN_ID", "42")
    held = [claim_domain(rng=random.Random(i)) for i in range(100)]
    assert {c.id for c in held} == set(range(1, 102)) - {42}
    with pytest.raises(DomainInUse, match=r"every ROS domain id 1-101 is in use"):
        claim_domain()
    held[17].release()
    assert claim_domain().id == held[17].id  # given back: free again
    for c in held:
        c.release()


def test_a_domain_another_process_holds_is_refused_until_it_dies(lock_dir):
    p, d = _holder(lock_dir)
    try:
        with pytest.raises(DomainInUse) as exc:
            claim_domain(d)
        msg = str(exc.value)
        assert f"ROS_DOMAIN_ID {d} is in use by another eha_ftc_ros run (pid {p.pid}: " in msg, msg
        assert "\n" not in msg
        picks = {claim_domain(rng=random.Random(i)).id for i in range(30)}  # each released at once
        assert d not in picks
    finally:
        p.send_signal(signal.SIGKILL)  # killed, not stopped: the kernel still drops its flock
        p.wait()
    with claim_domain(d) as c:
        assert c.id == d


def test_a_claim_passes_to_the_children_started_on_it(lock_dir):
    """A test (or a tool) that holds D and starts ``run_scenario --domain-id D`` on it."""
    with claim_domain() as mine:
        p, d = _holder(lock_dir, mine.id)
        p.stdin.close()
        assert p.wait(timeout=30) == 0 and d == mine.id
        with claim_domain(mine.id) as again:  # and in the holder's own process
            assert again.id == mine.id


def test_run_scenario_refuses_a_domain_another_run_holds_and_touches_nothing(tmp_path):
    """The real claim directory and the real CLI: a sibling process (not our child's ancestor)
    holds the domain, as a second user's run_scenario would."""
    p, d = _holder(domains.LOCK_DIR)
    try:
        out = tmp_path / "out"
        r = subprocess.run([sys.executable, "-m", "eha_ftc_ros.cli.run_scenario",
                            str(REPO / "config" / "scenarios" / "paper.yaml"), "--out", str(out),
                            "--domain-id", str(d), "--no-figures"],
                           cwd=str(REPO), env=dict(os.environ, PYTHONPATH=str(REPO)),
                           capture_output=True, text=True, timeout=120)
    finally:
        p.stdin.close()
        p.wait(timeout=30)
    err = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(err) == 1, r.stderr
    assert err[0].startswith(f"run_scenario: error: ROS_DOMAIN_ID {d} is in use by another eha_ftc_ros run "
                             f"(pid {p.pid}"), err
    assert not out.exists()


def test_without_a_claim_directory_a_run_goes_on_unclaimed(tmp_path, monkeypatch):
    """No writable temp directory (here: the claim directory's parent is a file) must not stop
    a run with a traceback: it goes on as before claims existed."""
    (tmp_path / "file").write_text("")
    monkeypatch.setattr(domains, "LOCK_DIR", tmp_path / "file" / "locks")
    monkeypatch.delenv("ROS_DOMAIN_ID", raising=False)
    c = claim_domain(rng=random.Random(3))
    assert 1 <= c.id <= 101 and "not held" in repr(c)
    assert claim_domain(7).id == 7
