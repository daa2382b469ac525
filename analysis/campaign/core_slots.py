"""Cores shared by several processes: at most N lab tests run at once, the highest-priority waiter first.

``make validate`` runs every rock's calibration at once, each with JOBS workers, and lets them share
JOBS cores through this module instead of giving each rock a fixed share: a rock whose iteration has
fewer runs left than cores (its third UCS test, say) no longer leaves a core idle while the other
rocks wait for it to end, because their runs take the free core.

A core is a lock file ``<folder>/core<i>`` held with ``flock`` for the length of one run (the kernel
releases it if the holder dies, so a killed calibration frees its cores). Waiters queue as ticket
files ``<folder>/waiting/<rank>_<time>_<pid>_<thread>``: only the first ticket in order (lowest rank,
then earliest) may take a free core, so the order of the rocks (longest UCS test first) is the order
in which the cores go to them, iteration after iteration. A ticket whose process is gone is removed
by the next waiter that sees it.

A rock between two of its runs is still in line. A ticket exists only while a run waits, so without
more the cores would go, at the start of ``make validate`` and whenever a rock reads back its runs or
works out its next iteration, to whichever rock asked first (session 37: sandstone's two 27 min UCS
tests took both cores ahead of Hawkesbury's 104 min one, because Hawkesbury took longer to read back
its records). So two kinds of marker, sorted before every ticket of their rank, hold a rock's place:

- ``<rank>_0…0_<parent pid>_starting``: written by ``calibrate_all`` (``expect``) for every rock before
  it launches any of them, removed by the rock at its first claim (or by ``calibrate_all`` when the
  rock ends without one);
- ``<rank>_0…0_<pid>_idle``: written by a rock's process when its last core is freed (before the lock
  is released, so there is no gap) and removed when it next takes a core.

A marker of a dead process, like a dead waiter's ticket, is skipped and removed.

Near the stop the order is by length (``_first_in_line``): a run that knows its estimate writes it in
its ticket with the stop, and once the waiting runs that fit need more than the time left, the
longest of them goes first.

The processes learn the cores from the environment (``SHARED_CORES`` and ``CORE_RANK``, set by
``make study`` for its two lanes, the rocks' steps at rank 0 and the campaigns' at 100, and by
``calibrate_all`` for its rocks, from the rank it was given); without it ``claimed()`` holds nothing
and every run starts at once, as a single ``make calibrate`` always did. A calibration's run waits
in ``held``; a campaign pool asks without blocking (``Queue``), since its loop also follows the jobs
it runs; a single test (``make ucs`` inside ``make study``) runs through ``main``.
"""
from __future__ import annotations

import contextlib
import fcntl
import os
import shutil
import tempfile
import threading
import time

SHARED_CORES = "FJM_SHARED_CORES"   # "<count>:<folder>"
CORE_RANK = "FJM_CORE_RANK"         # the claiming process's priority, 0 first
POLL_S = 0.5                        # a lab test runs minutes to hours: half a second's wait is nothing


def new_folder(parent: str) -> str:
    """A fresh cores folder under ``parent`` for this process (``<pid>_…``), after removing those of
    processes that no longer run (a killed command's)."""
    os.makedirs(parent, exist_ok=True)
    for name in os.listdir(parent):
        pid = name.split("_")[0]
        if pid.isdigit() and not process_alive(int(pid)):
            shutil.rmtree(os.path.join(parent, name), ignore_errors=True)
    return tempfile.mkdtemp(prefix=f"{os.getpid()}_", dir=parent)


def environment(count: int, folder: str, rank: int) -> dict:
    """The variables that make a child process claim one of ``count`` cores in ``folder``."""
    return {SHARED_CORES: f"{count}:{folder}", CORE_RANK: str(rank)}


def process_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:       # another user's live process
        pass
    return True


def _ticket_alive(name: str) -> bool:
    pid = name.split("_")[2] if name.count("_") >= 3 else ""
    return pid.isdigit() and process_alive(int(pid))


MARKERS = ("starting", "idle")     # the last field of a marker's name (a ticket's is a thread id)


def _marker(rank: int, pid: int, kind: str) -> str:
    return f"{rank:04d}_{0:020d}_{pid}_{kind}"


