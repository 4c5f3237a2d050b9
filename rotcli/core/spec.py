"""The rotation spec language: one shell word per rotation.

=============================  =====================================================
spec                           meaning
=============================  =====================================================
``x:A``, ``y:A``, ``z:A``      rotation about a coordinate axis
``axis:X,Y,Z:A``               rotation by A about the axis (X,Y,Z), normalised
``euler:SEQ:A1,A2,A3``         Euler angles; SEQ upper case = intrinsic, lower = extrinsic
``quat:W,X,Y,Z``               quaternion, scalar first (normalised; warns when far from unit)
``quat-xyzw:X,Y,Z,W``          quaternion, scalar last (glTF, ROS, Unity, scipy)
``rotvec:X,Y,Z``               rotation vector: direction = axis, length = angle (radians)
``matrix:m00,…,m22``           row-major 3x3, or 4x4 (16 numbers, last row 0 0 0 1)
``align:X1,Y1,Z1:X2,Y2,Z2``    shortest rotation taking the first direction to the second
``zup-to-yup``, ``yup-to-zup`` ``x:-90`` and ``x:90``
``scale:S``                    uniform scale, finite, S > 0 (``scale:0.01``: cm → m)
``translate:X,Y,Z``            translation
``mirror:x|y|z``               reflection in the plane through the origin normal to that axis
``mirror:NX,NY,NZ``            reflection in the plane through the origin with that normal
=============================  =====================================================

``matrix:`` takes any similarity transform (orthogonal times a uniform scale,
either determinant sign, plus a translation in a 4x4); one that mirrors warns.

Angles are degrees unless suffixed ``deg``, ``rad`` or ``turn`` (``90``,
``1.5708rad``, ``0.25turn``). In a list of angles (``euler``, ``rotvec``) a
suffix on the last one applies to all; otherwise every angle carries its own.
"""

from __future__ import annotations

import math
import re
import warnings
from typing import TYPE_CHECKING, NoReturn

from rotcli.core.angles import DEGREES_PER_UNIT
from rotcli.core.axis_angle import matrix_from_axis_angle, matrix_from_rotation_vector
from rotcli.core.elementary import AXIS_INDEX, elementary, reflection, translation, uniform_scale
from rotcli.core.euler import check_sequence, matrix_from_euler
from rotcli.core.matrix import check_similarity_matrix, compose, is_mirror, matrix_from_align
from rotcli.core.quaternion import matrix_from_quaternion, normalize
from rotcli.errors import RotcliWarning, SpecError

if TYPE_CHECKING:
    from collections.abc import Callable, Iterable

    import numpy as np
    from numpy.typing import NDArray

#: Expected form of each spec kind, quoted in error messages and help.
FORMS: dict[str, str] = {
    "x": "x:ANGLE",
    "y": "y:ANGLE",
    "z": "z:ANGLE",
    "axis": "axis:X,Y,Z:ANGLE",
    "euler": "euler:SEQ:A1,A2,A3",
    "quat": "quat:W,X,Y,Z",
    "quat-xyzw": "quat-xyzw:X,Y,Z,W",
    "rotvec": "rotvec:X,Y,Z",
    "matrix": "matrix: 9 or 16 row-major numbers",
    "align": "align:X1,Y1,Z1:X2,Y2,Z2",
    "scale": "scale:S",
    "translate": "translate:X,Y,Z",
    "mirror": "mirror:x|y|z or mirror:NX,NY,NZ",
}

#: Named conversions between the usual up-axis conventions.
PRESETS: dict[str, tuple[str, float]] = {"zup-to-yup": ("x", -90.0), "yup-to-zup": ("x", 90.0)}

#: How far a quaternion's norm may be from 1 before normalising it is worth a warning.
QUATERNION_NORM_TOLERANCE = 1e-6

_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")
_ALL_KINDS = ", ".join([*FORMS.values(), *PRESETS])


def parse_specs(specs: Iterable[str]) -> NDArray[np.float64]:
    """Parse several specs and compose them, the first applied first.

    Parameters
    ----------
    specs : iterable of str

    Returns
    -------
    ndarray, shape (4, 4)
        ``S_n ··· S_2 S_1``; the identity for no specs.

    Raises
    ------
    SpecError
        For the first spec that does not parse.
    """
    return compose(*(parse_spec(s) for s in specs))


