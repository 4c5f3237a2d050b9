"""Test matrices built with plain numpy and scipy, independently of rotcli.core."""

import numpy as np

#: x:90 as an exact 4x4.
X90 = np.array([[1, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]], dtype=float)


def random_rotation(seed):
    """A random proper rotation as a 4x4 (scipy), reproducible by ``seed``."""
    from scipy.spatial.transform import Rotation

    m = np.eye(4)
    m[:3, :3] = Rotation.random(random_state=seed).as_matrix()
    return m


def about_pivot(m, c):
    """``T(c) m T(-c)``, written out without rotcli."""
    t, back = np.eye(4), np.eye(4)
    t[:3, 3], back[:3, 3] = c, -np.asarray(c)
    return t @ m @ back