def _needs(path: str):
    """(seconds, finish_by) written in a ticket by a run that knows its estimate and the stop, or None."""
    try:
        with open(path) as f:
            seconds, finish_by = map(float, f.read().split())
        return seconds, finish_by
    except (OSError, ValueError):
        return None


def _fits(needs, now: float) -> bool:
    return needs is not None and now + needs[0] <= needs[1]


def _crunch(waiting: str, names, now: float) -> dict | None:
    """Near the stop: the needs of the live tickets whose runs fit before it, when together they
    need more than the time left (as if on one core: the cores may be busy with runs in flight),
    else None (the normal order serves)."""
    fitting = {}
    for name in names:
        if name.rsplit("_", 1)[-1] in MARKERS or not _ticket_alive(name):
            continue
        needs = _needs(os.path.join(waiting, name))
        if _fits(needs, now):
            fitting[name] = needs
    if not fitting:
        return None
    left = min(finish_by - now for _, finish_by in fitting.values())
    return fitting if sum(seconds for seconds, _ in fitting.values()) > left else None


def _first_in_line(waiting: str, ticket: str) -> bool:
    """Whether ``ticket`` is the one that may take a free core: the first in order (rank, then time),
    a marker of its own rank aside. Near the stop (``_crunch``), the longest run that still fits goes
    first instead, as the campaign runner orders its last hour (session 37: Hawkesbury's three short
    DTTs took both cores ahead of coal's 28 min UCS test, which then no longer fitted): a fitting
    ticket passes those before it that are shorter or do not fit, and gives way to a longer fitting
    one after it. Tickets without an estimate (a campaign pool's) are never passed, nor the marker
    of a rock that has no run waiting; a rock's marker gives way to its own waiting runs, which hold
    its place (session 39: granite's idle marker stopped sandstone's longer run, and granite's short
    runs gave way to it: a core stood idle until one of them stopped fitting)."""
    rank = ticket.split("_")[0]
    names = sorted(os.listdir(waiting))
    now = time.time()
    crunch = _crunch(waiting, names, now)
    own = crunch.get(ticket) if crunch else None      # None: this ticket keeps the normal order
    # the ranks with a run waiting: their tickets hold their places, which their markers held
    in_line = {name.split("_")[0] for name in names
               if name.rsplit("_", 1)[-1] not in MARKERS and _ticket_alive(name)}
    for name in names:
        if name == ticket:
            return own is None or not any(needs[0] > own[0] for other, needs in crunch.items()
                                          if other > ticket)
        if name.rsplit("_", 1)[-1] in MARKERS and name.split("_")[0] in in_line | {rank}:
            continue           # a place its rock's waiting runs hold now (ours, or one we may pass)
        if _ticket_alive(name):
            if own is not None and name.rsplit("_", 1)[-1] not in MARKERS:
                needs = _needs(os.path.join(waiting, name))
                if needs is not None and (not _fits(needs, now) or needs[0] < own[0]):
                    continue   # a shorter run, or one the stop refuses anyway
            return False
        with contextlib.suppress(FileNotFoundError):   # a dead process's ticket
            os.remove(os.path.join(waiting, name))
    return False     # our own ticket is gone (removed by hand): wait, and queue again


