"""Clustering and deployment (SPEC section 8; paper Algorithms 1 and 2).

* :func:`ckm` - Lloyd's k-means on the user positions.
* :func:`takm` - threat-aware k-means (Algorithm 1): centroids live on the
  safe set S, a grid over the area minus every point closer than
  ``r_n + d_safe`` to a threat centre; an unsafe cluster mean is replaced by
  its nearest point of S (a ``scipy.spatial.cKDTree`` query).
* :func:`min_fleet` - Algorithm 2: the smallest M whose TAKM clustering gives
  every user ``R_k >= R_min`` at ``P_m = P_max`` under the clustering's own
  association (``N_m`` = cluster size), searched up to a cap.
* :func:`match_launch` - Hungarian matching of launch points to centroids.
* :func:`deploy` - all of the above, as ``ub.deploy``.

Decisions where SPEC 8 is silent: both k-means variants seed with k-means++
on the users (TAKM projects the seeds onto S, so its initial centroids are
drawn from S); an empty cluster is re-seeded at the user farthest from its
centroid; with ``clustering="ckm"`` and an ``auto`` fleet, M comes from
Algorithm 2 (TAKM) so that CKM and TAKM are compared at the same M.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree

from .channel import channel_gain, rate_bps
from .params import SystemParams

DEPLOY_SEED = 0
"""Seed of the shared deployment: fixed, so every method and seed of a scenario gets the
same problem (start positions)."""


class DeploymentError(ValueError):
    """Deployment impossible: no fleet size up to the cap meets R_min, or bad arguments."""


@dataclass(frozen=True, eq=False)
class Clustering:
    """Result of one k-means run: centroids (M, 2) m, labels (K,), within-cluster SSE m^2."""

    centroids: np.ndarray
    labels: np.ndarray
    sse: float
    iterations: int


@dataclass(frozen=True, eq=False)
class Deployment:
    """Where the fleet starts the episode, in UAV order (UAV m serves cluster m).

    centroids (M, 2) m; assignment (K,) cluster (= UAV) of each user;
    start (M, 2) m, the episode's ``positions[0]`` (equal to the centroids);
    launch (M, 2) m, the launch point matched to each UAV;
    cluster_sizes (M,); threat_distance_m (M, N) from each centroid to each
    threat centre; sse m^2; clustering "takm" | "ckm"; fleet_rule
    "fixed" | "algorithm2".
    """

    n_uavs: int
    centroids: np.ndarray
    assignment: np.ndarray
    start: np.ndarray
    launch: np.ndarray
    cluster_sizes: np.ndarray
    threat_distance_m: np.ndarray
    sse: float
    clustering: str
    fleet_rule: str

    def threat_margin_m(self, scenario) -> np.ndarray:
        """(M, N) distance from each centroid to each threat's buffered edge, m (< 0: unsafe)."""
        return self.threat_distance_m - (scenario.threat_radii_m + scenario.params.d_safe_m)

    def to_dict(self, scenario) -> dict:
        """JSON-ready summary."""
        return {
            "n_uavs": self.n_uavs,
            "clustering": self.clustering,
            "fleet_rule": self.fleet_rule,
            "centroids_m": self.centroids.round(2).tolist(),
            "cluster_sizes": self.cluster_sizes.tolist(),
            "sdnu": float(np.std(self.cluster_sizes)),
            "sse_m2": self.sse,
            "threat_distance_m": self.threat_distance_m.round(2).tolist(),
            "threat_margin_m": self.threat_margin_m(scenario).round(2).tolist(),
            "launch_m": self.launch.tolist(),
        }


# --------------------------------------------------------------------------- safe set


def safe_grid(params: SystemParams, threats, grid_m: float) -> np.ndarray:
    """The safe set S of Algorithm 1: (P, 2) grid points at least r_n + d_safe from every threat."""
    key = tuple((t.center[0], t.center[1], t.radius_m) for t in threats)
    return _safe_grid(params.area_m, key, params.d_safe_m, grid_m)


@lru_cache(maxsize=32)
def _safe_grid(area, threats_key, d_safe_m, grid_m) -> np.ndarray:
    x0, x1, y0, y1 = area
    xs = np.arange(x0, x1 + 1e-9, grid_m)
    ys = np.arange(y0, y1 + 1e-9, grid_m)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    pts = np.stack([gx.ravel(), gy.ravel()], axis=1)
    keep = np.ones(len(pts), dtype=bool)
    for cx, cy, r in threats_key:  # loop over the few threats, not over points
        keep &= np.hypot(pts[:, 0] - cx, pts[:, 1] - cy) >= r + d_safe_m
    out = pts[keep]
    out.setflags(write=False)
    return out


