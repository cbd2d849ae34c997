"""Air-to-ground channel (SPEC section 2), batched over any leading shape.

The linear gain of paper eq. (11) is normative:

    g = (c / (4 pi f_c d))^2 / (P_LoS 10^(gamma_LoS/10) + P_NLoS 10^(gamma_NLoS/10))

with ``P_LoS = 1 / (1 + a exp(-b (theta - a)))`` and theta the elevation angle
in degrees. For speed the hot path uses ``theta_rad = pi/2 - atan(h / H)``
(``atan`` is cheaper than ``atan2``), rewrites ``a exp(-b (theta_deg - a))`` as
``exp(log(a) + a b - b (180/pi) theta_rad)`` (one exp, no power) and the
denominator as ``L_NLoS + (L_LoS - L_NLoS) P_LoS``; all exact identities.
"""

from __future__ import annotations

import math

import numpy as np

from .params import SPEED_OF_LIGHT_MPS, SystemParams


def los_probability(horizontal_m: np.ndarray, params: SystemParams) -> np.ndarray:
    """P_LoS of SPEC 2 for horizontal distances (any shape, m). Reference form."""
    theta_deg = np.degrees(np.arctan2(params.altitude_m, horizontal_m))
    return 1.0 / (1.0 + params.los_a * np.exp(-params.los_b * (theta_deg - params.los_a)))


def channel_gain(horizontal_m: np.ndarray, params: SystemParams) -> np.ndarray:
    """Linear channel gain g (SPEC 2, eq. 11) for horizontal distances (any shape, m)."""
    h = np.asarray(horizontal_m, dtype=np.float64)
    return gain_from_sq_distance(h * h, params)


def gain_from_sq_distance(
    horizontal_sq_m2: np.ndarray, params: SystemParams, out: np.ndarray | None = None
) -> np.ndarray:
    """Channel gain from squared horizontal distances (any shape, m^2).

    The evaluator's hot path: every operation is an in-place ufunc on one
    buffer of the input's shape, so a (N, M, K) block allocates two arrays.
    """
    h2 = np.asarray(horizontal_sq_m2, dtype=np.float64)
    height = params.altitude_m
    fspl_const = (SPEED_OF_LIGHT_MPS / (4.0 * math.pi * params.carrier_hz)) ** 2
    loss_los = 10.0 ** (params.loss_los_db / 10.0)
    loss_nlos = 10.0 ** (params.loss_nlos_db / 10.0)
    exp_offset = math.log(params.los_a) + params.los_a * params.los_b
    exp_slope = params.los_b * 180.0 / math.pi

    buf = np.sqrt(h2, out=np.empty_like(h2) if out is None else out)  # h
    buf *= 1.0 / height
    np.arctan(buf, out=buf)                      # pi/2 - theta, rad
    buf *= exp_slope
    buf += exp_offset - exp_slope * (0.5 * math.pi)
    np.exp(buf, out=buf)                         # a exp(-b (theta_deg - a))
    buf += 1.0
    np.divide(loss_los - loss_nlos, buf, out=buf)  # (L_LoS - L_NLoS) P_LoS
    buf += loss_nlos                             # mean excess loss
    d2 = h2 + height * height                    # 3-D distance squared
    buf *= d2
    np.divide(fspl_const, buf, out=buf)
    return buf


def rate_bps(gain: np.ndarray, power_per_user_w: np.ndarray, bandwidth_per_user_hz: np.ndarray,
             params: SystemParams) -> np.ndarray:
    """Shannon rate ``(B/N) log2(1 + g p / sigma^2)`` of SPEC 3, broadcast over inputs."""
    snr = gain * power_per_user_w / params.noise_w
    return bandwidth_per_user_hz * np.log2(1.0 + snr)
