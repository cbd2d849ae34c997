"""Scenarios: strict YAML -> frozen :class:`Scenario` (SPEC section 1).

A scenario file fixes the area, threats, user generator and its seed, the
fleet (a fixed count or ``auto`` = Algorithm 2), the episode, overrides of the
SPEC 1 defaults, and the deployment settings. Loading is strict: unknown or repeated
keys, wrong types, non-finite numbers, negative radii or counts, users or launch
points outside the area, threats that leave no safe grid point, and a fixed
fleet larger than K are each a :class:`ScenarioError` naming the field.

User generators (all drawn from one ``numpy.random.Generator`` seeded by the
file's ``seed`` or by ``load_scenario(..., user_seed=N)``), in this order:

* ``hotspots``: isotropic or axis-aligned Gaussians, truncated to the area by
  redrawing the points that fall outside;
* ``trapped``: uniform inside threat discs (split evenly over the threats,
  or over explicit ``zones`` so that another threat set keeps the same users),
  truncated to the area the same way;
* ``uniform``: uniform background over the area;
* ``points``: explicit positions, for hand-made test scenarios.

An optional ``disturbances:`` section (wind, GPS noise, user mobility and activity, a
pop-up threat, an onboard compute rate; :mod:`uavbench.disturbances`, SPEC 10) makes
the scenario a closed-loop one; without it the scenario is the static world of SPEC
1-9.

YAML 1.1 reads ``10e6`` (no dot) as a string; numeric fields accept such
strings when they parse as a float, so ``bandwidth_hz: 10e6`` works.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from . import scenarios as _shipped_scenarios
from .channel import check_rate_target
from .disturbances import (
    NO_DISTURBANCES,
    Disturbances,
    check_failure_fleet,
    check_plausible_disturbances,
    parse_disturbances,
)
from .fields import SCENARIO as F
from .fields import ScenarioError
from .geometry import inside_area, outside_threats, safe_grid, safe_grid_tree
from .params import (
    OPTIONAL_FIELDS,
    SystemParams,
    check_params,
    check_plausible,
    field_names,
)
from .yamlio import safe_load_unique

SCENARIO_DIR = Path(next(iter(_shipped_scenarios.__path__)))
"""The shipped scenario files: the repository's top-level ``scenarios/``, installed as the
``uavbench.scenarios`` package."""


@dataclass(frozen=True)
class Threat:
    """A circular threat zone (SPEC 1): keep ``radius_m + d_safe`` away from ``center``."""

    center: tuple[float, float]
    radius_m: float


@dataclass(frozen=True)
class DeployConfig:
    """Deployment settings (SPEC 8)."""

    grid_m: float = 10.0
    """Spacing of TAKM's safe grid, m."""
    restarts: int = 10
    """K-means restarts; the lowest within-cluster sum of squares wins."""
    max_iter: int = 300
    """I_max, Lloyd iterations per restart."""
    tol_m: float = 1e-3
    """epsilon: stop when every centroid moves less than this, m."""
    fleet_search: str = "linear"
    """How Algorithm 2 searches M: ``linear`` (the paper: M = lower bound, +1, ...) or
    ``bisect`` (grow M by 25 % until a fleet serves everyone, then bisect; the same M
    when coverage is monotone in M, and always a feasible M whose M - 1 failed; for
    city-sized scenarios, see :func:`uavbench.deploy.min_fleet`)."""


