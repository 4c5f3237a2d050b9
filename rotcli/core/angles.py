"""Angles in degrees with exact values at multiples of 90°.

``math.cos(math.pi / 2)`` is ``6.1e-17``, not 0; reducing the angle in degrees
first (``math.fmod`` is exact) lets right angles give exact 0 and ±1.
"""

from __future__ import annotations

import math

#: Degrees per unit of each angle suffix of the spec language.
DEGREES_PER_UNIT: dict[str, float] = {"deg": 1.0, "rad": 180.0 / math.pi, "turn": 360.0}

#: cos, sin of 0°, 90°, 180°, 270°.
_QUARTER_TURNS: tuple[tuple[float, float], ...] = ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0))


def cos_sin_degrees(degrees: float) -> tuple[float, float]:
    """Cosine and sine of an angle in degrees, exact at multiples of 90°.

    Parameters
    ----------
    degrees : float
        Any finite angle.

    Returns
    -------
    (float, float)
        ``(cos, sin)``.

    Examples
    --------
    >>> cos_sin_degrees(-270.0)
    (0.0, 1.0)
    """
    reduced = math.fmod(float(degrees), 360.0)
    if reduced < 0.0:
        reduced += 360.0
    if reduced % 90.0 == 0.0:
        return _QUARTER_TURNS[int(reduced // 90.0) % 4]
    # Evaluate near zero for accuracy: sin(180° - x) loses nothing in degrees.
    if reduced > 180.0:
        reduced -= 360.0
    radians = math.radians(reduced)
    return math.cos(radians), math.sin(radians)


def wrap_degrees(degrees: float) -> float:
    """Wrap an angle into ``(-180, 180]``."""
    wrapped = math.fmod(degrees, 360.0)
    if wrapped > 180.0:
        wrapped -= 360.0
    elif wrapped <= -180.0:
        wrapped += 360.0
    return wrapped + 0.0