# --------------------------------------------------------------------------- k-means


def _sq_dists(points: np.ndarray, centroids: np.ndarray) -> np.ndarray:
    """(K, M) squared distances."""
    diff = points[:, None, :] - centroids[None, :, :]
    return np.einsum("kmi,kmi->km", diff, diff)


def _kmeans_pp(points: np.ndarray, m: int, rng: np.random.Generator) -> np.ndarray:
    """k-means++ seeds drawn from the points."""
    seeds = [points[rng.integers(len(points))]]
    for _ in range(1, m):
        d2 = _sq_dists(points, np.array(seeds)).min(axis=1)
        total = d2.sum()
        probs = d2 / total if total > 0 else np.full(len(points), 1.0 / len(points))
        seeds.append(points[rng.choice(len(points), p=probs)])
    return np.array(seeds, dtype=np.float64)


def _lloyd(points, centroids, max_iter, tol_m, project=None) -> Clustering:
    """Lloyd iterations; ``project`` maps unsafe means onto S (TAKM)."""
    m = len(centroids)
    it = 0
    for it in range(1, max_iter + 1):  # noqa: B007 - iteration count is reported
        d2 = _sq_dists(points, centroids)
        labels = d2.argmin(axis=1)
        counts = np.bincount(labels, minlength=m)
        sums = np.stack(
            [np.bincount(labels, weights=points[:, i], minlength=m) for i in range(2)], axis=1
        )
        new = centroids.copy()
        nonempty = counts > 0
        new[nonempty] = sums[nonempty] / counts[nonempty, None]
        if (~nonempty).any():  # re-seed empty clusters at the worst-served users
            worst = np.argsort(d2[np.arange(len(points)), labels])[::-1]
            new[~nonempty] = points[worst[: (~nonempty).sum()]]
        if project is not None:
            new = project(new)
        moved = np.linalg.norm(new - centroids, axis=1).max()
        centroids = new
        if moved < tol_m:
            break
    d2 = _sq_dists(points, centroids)
    labels = d2.argmin(axis=1)
    sse = float(d2[np.arange(len(points)), labels].sum())
    return Clustering(centroids=centroids, labels=labels, sse=sse, iterations=it)


def _best_of(points, m, restarts, rng, run) -> Clustering:
    if m > len(points):
        raise DeploymentError(f"cannot form {m} clusters from {len(points)} users")
    best = None
    for _ in range(restarts):
        result = run(_kmeans_pp(points, m, rng))
        if best is None or result.sse < best.sse - 1e-9:
            best = result
    return best


def ckm(users: np.ndarray, m: int, seed: int = 0, restarts: int = 10, max_iter: int = 300,
        tol_m: float = 1e-3) -> Clustering:
    """Conventional k-means (SPEC 8) with k-means++ seeding and restarts."""
    rng = np.random.default_rng(seed)
    return _best_of(users, m, restarts, rng, lambda c: _lloyd(users, c, max_iter, tol_m))


def takm(scenario, m: int, seed: int = 0) -> Clustering:
    """Threat-aware k-means (Algorithm 1, SPEC 8) with the scenario's deploy settings."""
    cfg = scenario.deploy
    safe = safe_grid(scenario.params, scenario.threats, cfg.grid_m)
    tree = cKDTree(safe)

    def project(c: np.ndarray) -> np.ndarray:
        unsafe = ~outside_threats(c, scenario)
        if unsafe.any():
            c = c.copy()
            c[unsafe] = safe[tree.query(c[unsafe])[1]]
        return c

    rng = np.random.default_rng(seed)
    users = scenario.users
    return _best_of(
        users, m, cfg.restarts, rng,
        lambda c: _lloyd(users, project(c), cfg.max_iter, cfg.tol_m, project),
    )


