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
on the users; TAKM moves each seed within ``r_n + d_safe`` of a threat to its
nearest point of S, as its update does an unsafe mean, and keeps a safe seed where
it is (SPEC 8's "drawn from S" does not say how; docs/model.md); an empty cluster
is re-seeded at the user farthest from its centroid; with ``clustering="ckm"`` and
an ``auto`` fleet, M comes from Algorithm 2 (TAKM) so that CKM and TAKM are compared
at the same M.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree

from .channel import channel_gain, rate_bps
from .progress import progress_bar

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
    threat centre; sse m^2; kmeans_iterations, the Lloyd iterations of the kept
    restart (the I of the paper's O(MKI)); clustering "takm" | "ckm"; fleet_rule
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
    kmeans_iterations: int
    clustering: str
    fleet_rule: str

    def threat_margin_m(self, scenario) -> np.ndarray:
        """(M, N) distance from each centroid to each threat's buffered edge, m (< 0: unsafe)."""
        return self.threat_distance_m - scenario.keep_out_radii_m

    def to_dict(self, scenario) -> dict:
        """JSON-ready summary."""
        return {
            "n_uavs": self.n_uavs,
            "clustering": self.clustering,
            "fleet_rule": self.fleet_rule,
            "centroids_m": self.centroids.tolist(),
            "cluster_sizes": self.cluster_sizes.tolist(),
            "sdnu": float(np.std(self.cluster_sizes)),
            "sse_m2": self.sse,
            "kmeans_iterations": self.kmeans_iterations,
            "threat_distance_m": self.threat_distance_m.tolist(),
            "threat_margin_m": self.threat_margin_m(scenario).tolist(),
            "launch_m": self.launch.tolist(),
        }


# --------------------------------------------------------------------------- k-means


def _sq_dists(points: np.ndarray, centroids: np.ndarray) -> np.ndarray:
    """(K, M) squared distances: per axis, in place, so the only temporaries are two
    (K, M) arrays (exact: the same products and sum as ``dx * dx + dy * dy``)."""
    d2 = points[:, 0:1] - centroids[None, :, 0]
    np.multiply(d2, d2, out=d2)
    dy = points[:, 1:2] - centroids[None, :, 1]
    np.multiply(dy, dy, out=dy)
    d2 += dy
    return d2


KDTREE_PAIRS = 2_000_000
"""Above this many (user, centroid) pairs the nearest centroid comes from a k-d tree over
the centroids (O(K log M), no (K, M) matrix) instead of the full distance matrix. Both
give the same labels except at exact distance ties (the matrix takes the lowest index)
and the same squared distances (the same products and sum), so every shipped scenario
below the threshold is bit-for-bit unchanged."""


def _own_sq_dists(points: np.ndarray, centroids: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """(K,) squared distance of each point to its labelled centroid."""
    diff = points - centroids[labels]
    np.multiply(diff, diff, out=diff)
    return diff[:, 0] + diff[:, 1]


def _nearest(points: np.ndarray, centroids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each point's nearest centroid (K,) and its squared distance (K,)."""
    if len(points) * len(centroids) <= KDTREE_PAIRS:
        d2 = _sq_dists(points, centroids)
        labels = d2.argmin(axis=1)
        return labels, d2[np.arange(len(points)), labels]
    labels = cKDTree(centroids).query(points)[1]
    return labels, _own_sq_dists(points, centroids, labels)


MOVED_CHECK = 32
"""At most this many moved centroids are checked directly against the points that
Hamerly's bound cannot settle (:class:`_BoundedNearest`); more go to the k-d tree."""


class _BoundedNearest:
    """Each point's nearest centroid across Lloyd's iterations, with Hamerly's bounds
    (G. Hamerly, "Making k-means even faster", SDM 2010): the exact distance to the
    point's own centroid and a lower bound on the distance to every other one, which drops
    by the largest centroid move of the iteration. A point whose own distance stays below
    its lower bound (by 1e-6 m) keeps its label. Late in a TAKM run most centroids stand
    still while a few near the threats still move; so when at most :data:`MOVED_CHECK`
    centroids moved, a point the bound cannot settle whose own centroid stood still is
    checked against the moved ones only (the others are no nearer than before), and its
    bound becomes the smaller of its old one and its nearest moved centroid. Only the
    rest are queried again (k-d tree). A label is kept only when it is strictly nearest,
    and a queried one is the plain k-d tree's (also at exact ties, e.g. two centroids
    projected onto one grid point), and the squared distances are the same
    :func:`_own_sq_dists`, so the clustering is bit-for-bit that of :func:`_nearest`
    (``tests/test_scale.py``). Used above :data:`KDTREE_PAIRS` (city-sized problems)."""

    def __init__(self, points: np.ndarray) -> None:
        self.points = points
        self.centroids = None

    def __call__(self, centroids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        pts = self.points
        if self.centroids is None:
            self.labels = np.zeros(len(pts), dtype=np.int64)
            self.lower = np.zeros(len(pts))
            d2_own = np.zeros(len(pts))
            stale = np.arange(len(pts))
        else:
            d2_own = _own_sq_dists(pts, centroids, self.labels)
            stale = self._unsettled(centroids, np.sqrt(d2_own))
        if len(stale):  # the plain k-d tree's label; the nearest other centroid's distance
            tree = cKDTree(centroids)
            dist, idx = tree.query(pts[stale], k=2)
            label = idx[:, 0]
            tie = np.flatnonzero(dist[:, 0] == dist[:, 1])
            if len(tie):  # at an exact tie the plain (k = 1) query decides
                label[tie] = tree.query(pts[stale[tie]])[1]
            self.labels[stale] = label
            self.lower[stale] = dist[:, 1]
            d2_own[stale] = _own_sq_dists(pts[stale], centroids, label)
        self.centroids = centroids.copy()
        return self.labels.copy(), d2_own

    def _unsettled(self, centroids: np.ndarray, own: np.ndarray) -> np.ndarray:
        """Indices of the points whose label may change; updates the others' bounds."""
        shift = np.linalg.norm(centroids - self.centroids, axis=1)  # each centroid's move
        before = self.lower
        self.lower = before - shift.max()
        stale = np.flatnonzero(~(own + 1e-6 < self.lower))
        moved = np.flatnonzero(shift > 0)
        if not len(moved):  # the same centroids: the same labels
            return stale[:0]
        if not len(stale) or len(moved) > MOVED_CHECK:
            return stale
        own_moved = shift[self.labels[stale]] > 0
        check = stale[~own_moved]
        nearest_moved = np.sqrt(_sq_dists(self.points[check], centroids[moved]).min(axis=1))
        u = own[check] + 1e-6
        settled = (u < nearest_moved) & (u < before[check])
        keep = check[settled]
        self.lower[keep] = np.minimum(before[keep], nearest_moved[settled])
        return np.concatenate([stale[own_moved], check[~settled]])


def _assigner(points: np.ndarray, m: int):
    """The nearest-centroid function of one Lloyd run: :func:`_nearest` up to
    :data:`KDTREE_PAIRS` pairs, else :class:`_BoundedNearest`."""
    if len(points) * m <= KDTREE_PAIRS or m < 2:
        return lambda centroids: _nearest(points, centroids)
    return _BoundedNearest(points)


def _kmeans_pp(points: np.ndarray, m: int, rng: np.random.Generator) -> np.ndarray:
    """k-means++ seeds drawn from the points (each user's squared distance to its nearest
    seed so far is kept and lowered by every new seed: the same numbers as recomputing
    it against all seeds, in O(K M)). Each draw is the one ``rng.choice(K, p=probs)``
    makes (its normalised cumulative sum and one uniform), written out to skip its checks
    of ``p``: the same seeds (``tests/test_deploy.py``), faster at city scale."""
    seeds = [points[rng.integers(len(points))]]
    d2 = _sq_dists(points, seeds[0][None])[:, 0]
    for _ in range(1, m):
        total = d2.sum()
        probs = d2 / total if total > 0 else np.full(len(points), 1.0 / len(points))
        cdf = np.cumsum(probs)
        cdf /= cdf[-1]
        seeds.append(points[int(cdf.searchsorted(rng.random(), side="right"))])
        np.minimum(d2, _sq_dists(points, seeds[-1][None])[:, 0], out=d2)
    return np.array(seeds, dtype=np.float64)


def _lloyd(points, centroids, max_iter, tol_m, project=None) -> Clustering:
    """Lloyd iterations; ``project`` maps unsafe means onto S (TAKM)."""
    m = len(centroids)
    nearest = _assigner(points, m)
    it = 0
    for it in range(1, max_iter + 1):  # noqa: B007 - iteration count is reported
        labels, d2_own = nearest(centroids)
        counts = np.bincount(labels, minlength=m)
        sums = np.stack(
            [np.bincount(labels, weights=points[:, i], minlength=m) for i in range(2)], axis=1
        )
        new = centroids.copy()
        nonempty = counts > 0
        new[nonempty] = sums[nonempty] / counts[nonempty, None]
        if (~nonempty).any():  # re-seed empty clusters at the worst-served users
            worst = np.argsort(d2_own)[::-1]
            new[~nonempty] = points[worst[: (~nonempty).sum()]]
        if project is not None:
            new = project(new)
        moved = np.linalg.norm(new - centroids, axis=1).max()
        centroids = new
        if moved < tol_m:
            break
    labels, d2_own = nearest(centroids)
    sse = float(d2_own.sum())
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


def ckm(
    users: np.ndarray,
    m: int,
    seed: int = 0,
    restarts: int = 10,
    max_iter: int = 300,
    tol_m: float = 1e-3,
) -> Clustering:
    """Conventional k-means (SPEC 8) with k-means++ seeding and restarts."""
    rng = np.random.default_rng(seed)
    return _best_of(users, m, restarts, rng, lambda c: _lloyd(users, c, max_iter, tol_m))


def takm(scenario, m: int, seed: int = 0) -> Clustering:
    """Threat-aware k-means (Algorithm 1, SPEC 8) with the scenario's deploy settings."""
    cfg = scenario.deploy
    safe = scenario.safe_grid()
    tree = scenario.safe_grid_tree()

    def project(c: np.ndarray) -> np.ndarray:
        unsafe = ~scenario.outside_threats(c)
        if unsafe.any():
            c = c.copy()
            c[unsafe] = safe[tree.query(c[unsafe])[1]]
        return c

    rng = np.random.default_rng(seed)
    users = scenario.users
    return _best_of(
        users,
        m,
        cfg.restarts,
        rng,
        lambda c: _lloyd(users, project(c), cfg.max_iter, cfg.tol_m, project),
    )


# --------------------------------------------------------------------------- Algorithm 2


def clustering_rates_bps(scenario, clustering: Clustering) -> np.ndarray:
    """(K,) user rates with each UAV at its centroid, P_max, and N_m = cluster size."""
    p = scenario.params
    users = scenario.users
    horiz = np.linalg.norm(users - clustering.centroids[clustering.labels], axis=1)
    sizes = np.bincount(clustering.labels, minlength=len(clustering.centroids))[clustering.labels]
    return rate_bps(channel_gain(horiz, p), p.p_max_w / sizes, p.bandwidth_hz / sizes, p)


def max_users_per_uav(scenario) -> int:
    """The most users one UAV can give R_min at once, directly above all of them at P_max:
    the largest N with ``(B/N) log2(1 + g(0) P_max / (N sigma^2)) >= R_min`` (the rate
    falls with N). 0 when not even one user can be served."""
    p = scenario.params
    g0 = float(channel_gain(np.zeros(1), p)[0])

    def ok(n: int) -> bool:
        return bool(rate_bps(g0, p.p_max_w / n, p.bandwidth_hz / n, p) >= p.r_min_bps)

    if not ok(1):
        return 0
    hi = 1
    while hi < scenario.n_users and ok(min(2 * hi, scenario.n_users)):
        hi = min(2 * hi, scenario.n_users)
    if hi == scenario.n_users:
        return hi
    lo, hi = hi, min(2 * hi, scenario.n_users)  # ok(lo), not ok(hi)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo


def min_fleet(scenario, seed: int = 0, cap: int | None = None) -> tuple[int, Clustering]:
    """Algorithm 2: the first M in 1..cap whose TAKM clustering serves every user at R_min.

    Fleets below ``ceil(K / max_users_per_uav)`` cannot serve everyone (some cluster would
    hold more users than any UAV can serve), so the search starts there and a cap below
    it fails at once; the result is that of the plain search from M = 1. With the
    scenario's ``deploy.fleet_search: bisect`` M grows by 25 % (at least 1) from there
    until a fleet serves everyone, then bisects between the last failing and the first
    serving M: the same M as the linear search whenever coverage is monotone in M, and
    in any case a serving M whose M - 1 was tried and failed, in O(log M) clusterings
    instead of O(M) (city-sized scenarios). Progress (:mod:`uavbench.progress`) appears
    when the search runs longer than 2 s.
    """
    cap = scenario.max_uavs if cap is None else cap
    cap = min(cap, scenario.n_users)
    p = scenario.params
    per_uav = max_users_per_uav(scenario)
    first = -(-scenario.n_users // per_uav) if per_uav else cap + 1
    if first > cap:
        raise DeploymentError(
            f"no fleet of up to {cap} UAVs gives every user R_min = {p.r_min_bps:g} bit/s: "
            f"one UAV serves at most {per_uav} users at R_min even directly above them, so "
            f"the K = {scenario.n_users} users need at least {first}; raise uavs.max or "
            "lower r_min_bps"
        )
    tried: dict[int, tuple[Clustering, float]] = {}

    def serves(m: int) -> bool:
        if m not in tried:
            result = takm(scenario, m, seed=seed)
            tried[m] = (result, float(clustering_rates_bps(scenario, result).min()))
            bar.update()
        return tried[m][1] >= p.r_min_bps

    bisect = scenario.deploy.fleet_search == "bisect"
    bar = progress_bar(cap + 1 - first, "Algorithm 2: fleet size M", "M", delay_s=2.0)
    try:
        found = _bisect_fleet(serves, first, cap) if bisect else _linear_fleet(serves, first, cap)
    finally:
        bar.close()
    if found is not None:
        return found, tried[found][0]
    worst = tried[max(tried)][1]
    if bisect:  # it skips M on the way up: an untried M may still serve
        raise DeploymentError(
            f"no fleet among M = {', '.join(map(str, sorted(tried)))} (the bisect search's "
            f"tries up to {cap}) gives every user R_min = {p.r_min_bps:g} bit/s (worst user "
            f"at M={max(tried)}: {worst:.4g} bit/s); fleet_search: linear tries every M, or "
            "raise uavs.max or lower r_min_bps"
        )
    raise DeploymentError(
        f"no fleet of up to {cap} UAVs gives every user R_min = "
        f"{p.r_min_bps:g} bit/s (worst user at M={max(tried)}: {worst:.4g} bit/s); "
        "raise uavs.max or lower r_min_bps"
    )


def _linear_fleet(serves, first: int, cap: int) -> int | None:
    """The paper's search: the first serving M of first, first + 1, ..., cap."""
    return next((m for m in range(first, cap + 1) if serves(m)), None)


def _bisect_fleet(serves, first: int, cap: int) -> int | None:
    """Grow M by 25 % from ``first`` until it serves, then bisect down to a serving M
    whose M - 1 fails (or ``first``)."""
    low, m = first - 1, first  # low: the largest M known (or assumed) to fail
    while not serves(m):
        if m == cap:
            return None
        low, m = m, min(cap, max(m + 1, int(m * 1.25)))
    high = m
    while high - low > 1:
        mid = (low + high) // 2
        low, high = (low, mid) if serves(mid) else (mid, high)
    return high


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
        result = ckm(
            scenario.users,
            m,
            seed=seed,
            restarts=cfg.restarts,
            max_iter=cfg.max_iter,
            tol_m=cfg.tol_m,
        )
    order = match_launch(scenario.launch_m, result.centroids)
    centroids = result.centroids[order]
    relabel = np.empty(m, dtype=np.int64)
    relabel[order] = np.arange(m)
    assignment = relabel[result.labels]
    dist = np.linalg.norm(centroids[:, None, :] - scenario.threat_centers_m[None], axis=-1)
    for arr in (centroids, assignment):
        arr.setflags(write=False)
    return Deployment(
        n_uavs=m,
        centroids=centroids,
        assignment=assignment,
        start=centroids.copy(),
        launch=scenario.launch_m[np.arange(m) % len(scenario.launch_m)],
        cluster_sizes=np.bincount(assignment, minlength=m),
        threat_distance_m=dist,
        sse=result.sse,
        kmeans_iterations=result.iterations,
        clustering=clustering,
        fleet_rule=rule,
    )
