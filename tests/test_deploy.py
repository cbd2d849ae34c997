"""Deployment (SPEC 8) and the paper's calibration facts (paper-reference.md)."""

from __future__ import annotations

import numpy as np
import pytest

import uavbench as ub
from uavbench.deploy import ckm, clustering_rates_bps, match_launch, min_fleet, takm


def test_algorithm2_gives_four_uavs_on_paper(paper):
    m, clustering = min_fleet(paper)
    assert m == 4
    rates = clustering_rates_bps(paper, clustering)
    assert (rates >= paper.params.r_min_bps).all()
    three = clustering_rates_bps(paper, takm(paper, 3))
    assert (three < paper.params.r_min_bps).any(), "M = 3 must fail R_min (else Alg. 2 stops early)"


def test_takm_cluster_sizes_near_paper(paper):
    dep = ub.deploy(paper)
    sizes = sorted(dep.cluster_sizes.tolist())
    paper_sizes = sorted([65, 198, 55, 82])
    assert sum(sizes) == 400
    for ours, theirs in zip(sizes, paper_sizes, strict=True):
        assert abs(ours - theirs) <= 5, (sizes, paper_sizes)


def test_ckm_cluster_inside_threat_1_takm_safe(paper):
    ckm = ub.deploy(paper, clustering="ckm")
    takm_dep = ub.deploy(paper)
    ckm_margin = ckm.threat_margin_m(paper)
    assert (ckm_margin[:, 0] < -paper.params.d_safe_m).sum() == 1, ckm_margin
    inside = int(np.argmin(ckm_margin[:, 0]))
    # the paper's CKM cluster 3 centroid is near (909, 1145), 363 m from threat 1
    assert np.linalg.norm(ckm.centroids[inside] - [909.04, 1145.0]) < 100
    assert (takm_dep.threat_margin_m(paper) >= -1e-9).all()
    # TAKM's cluster 3 sits on the buffered edge of threat 1 (paper: 510 m)
    assert takm_dep.threat_distance_m[:, 0].min() == pytest.approx(510.0, abs=10.0)


def test_ckm_and_takm_agree_away_from_threats(paper):
    a, b = ub.deploy(paper), ub.deploy(paper, clustering="ckm")
    dist = np.linalg.norm(a.centroids[:, None] - b.centroids[None], axis=-1).min(axis=1)
    assert (np.sort(dist)[:3] < 1.0).all(), dist


def test_deploy_is_deterministic_and_seeded(paper):
    """One seed, one deployment; the seed drives k-means++, so on a layout where restarts
    end in different local optima another seed gives another clustering."""
    a, b = ub.deploy(paper, seed=3), ub.deploy(paper, seed=3)
    np.testing.assert_array_equal(a.centroids, b.centroids)
    np.testing.assert_array_equal(a.start, a.centroids)  # the fleet starts at the centroids
    rng = np.random.default_rng(0)
    users = rng.uniform(0, 1000, (300, 2))  # no structure: many local optima
    one = [ckm(users, 9, seed=s, restarts=1).centroids for s in (0, 0, 1)]
    np.testing.assert_array_equal(one[0], one[1])
    assert not np.array_equal(one[0], one[2])


def test_fixed_fleet_and_errors(paper, tiny):
    assert ub.deploy(paper, n_uavs=6).n_uavs == 6
    with pytest.raises(ub.DeploymentError, match="exceeds the K = 40 users"):
        ub.deploy(tiny, n_uavs=41)
    with pytest.raises(ub.DeploymentError, match="clustering must be"):
        ub.deploy(tiny, clustering="dbscan")
    with pytest.raises(ub.DeploymentError, match="positive integer"):
        ub.deploy(tiny, n_uavs=0)


def test_impossible_rate_target_is_a_clear_error():
    """A target above what a user alone under a UAV can get is refused when the scenario
    loads; one that only the fleet cap makes impossible, by Algorithm 2."""
    with pytest.raises(ub.ScenarioError, match="impossible rate target: no user can get"):
        ub.load_scenario("paper", overrides={"system": {"r_min_bps": 1e9}})
    sc = ub.load_scenario("paper", overrides={"system": {"r_min_bps": 1.5e8}, "uavs": {"max": 3}})
    with pytest.raises(ub.DeploymentError, match="no fleet of up to 3 UAVs"):
        ub.deploy(sc)
    sc = ub.load_scenario(
        "paper",
        overrides={"uavs": {"max": 3}, "deploy": {"fleet_search": "bisect"}},  # paper needs 4
    )
    with pytest.raises(ub.DeploymentError, match=r"no fleet among M = [0-9, ]*3 \(the bisect"):
        ub.deploy(sc)