def outside_threats(points: np.ndarray, scenario, tol_m: float = 0.0) -> np.ndarray:
    """(...,) True where a point of ``points`` (..., 2) is at least ``r_n + d_safe - tol_m``
    from every threat centre (SPEC 6 threat check; the evaluator uses tol_m = 1e-6)."""
    points = np.asarray(points, dtype=np.float64)
    centers = scenario.threat_centers_m
    if len(centers) == 0:
        return np.ones(points.shape[:-1], dtype=bool)
    radii = scenario.threat_radii_m + scenario.params.d_safe_m
    dist = np.linalg.norm(points[..., None, :] - centers, axis=-1)
    return (dist >= radii - tol_m).all(axis=-1)


# --------------------------------------------------------------------------- Algorithm 2


def clustering_rates_bps(scenario, clustering: Clustering) -> np.ndarray:
    """(K,) user rates with each UAV at its centroid, P_max, and N_m = cluster size."""
    p = scenario.params
    users = scenario.users
    horiz = np.linalg.norm(users - clustering.centroids[clustering.labels], axis=1)
    sizes = np.bincount(clustering.labels, minlength=len(clustering.centroids))[clustering.labels]
    return rate_bps(channel_gain(horiz, p), p.p_max_w / sizes, p.bandwidth_hz / sizes, p)


def min_fleet(scenario, seed: int = 0, cap: int | None = None) -> tuple[int, Clustering]:
    """Algorithm 2: the first M in 1..cap whose TAKM clustering serves every user at R_min."""
    cap = scenario.max_uavs if cap is None else cap
    cap = min(cap, scenario.n_users)
    worst = None
    for m in range(1, cap + 1):
        result = takm(scenario, m, seed=seed)
        rates = clustering_rates_bps(scenario, result)
        if (rates >= scenario.params.r_min_bps).all():
            return m, result
        worst = rates.min()
    raise DeploymentError(
        f"no fleet of up to {cap} UAVs gives every user R_min = "
        f"{scenario.params.r_min_bps:g} bit/s (worst user at M={cap}: {worst:.4g} bit/s); "
        "raise uavs.max or lower r_min_bps"
    )


def match_launch(launch_m: np.ndarray, centroids: np.ndarray) -> np.ndarray:
    """Hungarian matching (SPEC 8): ``order[i]`` is the centroid flown to by UAV i."""
    m = len(centroids)
    points = launch_m[np.arange(m) % len(launch_m)]
    cost = np.linalg.norm(points[:, None, :] - centroids[None], axis=-1)
    rows, cols = linear_sum_assignment(cost)
    order = np.empty(m, dtype=np.int64)
    order[rows] = cols
    return order


def deploy(
    scenario, seed: int = 0, clustering: str = "takm", n_uavs: int | None = None
) -> Deployment:
    """Cluster the users, size the fleet, and match UAVs to centroids (SPEC 8)."""
    if clustering not in ("takm", "ckm"):
        raise DeploymentError(f"clustering must be 'takm' or 'ckm', got {clustering!r}")
    fixed = n_uavs if n_uavs is not None else scenario.n_uavs
    if fixed is not None:
        if isinstance(fixed, bool) or not isinstance(fixed, (int, np.integer)) or fixed < 1:
            raise DeploymentError(f"n_uavs must be a positive integer, got {fixed!r}")
        if fixed > scenario.n_users:
            raise DeploymentError(f"n_uavs = {fixed} exceeds the K = {scenario.n_users} users")
        m, rule = int(fixed), "fixed"
        result = takm(scenario, m, seed=seed) if clustering == "takm" else None
    else:
        m, result = min_fleet(scenario, seed=seed)
        rule = "algorithm2"
    if clustering == "ckm":
        cfg = scenario.deploy
        result = ckm(scenario.users, m, seed=seed, restarts=cfg.restarts,
                     max_iter=cfg.max_iter, tol_m=cfg.tol_m)
    order = match_launch(scenario.launch_m, result.centroids)
    centroids = result.centroids[order]
    relabel = np.empty(m, dtype=np.int64)
    relabel[order] = np.arange(m)
    assignment = relabel[result.labels]
    dist = np.linalg.norm(centroids[:, None, :] - scenario.threat_centers_m[None], axis=-1)
    for arr in (centroids, assignment):
        arr.setflags(write=False)
    return Deployment(
        n_uavs=m, centroids=centroids, assignment=assignment, start=centroids.copy(),
        launch=scenario.launch_m[np.arange(m) % len(scenario.launch_m)],
        cluster_sizes=np.bincount(assignment, minlength=m), threat_distance_m=dist,
        sse=result.sse, clustering=clustering, fleet_rule=rule,
    )
