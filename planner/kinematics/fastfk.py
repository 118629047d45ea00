"""Building blocks of the fastest compiled FK: a polynomial sine/cosine and the z-axis joint step.

``_sincos`` is sin and cos of one angle with one shared range reduction (Cody-Waite by pi/2,
Taylor polynomials to degree 13/14 on [-pi/4, pi/4], a branch-free quadrant fix): within
2e-15 of ``math.sin``/``math.cos`` for |x| <= 8 pi (tests/test_fast_collision.py), about
three times cheaper than the two libm calls. ``_joint_step_z`` is
:func:`planner.kinematics.capsules._joint_step_cs` for a joint turning about its local z axis
(every joint of the shipped UR arms): the rotation needs 4 products per row instead of 9.
"""

from __future__ import annotations

import math

from numba import njit

_TWO_OVER_PI = 0.6366197723675814
_PIO2_HI = 1.5707963267341256  # pi / 2 = _PIO2_HI + _PIO2_LO (Cody-Waite split)
_PIO2_LO = 6.077100506506192e-11


@njit(cache=True, inline="always")
def _sincos(x):  # type: ignore[no-untyped-def]
    """(sin x, cos x) of a float x [rad], |x| <= 8 pi for full accuracy."""
    k = math.floor(x * _TWO_OVER_PI + 0.5)
    r = (x - k * _PIO2_HI) - k * _PIO2_LO
    r2 = r * r
    s = r + r * r2 * (
        -1.6666666666666666e-01
        + r2 * (8.3333333333333332e-03 + r2 * (-1.9841269841269841e-04 + r2 * (2.7557319223985893e-06
        + r2 * (-2.5052108385441720e-08 + r2 * (1.6059043836821613e-10 + r2 * -7.6471637318198164e-13)))))
    )  # fmt: skip
    c = 1.0 + r2 * (
        -0.5
        + r2 * (4.1666666666666664e-02 + r2 * (-1.3888888888888889e-03 + r2 * (2.4801587301587302e-05
        + r2 * (-2.7557319223985888e-07 + r2 * (2.0876756987868100e-09 + r2 * -1.1470745597729725e-11)))))
    )  # fmt: skip
    q = int(k)
    w = float(q & 1)  # odd quadrants swap sine and cosine
    sv = s + w * (c - s)
    cv = c + w * (s - c)
    return sv * float(1 - (q & 2)), cv * float(1 - ((q + 1) & 2))


@njit(cache=True, inline="always")
def _joint_step_z(origins, c, s, F, j):  # type: ignore[no-untyped-def]
    """F[j + 1] = F[j] @ origins[j] @ Rz(q_j) from c = cos q_j, s = sin q_j (F (n + 1, 4, 4))."""
    for r in range(3):
        f0, f1, f2 = F[j, r, 0], F[j, r, 1], F[j, r, 2]
        g0 = f0 * origins[j, 0, 0] + f1 * origins[j, 1, 0] + f2 * origins[j, 2, 0]
        g1 = f0 * origins[j, 0, 1] + f1 * origins[j, 1, 1] + f2 * origins[j, 2, 1]
        F[j + 1, r, 2] = f0 * origins[j, 0, 2] + f1 * origins[j, 1, 2] + f2 * origins[j, 2, 2]
        F[j + 1, r, 3] = f0 * origins[j, 0, 3] + f1 * origins[j, 1, 3] + f2 * origins[j, 2, 3] + F[j, r, 3]
        F[j + 1, r, 0] = g0 * c + g1 * s
        F[j + 1, r, 1] = g1 * c - g0 * s


@njit(cache=True, inline="always")
def _emit(S, k, cap_a, cap_b, r00, r01, r02, r10, r11, r12, r20, r21, r22, t0, t1, t2):  # type: ignore[no-untyped-def]
    """S[k] = (a, b, (a + b) / 2) [m] of capsule k from its frame's rotation r and origin t."""
    a0, a1, a2 = cap_a[k, 0], cap_a[k, 1], cap_a[k, 2]
    b0, b1, b2 = cap_b[k, 0], cap_b[k, 1], cap_b[k, 2]
    ax = t0 + r00 * a0 + r01 * a1 + r02 * a2
    ay = t1 + r10 * a0 + r11 * a1 + r12 * a2
    az = t2 + r20 * a0 + r21 * a1 + r22 * a2
    bx = t0 + r00 * b0 + r01 * b1 + r02 * b2
    by = t1 + r10 * b0 + r11 * b1 + r12 * b2
    bz = t2 + r20 * b0 + r21 * b1 + r22 * b2
    S[k, 0], S[k, 1], S[k, 2] = ax, ay, az
    S[k, 3], S[k, 4], S[k, 5] = bx, by, bz
    S[k, 6], S[k, 7], S[k, 8] = 0.5 * (ax + bx), 0.5 * (ay + by), 0.5 * (az + bz)


