"""Exclusive ROS domain ids for the tools' private graphs (run_scenario, replay --open-loop --node).

Two runs on one domain mix their messages: measured with two ``run_scenario --deployment
processes --domain-id 51`` started together, one stopped with "no sample progress for 30 s" and
the other recorded a bag short of 600 samples on 12 topics; composed, each run's progress
monitor followed the other's graph. A random domain in 1-101 collides for 1 pair of runs in 101.

So a tool claims its domain for as long as it runs: an advisory ``flock`` on
``<tmp>/eha_ftc_ros-domains/<id>.lock``, which the kernel releases when the process ends, even
killed (no stale claims). The file holds the claimer's pid, for the error message.

* no id given: a random free id in options.DEFAULT_DOMAIN_RANGE, never the environment's
  ROS_DOMAIN_ID;
* an id given: refused (:class:`DomainInUse`, one line naming the holder) while another process
  holds it, unless that process is the caller or one of its ancestors: a claim passes to the
  children a claimer starts on its domain (a test that runs ``run_scenario --domain-id D`` on its
  own D).

The claim covers this package's tools on this machine. A foreign ROS graph on the same domain is
not seen here; the nodes report it ("another node named /plant is running").
"""
from __future__ import annotations

import fcntl
import os
import random
import tempfile
from pathlib import Path

from .options import DEFAULT_DOMAIN_RANGE

#: where the claims live (one file per domain id, shared by every user of the machine)
LOCK_DIR = Path(tempfile.gettempdir()) / "eha_ftc_ros-domains"


class DomainInUse(RuntimeError):
    """The domain id is claimed by another run (or every default id is)."""


def _lock_path(domain: int) -> Path:
    LOCK_DIR.mkdir(mode=0o1777, exist_ok=True)
    try:
        os.chmod(LOCK_DIR, 0o1777)  # other users of the machine claim here too
    except OSError:
        pass
    return LOCK_DIR / f"{int(domain)}.lock"


def _holder(path: Path) -> str:
    """'pid N: command' of the process whose pid the lock file holds, or '' if unknown."""
    try:
        pid = int(path.read_text().strip() or 0)
    except (OSError, ValueError):
        return ""
    if pid <= 0:
        return ""
    try:
        cmd = " ".join(Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace").replace("\0", " ").split())
    except OSError:
        cmd = ""
    if len(cmd) > 160:
        cmd = cmd[:159] + "…"
    return f"pid {pid}" + (f": {cmd}" if cmd else "")


def _ancestors() -> set[int]:
    """The pids of this process's parent, grandparent, ... (from /proc; empty where it is missing)."""
    out, pid = set(), os.getppid()
    while pid > 1 and pid not in out:
        out.add(pid)
        try:
            stat = Path(f"/proc/{pid}/stat").read_text()
            pid = int(stat.rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            break
    return out


class DomainClaim:
    """A held domain id (``.id``); ``release()`` or leave the ``with`` block to give it back."""

    def __init__(self, domain: int, fd: int | None):
        self.id, self._fd = int(domain), fd

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing the file drops the flock
            self._fd = None

    def __del__(self):  # a claim nobody keeps is given back, as a file nobody keeps is closed
        self.release()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.release()

    def __repr__(self):
        return f"DomainClaim({self.id}{'' if self._fd is not None else ', not held'})"


#: _try_lock's answer when no claim can be made here at all (no writable temp directory)
_UNLOCKABLE = -1


def _try_lock(domain: int) -> int | None:
    """The open, locked fd of domain's claim file; None if another process holds it; _UNLOCKABLE
    if the claim directory cannot be made (then the run goes on unclaimed, as before claims)."""
    try:
        path = _lock_path(domain)
    except OSError:
        return _UNLOCKABLE
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    except PermissionError:  # another user's file, not writable to us: a read-only fd locks too
        try:
            fd = os.open(path, os.O_RDONLY)
        except OSError:
            return None
    except OSError:
        return _UNLOCKABLE
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        return None
    try:
        os.fchmod(fd, 0o666)
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
    except OSError:  # read-only: held, but the holder's pid stays the old one
        pass
    return fd


def claim_domain(domain: int | None = None, rng=random, exclude=()) -> DomainClaim:
    """Claim ``domain`` (or a random free default id, none of ``exclude``: this process's other
    claims, in case the claim directory cannot be made) for this process; see the module doc."""
    if domain is not None:
        fd = _try_lock(domain)
        if fd is not None:
            return DomainClaim(domain, None if fd == _UNLOCKABLE else fd)
        path = _lock_path(domain)
        holder = _holder(path)
        try:
            pid = int(holder.split()[1].rstrip(":")) if holder else 0
        except (IndexError, ValueError):
            pid = 0
        if pid and (pid == os.getpid() or pid in _ancestors()):
            return DomainClaim(domain, None)  # our own claim, or our parent's passed down to us
        raise DomainInUse(f"ROS_DOMAIN_ID {domain} is in use by another eha_ftc_ros run "
                          f"({holder or 'holder unknown'}); give another --domain-id, or none for a free one")
    lo, hi = DEFAULT_DOMAIN_RANGE
    mine = os.environ.get("ROS_DOMAIN_ID", "").strip()
    ids = [d for d in range(lo, hi + 1) if str(d) != mine and d not in exclude]
    rng.shuffle(ids)
    for d in ids:
        fd = _try_lock(d)
        if fd is not None:
            return DomainClaim(d, None if fd == _UNLOCKABLE else fd)
    raise DomainInUse(f"every ROS domain id {lo}-{hi} is in use by other eha_ftc_ros runs on this machine "
                      f"(claims in {LOCK_DIR}); wait for one to end")


#: the claims free_domain_id made: held until the process ends
_KEPT: list = []


def free_domain_id() -> int:
    """A random free default domain id, claimed until this process ends (benchmarks, scripts)."""
    claim = claim_domain()
    _KEPT.append(claim)
    return claim.id
