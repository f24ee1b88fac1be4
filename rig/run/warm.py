"""Every built-in kernel compiled into numba's cache: ``python -m rig.run.warm`` (``make install`` runs it), and a run
that finds the cache incomplete (:func:`rig.core.kernel_cache.missing`: a wheel installed by pip, a new numba), so
that later runs compile nothing. The command prints one line: what it did and how long it took."""

from __future__ import annotations

import sys
import time

from rig.controllers import REGISTRY as CONTROLLERS
from rig.controllers import controller_class
from rig.core.kernel_cache import missing
from rig.drivers.sim import SimBackend
from rig.plant import resim
from rig.run import compiled


def warm_all() -> float:
    """Compile (or load) the kernels of every built-in controller, the sim backend, the compiled lockstep loop and
    the re-simulation of ``rig identify``; returns the seconds it took."""
    t0 = time.perf_counter()
    SimBackend.warm_up()
    resim.warm_up()
    for e in CONTROLLERS.entries():
        if e.origin == "built-in":
            controller_class(e.name).warm_up()
    compiled.warm_up()
    return time.perf_counter() - t0


def main() -> int:
    cold = missing()
    took_s = warm_all()
    left = missing()
    if left:
        print(
            f"rig: kernels compiled in {took_s:.1f} s, but numba kept no cache for {', '.join(left)}", file=sys.stderr
        )
        return 1
    what = f"compiled {len(cold)} kernel modules into numba's cache" if cold else "kernels already in numba's cache"
    print(f"rig: {what} ({took_s:.1f} s); runs load them from there")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
