"""What building a residual will cost, estimated before it is built.

The CasADi graph of a clearance's kink-corrected AFT map and its Jacobian holds, per time sample,
terms for every pair of harmonics: about 16 bytes x N (2H + 1)^2 at its peak while it is built
(measured here: 11 MB at H = 12, N = 256; 25 MB at H = 24, N = 512; 152 MB at H = 48, N = 1024;
and 9.5 GB at H = 200, N = 4096, reported in issue 13). A discretisation whose estimate exceeds
the limit is refused with one line before anything is built, instead of the kernel killing the
process after minutes with nothing printed.
"""

from __future__ import annotations

import os

from .errors import InputError

BYTES_PER_TERM = 16.0
ENV_LIMIT = "CLEARANCE_HBM_MEMORY_LIMIT_GB"


def residual_bytes(harmonics: int, samples: int) -> float:
    """Estimated peak memory (bytes) of building one residual at (H, N)."""
    return BYTES_PER_TERM * float(samples) * float(2 * harmonics + 1) ** 2


def memory_limit() -> tuple[float, str]:
    """(bytes, how it was set): the environment variable, else 80 % of the available memory."""
    text = os.environ.get(ENV_LIMIT)
    if text:
        try:
            value = float(text)
        except ValueError:
            raise InputError(f"{ENV_LIMIT} must be a number of GB (got {text!r})") from None
        if not value > 0:
            raise InputError(f"{ENV_LIMIT} must be > 0 (got {text!r})")
        return value * 1e9, f"{ENV_LIMIT}={text}"
    available = None
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    available = float(line.split()[1]) * 1024.0
                    break
    except OSError:
        pass
    if available is None:
        available = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    return 0.8 * available, "80 % of the available memory"


def check_memory(harmonics: int, samples: int, what: str = "") -> None:
    """Refuse (InputError) a discretisation whose residual would not fit in memory."""
    need = residual_bytes(harmonics, samples)
    limit, how = memory_limit()
    if need > limit:
        raise InputError(f"harmonics={harmonics}, samples={samples}{what} need about "
                         f"{need / 1e9:.3g} GB to build the residual, above the limit of "
                         f"{limit / 1e9:.3g} GB ({how}); use fewer harmonics or samples, or set "
                         f"{ENV_LIMIT} to raise the limit")