def test_bisect_names_what_it_tried_because_it_skips_fleet_sizes():
    """Growing by 25 %, the search skips M = 9 of 1..10: when only that M serves, it
    fails, and its error (above) names the sizes it tried instead of claiming none serves."""
    from uavbench.deploy import _bisect_fleet, _linear_fleet

    assert _linear_fleet(lambda m: m == 9, 1, 10) == 9
    assert _bisect_fleet(lambda m: m == 9, 1, 10) is None
    assert _bisect_fleet(lambda m: m >= 7, 1, 10) == 7  # monotone: the same M as linear


def test_paper_uav_order_is_pinned(paper):
    """With one launch point every Hungarian assignment costs the same, so the UAV order is
    scipy's tie-break; PSO and the learners index UAVs, so a scipy that breaks ties another
    way would change their numbers. This pins the order the published runs used."""
    dep = ub.deploy(paper)
    np.testing.assert_allclose(
        dep.start,
        [[659.4486, 3162.5912], [1060.0, 1150.0], [3195.3324, 627.388], [3205.048, 3033.8074]],
        atol=1e-3,
    )


def test_takm_centroids_are_safe_means_or_projected_onto_the_grid(paper):
    """Algorithm 1's fixed point: each centroid is its cluster's mean when that is safe,
    else the nearest point of the safe grid S; on `paper` one centroid is projected."""
    result = takm(paper, 4)
    grid = paper.safe_grid()
    dist = np.linalg.norm(paper.threat_centers_m[None] - result.centroids[:, None], axis=-1)
    assert (dist >= paper.threat_radii_m + paper.params.d_safe_m).all()
    projected = 0
    for m, c in enumerate(result.centroids):
        mean = paper.users[result.labels == m].mean(axis=0)
        if not np.array_equal(c, mean):
            assert not paper.outside_threats(mean[None])[0], "a safe mean was moved"
            assert np.linalg.norm(grid - c, axis=1).min() == 0.0  # a point of S
            nearest = grid[np.linalg.norm(grid - mean, axis=1).argmin()]
            np.testing.assert_array_equal(c, nearest)
            projected += 1
    assert projected == 1


def test_hungarian_matching_minimises_distance():
    launch = np.array([[0.0, 0.0], [1000.0, 0.0], [0.0, 1000.0]])
    centroids = np.array([[0.0, 900.0], [10.0, 10.0], [900.0, 0.0]])
    assert match_launch(launch, centroids).tolist() == [1, 2, 0]


def test_deployment_orders_uavs_by_matching(tiny):
    dep = ub.deploy(tiny)
    # tiny launches UAV 0 at (0, 0) and UAV 1 at (1000, 1000)
    assert dep.centroids[0].sum() < dep.centroids[1].sum()
    assert np.bincount(dep.assignment).tolist() == dep.cluster_sizes.tolist()


def test_fast_kmeans_pieces_equal_the_naive_ones():
    """The in-place distances and the incremental k-means++ give exactly the numbers of the
    plain formulas (deployments stay bit-for-bit)."""
    from uavbench.deploy import _kmeans_pp, _sq_dists

    rng = np.random.default_rng(0)
    points = rng.uniform(0, 4000, (500, 2))
    cents = rng.uniform(0, 4000, (7, 2))
    diff = points[:, None, :] - cents[None]
    np.testing.assert_array_equal(_sq_dists(points, cents), (diff * diff).sum(-1))

    def naive_pp(points, m, rng):
        seeds = [points[rng.integers(len(points))]]
        for _ in range(1, m):
            d2 = _sq_dists(points, np.array(seeds)).min(axis=1)
            seeds.append(points[rng.choice(len(points), p=d2 / d2.sum())])
        return np.array(seeds)

    np.testing.assert_array_equal(
        _kmeans_pp(points, 6, np.random.default_rng(3)),
        naive_pp(points, 6, np.random.default_rng(3)),
    )