def parse_spec(spec: str) -> NDArray[np.float64]:
    """Parse one spec into its 4x4 matrix.

    Parameters
    ----------
    spec : str

    Returns
    -------
    ndarray, shape (4, 4)

    Raises
    ------
    SpecError
        Quoting the spec, naming the bad part and the expected form.

    Examples
    --------
    >>> parse_spec("y:90")[:3, :3] @ [1, 0, 0]
    array([ 0.,  0., -1.])
    """
    text = spec.strip()
    if not text:
        raise SpecError(spec, "empty spec", "one of " + _ALL_KINDS)
    if text.lower() in PRESETS:
        axis, degrees = PRESETS[text.lower()]
        return elementary(axis, degrees)
    kind, sep, rest = text.partition(":")
    kind = kind.strip().lower()
    parser = _PARSERS.get(kind)
    if parser is None or not sep:
        problem = f"unknown kind {kind!r}" if sep else "missing ':' after the kind"
        raise SpecError(spec, problem, "one of " + _ALL_KINDS)
    return parser(_Parts(spec, kind, rest))


class _Parts:
    """The text after ``kind:`` of one spec, with helpers that raise :class:`SpecError`."""

    def __init__(self, spec: str, kind: str, rest: str) -> None:
        self.spec, self.kind, self.rest = spec, kind, rest

    def fail(self, problem: str) -> NoReturn:
        raise SpecError(self.spec, problem, FORMS[self.kind])

    def fields(self, count: int) -> list[str]:
        parts = self.rest.split(":")
        if len(parts) != count:
            self.fail(
                f"needs {count} ':'-separated field{'s' if count > 1 else ''} after '{self.kind}:', got {len(parts)}"
            )
        return [p.strip() for p in parts]

    def numbers(self, text: str, count: int, what: str) -> list[float]:
        items = [t.strip() for t in text.split(",")]
        if len(items) != count:
            self.fail(f"{what} needs {count} numbers, got {len(items)} in {text!r}")
        return [self.number(item, what) for item in items]

    def number(self, text: str, what: str) -> float:
        value, unit = self._split_unit(text, what)
        if unit:
            self.fail(f"{what}: unexpected suffix {unit!r} in {text!r}")
        return value

    def angles(self, text: str, count: int, what: str, default_unit: str = "deg") -> list[float]:
        """Numbers in degrees; a unit suffix on the last applies to all unsuffixed ones."""
        items = [t.strip() for t in text.split(",")]
        if len(items) != count:
            self.fail(f"{what} needs {count} value{'s' if count > 1 else ''}, got {len(items)} in {text!r}")
        split = [self._split_unit(item, what) for item in items]
        units = [unit for _, unit in split]
        if count > 1 and any(units[:-1]) and not all(units):
            self.fail(f"{what}: give a unit on the last value only, or on every value ({text!r})")
        shared = units[-1] or default_unit
        result = []
        for (value, given), item in zip(split, items, strict=True):
            unit = given or shared
            if unit not in DEGREES_PER_UNIT:
                self.fail(f"unknown unit {unit!r} in {item!r} (use deg, rad or turn)")
            degrees = value * DEGREES_PER_UNIT[unit]
            if not math.isfinite(degrees):
                self.fail(f"{what} {item!r} is out of range")
            result.append(degrees)
        return result

    def _split_unit(self, text: str, what: str) -> tuple[float, str]:
        match = _NUMBER.match(text)
        if match is None:
            self.fail(f"{what}: {text!r} is not a number")
        value = float(match.group())
        if not math.isfinite(value):
            self.fail(f"{what}: {text!r} is out of range")
        return value, text[match.end() :].strip()


def _axis_rotation(parts: _Parts) -> NDArray[np.float64]:
    (angle,) = parts.fields(1)
    return elementary(parts.kind, parts.angles(angle, 1, "angle")[0])


def _axis_angle(parts: _Parts) -> NDArray[np.float64]:
    axis_text, angle = parts.fields(2)
    axis = parts.numbers(axis_text, 3, "axis")
    if not any(axis):
        parts.fail(f"axis {axis_text!r} has zero length")
    degrees = parts.angles(angle, 1, "angle")[0]
    try:
        return matrix_from_axis_angle(axis, degrees)
    except ValueError as exc:  # overflowing axis length, e.g. 1e200,1e200,0
        parts.fail(f"axis {axis_text!r}: {exc}")


