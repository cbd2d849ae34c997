"""A method's whole decision for one episode (SPEC section 5)."""

from __future__ import annotations

import json
import math
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .atomic import atomic_open


class PlanError(ValueError):
    """A plan that cannot be scored: wrong shape, non-finite or negative values."""


@dataclass(frozen=True, eq=False)
class Plan:
    """Positions and transmit powers of every UAV over one episode (SPEC 5).

    positions:   (T+1, M, 2) m; ``positions[0]`` is the start, slot t flies
                 from ``positions[t-1]`` to ``positions[t]``.
    tx_power_w:  (T, M) W; ``tx_power_w[t-1]`` is the total power of slot t.
    world_seed:  optional identity of the world the plan flew (SPEC 10): the seed with
                 which ``uavbench.sim.make_world(scenario, M, world_seed)`` draws it
                 again. The environment's and the closed loop's plans carry it, and
                 :func:`~uavbench.evaluator.evaluate` scores a plan of a disturbed
                 scenario in that world. None: made without one (offline, calm).
    """

    positions: np.ndarray
    tx_power_w: np.ndarray
    world_seed: int | None = None

    def __post_init__(self) -> None:
        pos = real_array(self.positions, "positions", copy=True)
        pw = real_array(self.tx_power_w, "tx_power_w", copy=True)
        check_plan_arrays(pos[None], pw[None], batched=False)
        pos.setflags(write=False)
        pw.setflags(write=False)
        object.__setattr__(self, "positions", pos)
        object.__setattr__(self, "tx_power_w", pw)
        object.__setattr__(self, "world_seed", check_world_seed(self.world_seed))

    @property
    def n_slots(self) -> int:
        """T."""
        return self.tx_power_w.shape[0]

    @property
    def n_uavs(self) -> int:
        """M."""
        return self.tx_power_w.shape[1]

    def save(self, path: str | Path, identity: dict | None = None) -> None:
        """Write ``positions`` and ``tx_power_w`` to an ``.npz`` file atomically, with the
        ``identity`` of the problem it was made for (:func:`plan_identity`) when given and
        the ``world_seed`` (an int64 scalar) when the plan has one."""
        extra = {} if identity is None else {"identity": np.array(json.dumps(identity))}
        if self.world_seed is not None:
            extra["world_seed"] = np.array(self.world_seed, dtype=np.int64)
        with atomic_open(path, "wb") as fh:
            np.savez(fh, positions=self.positions, tx_power_w=self.tx_power_w, **extra)

    @classmethod
    def load(cls, path: str | Path) -> Plan:
        """Read a plan written by :meth:`save` (or any npz with the same two arrays; a
        file without ``world_seed``, as older versions wrote, loads with None)."""
        try:
            data = np.load(path, allow_pickle=False)
            if not isinstance(data, np.lib.npyio.NpzFile):
                raise PlanError(f"{path}: cannot read plan (not an .npz archive)")
            with data:
                missing = {"positions", "tx_power_w"} - set(data.files)
                if missing:
                    raise PlanError(f"{path}: plan file lacks {sorted(missing)}")
                for name in ("positions", "tx_power_w"):
                    _check_stored_size(data, name, path)
                return cls(
                    positions=data["positions"],
                    tx_power_w=data["tx_power_w"],
                    world_seed=_stored_world_seed(data, path),
                )
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:  # damaged files
            if isinstance(exc, PlanError):
                raise
            if "pickled" in str(exc) or "Object arrays" in str(exc):
                reason = "not a plan .npz (pickled or object data is never loaded)"
            else:
                reason = " ".join(str(exc).split())
            raise PlanError(f"{path}: cannot read plan: {reason}") from None


MAX_WORLD_SEED = 2**63 - 1
"""Largest world seed a plan carries (an int64 in the file; the runner's seed range)."""


def check_world_seed(seed) -> int | None:
    """``seed`` as a Python int in [0, :data:`MAX_WORLD_SEED`], or None;
    :class:`PlanError` for anything else (a bool, a float, a negative number)."""
    if seed is None:
        return None
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
        raise PlanError(f"world_seed must be an integer or None, got {seed!r:.40}")
    if not 0 <= int(seed) <= MAX_WORLD_SEED:
        raise PlanError(f"world_seed must be from 0 to 2**63 - 1, got {seed}")
    return int(seed)


def _stored_world_seed(data, path) -> int | None:
    """The ``world_seed`` entry of a plan archive (None when absent): an integer scalar."""
    if "world_seed" not in data.files:
        return None
    _check_stored_size(data, "world_seed", path)
    value = data["world_seed"]
    if value.shape != () or value.dtype.kind not in "iu":
        raise PlanError(f"{path}: world_seed must be one integer, got {value.dtype} {value.shape}")
    try:
        return check_world_seed(value.item())
    except PlanError as exc:
        raise PlanError(f"{path}: {exc}") from None


MAX_PLAN_VALUES = 100_000_000
"""Most numbers one stored plan array may hold (800 MB of float64; a city plan holds
T x M x 2 = 12 800): a larger header is refused before anything is allocated."""


