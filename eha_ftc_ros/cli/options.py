"""Command-line value checks shared by the CLIs: argparse ``type=`` functions that reject a bad
value when it is given (Parser then prints ``prog: error: argument --x: ...`` and exits 2),
and the ROS domain id range a run picks from when none is given (cli/domains.py claims one).

ROS domain ids: Fast DDS computes its ports as 7400 + 250 x domain + ..., so 232 is the largest
id it accepts. On Linux, ids above 101 can put those ports into the ephemeral port range
(32768-60999), where another socket may already hold them and discovery can fail silently
(ROS 2 docs, "The ROS_DOMAIN_ID"); the random default therefore stays in 1-101.
"""
from __future__ import annotations

import argparse
import functools
import math
import os
import sys


class Parser(argparse.ArgumentParser):
    """argparse.ArgumentParser whose usage errors are one line: ``prog: error: ... (see prog
    --help)`` on stderr, exit 2 (argparse prints its whole usage above the error)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {' '.join(str(message).split())} (see {self.prog} --help)\n")


#: the largest ROS domain id Fast DDS accepts (its port formula overflows above it)
DOMAIN_ID_MAX = 232
#: random default domain ids: 1..101 (0 is everyone's default; above 101 Linux's ephemeral ports)
DEFAULT_DOMAIN_RANGE = (1, 101)


def _number(text: str, cast):
    try:
        return cast(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected {'an integer' if cast is int else 'a number'}, got {text!r}") from None


def positive_float(text: str) -> float:
    """A finite number > 0 (rates, durations, timeouts)."""
    v = _number(text, float)
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return v


def nonneg_float(text: str) -> float:
    """A finite number >= 0 (offsets)."""
    v = _number(text, float)
    if not (math.isfinite(v) and v >= 0):
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {text!r}")
    return v


def positive_int(text: str) -> int:
    """An integer >= 1 (counts, windows)."""
    v = _number(text, int)
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text!r}")
    return v


#: local worker processes per core at most (--workers): more only thrash the machine
WORKERS_PER_CORE = 8


def local_workers(text: str) -> int:
    """Local worker processes: an integer from 1 to WORKERS_PER_CORE x this machine's cores (each
    is a Python process with its own copy of the model; a thousand of them exhausted the machine
    before the first run ended)."""
    v = positive_int(text)
    cores = os.cpu_count() or 1
    if v > WORKERS_PER_CORE * cores:
        raise argparse.ArgumentTypeError(f"{v} worker processes on a {cores}-core machine: at most "
                                         f"{WORKERS_PER_CORE * cores} ({WORKERS_PER_CORE} per core)")
    return v


def nonneg_int(text: str) -> int:
    """An integer >= 0 (counts where 0 means never / unlimited)."""
    v = _number(text, int)
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0, got {text!r}")
    return v


def domain_id(text: str) -> int:
    """A ROS domain id Fast DDS can open: 0..DOMAIN_ID_MAX."""
    v = _number(text, int)
    if not 0 <= v <= DOMAIN_ID_MAX:
        raise argparse.ArgumentTypeError(
            f"valid ROS domain ids are 0-{DOMAIN_ID_MAX} (Fast DDS limit), got {text!r}")
    return v


class _ClosedPipeSafe:
    """sys.stdout for a CLI: once its reader is gone (``| head``), writes go nowhere instead of
    raising BrokenPipeError in the middle of the work (a progress line, the table)."""

    def __init__(self, stream):
        self._stream, self._gone = stream, False

    def write(self, text):
        if not self._gone:
            try:
                return self._stream.write(text)
            except BrokenPipeError:
                self._drop()
        return len(text)

    def flush(self):
        if not self._gone:
            try:
                self._stream.flush()
            except BrokenPipeError:
                self._drop()

    def _drop(self):
        self._gone = True
        try:  # what the stream still buffers is flushed at exit: into /dev/null, silently
            os.dup2(os.open(os.devnull, os.O_WRONLY), self._stream.fileno())
        except (OSError, ValueError):
            pass

    def __getattr__(self, name):  # isatty, fileno, encoding, ...
        return getattr(self._stream, name)


def pipe_safe(main):
    """A CLI main() whose output may go into a pipe that closes early (``analyze ... | head -1``):
    the work goes on and ends as it would, the rest of the output is dropped (before: a
    BrokenPipeError traceback, or a write error reported as "nothing was written")."""
    @functools.wraps(main)
    def wrapper(*args, **kwargs):
        old = sys.stdout
        if not isinstance(old, _ClosedPipeSafe):
            sys.stdout = _ClosedPipeSafe(old)
        try:
            code = main(*args, **kwargs)
            sys.stdout.flush()
            return code
        finally:
            sys.stdout = old
    return wrapper
