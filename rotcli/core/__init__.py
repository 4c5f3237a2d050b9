"""Rotation core: pure numpy, no I/O, no mesh libraries.

Conventions (written once; the README's "Conventions" section repeats them)
---------------------------------------------------------------------------
- Right-handed coordinates, **active** rotations, column vectors:
  ``p' = M @ p``. Matrices are 4x4 float64 homogeneous transforms.
- Angles are **degrees** throughout the core API (exact reduction of
  multiples of 90° gives exact 0/±1 entries); the spec language also takes
  ``rad`` and ``turn`` suffixes.
- Quaternions are Hamilton quaternions stored scalar-first ``(w, x, y, z)``,
  ``q = cos(θ/2) + sin(θ/2)(x i + y j + z k)``; a point rotates as
  ``q p q⁻¹``. ``q`` and ``−q`` are the same rotation; the canonical one has
  ``w ≥ 0``.
- Euler sequences follow scipy's case rule: upper case = intrinsic (rotating
  axes), lower case = extrinsic (fixed axes). Intrinsic ``"ZXZ"`` with angles
  ``(φ, θ, ψ)`` is ``Rz(φ) Rx(θ) Rz(ψ)``; extrinsic ``"xyz"`` with
  ``(a, b, c)`` is ``Rz(c) Ry(b) Rx(a)``.
- Several rotations compose in the order given, the **first applied first**:
  ``compose(S1, S2, …, Sn) = Sn ··· S2 S1``.
- A pivot ``c`` gives ``T(c) · M · T(−c)``. The passive (frame) matrix of
  ``M`` is its inverse.

Modules: :mod:`.angles` (exact trigonometry in degrees), :mod:`.elementary`
(``Rx``, ``Ry``, ``Rz``, translations), :mod:`.axis_angle` (Rodrigues, the
axis-alignment composition, rotation vectors), :mod:`.quaternion`,
:mod:`.euler`, :mod:`.matrix` (validation, composition, pivots, alignment),
:mod:`.spec` (the spec language), :mod:`.describe` (one rotation every way).
"""
