"""Random forests with the similarity-aware diversity index (method C, paper 002 section 3.2, eq. 8)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fd_active_recog.classes.forest import (
    FORMAT_VERSION,
    BinnedFeatures,
    ForestFileError,
    ForestParams,
    RandomForest,
    best_split,
    bin_features,
    diversity_index,
    fit_bins,
    gini_weights,
    load_forest,
    similarity_weights,
    split_scores,
)
from fd_active_recog.errors import ConfigError, DatabaseError


def blobs(n: int, seed: int, C: int = 5, D: int = 20, spread: float = 1.0):
    means = np.random.default_rng(99).normal(0, 1.0, (C, D))
    rng = np.random.default_rng(seed)
    y = rng.integers(0, C, n)
    return (means[y] + rng.normal(0, spread, (n, D))).astype(np.float32), y


@pytest.fixture(scope="module")
def data():
    return blobs(1500, 1), blobs(1500, 2)


@pytest.fixture(scope="module")
def forest(data):
    (X, y), _ = data
    return RandomForest.fit(X, y, ForestParams(n_trees=20, max_depth=12, seed=7), workers=2)


def gini(y: np.ndarray, C: int) -> float:
    p = np.bincount(y, minlength=C) / len(y)
    return 1.0 - (p ** 2).sum()


def brute_force_gini(X: np.ndarray, y: np.ndarray, C: int) -> dict[tuple[int, int], float]:
    """n_l Gini(l) + n_r Gini(r) of every split "x < midpoint of consecutive distinct values" (feature, k)."""
    out = {}
    for j in range(X.shape[1]):
        u = np.unique(X[:, j])
        for k in range(len(u) - 1):
            left = X[:, j] < (u[k] + u[k + 1]) / 2
            out[j, k] = left.sum() * gini(y[left], C) + (~left).sum() * gini(y[~left], C)
    return out


def test_accuracy_on_blobs_beats_a_stump(data, forest):
    (X, y), (Xt, yt) = data
    acc = (forest.predict(Xt) == yt).mean()
    stump = RandomForest.fit(X, y, ForestParams(n_trees=1, max_depth=1, max_features=1.0, bootstrap=False), workers=1)
    acc_stump = (stump.predict(Xt) == yt).mean()
    assert acc >= 0.9, acc
    assert acc_stump < 0.5 < acc
    assert stump.depth == 1 and len(stump.feature) == 3


def test_predict_proba_rows_are_distributions(data, forest):
    _, (Xt, _) = data
    p = forest.predict_proba(Xt)
    assert p.shape == (len(Xt), 5)
    assert (p >= 0).all()
    np.testing.assert_allclose(p.sum(axis=1), 1.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(forest.predict_proba(Xt, chunk_rows=37), p, rtol=0, atol=0)


def test_gini_special_case_equals_brute_force_on_a_hand_built_node():
    rng = np.random.default_rng(3)
    X = rng.integers(0, 7, (14, 4)).astype(np.float64)
    y = np.array([0, 0, 0, 1, 1, 1, 1, 2, 2, 2, 0, 1, 2, 2])
    C = 3
    brute = brute_force_gini(X, y, C)
    best = min(brute, key=brute.get)
    assert sorted(brute.values())[1] > brute[best] + 1e-9  # a unique best split
    edges = fit_bins(X, 256)
    codes = bin_features(X, edges)
    scores = split_scores(codes, y, gini_weights(C), 256)
    for (j, k), v in brute.items():
        assert scores[j, k] == pytest.approx(v, abs=1e-12)
        assert edges[j, k] == (np.unique(X[:, j])[k] + np.unique(X[:, j])[k + 1]) / 2
    assert np.isinf(np.delete(scores, [k for k in range(255) if (0, k) in brute], axis=1)[0]).all()
    for method in ("dense", "sparse", "compiled"):
        j, b, s = best_split(codes, y, gini_weights(C), 256, method=method)
        assert (j, b) == best and s == pytest.approx(brute[best], abs=1e-12)
    # the forest's root makes the same choice (all features, no bootstrap)
    root = RandomForest.fit(X, y, ForestParams(n_trees=1, max_depth=1, max_features=1.0, bootstrap=False), workers=1)
    j, k = best
    u = np.unique(X[:, j])
    assert root.feature[0] == j and root.threshold[0] == (u[k] + u[k + 1]) / 2


def test_similarity_aware_index_separates_dissimilar_classes_where_gini_ties():
    # classes 0~1 and 2~3 look alike; feature 0 splits {0,2}|{1,3}, feature 1 splits {0,1}|{2,3}
    y = np.repeat([0, 1, 2, 3], 5)
    X = np.stack([np.isin(y, [1, 3]), np.isin(y, [2, 3])], axis=1).astype(np.float64)
    D = np.array([[0, 0.1, 3, 3], [0.1, 0, 3, 3], [3, 3, 0, 0.1], [3, 3, 0.1, 0]])
    Pi = similarity_weights(D, sigma=1.0)
    codes = bin_features(X, fit_bins(X, 16))
    g = split_scores(codes, y, gini_weights(4), 16)
    assert g[0, 0] == pytest.approx(g[1, 0], abs=1e-12)  # Gini ties ...
    assert best_split(codes, y, gini_weights(4), 16)[0] == 0  # ... and its tie-break takes the first feature
    s = split_scores(codes, y, Pi, 16)
    assert s[1, 0] < s[0, 0] - 1.0  # the similarity-aware index prefers the dissimilar split by far
    for method in ("dense", "sparse", "compiled"):
        assert best_split(codes, y, Pi, 16, method=method)[:2] == (1, 0)
    root = RandomForest.fit(X, y, ForestParams(n_trees=1, max_depth=1, max_features=1.0, bootstrap=False),
                            class_distances=D, sigma=1.0, workers=1)
    assert root.feature[0] == 1
    # after that split each child holds two look-alike classes: C(n) is small, and it reaches 0 for D = 0
    p = np.array([0.5, 0.5, 0, 0])
    assert diversity_index(p, Pi) == pytest.approx(0.5 * (1 - np.exp(-0.01)))
    assert diversity_index(p, similarity_weights(np.where(D > 1, 3.0, 0.0), 1.0)) == 0
    # with identical look-alikes (distance 0) those children are pure: the tree stops there
    tree = RandomForest.fit(X, y, ForestParams(n_trees=1, max_depth=5, max_features=1.0, bootstrap=False),
                            class_distances=np.where(D > 1, 3.0, 0.0), sigma=1.0, workers=1)
    assert tree.depth == 1 and tree.feature[0] == 1


def test_weights_and_index():
    Pi = similarity_weights(np.array([[0, 1], [1, 0]]), 2.0)
    np.testing.assert_allclose(Pi, [[0, 1 - np.exp(-0.25)], [1 - np.exp(-0.25), 0]])
    p = np.array([[0.2, 0.3, 0.5], [1, 0, 0]])
    np.testing.assert_allclose(diversity_index(p, gini_weights(3)), 1 - (p ** 2).sum(axis=1))
    with pytest.raises(ConfigError):
        similarity_weights(np.ones((2, 3)), 1.0)
    with pytest.raises(ConfigError):
        similarity_weights(np.eye(2), 0.0)
    with pytest.raises(ConfigError):
        RandomForest.fit(np.zeros((4, 2)), np.zeros(4, int), Pi=np.array([[0, 1], [0.5, 0]]))


def test_dense_sparse_and_compiled_search_agree(rng):
    for trial in range(6):
        m, f, C, B = [(30, 5, 3, 16), (400, 8, 6, 64), (2000, 3, 10, 256)][trial % 3]
        X = rng.normal(size=(m, f))
        y = rng.integers(0, C, m)
        codes = bin_features(X, fit_bins(X, B))
        D = np.abs(rng.normal(size=(C, C)))
        Pi = gini_weights(C) if trial < 3 else similarity_weights(D + D.T, 1.0)
        leaf = 1 + trial
        scores = split_scores(codes, y, Pi, B, min_samples_leaf=leaf)
        a = best_split(codes, y, Pi, B, leaf, method="dense")
        b = best_split(codes, y, Pi, B, leaf, method="sparse")
        c = best_split(codes, y, Pi, B, leaf, method="compiled")
        assert a[:2] == b[:2] == c[:2] == np.unravel_index(np.argmin(scores), scores.shape)
        assert a[2] == pytest.approx(b[2], rel=1e-12) and a[2] == pytest.approx(scores.min(), rel=1e-12)
        assert c[2] == pytest.approx(a[2], rel=1e-9)  # summed sample by sample: a few ulps apart


def test_min_samples_leaf_and_depth_are_respected(data):
    (X, y), _ = data
    f = RandomForest.fit(X, y, ForestParams(n_trees=3, max_depth=6, min_samples_leaf=20, seed=1), workers=1)
    assert f.depth <= 6
    assert f.leaf_counts.sum(axis=1).min() >= 20
    assert (f.leaf_counts.sum() == 3 * len(X))  # every bootstrap sample lands in exactly one leaf per tree


def test_deterministic_for_a_seed_and_any_worker_count(data):
    (X, y), (Xt, _) = data
    params = ForestParams(n_trees=4, max_depth=8, seed=11)
    a = RandomForest.fit(X, y, params, workers=1)
    b = RandomForest.fit(X, y, params, workers=2)
    for name in ("feature", "threshold", "left", "right", "leaf", "leaf_counts", "roots"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    np.testing.assert_array_equal(a.predict_proba(Xt), b.predict_proba(Xt))
    c = RandomForest.fit(X, y, ForestParams(n_trees=4, max_depth=8, seed=12), workers=1)
    assert not np.array_equal(a.predict_proba(Xt), c.predict_proba(Xt))


def test_progress_callback(data):
    (X, y), _ = data
    seen = []
    RandomForest.fit(X[:300], y[:300], ForestParams(n_trees=3, max_depth=3), workers=2,
                     progress=lambda done, total: seen.append((done, total)))
    assert seen == [(1, 3), (2, 3), (3, 3)]


def test_save_load_round_trip(tmp_path, data, forest):
    _, (Xt, _) = data
    path = tmp_path / "forest.npz"
    forest.save(path)
    back = load_forest(path)
    for name in ("feature", "threshold", "left", "right", "leaf", "leaf_counts", "roots", "Pi"):
        np.testing.assert_array_equal(getattr(back, name), getattr(forest, name))
    assert back.params == forest.params and back.n_features == 20
    np.testing.assert_array_equal(back.predict_proba(Xt), forest.predict_proba(Xt))
    assert not list(tmp_path.glob(".*.tmp"))


def test_refuses_other_versions_and_foreign_files(tmp_path, forest):
    path = tmp_path / "forest.npz"
    forest.save(path)
    with np.load(path) as npz:
        arrays = dict(npz)
    manifest = json.loads(arrays["manifest"].tobytes().decode())
    manifest["format_version"] = FORMAT_VERSION + 1
    arrays["manifest"] = np.frombuffer(json.dumps(manifest).encode(), dtype=np.uint8)
    other = tmp_path / "other.npz"
    np.savez(other, **arrays)
    with pytest.raises(ConfigError, match=f"version {FORMAT_VERSION + 1}.*reads version {FORMAT_VERSION}"):
        load_forest(other)
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, a=np.zeros(3))
    with pytest.raises(ForestFileError, match="not an fd_active_recog forest"):
        RandomForest.load(foreign)
    text = tmp_path / "text.npz"
    text.write_text("hello")
    with pytest.raises(DatabaseError, match="corrupt or not a forest"):
        load_forest(text)
    with pytest.raises(ForestFileError, match="not found"):
        load_forest(tmp_path / "missing.npz")
    arrays["manifest"] = np.frombuffer(json.dumps({**manifest, "format_version": FORMAT_VERSION}).encode(), np.uint8)
    arrays["left"] = arrays["left"] + 10 ** 6
    broken = tmp_path / "broken.npz"
    np.savez(broken, **arrays)
    with pytest.raises(ForestFileError, match="inconsistent"):
        load_forest(broken)


def test_bad_parameters_are_config_errors():
    for bad in ({"max_depth": 31}, {"n_trees": 0}, {"min_samples_leaf": 0}, {"max_features": "all"},
                {"max_features": 1.5}, {"n_bins": 300}, {"max_samples": 0.0}):
        with pytest.raises(ConfigError):
            ForestParams(**bad)
    assert ForestParams().features_per_node(200) == 14
    assert ForestParams(max_features=0.5).features_per_node(20) == 10


@settings(max_examples=30, deadline=None)
@given(st.integers(1, 400), st.integers(1, 12), st.integers(2, 256), st.integers(0, 2**31 - 1))
def test_compiled_binning_is_searchsorted(n, D, n_bins, seed):
    """bin_features (compiled) counts the finite edges <= x, as searchsorted(side="right") does,
    for repeated values, values on an edge and features with fewer distinct values than bins."""
    rng = np.random.default_rng(seed)
    X = np.round(rng.normal(size=(n, D)) * rng.choice([1, 3, 100], size=D), 1).astype(np.float32)
    edges = fit_bins(X, n_bins)
    X[: n // 2, 0] = edges[0, 0] if np.isfinite(edges[0, 0]) else X[0, 0]  # values exactly on an edge
    codes = bin_features(X, edges)
    for d in range(D):
        e = edges[d][np.isfinite(edges[d])]
        np.testing.assert_array_equal(codes[:, d], np.searchsorted(e, X[:, d].astype(np.float64), side="right"))


def test_forests_on_shared_bins_are_the_forests_on_the_features(data):
    (X, y), _ = data
    binned = BinnedFeatures.of(X)
    params = ForestParams(n_trees=3, max_depth=6, seed=2)
    a = RandomForest.fit(X, y, params, workers=1)
    b = RandomForest.fit(binned, y, params, workers=1)
    assert np.array_equal(a.feature, b.feature) and np.array_equal(a.threshold, b.threshold, equal_nan=True)
    head = RandomForest.fit(binned.head(len(y) // 2), y[: len(y) // 2], params, workers=1)
    assert head.info["n_samples"] == len(y) // 2
    with pytest.raises(ValueError, match="bins"):
        RandomForest.fit(binned, y, ForestParams(n_trees=1, n_bins=16), workers=1)
