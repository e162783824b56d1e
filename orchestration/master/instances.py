"""Where a system's slaves come from and go: instantiated afresh, or reused within a process.

By default every :class:`~kneecosim.orchestration.master.system.System` instantiates its FMUs
and frees them at the end. Inside :func:`reusing_instances` (a sweep worker runs its runs
there), a system that ran is not freed: each slave is terminated and reset (``fmi2Reset`` /
``fmi3Reset``: the state of a new instance, every variable at its start value) and kept, and
the next system of the same FMU file and instance name takes it instead of loading the shared
library and instantiating again. A slave that ended in Error, or whose reset fails, is freed
as before. A reused run is the same run: tests/test_instance_reuse.py checks the rows and the
summary byte for byte against a fresh process's.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager

from kneecosim.orchestration.master.fmi import FmuFile, Slave

#: (FMU file identity, instance name) -> [(slave, the FmuFile holding its extracted folder)]
_IDLE: dict[tuple, list[tuple[Slave, FmuFile]]] = {}
_DEPTH = [0]  # reusing_instances() blocks open (nested blocks share one pool)
#: Idle slaves kept per FMU file and instance name (one system at a time takes one).
KEEP = 1


def acquire(fmu: FmuFile, instance_name: str) -> Slave:
    """A slave of ``fmu`` named ``instance_name``: an idle one when reusing, else a new one."""
    idle = _IDLE.get((fmu._key, instance_name))
    if _DEPTH[0] and idle:
        slave, hold = idle.pop()
        fmu.unzip()  # the new system's FmuFile holds the folder, then the pool lets go
        hold.cleanup()
        slave.reused(fmu)
        return slave
    return Slave(fmu, instance_name)


def release(slave: Slave, ran: bool, entering: Callable[[int], None] | None = None) -> None:
    """Free ``slave``, or (when reusing, and the system ``ran``) reset it and keep it
    (``entering``: as for :meth:`Slave.free`, told each FMI call first)."""
    if _DEPTH[0] and ran:
        idle = _IDLE.setdefault((slave.fmu._key, slave.name), [])
        if len(idle) < KEEP and slave.reset():
            hold = FmuFile(slave.fmu.path)  # keeps the extracted folder (its library) in place
            hold.unzip()
            idle.append((slave, hold))
            return
    slave.free(entering)


def free_idle() -> None:
    """Free every idle slave."""
    for idle in _IDLE.values():
        while idle:
            slave, hold = idle.pop()
            slave.free()
            hold.cleanup()
    _IDLE.clear()


@contextmanager
def reusing_instances(keep: bool = False) -> Iterator[None]:
    """Reuse slaves between the systems made inside; on leaving, free the idle ones (unless
    ``keep``: a sweep worker keeps them for its next task)."""
    _DEPTH[0] += 1
    try:
        yield
    finally:
        _DEPTH[0] -= 1
        if not keep and not _DEPTH[0]:
            free_idle()