@dataclass(frozen=True, eq=False)
class Scenario:
    """A loaded scenario. Arrays are read-only; ``hash`` identifies the content."""

    name: str
    version: int
    description: str
    users: np.ndarray
    """(K, 2) user positions, m."""
    threats: tuple[Threat, ...]
    params: SystemParams
    n_uavs: int | None
    """Fixed fleet size, or None for Algorithm 2."""
    max_uavs: int
    """Cap of Algorithm 2."""
    launch_m: np.ndarray
    """(L, 2) launch points; UAV i launches from ``launch_m[i % L]``."""
    user_seed: int
    deploy: DeployConfig
    config: dict
    """The validated configuration (after overrides), for provenance."""
    hash: str
    """sha256 of the configuration, user seed and user positions."""
    disturbances: Disturbances = NO_DISTURBANCES
    """The optional ``disturbances:`` section (SPEC 10; :mod:`uavbench.disturbances`)."""

    @property
    def n_users(self) -> int:
        """K."""
        return self.users.shape[0]

    @property
    def threat_centers_m(self) -> np.ndarray:
        """(N, 2) threat centres, m."""
        return np.array([t.center for t in self.threats], dtype=np.float64).reshape(-1, 2)

    @property
    def threat_radii_m(self) -> np.ndarray:
        """(N,) threat radii without the safety margin, m."""
        return np.array([t.radius_m for t in self.threats], dtype=np.float64)

    @property
    def keep_out_radii_m(self) -> np.ndarray:
        """(N,) keep-out radii r_n + d_safe of the threats (SPEC 6), m."""
        return self.threat_radii_m + self.params.d_safe_m

    def outside_threats(self, points_m, tol_m: float = 0.0) -> np.ndarray:
        """(...,) True where points (..., 2) keep r_n + d_safe - tol_m from every threat."""
        return outside_threats(points_m, self.threat_centers_m, self.keep_out_radii_m, tol_m)

    def safe_grid(self) -> np.ndarray:
        """TAKM's safe set S (SPEC 8): (P, 2) grid points outside every keep-out disc."""
        return safe_grid(
            self.params.area_m, self.threat_centers_m, self.keep_out_radii_m, self.deploy.grid_m
        )

    def safe_grid_tree(self):
        """A cached ``scipy.spatial.cKDTree`` over :meth:`safe_grid`."""
        return safe_grid_tree(
            self.params.area_m, self.threat_centers_m, self.keep_out_radii_m, self.deploy.grid_m
        )


# --------------------------------------------------------------------------- loading