@njit(cache=True, inline="always")
def _place_soa(origins, axes, cap_frame, cap_a, cap_b, q, S, low, cap_radius, floor_z, pad, inv_rate):  # type: ignore[no-untyped-def]
    """S (K, 9) [m] = each capsule's axis ends a, b and midpoint for q (n,) [rad]; False at a low capsule.

    The chain's frame is kept in 12 scalars (no frame array), capsules are placed as their
    frame is reached (``cap_frame`` ascending, as :class:`planner.robot.RobotModel` orders them).
    A capsule k with ``low[k]`` whose lowest point (radius ``cap_radius[k]`` below its axis)
    is below ``floor_z + pad / inv_rate[k]`` [m] stops the placement at once (returns False:
    the rest of S is not written); True when every capsule is placed.
    """
    K = cap_frame.shape[0]
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0
    t0 = t1 = t2 = 0.0
    k = 0
    while k < K and cap_frame[k] == 0:
        _emit(S, k, cap_a, cap_b, r00, r01, r02, r10, r11, r12, r20, r21, r22, t0, t1, t2)
        if low[k] and min(S[k, 2], S[k, 5]) - cap_radius[k] < floor_z + pad / inv_rate[k]:
            return False
        k += 1
    for j in range(origins.shape[0]):
        s, c = _sincos(q[j])
        o = origins[j]
        t0 += r00 * o[0, 3] + r01 * o[1, 3] + r02 * o[2, 3]
        t1 += r10 * o[0, 3] + r11 * o[1, 3] + r12 * o[2, 3]
        t2 += r20 * o[0, 3] + r21 * o[1, 3] + r22 * o[2, 3]
        g00 = r00 * o[0, 0] + r01 * o[1, 0] + r02 * o[2, 0]
        g01 = r00 * o[0, 1] + r01 * o[1, 1] + r02 * o[2, 1]
        g02 = r00 * o[0, 2] + r01 * o[1, 2] + r02 * o[2, 2]
        g10 = r10 * o[0, 0] + r11 * o[1, 0] + r12 * o[2, 0]
        g11 = r10 * o[0, 1] + r11 * o[1, 1] + r12 * o[2, 1]
        g12 = r10 * o[0, 2] + r11 * o[1, 2] + r12 * o[2, 2]
        g20 = r20 * o[0, 0] + r21 * o[1, 0] + r22 * o[2, 0]
        g21 = r20 * o[0, 1] + r21 * o[1, 1] + r22 * o[2, 1]
        g22 = r20 * o[0, 2] + r21 * o[1, 2] + r22 * o[2, 2]
        x, y, z = axes[j, 0], axes[j, 1], axes[j, 2]
        if x == 0.0 and y == 0.0 and z == 1.0:
            r00, r01, r02 = g00 * c + g01 * s, g01 * c - g00 * s, g02
            r10, r11, r12 = g10 * c + g11 * s, g11 * c - g10 * s, g12
            r20, r21, r22 = g20 * c + g21 * s, g21 * c - g20 * s, g22
        else:  # Rodrigues' rotation about the unit axis (x, y, z)
            C = 1.0 - c
            a00, a01, a02 = c + x * x * C, x * y * C - z * s, x * z * C + y * s
            a10, a11, a12 = y * x * C + z * s, c + y * y * C, y * z * C - x * s
            a20, a21, a22 = z * x * C - y * s, z * y * C + x * s, c + z * z * C
            r00, r01, r02 = (
                g00 * a00 + g01 * a10 + g02 * a20,
                g00 * a01 + g01 * a11 + g02 * a21,
                g00 * a02 + g01 * a12 + g02 * a22,
            )
            r10, r11, r12 = (
                g10 * a00 + g11 * a10 + g12 * a20,
                g10 * a01 + g11 * a11 + g12 * a21,
                g10 * a02 + g11 * a12 + g12 * a22,
            )
            r20, r21, r22 = (
                g20 * a00 + g21 * a10 + g22 * a20,
                g20 * a01 + g21 * a11 + g22 * a21,
                g20 * a02 + g21 * a12 + g22 * a22,
            )
        while k < K and cap_frame[k] == j + 1:
            _emit(S, k, cap_a, cap_b, r00, r01, r02, r10, r11, r12, r20, r21, r22, t0, t1, t2)
            if low[k] and min(S[k, 2], S[k, 5]) - cap_radius[k] < floor_z + pad / inv_rate[k]:
                return False
            k += 1
    return True
