"""Han's tracking differentiator: velocity from the measured position, without a clock.

docs/controllers.md#tracking-differentiator
"""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True)
def _sign(a):
    if a > 0.0:
        return 1.0
    if a < 0.0:
        return -1.0
    return 0.0


@njit(cache=True)
def fhan(x1, x2, r, h0):
    """Han's time-optimal synthesis function, 2009 (IEEE TIE 56(3)) form; ``r`` in m/s², ``h0`` in s."""
    d = r * h0 * h0
    a0 = h0 * x2
    y = x1 + a0
    a1 = math.sqrt(d * (d + 8.0 * abs(y)))
    a2 = a0 + _sign(y) * (a1 - d) / 2.0
    sy = (_sign(y + d) - _sign(y - d)) / 2.0
    a = (a0 + y - a2) * sy + a2
    sa = (_sign(a + d) - _sign(a - d)) / 2.0
    return -r * (a / d - _sign(a)) * sa - r * _sign(a)


@njit(cache=True)
def td_step(state, v, r, h0, h):
    """Advance the TD by one step ``h`` (s) towards input ``v``; ``state = [x1, x2]`` is updated in place.

    Returns x2, the velocity estimate (units of ``v`` per second).
    """
    x1 = state[0]
    x2 = state[1]
    fh = fhan(x1 - v, x2, r, h0)
    state[0] = x1 + h * x2
    state[1] = x2 + h * fh
    return state[1]


@njit(cache=True)
def td_track(state, v, r, h0, h):
    """:func:`td_step` on ``state = [x1, x2, started]``, starting at rest on the first input (no startup spike)."""
    if state[2] == 0.0:
        state[0] = v
        state[1] = 0.0
        state[2] = 1.0
    return td_step(state, v, r, h0, h)
