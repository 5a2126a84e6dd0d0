"""The HMM against hmmlearn: same parameters give the same log-likelihood and Viterbi path; fitting the same
data from the same start is at least as good."""

import numpy as np
import pytest

hmmlearn = pytest.importorskip("hmmlearn.hmm")

from primctl import _core
from primctl import GaussianHMM


def random_model(rng, K=4, D=3, left_to_right=False):
    if left_to_right:
        A = np.zeros((K, K))
        for k in range(K - 1):
            A[k, k] = rng.uniform(0.7, 0.95)
            A[k, k + 1] = 1 - A[k, k]
        A[-1, -1] = 1.0
        start = np.eye(K)[0]
    else:
        A = rng.dirichlet(np.ones(K) * 2, size=K)
        start = rng.dirichlet(np.ones(K))
    model = GaussianHMM(n_components=K, topology="left-to-right" if left_to_right else "ergodic")
    model._store(_core.GaussianHmmModel(start, A, rng.normal(0, 2, (K, D)), rng.uniform(0.2, 1.5, (K, D))))
    return model


def reference(model, **kwargs):
    ref = hmmlearn.GaussianHMM(n_components=model.n_components, covariance_type="diag", init_params="", **kwargs)
    ref.startprob_, ref.transmat_, ref.means_ = model.startprob_, model.transmat_, model.means_
    ref.covars_ = np.array([np.diag(c) for c in model.covars_])  # hmmlearn sets diagonal covariances as (K, D)
    return ref


@pytest.mark.parametrize("seed, left_to_right", [(1, False), (2, False), (3, True), (4, True)])
def test_same_parameters_same_likelihood_and_path(seed, left_to_right):
    rng = np.random.default_rng(seed)
    model = random_model(rng, left_to_right=left_to_right)
    X, _ = model.sample(600, random_state=seed)
    lengths = [250, 350]
    ref = reference(model)
    assert model.score(X, lengths) == pytest.approx(ref.score(X, lengths), rel=1e-10)
    logprob, states = model.decode(X, lengths)
    ref_logprob, ref_states = ref.decode(X, lengths, algorithm="viterbi")
    assert logprob == pytest.approx(ref_logprob, rel=1e-10)
    np.testing.assert_array_equal(states, ref_states)


@pytest.mark.parametrize("seed, left_to_right", [(5, False), (6, True)])
def test_fit_is_no_worse_than_hmmlearn_from_the_same_start(seed, left_to_right):
    rng = np.random.default_rng(seed)
    truth = random_model(rng, K=4, D=3, left_to_right=left_to_right)
    X, _ = truth.sample(1500, random_state=seed)
    start = random_model(np.random.default_rng(seed + 100), K=4, D=3, left_to_right=left_to_right)
    ours = GaussianHMM(n_components=4, topology=start.topology, n_iter=40, tol=1e-6, min_covar=1e-3)
    ours.fit(X, init=start.to_core())
    ref = reference(start, n_iter=40, tol=1e-6, min_covar=1e-3, params="stmc")
    ref.fit(X)
    assert ours.score(X) >= ref.score(X) - 1e-3 * abs(ref.score(X))
    assert all(b >= a - 1e-6 for a, b in zip(ours.log_likelihoods_, ours.log_likelihoods_[1:]))


def test_fit_on_several_sequences_and_generate():
    rng = np.random.default_rng(9)
    t = np.linspace(0, 1, 80)[:, None]
    sequences = [np.hstack([np.sin(np.pi * t) + rng.normal(0, 0.02, t.shape), t]) for _ in range(5)]
    model = GaussianHMM(n_components=6).fit(np.vstack(sequences), [len(s) for s in sequences])
    generated = model.generate()
    assert 40 <= len(generated) <= 160
    # the generated motion rises and falls like the data
    assert generated[:, 0].max() > 0.8 and generated[0, 0] < 0.4 and generated[-1, 0] < 0.4
    assert np.all(np.diff(generated[:, 1]) >= -1e-9)


def test_bad_lengths_are_refused_with_the_numbers():
    with pytest.raises(ValueError, match=r"lengths \[3, 3\] must be >= 0 and sum to the 7 frames"):
        GaussianHMM().fit(np.zeros((7, 2)), [3, 3])


def test_lengths_that_are_not_whole_numbers_are_refused_not_truncated():
    # [100.2, 99.8, 1.5] was read as [100, 99, 1]: it summed to the 200 frames, and X was split into sequences of
    # lengths nobody gave; [100.5, 99.5] was refused as "lengths [100, 99]", numbers not given either.
    X = np.random.default_rng(0).normal(size=(200, 2))
    for lengths in ([100.2, 99.8, 1.5], [100.5, 99.5], [100.0, float("nan")]):
        with pytest.raises(ValueError, match=r"lengths \[100\.(0|2|5), .*whole numbers"):
            GaussianHMM(n_components=2).fit(X, lengths)
    assert GaussianHMM(n_components=2, random_state=0).fit(X, np.array([120, 80])).n_features == 2
