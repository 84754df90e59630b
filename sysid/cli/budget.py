"""
Work estimated before it starts: too much memory or over a day is refused with one line.

A command whose largest allocation would not fit the machine's memory, or whose run
would take over a day, is refused before it allocates or runs anything.

The estimates are deliberately rough (within a factor of a few): they are there to tell a
run of seconds from one of days, or a few MB from terabytes, before the first allocation.
"""
from __future__ import annotations

import os
import resource

from sysid.errors import ConfigError

__all__ = ['MAX_SECONDS', 'check_work', 'memory_limit']

#: Longest run a command starts [s]: one day.
MAX_SECONDS = 86_400.0


def memory_limit() -> int:
    """
    Return the memory a command may allocate [bytes].

    That is the machine's physical memory, or less when the process has an address-space
    limit (``ulimit -v``, the fuzz harness's bound), less what it uses already.
    """
    physical = os.sysconf('SC_PAGE_SIZE') * os.sysconf('SC_PHYS_PAGES')
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft == resource.RLIM_INFINITY:
        return int(physical)
    with open('/proc/self/statm') as statm:
        used = int(statm.read().split()[0]) * os.sysconf('SC_PAGE_SIZE')
    return int(max(0, min(physical, soft - used)))


def _size(count: float) -> str:
    for unit, scale in (('TiB', 2**40), ('GiB', 2**30), ('MiB', 2**20)):
        if count >= scale:
            return f'{count / scale:.3g} {unit}'
    return f'{count:.0f} bytes'


def _duration(seconds: float) -> str:
    for unit, scale in (('days', 86_400.0), ('hours', 3600.0), ('minutes', 60.0)):
        if seconds >= scale:
            return f'{seconds / scale:.3g} {unit}'
    return f'{seconds:.3g} s'


def check_work(what: str, memory_bytes: float, seconds: float, advice: str) -> None:
    """
    Refuse ``what`` when it needs more memory than :func:`memory_limit` or over a day.

    Parameters
    ----------
    what : str
        The work, as the message names it ('excite --samples 1e+12').
    memory_bytes : float
        Estimate of its largest allocation (all arrays alive at once) [bytes].
    seconds : float
        Estimate of its run time on one core [s].
    advice : str
        How to make it smaller ('give fewer --samples').

    """
    limit = memory_limit()
    if memory_bytes > limit:
        raise ConfigError(f'{what} would need about {_size(memory_bytes)} of memory, more '
                          f'than the {_size(limit)} this machine gives it; {advice}')
    if seconds > MAX_SECONDS:
        raise ConfigError(f'{what} would run for about {_duration(seconds)}, over the one '
                          f'day sysid starts; {advice}')
