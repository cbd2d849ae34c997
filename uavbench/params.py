"""System parameters of the model (SPEC section 1), frozen.

Every default is the paper's value as listed in SPEC.md section 1. A scenario
file may override any field by name under its ``system:`` key.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

SPEED_OF_LIGHT_MPS = 299_792_458.0


@dataclass(frozen=True)
class SystemParams:
    """Physical, radio and reward constants (SPEC 1, 2, 4, 7). Units in the names."""

    area_m: tuple[float, float, float, float] = (0.0, 4000.0, 0.0, 4000.0)
    """(x_min, x_max, y_min, y_max) of the service area, m."""
    altitude_m: float = 300.0
    """Common fixed flight altitude H, m."""
    d_safe_m: float = 10.0
    """Safety margin added to every threat radius, m."""
    d_min_m: float = 10.0
    """Minimum UAV separation, m."""
    v_max_mps: float = 10.0
    """Maximum horizontal speed, m/s."""
    slot_s: float = 0.3
    """Slot length delta_t, s."""
    n_slots: int = 100
    """Slots per episode T."""
    bandwidth_hz: float = 10e6
    """Bandwidth of each UAV's own orthogonal channel B, Hz."""
    carrier_hz: float = 1e9
    """Carrier frequency f_c, Hz."""
    noise_dbm: float = -111.0
    """Noise power sigma^2, dBm."""
    p_max_dbm: float = 33.0
    """Maximum total transmit power of one UAV, dBm (1.995 W)."""
    r_min_bps: float = 128e3
    """Minimum user rate R_min, bit/s."""
    los_a: float = 9.61
    """LoS-probability constant a (urban)."""
    los_b: float = 0.16
    """LoS-probability constant b (urban)."""
    loss_los_db: float = 1.0
    """Excess loss gamma_LoS, dB."""
    loss_nlos_db: float = 20.0
    """Excess loss gamma_NLoS, dB."""
    blade_power_w: float = 9.1827
    """Blade profile power in hover P0, W."""
    induced_power_w: float = 11.5274
    """Induced power in hover Pi, W."""
    tip_speed_mps: float = 60.0
    """Rotor blade tip speed U_tip, m/s."""
    hover_induced_velocity_mps: float = 2.4868
    """Mean rotor induced velocity in hover v0, m/s."""
    fuselage_drag_ratio: float = 0.5017
    """Fuselage drag ratio d0."""
    air_density_kgpm3: float = 1.205
    """Air density rho, kg/m^3."""
    rotor_solidity: float = 0.0832
    """Rotor solidity s."""
    rotor_disc_area_m2: float = 0.2827
    """Rotor disc area A, m^2."""
    e_max_bit_per_j: float = 1e6
    """EE normaliser E_max of the reward (eq. 22), bit/J."""
    zeta_e: float = 1.0
    """Reward weight of energy efficiency (eq. 22)."""
    zeta_c: float = 1.0
    """Reward weight of the coverage shortfall (eq. 22)."""
    zeta_saf: float = 5.0
    """Reward weight of the safety flag (eq. 22)."""
    a_max_mps2: float | None = None
    """Maximum horizontal acceleration |v_t - v_(t-1)| / delta_t, m/s^2; None = no limit
    (the paper's model). SPEC 10: a slot t >= 2 above it is a dynamics violation."""

    @property
    def p_max_w(self) -> float:
        """P_max in W (33 dBm = 1.995 W)."""
        return dbm_to_w(self.p_max_dbm)

    @property
    def noise_w(self) -> float:
        """sigma^2 in W."""
        return dbm_to_w(self.noise_dbm)

    @property
    def max_step_change_m(self) -> float | None:
        """Largest change of the per-slot move, a_max * delta_t^2, m (None: no limit)."""
        return None if self.a_max_mps2 is None else self.a_max_mps2 * self.slot_s**2

    @property
    def max_step_m(self) -> float:
        """Largest allowed move in one slot, V_max * delta_t, m."""
        return self.v_max_mps * self.slot_s

    def replace(self, **changes) -> SystemParams:
        """A copy with some fields changed."""
        return dataclasses.replace(self, **changes)


def dbm_to_w(value_dbm: float) -> float:
    """Convert dBm to W."""
    return 10.0 ** ((value_dbm - 30.0) / 10.0)


def field_names() -> tuple[str, ...]:
    """Names a scenario's ``system:`` block may override."""
    return tuple(f.name for f in dataclasses.fields(SystemParams))


OPTIONAL_FIELDS = ("a_max_mps2",)
"""Fields whose None means "no limit"."""