def _check_stored_size(data, name: str, path) -> None:
    """Refuse an array whose ``.npy`` header in the archive claims more than
    :data:`MAX_PLAN_VALUES` numbers (a few bytes can claim terabytes)."""
    readers = {
        (1, 0): np.lib.format.read_array_header_1_0,
        (2, 0): np.lib.format.read_array_header_2_0,
    }
    with data.zip.open(f"{name}.npy") as fh:
        reader = readers.get(np.lib.format.read_magic(fh))
        if reader is None:
            return  # another format version: np.load reads (and checks) it itself
        shape = reader(fh)[0]
    size = math.prod(shape)
    if size > MAX_PLAN_VALUES:
        raise PlanError(
            f"{path}: {name} claims shape {tuple(shape)}, {size:.3g} numbers (at most "
            f"{MAX_PLAN_VALUES:.0e}); not a plan"
        )


def real_array(value, name: str, copy: bool = False) -> np.ndarray:
    """``value`` as a float64 array; :class:`PlanError` for complex, object, string or
    boolean input (numbers that do not fit an integer type arrive as object arrays)."""
    try:
        arr = np.asarray(value)
    except (ValueError, TypeError) as exc:  # ragged nesting
        raise PlanError(f"{name}: not a numeric array ({exc})") from None
    if arr.dtype.kind not in "fiu":
        raise PlanError(f"{name} must hold real numbers, got dtype {arr.dtype}")
    return np.array(arr, dtype=np.float64) if copy else arr.astype(np.float64, copy=False)


def plan_identity(scenario, plan: Plan) -> dict:
    """What a plan was made for: the scenario (name, content hash, user seed), M and T."""
    return {
        "scenario": scenario.name,
        "scenario_hash": scenario.hash,
        "user_seed": scenario.user_seed,
        "n_uavs": plan.n_uavs,
        "n_slots": plan.n_slots,
    }


def read_plan_identity(path: str | Path) -> dict | None:
    """The identity a plan file was saved with (None for a plan saved without one)."""
    try:
        with np.load(path, allow_pickle=False) as data:
            if "identity" not in data.files:
                return None
            identity = json.loads(str(data["identity"]))
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise PlanError(f"{path}: cannot read the plan's identity ({exc})") from exc
    if not isinstance(identity, dict):
        raise PlanError(f"{path}: the plan's identity is not a mapping ({identity!r:.40})")
    return identity


def identity_mismatch(identity: dict | None, scenario, plan: Plan) -> str | None:
    """Why ``plan`` (saved with ``identity``) was not made for ``scenario``, or None. The
    episode length is always checked; the rest only when the file carries an identity."""
    if plan.n_slots != scenario.params.n_slots:
        t = scenario.params.n_slots
        return f"the plan has T = {plan.n_slots} slots, scenario {scenario.name!r} has {t}"
    if identity is None:
        return None
    if identity.get("n_uavs") != plan.n_uavs or identity.get("n_slots") != plan.n_slots:
        return "the plan's arrays do not match the M and T it was saved with"
    if identity.get("scenario_hash") != scenario.hash:
        what = (
            f"user seed {identity.get('user_seed')}"
            if identity.get("scenario") == scenario.name
            else f"scenario {identity.get('scenario')!r}"
        )
        return (
            f"the plan was made for {what} (hash {identity.get('scenario_hash')}), not for "
            f"{scenario.name!r} with user seed {scenario.user_seed} (hash {scenario.hash})"
        )
    return None


def check_plan_arrays(positions: np.ndarray, tx_power_w: np.ndarray, batched: bool = True) -> None:
    """Raise :class:`PlanError` unless positions (B, T+1, M, 2) and powers (B, T, M) fit.

    Checks shapes, finiteness and non-negative power. Speed and power limits are
    not errors: the evaluator scores such plans and marks them invalid.
    """
    lead = "B, " if batched else ""
    if positions.ndim != 4 or positions.shape[-1] != 2:
        shape = positions.shape if batched else positions.shape[1:]
        raise PlanError(f"positions must have shape ({lead}T+1, M, 2), got {shape}")
    if tx_power_w.ndim != 3:
        shape = tx_power_w.shape if batched else tx_power_w.shape[1:]
        raise PlanError(f"tx_power_w must have shape ({lead}T, M), got {shape}")
    b, t1, m, _ = positions.shape
    if t1 < 2 or m < 1:
        raise PlanError(f"a plan needs T >= 1 slots and M >= 1 UAVs, got T={t1 - 1}, M={m}")
    if tx_power_w.shape != (b, t1 - 1, m):
        want = (b, t1 - 1, m) if batched else (t1 - 1, m)
        got = tx_power_w.shape if batched else tx_power_w.shape[1:]
        raise PlanError(f"tx_power_w must have shape {want} to match positions, got {got}")
    if not np.isfinite(positions).all():
        raise PlanError("positions contain NaN or infinite values")
    if not np.isfinite(tx_power_w).all():
        raise PlanError("tx_power_w contains NaN or infinite values")
    if (tx_power_w < 0).any():
        raise PlanError(f"tx_power_w must be >= 0 W, min is {tx_power_w.min():.6g}")