def available_scenarios() -> list[str]:
    """Names of the scenarios shipped with the package."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))


def load_scenario(
    name_or_path: str | Path, user_seed: int | None = None, overrides: dict | None = None
) -> Scenario:
    """Load a shipped scenario by name, or a YAML file by path.

    ``user_seed`` replaces the file's ``seed`` (the paper's unseen-user tests);
    ``overrides`` is a nested dict merged into the file before validation,
    e.g. ``{"system": {"zeta_e": 0}}`` or ``{"uavs": {"count": 4}}``.
    """
    path = _resolve(name_or_path)
    try:
        raw = safe_load_unique(path.read_text())
    except yaml.YAMLError as exc:
        raise ScenarioError(f"{path}: not valid YAML ({exc})") from exc
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{path}: not a UTF-8 text file ({exc.reason})") from None
    if not isinstance(raw, dict):
        raise ScenarioError(f"{path}: a scenario must be a mapping, got {type(raw).__name__}")
    if overrides:
        raw = _merge(raw, overrides)
    if user_seed is not None:
        raw["seed"] = user_seed
    try:
        return build_scenario(raw)
    except ScenarioError as exc:
        raise ScenarioError(f"{path.name}: {exc}") from None


def without_disturbances(scenario: Scenario) -> Scenario:
    """The same scenario in the static world of SPEC 1-9 (its hash is that of the file
    without the ``disturbances:`` section)."""
    if "disturbances" not in scenario.config:
        return scenario
    return build_scenario({k: v for k, v in scenario.config.items() if k != "disturbances"})


def with_disturbances(scenario: Scenario, disturbances: dict) -> Scenario:
    """``scenario`` with its ``disturbances:`` section replaced by ``disturbances``."""
    return build_scenario({**scenario.config, "disturbances": disturbances})


def with_user_seed(scenario: Scenario, user_seed: int) -> Scenario:
    """``scenario`` with another user layout: its users drawn with ``user_seed`` (the
    same as ``load_scenario(..., user_seed=...)`` of its file)."""
    return build_scenario({**scenario.config, "seed": int(user_seed)})


def _resolve(name_or_path: str | Path) -> Path:
    candidate = Path(name_or_path)
    if candidate.suffix in (".yaml", ".yml") or candidate.exists():
        if not candidate.is_file():
            raise ScenarioError(f"scenario file not found: {candidate}")
        return candidate
    shipped = SCENARIO_DIR / f"{name_or_path}.yaml"
    if not shipped.is_file():
        names = ", ".join(available_scenarios())
        raise ScenarioError(f"unknown scenario {str(name_or_path)!r}; shipped: {names}")
    return shipped


def _merge(base: dict, extra: dict) -> dict:
    out = copy.deepcopy(base)
    for key, value in extra.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


# --------------------------------------------------------------------------- validation

_TOP_KEYS = {
    "name",
    "version",
    "description",
    "seed",
    "area_m",
    "altitude_m",
    "threats",
    "users",
    "uavs",
    "episode",
    "system",
    "deploy",
    "allow_unphysical",
    "disturbances",
    "generator",
}


def build_scenario(raw: dict) -> Scenario:
    """Validate a scenario mapping and generate its users."""
    F.keys(raw, "scenario", _TOP_KEYS, required={"name", "area_m", "users"})
    name = F.string(raw["name"], "name")
    version = F.integer(raw.get("version", 1), "version", minimum=1)
    description = F.string(raw.get("description", ""), "description")
    seed = F.integer(raw.get("seed", 0), "seed", minimum=0)
    params = _params(raw)
    threats = _threats(raw.get("threats", []))
    deploy = _deploy(raw.get("deploy", {}))
    _check_safe_space(params, threats, deploy.grid_m)
    users = _users(raw["users"], params, threats, seed)
    n_uavs, max_uavs, launch = _uavs(raw.get("uavs", {}), params, users.shape[0])
    disturbances = parse_disturbances(raw.get("disturbances"), params)
    _check_hotspot_refs(disturbances, raw["users"])
    if n_uavs is None:  # an auto fleet: checked again against the run's fleet (sim.make_world)
        check_failure_fleet(disturbances, max_uavs, "the largest fleet (uavs.max)")
    else:
        check_failure_fleet(disturbances, n_uavs, "the fleet (uavs.count)")
    _generator(raw.get("generator", {}))
    if not raw.get("allow_unphysical", False):
        try:
            check_plausible_disturbances(disturbances)
        except ValueError as exc:
            raise ScenarioError(str(exc)) from None
    users.setflags(write=False)
    launch.setflags(write=False)
    config = json.loads(json.dumps(raw, default=str))
    digest = hashlib.sha256()
    digest.update(json.dumps(config, sort_keys=True).encode())
    digest.update(users.tobytes())
    return Scenario(
        name=name,
        version=version,
        description=description,
        users=users,
        threats=threats,
        params=params,
        n_uavs=n_uavs,
        max_uavs=max_uavs,
        launch_m=launch,
        user_seed=seed,
        deploy=deploy,
        config=config,
        hash=digest.hexdigest()[:16],
        disturbances=disturbances,
    )


MAX_USERS = 10_000_000
"""Most users one ``users:`` entry may draw (100 times ``city-100k``'s): a count beyond it
would only fail later, allocating its arrays."""


def _params(raw: dict) -> SystemParams:
    area = raw["area_m"]
    F.keys(area, "area_m", {"x", "y"}, required={"x", "y"})
    x0, x1 = F.point(area["x"], "area_m.x")
    y0, y1 = F.point(area["y"], "area_m.y")
    if not (x0 < x1 and y0 < y1):
        raise ScenarioError(f"area_m needs min < max, got x={area['x']}, y={area['y']}")
    values: dict[str, Any] = {"area_m": (x0, x1, y0, y1)}
    if "altitude_m" in raw:
        values["altitude_m"] = F.num(raw["altitude_m"], "altitude_m", 0.0, strict=True)
    episode = raw.get("episode", {})
    F.keys(episode, "episode", {"slots", "slot_s"})
    if "slots" in episode:
        values["n_slots"] = F.integer(episode["slots"], "episode.slots", minimum=1)
    if "slot_s" in episode:
        values["slot_s"] = F.num(episode["slot_s"], "episode.slot_s", 0.0, strict=True)
    system = raw.get("system", {})
    owned = {"area_m", "altitude_m", "n_slots", "slot_s"}
    F.keys(system, "system", set(field_names()) - owned)
    for key, value in system.items():
        none_ok = value is None and key in OPTIONAL_FIELDS
        values[key] = None if none_ok else F.num(value, f"system.{key}")
    unphysical = raw.get("allow_unphysical", False)
    if not isinstance(unphysical, bool):
        raise ScenarioError(f"allow_unphysical must be true or false, got {unphysical!r}")
    try:
        params = SystemParams(**values)
        check_params(params)
        if not unphysical:
            check_plausible(params)
        check_rate_target(params)
    except ValueError as exc:
        raise ScenarioError(str(exc)) from None
    return params


def _threats(block: Any, where: str = "threats") -> tuple[Threat, ...]:
    if not isinstance(block, list):
        raise ScenarioError(f"{where} must be a list, got {type(block).__name__}")
    out = []
    for i, item in enumerate(block):
        F.keys(item, f"{where}[{i}]", {"center", "radius_m"}, required={"center", "radius_m"})
        center = F.point(item["center"], f"{where}[{i}].center")
        radius = F.num(item["radius_m"], f"{where}[{i}].radius_m", 0.0, strict=True)
        out.append(Threat(center=center, radius_m=radius))
    return tuple(out)


def _check_hotspot_refs(d, users_block: dict) -> None:
    """A drift or burst names an existing hotspot (SPEC 11)."""
    n = len(users_block.get("hotspots", []))
    for name in ("drift", "bursts"):
        for i, entry in enumerate(getattr(d, name) or ()):
            if entry.hotspot >= n:
                raise ScenarioError(
                    f"disturbances.{name}[{i}].hotspot = {entry.hotspot}: the scenario has "
                    f"{n} hotspot(s), numbered from 0"
                )


def _generator(block: Any) -> None:
    """The provenance of a generated instance (uavbench.generator); only checked for its
    shape: the instance never needs the generator."""
    F.keys(block, "generator", {"family", "seed", "version", "knobs"})
    if block:
        F.string(block.get("family"), "generator.family")
        F.integer(block.get("seed"), "generator.seed", minimum=0)
        F.integer(block.get("version"), "generator.version", minimum=1)
        F.keys(block.get("knobs"), "generator.knobs", set(block.get("knobs") or {}))


def _deploy(block: Any) -> DeployConfig:
    F.keys(block, "deploy", {"grid_m", "restarts", "max_iter", "tol_m", "fleet_search"})
    d = DeployConfig()
    search = F.string(block.get("fleet_search", d.fleet_search), "deploy.fleet_search")
    if search not in ("linear", "bisect"):
        raise ScenarioError(f"deploy.fleet_search must be linear or bisect, got {search!r}")
    return DeployConfig(
        grid_m=F.num(block.get("grid_m", d.grid_m), "deploy.grid_m", 0.0, strict=True),
        restarts=F.integer(block.get("restarts", d.restarts), "deploy.restarts", minimum=1),
        max_iter=F.integer(block.get("max_iter", d.max_iter), "deploy.max_iter", minimum=1),
        tol_m=F.num(block.get("tol_m", d.tol_m), "deploy.tol_m", 0.0, strict=True),
        fleet_search=search,
    )


MAX_GRID_POINTS = 20_000_000
"""Largest safe grid TAKM may build (about 320 MB of float64 points)."""


def _check_safe_space(params: SystemParams, threats, grid_m: float) -> None:
    x0, x1, y0, y1 = params.area_m
    points = (math.floor((x1 - x0) / grid_m) + 1) * (math.floor((y1 - y0) / grid_m) + 1)
    if points > MAX_GRID_POINTS:
        raise ScenarioError(
            f"deploy.grid_m = {grid_m:g} m gives {points:.3g} grid points over the area "
            f"(at most {MAX_GRID_POINTS:.0e}); use a coarser grid"
        )
    centers = np.array([t.center for t in threats], dtype=np.float64).reshape(-1, 2)
    keep_out = np.array([t.radius_m for t in threats], dtype=np.float64) + params.d_safe_m
    if len(safe_grid(params.area_m, centers, keep_out, grid_m)) == 0:
        raise ScenarioError(
            "threats: no safe grid point is left in the area (every point is within "
            "radius_m + d_safe of a threat)"
        )


def _users(block: Any, params: SystemParams, threats, seed: int) -> np.ndarray:
    F.keys(block, "users", {"hotspots", "trapped", "uniform", "points"})
    rng = np.random.default_rng(seed)
    parts = [_hotspot_users(block.get("hotspots", []), params, rng)]
    parts.append(_trapped_users(block.get("trapped", {"count": 0}), params, threats, rng))
    uniform = block.get("uniform", {"count": 0})
    F.keys(uniform, "users.uniform", {"count"})
    n_uniform = F.integer(
        uniform.get("count", 0), "users.uniform.count", minimum=0, maximum=MAX_USERS
    )
    x0, x1, y0, y1 = params.area_m
    parts.append(rng.uniform((x0, y0), (x1, y1), size=(n_uniform, 2)))
    parts.append(_explicit_users(block.get("points", []), params))
    users = np.concatenate(parts).astype(np.float64)
    if users.shape[0] > MAX_USERS:
        raise ScenarioError(f"users: {users.shape[0]} users, at most {MAX_USERS:.0e}")
    if users.shape[0] == 0:
        raise ScenarioError("users: the scenario has no users")
    return users


def _hotspot_users(block: Any, params: SystemParams, rng: np.random.Generator) -> np.ndarray:
    if not isinstance(block, list):
        raise ScenarioError("users.hotspots must be a list")
    parts = []
    for i, spot in enumerate(block):
        where = f"users.hotspots[{i}]"
        F.keys(spot, where, {"center", "std_m", "count"}, required={"center", "std_m", "count"})
        center = np.array(F.point(spot["center"], f"{where}.center"))
        if not inside_area(center, params.area_m):
            raise ScenarioError(
                f"{where}.center ({center[0]:g}, {center[1]:g}) is outside the area"
            )
        std = spot["std_m"]
        if isinstance(std, (list, tuple)):
            std = np.array(F.point(std, f"{where}.std_m"))
        else:
            std = np.full(2, F.num(std, f"{where}.std_m"))
        if (std < 0).any():
            raise ScenarioError(f"{where}.std_m must be >= 0, got {std.tolist()}")
        count = F.integer(spot["count"], f"{where}.count", minimum=0, maximum=MAX_USERS)
        parts.append(_truncated(lambda n, c=center, s=std: rng.normal(c, s, (n, 2)), count, params))
    return np.concatenate(parts) if parts else np.zeros((0, 2))


def _trapped_users(block: Any, params, threats, rng: np.random.Generator) -> np.ndarray:
    """Uniform users inside discs: the threats, or explicit ``zones`` (same shape as threats)."""
    F.keys(block, "users.trapped", {"count", "zones"})
    count = F.integer(block.get("count", 0), "users.trapped.count", minimum=0, maximum=MAX_USERS)
    if count == 0:
        return np.zeros((0, 2))
    zones = _threats(block["zones"], "users.trapped.zones") if "zones" in block else threats
    if not zones:
        raise ScenarioError("users.trapped.count > 0 but there are no threats or zones")
    per = [count // len(zones) + (i < count % len(zones)) for i in range(len(zones))]
    parts = []
    for j, (zone, n) in enumerate(zip(zones, per, strict=True)):
        c, r = np.array(zone.center), zone.radius_m

        def draw(n_draw, c=c, r=r):
            radius = r * np.sqrt(rng.uniform(size=n_draw))
            angle = rng.uniform(0, 2 * np.pi, size=n_draw)
            return c + radius[:, None] * np.stack([np.cos(angle), np.sin(angle)], axis=1)

        parts.append(_truncated(draw, n, params, where=f"users.trapped (zone {j})"))
    return np.concatenate(parts)


def _truncated(draw, count: int, params, where: str = "users.hotspots") -> np.ndarray:
    """Draw ``count`` points, redrawing those outside the area (truncation)."""
    out = np.zeros((0, 2))
    for _ in range(1000):
        if len(out) >= count:
            break
        pts = draw(count - len(out))
        out = np.concatenate([out, pts[inside_area(pts, params.area_m)]])
    if len(out) < count:
        raise ScenarioError(f"{where}: cannot place users inside the area")
    return out[:count]


def _explicit_users(block: Any, params) -> np.ndarray:
    if not isinstance(block, list):
        raise ScenarioError("users.points must be a list of [x, y]")
    pts = [F.point(p, f"users.points[{i}]") for i, p in enumerate(block)]
    for i, p in enumerate(pts):
        if not inside_area(p, params.area_m):
            raise ScenarioError(f"users.points[{i}] {p} is outside the area")
    return np.array(pts, dtype=np.float64).reshape(-1, 2)


def _uavs(block: Any, params: SystemParams, n_users: int):
    F.keys(block, "uavs", {"count", "max", "launch"})
    count = block.get("count", "auto")
    max_uavs = F.integer(block.get("max", 20), "uavs.max", minimum=1)
    if count == "auto":
        n_uavs = None
    else:
        n_uavs = F.integer(count, "uavs.count (an integer or 'auto')", minimum=1)
        if n_uavs > n_users:
            raise ScenarioError(f"uavs.count = {n_uavs} is larger than the K = {n_users} users")
    launch_raw = block.get("launch", [params.area_m[0], params.area_m[2]])
    if isinstance(launch_raw, list) and launch_raw and isinstance(launch_raw[0], (list, tuple)):
        points = [F.point(p, f"uavs.launch[{i}]") for i, p in enumerate(launch_raw)]
    else:
        points = [F.point(launch_raw, "uavs.launch")]
    for p in points:
        if not inside_area(p, params.area_m):
            raise ScenarioError(f"uavs.launch point {p} is outside the area")
    return n_uavs, max_uavs, np.array(points, dtype=np.float64)