def check_params(p: SystemParams) -> None:
    """Raise ``ValueError`` naming the first non-physical field."""
    for f in dataclasses.fields(p):
        value = getattr(p, f.name)
        if value is None and f.name in OPTIONAL_FIELDS:
            continue
        values = value if isinstance(value, tuple) else (value,)
        if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in values):
            raise ValueError(f"system.{f.name} must be finite, got {value!r}")
    x0, x1, y0, y1 = p.area_m
    if not (x0 < x1 and y0 < y1):
        raise ValueError(f"area_m must have min < max on both axes, got {p.area_m}")
    positive = (
        "altitude_m",
        "v_max_mps",
        "slot_s",
        "n_slots",
        "bandwidth_hz",
        "carrier_hz",
        "r_min_bps",
        "los_a",
        "los_b",
        "tip_speed_mps",
        "hover_induced_velocity_mps",
        "air_density_kgpm3",
        "rotor_solidity",
        "rotor_disc_area_m2",
        "e_max_bit_per_j",
    )
    if p.a_max_mps2 is not None:
        positive = (*positive, "a_max_mps2")
    for name in positive:
        if getattr(p, name) <= 0:
            raise ValueError(f"system.{name} must be > 0, got {getattr(p, name)}")
    nonneg = (
        "d_safe_m",
        "d_min_m",
        "loss_los_db",
        "loss_nlos_db",
        "blade_power_w",
        "induced_power_w",
        "fuselage_drag_ratio",
        "zeta_e",
        "zeta_c",
        "zeta_saf",
    )
    for name in nonneg:
        if getattr(p, name) < 0:
            raise ValueError(f"system.{name} must be >= 0, got {getattr(p, name)}")
    if p.blade_power_w + p.induced_power_w <= 0:
        raise ValueError(
            "system.blade_power_w + system.induced_power_w must be > 0: a UAV that draws no "
            "power in hover has no energy efficiency (EE = 0 / 0)"
        )
    if p.loss_los_db > p.loss_nlos_db:
        raise ValueError(
            f"system.loss_los_db = {p.loss_los_db:g} must be <= system.loss_nlos_db = "
            f"{p.loss_nlos_db:g}: a LoS link loses less than an NLoS one, and the gain must "
            "fall with distance (SPEC 2; the association rule and the EE bounds rely on it)"
        )
    if not isinstance(p.n_slots, int) or isinstance(p.n_slots, bool):
        raise ValueError(f"n_slots must be an integer, got {p.n_slots!r}")
    for name in ("noise_dbm", "p_max_dbm"):
        try:
            watts = dbm_to_w(getattr(p, name))
        except OverflowError:
            watts = math.inf
        if not (0.0 < watts < math.inf):
            raise ValueError(
                f"system.{name} = {getattr(p, name):g} dBm is not representable in watts"
            )


PLAUSIBLE_RANGES: dict[str, tuple[float, float]] = {
    "altitude_m": (10.0, 3000.0),
    "d_safe_m": (0.0, 10_000.0),
    "d_min_m": (0.0, 10_000.0),
    "v_max_mps": (0.1, 100.0),
    "slot_s": (0.01, 60.0),
    "n_slots": (1, 100_000),
    "bandwidth_hz": (1e3, 1e10),
    "carrier_hz": (1e7, 1e11),
    "noise_dbm": (-200.0, -30.0),
    "p_max_dbm": (-30.0, 50.0),
    "r_min_bps": (1.0, 1e10),
    "los_a": (0.01, 100.0),
    "los_b": (0.001, 10.0),
    "loss_los_db": (0.0, 100.0),
    "loss_nlos_db": (0.0, 100.0),
    "blade_power_w": (0.0, 10_000.0),
    "induced_power_w": (0.0, 10_000.0),
    "tip_speed_mps": (1.0, 400.0),
    "hover_induced_velocity_mps": (0.01, 100.0),
    "fuselage_drag_ratio": (0.0, 10.0),
    "air_density_kgpm3": (0.1, 2.0),
    "rotor_solidity": (0.001, 1.0),
    "rotor_disc_area_m2": (0.001, 100.0),
    "e_max_bit_per_j": (1.0, 1e12),
    "zeta_e": (0.0, 1000.0),
    "zeta_c": (0.0, 1000.0),
    "zeta_saf": (0.0, 1000.0),
    "a_max_mps2": (0.01, 100.0),
}
"""Plausible range of every system parameter for a UAV base station: from a micro-UAV to a
heavy multirotor, 10 m to 3 km of altitude, 10 MHz to 100 GHz, 1 uW to 100 W of transmit
power, thermal noise from -200 to -30 dBm. A scenario outside them is refused unless it
sets ``allow_unphysical: true`` (the range checks of :func:`check_params` still hold)."""
MAX_AREA_SIDE_M = 1e6
"""Plausible largest side of the area, m (1000 km)."""


def check_plausible(p: SystemParams) -> None:
    """Raise ``ValueError`` naming the first field outside :data:`PLAUSIBLE_RANGES`."""
    for name, (lo, hi) in PLAUSIBLE_RANGES.items():
        value = getattr(p, name)
        if value is not None and not lo <= value <= hi:
            raise ValueError(
                f"system.{name} = {value:g} is outside its plausible range [{lo:g}, {hi:g}]; "
                "set allow_unphysical: true in the scenario to run it anyway"
            )
    x0, x1, y0, y1 = p.area_m
    if max(x1 - x0, y1 - y0) > MAX_AREA_SIDE_M:
        raise ValueError(
            f"area_m spans more than {MAX_AREA_SIDE_M:g} m; set allow_unphysical: true in "
            "the scenario to run it anyway"
        )