def _euler(parts: _Parts) -> NDArray[np.float64]:
    seq, angle_text = parts.fields(2)
    try:
        check_sequence(seq)
    except ValueError as exc:
        parts.fail(f"{exc}, got {seq!r}")
    return matrix_from_euler(seq, parts.angles(angle_text, 3, "angles"))


def _quaternion(parts: _Parts) -> NDArray[np.float64]:
    (text,) = parts.fields(1)
    values = parts.numbers(text, 4, "quaternion")
    wxyz = values if parts.kind == "quat" else values[3:] + values[:3]
    try:
        _, norm = normalize(wxyz)
    except ValueError as exc:
        parts.fail(str(exc))
    if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
        warnings.warn(f"quaternion in {parts.spec!r} has norm {norm:.9g}; normalised", RotcliWarning, stacklevel=2)
    return matrix_from_quaternion(wxyz)


def _rotation_vector(parts: _Parts) -> NDArray[np.float64]:
    (text,) = parts.fields(1)
    degrees = parts.angles(text, 3, "rotation vector", default_unit="rad")
    try:
        return matrix_from_rotation_vector(degrees, degrees_per_unit=1.0)
    except ValueError as exc:
        parts.fail(str(exc))


def _matrix(parts: _Parts) -> NDArray[np.float64]:
    items = [t.strip() for t in parts.rest.split(",")]
    if len(items) not in (9, 16):
        parts.fail(f"needs 9 or 16 numbers, got {len(items)}")
    values = [parts.number(item, "matrix") for item in items]
    try:
        m = check_similarity_matrix(values)
    except ValueError as exc:
        parts.fail(str(exc))
    if is_mirror(m):
        warnings.warn(
            f"matrix in {parts.spec!r} mirrors (determinant < 0): faces are re-wound so they stay outward",
            RotcliWarning,
            stacklevel=2,
        )
    return m


def _scale(parts: _Parts) -> NDArray[np.float64]:
    (text,) = parts.fields(1)
    factor = parts.number(text, "scale")
    if not factor > 0.0:
        parts.fail(f"scale must be a finite number > 0, got {text!r}")
    return uniform_scale(factor)


def _translate(parts: _Parts) -> NDArray[np.float64]:
    (text,) = parts.fields(1)
    return translation(parts.numbers(text, 3, "offset"))


def _mirror(parts: _Parts) -> NDArray[np.float64]:
    (text,) = parts.fields(1)
    letter = text.lower()
    if letter in AXIS_INDEX:
        normal = [0.0, 0.0, 0.0]
        normal[AXIS_INDEX[letter]] = 1.0
        return reflection(normal)
    if "," not in text:
        parts.fail(f"plane {text!r}: give x, y, z or a normal NX,NY,NZ")
    normal = parts.numbers(text, 3, "plane normal")
    largest = max(abs(v) for v in normal)
    if largest == 0.0:
        parts.fail(f"plane normal {text!r} has zero length")
    # scaled so the largest component is ±1: exact for integer normals, no overflow for 1e200
    return reflection([v / largest for v in normal])


def _align(parts: _Parts) -> NDArray[np.float64]:
    first, second = parts.fields(2)
    source = parts.numbers(first, 3, "first direction")
    target = parts.numbers(second, 3, "second direction")
    for name, text, v in (("first", first, source), ("second", second, target)):
        if not any(v):
            parts.fail(f"{name} direction {text!r} has zero length")
    try:
        return matrix_from_align(source, target)
    except ValueError as exc:
        parts.fail(str(exc))


_PARSERS: dict[str, Callable[[_Parts], NDArray[np.float64]]] = {
    "x": _axis_rotation,
    "y": _axis_rotation,
    "z": _axis_rotation,
    "axis": _axis_angle,
    "euler": _euler,
    "quat": _quaternion,
    "quat-xyzw": _quaternion,
    "rotvec": _rotation_vector,
    "matrix": _matrix,
    "align": _align,
    "scale": _scale,
    "translate": _translate,
    "mirror": _mirror,
}
