"""Air-to-ground channel (SPEC section 2), written once for numpy and casadi.

The linear gain of paper eq. (11) is normative:

    g = (c / (4 pi f_c d))^2 / (P_LoS 10^(gamma_LoS/10) + P_NLoS 10^(gamma_NLoS/10))

with ``P_LoS = 1 / (1 + a exp(-b (theta - a)))`` and theta the elevation angle
in degrees. Every function takes squared horizontal distances ``h^2`` (m^2, any
shape) and an :class:`~uavbench.mathops.ArrayOps` (numpy by default; the NLP
passes casadi's). The form is chosen for speed and is an exact rewrite:
``theta_rad = pi/2 - atan(h / H)`` (``atan`` is cheaper than ``atan2``),
``a exp(-b (theta_deg - a)) = exp(log(a) + a b - b (180/pi) theta_rad)`` (one
exp, no power), and the mean excess loss ``L_NLoS + (L_LoS - L_NLoS) P_LoS``.
:mod:`uavbench.reference` keeps the printed form, and the tests compare the two.
"""

from __future__ import annotations

import math

import numpy as np

from .mathops import NUMPY, ArrayOps
from .params import SPEED_OF_LIGHT_MPS, SystemParams


def _los_exponential(h2, p: SystemParams, ops: ArrayOps):
    """``a exp(-b (theta_deg - a))`` of P_LoS, from squared horizontal distances."""
    slope = p.los_b * 180.0 / math.pi
    offset = math.log(p.los_a) + p.los_a * p.los_b - slope * (0.5 * math.pi)
    return ops.exp(ops.atan(ops.sqrt(h2) * (1.0 / p.altitude_m)) * slope + offset)


def los_probability_sq(h2, p: SystemParams, ops: ArrayOps = NUMPY):
    """P_LoS of SPEC 2 for squared horizontal distances h2 (m^2)."""
    return 1.0 / (_los_exponential(ops.asarray(h2), p, ops) + 1.0)


def mean_excess_loss(h2, p: SystemParams, ops: ArrayOps = NUMPY):
    """``P_LoS 10^(gamma_LoS/10) + P_NLoS 10^(gamma_NLoS/10)`` (linear) for h2 (m^2)."""
    loss_los = 10.0 ** (p.loss_los_db / 10.0)
    loss_nlos = 10.0 ** (p.loss_nlos_db / 10.0)
    return (loss_los - loss_nlos) / (_los_exponential(ops.asarray(h2), p, ops) + 1.0) + loss_nlos


def free_space_constant(p: SystemParams) -> float:
    """``(c / (4 pi f_c))^2``, m^2: the free-space gain times d^2."""
    return (SPEED_OF_LIGHT_MPS / (4.0 * math.pi * p.carrier_hz)) ** 2


def gain_from_sq_distance(h2, p: SystemParams, ops: ArrayOps = NUMPY):
    """Linear channel gain g (SPEC 2, eq. 11) for squared horizontal distances h2 (m^2)."""
    h2 = ops.asarray(h2)
    return free_space_constant(p) / (mean_excess_loss(h2, p, ops) * (h2 + p.altitude_m**2))


def path_loss_from_sq_distance(h2, p: SystemParams, ops: ArrayOps = NUMPY):
    """Path loss ``psi = 1 / g`` (SPEC 2) for squared horizontal distances h2 (m^2)."""
    h2 = ops.asarray(h2)
    return mean_excess_loss(h2, p, ops) * (h2 + p.altitude_m**2) / free_space_constant(p)


def channel_gain(horizontal_m, p: SystemParams):
    """Linear channel gain g (SPEC 2, eq. 11) for horizontal distances (any shape, m)."""
    h = NUMPY.asarray(horizontal_m)
    return gain_from_sq_distance(h * h, p)


def los_probability(horizontal_m, p: SystemParams):
    """P_LoS of SPEC 2 for horizontal distances (any shape, m)."""
    h = NUMPY.asarray(horizontal_m)
    return los_probability_sq(h * h, p)


def rate_bps(gain, power_per_user_w, bandwidth_per_user_hz, p: SystemParams, ops: ArrayOps = NUMPY):
    """Shannon rate ``(B/N) log2(1 + g p / sigma^2)`` of SPEC 3, broadcast over inputs."""
    snr = gain * power_per_user_w / p.noise_w
    return bandwidth_per_user_hz * ops.log2(1.0 + snr)


def path_loss_derivatives(sq_m2, p: SystemParams):
    """Path loss ``psi = 1/g`` (SPEC 2) and its first two derivatives in ``S = h^2``.

    sq_m2: squared horizontal distances S (any shape, m^2; clipped at 1e-12, where the
    elevation angle's derivative in S is singular). Returns psi (-), dpsi/dS (1/m^2),
    d2psi/dS2 (1/m^4), with ``psi = L(S) (S + H^2) / c0``,
    ``L = L_NLoS + (L_LoS - L_NLoS) P_LoS`` and ``c0 = (c / (4 pi f_c))^2``. Used by
    the SCA's bounds and by the certified EE bound (:mod:`uavbench.bounds`).
    """
    s = np.maximum(np.asarray(sq_m2, dtype=np.float64), 1e-12)
    height = p.altitude_m
    c0 = free_space_constant(p)
    spread = 10.0 ** (p.loss_los_db / 10.0) - 10.0 ** (p.loss_nlos_db / 10.0)  # L_LoS - L_NLoS
    slope = p.los_b * 180.0 / math.pi
    h, w = np.sqrt(s), s + height * height
    p_los = los_probability_sq(s, p)
    q = p_los * (1.0 - p_los)
    dp = -slope * q * height / (2.0 * h * w)  # dP_LoS / dS
    d2p = (
        -0.5
        * slope
        * height
        * ((1.0 - 2.0 * p_los) * dp / (h * w) - q * (w / (2.0 * h) + h) / (h * h * w * w))
    )
    loss = mean_excess_loss(s, p)
    dloss, d2loss = spread * dp, spread * d2p
    return (
        path_loss_from_sq_distance(s, p),
        (dloss * w + loss) / c0,
        (d2loss * w + 2.0 * dloss) / c0,
    )


def check_rate_target(p: SystemParams) -> None:
    """Raise ``ValueError`` when R_min is above what any user can ever get
    (:func:`best_rate_bps`): no plan of any method can serve anyone (checked after the
    range checks, so an implausible channel is named as such first)."""
    best_bps = best_rate_bps(p)
    if p.r_min_bps > best_bps:
        raise ValueError(
            f"system.r_min_bps = {p.r_min_bps:g} bit/s is an impossible rate target: no user "
            f"can get more than {best_bps:.4g} bit/s (alone, directly below a UAV at P_max "
            "with the whole band)"
        )


def best_rate_bps(p: SystemParams) -> float:
    """The most any user can get (SPEC 2-3): alone under a UAV (h = 0) at P_max, with the
    whole band. Every plan's rates are at most this."""
    return float(rate_bps(channel_gain(0.0, p), p.p_max_w, p.bandwidth_hz, p))