def _try_cores(folder: str, count: int):
    for i in range(count):
        fd = os.open(os.path.join(folder, f"core{i}"), os.O_CREAT | os.O_RDWR, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return fd
        except BlockingIOError:
            os.close(fd)
    return None


def free_cores(folder: str, count: int) -> int:
    """How many of the ``count`` cores no run holds now (each probed by taking and at once releasing
    its lock: a waiter that tries it in that instant tries again at its next poll)."""
    free = 0
    for i in range(count):
        fd = os.open(os.path.join(folder, f"core{i}"), os.O_CREAT | os.O_RDWR, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            free += 1
        except BlockingIOError:
            pass
        finally:
            os.close(fd)
    return free


def waiting_runs(folder: str) -> list[str]:
    """The live tickets of runs (and pools) waiting for a core, first in order first; markers aside."""
    waiting = os.path.join(folder, "waiting")
    names = sorted(os.listdir(waiting)) if os.path.isdir(waiting) else []
    return [n for n in names if n.rsplit("_", 1)[-1] not in MARKERS and _ticket_alive(n)]


# a waiter polls every POLL_S and a rock between two iterations keeps its place for seconds: a core
# free this long while runs wait is a fault of the order (session 39: a marker that blocked them)
IDLE_WARN_S = 120.0


class IdleWatch:
    """Watches a shared pool for a core left free while runs wait for one: ``check()`` returns a
    warning once such a spell has lasted ``limit_s``, and a line when it ends, else None."""

    def __init__(self, folder: str, count: int, limit_s: float = IDLE_WARN_S, clock=time.time):
        self.folder, self.count, self.limit_s, self.clock = folder, count, limit_s, clock
        self.since, self.warned = None, False

    def check(self) -> str | None:
        now = self.clock()
        waiters = waiting_runs(self.folder)
        free = free_cores(self.folder, self.count) if waiters else 0
        if free and waiters:
            if self.since is None:
                self.since = now
            if not self.warned and now - self.since >= self.limit_s:
                self.warned = True
                markers = sorted(n for n in os.listdir(os.path.join(self.folder, "waiting"))
                                 if n.rsplit("_", 1)[-1] in MARKERS)
                return (f"warning: {free} of {self.count} cores free for {now - self.since:.0f} s while "
                        f"{len(waiters)} run(s) wait (first: {waiters[0]}; markers: {', '.join(markers) or 'none'}; "
                        f"in {os.path.join(self.folder, 'waiting')})")
            return None
        spell, warned = (now - self.since if self.since is not None else 0.0), self.warned
        self.since, self.warned = None, False
        return f"the idle core is taken again after {spell:.0f} s" if warned else None


def expect(folder: str, ranks) -> None:
    """Hold the place of every rank in ``ranks`` until its process first claims a core (``calibrate_all``,
    before it launches the rocks): a rock that reads back its runs faster than the ones before it in
    the order cannot take the cores ahead of them."""
    waiting = os.path.join(folder, "waiting")
    os.makedirs(waiting, exist_ok=True)
    for rank in ranks:
        open(os.path.join(waiting, _marker(rank, os.getpid(), "starting")), "w").close()


def arrived(folder: str, rank: int) -> None:
    """Give up ``rank``'s starting place (its first claim does it; ``calibrate_all`` when it ended without one)."""
    waiting = os.path.join(folder, "waiting")
    for name in os.listdir(waiting) if os.path.isdir(waiting) else ():
        if name.startswith(f"{rank:04d}_{0:020d}_") and name.endswith("_starting"):
            with contextlib.suppress(FileNotFoundError):
                os.remove(os.path.join(waiting, name))


_holding = {"count": 0}           # cores this process holds through held(..., keep_place=True)
_holding_lock = threading.Lock()


def _took(waiting: str, rank: int) -> None:
    with _holding_lock:
        _holding["count"] += 1
        with contextlib.suppress(FileNotFoundError):
            os.remove(os.path.join(waiting, _marker(rank, os.getpid(), "idle")))


def _freeing(waiting: str, rank: int) -> None:
    with _holding_lock:
        _holding["count"] -= 1
        if _holding["count"] == 0:     # before the lock goes: no instant with neither core nor place
            open(os.path.join(waiting, _marker(rank, os.getpid(), "idle")), "w").close()


def _write(path: str, content: str) -> None:
    with open(path, "w") as f:
        f.write(content)


@contextlib.contextmanager
def held(folder: str, count: int, rank: int, poll_s: float | None = None, keep_place: bool = False,
         needs_s: float | None = None, finish_by: float | None = None):
    """Wait for one of ``count`` cores in ``folder`` (behind every waiter and marker of a lower rank,
    and the waiters of the same rank that came first), hold it for the ``with`` block, then free it.
    With ``keep_place`` (one rank per process, as ``claimed``), the process keeps its place in line
    while it holds no core (its idle marker). A run that knows how long it needs (``needs_s``, margin
    included) and when the machine stops (``finish_by``, epoch seconds) writes both in its ticket,
    for the order near the stop (``_first_in_line``)."""
    if count < 1:
        raise ValueError(f"count={count}: must be at least 1")
    waiting = os.path.join(folder, "waiting")
    os.makedirs(waiting, exist_ok=True)
    ticket = f"{rank:04d}_{time.time_ns():020d}_{os.getpid()}_{threading.get_ident()}"
    path = os.path.join(waiting, ticket)
    content = f"{needs_s:.0f} {finish_by:.0f}" if needs_s is not None and finish_by is not None else ""
    fd = None
    try:
        _write(path, content)
        if keep_place:
            arrived(folder, rank)      # the ticket holds the place now
        while fd is None:
            if not os.path.exists(path):
                _write(path, content)
            if _first_in_line(waiting, ticket):
                fd = _try_cores(folder, count)
            if fd is None:
                time.sleep(POLL_S if poll_s is None else poll_s)
        if keep_place:
            _took(waiting, rank)
        os.remove(path)
        yield
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.remove(path)
        if fd is not None:
            if keep_place:
                _freeing(waiting, rank)
            os.close(fd)          # closing the descriptor releases its flock


def shared(environ=None):
    """(count, folder, rank) of the shared pool this process was given (``environment``), or None.
    Bad values are an error naming the variable."""
    environ = os.environ if environ is None else environ
    spec = environ.get(SHARED_CORES, "")
    if not spec:
        return None
    count, _, folder = spec.partition(":")
    try:
        count, rank = int(count), int(environ.get(CORE_RANK, "0"))
    except ValueError:
        raise ValueError(f"{SHARED_CORES}={spec!r} / {CORE_RANK}={environ.get(CORE_RANK)!r}: "
                         "must be '<count>:<folder>' and an integer rank") from None
    if count < 1 or not folder:
        raise ValueError(f"{SHARED_CORES}={spec!r}: must be '<count>:<folder>' with count at least 1")
    return count, folder, rank


def claimed(environ=None, needs_s: float | None = None, finish_by: float | None = None):
    """A core of the shared pool this process was given (``environment``), held for the ``with``
    block, or nothing to hold when it was given none (``needs_s``, ``finish_by``: as ``held``)."""
    given = shared(environ)
    if given is None:
        return contextlib.nullcontext()
    count, folder, rank = given
    return held(folder, count, rank, keep_place=True, needs_s=needs_s, finish_by=finish_by)


class Queue:
    """A place in line that does not block: a campaign pool's loop asks for a core whenever it could
    start a job (``take``: the core's descriptor, or None while a core is busy or a waiter of a lower
    rank is before it), gives its place up when it has none to start (``withdraw``), and frees a core
    when the job that held it ends (``release``). Its ticket, like ``held``'s, holds its place between
    two calls, so a waiter of a higher rank cannot take a core that frees in between."""

    def __init__(self, folder: str, count: int, rank: int):
        if count < 1:
            raise ValueError(f"count={count}: must be at least 1")
        self.folder, self.count, self.rank = folder, count, rank
        self.waiting = os.path.join(folder, "waiting")
        self.ticket = None

    def take(self):
        self.hold_place()
        if not os.path.exists(os.path.join(self.waiting, self.ticket)):     # removed by hand: queue again
            open(os.path.join(self.waiting, self.ticket), "w").close()
        fd = _try_cores(self.folder, self.count) if _first_in_line(self.waiting, self.ticket) else None
        if fd is not None:
            self.withdraw()        # the next core it asks for queues again, behind those now waiting
        return fd

    def hold_place(self):
        """Be in line without asking for a core now (a job of the pool has just ended and the pool has
        more to start: the core it frees must not go to a waiter after it meanwhile)."""
        if self.ticket is None:
            os.makedirs(self.waiting, exist_ok=True)
            self.ticket = f"{self.rank:04d}_{time.time_ns():020d}_{os.getpid()}_queue"
            open(os.path.join(self.waiting, self.ticket), "w").close()

    def withdraw(self):
        if self.ticket is not None:
            with contextlib.suppress(FileNotFoundError):
                os.remove(os.path.join(self.waiting, self.ticket))
            self.ticket = None

    @staticmethod
    def release(fd):
        if fd is not None:
            os.close(fd)


def main(argv=None) -> int:
    """``python -m analysis.campaign.core_slots -- <command>``: run the command holding one of the
    shared cores this process was given (none without them): how `make ucs` and the other single
    tests take their core inside `make study`."""
    import subprocess
    import sys
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["--"]:
        argv = argv[1:]
    if not argv:
        print("usage: python -m analysis.campaign.core_slots -- <command> [args]", file=sys.stderr)
        return 2
    with claimed():
        return subprocess.call(argv)


if __name__ == "__main__":
    import sys
    sys.exit(main())
