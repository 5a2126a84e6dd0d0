"""Gaussian HMMs in hmmlearn's idiom, computed by the C++ core (primctl._core).

    model = GaussianHMM(n_states=10).fit(X, lengths)
    model.score(X, lengths); model.decode(X); model.sample(200, random_state=1); model.generate()

Learned attributes end in `_`: startprob_ (K,), transmat_ (K, K), means_ (K, D), variances_ (K, D) (diagonal
covariances), log_likelihoods_ (per Baum-Welch iteration), converged_.
"""

from __future__ import annotations

import numpy as np

from primctl import _core

_TOPOLOGIES = {"left-to-right": _core.Topology.left_to_right, "ergodic": _core.Topology.ergodic}


def split_sequences(X, lengths=None) -> list[np.ndarray]:
    """hmmlearn's (X, lengths) convention: X stacks the sequences, lengths their frame counts."""
    X = np.ascontiguousarray(X, dtype=np.float64)
    if X.ndim != 2:
        raise ValueError(f"X must be a 2-D array (frames, dimension), got shape {X.shape}")
    if lengths is None:
        return [X]
    lengths = [int(n) for n in lengths]
    if any(n < 0 for n in lengths) or sum(lengths) != len(X):
        raise ValueError(f"lengths {lengths} must be >= 0 and sum to the {len(X)} frames of X")
    edges = np.cumsum([0] + lengths)
    return [X[a:b] for a, b in zip(edges[:-1], edges[1:])]


class GaussianHMM:
    def __init__(self, n_states: int = 10, topology: str = "left-to-right", n_iter: int = 30, tol: float = 1e-4,
                 variance_floor: float = 1e-4, smoothing: float = 2.0):
        if topology not in _TOPOLOGIES:
            raise ValueError(f"topology must be one of {sorted(_TOPOLOGIES)}, got {topology!r}")
        self.n_states, self.topology, self.n_iter, self.tol = n_states, topology, n_iter, tol
        self.variance_floor, self.smoothing = variance_floor, smoothing

    # -- the C++ objects behind it
    def _settings(self) -> _core.HmmTrainingSettings:
        settings = _core.HmmTrainingSettings()
        settings.states, settings.topology = self.n_states, _TOPOLOGIES[self.topology]
        settings.max_iterations, settings.tolerance, settings.variance_floor = self.n_iter, self.tol, self.variance_floor
        return settings

    @property
    def model_(self) -> _core.GaussianHmmModel:
        if not hasattr(self, "means_"):
            raise RuntimeError("this GaussianHMM is not fitted yet: call fit() or set_params_from()")
        return _core.GaussianHmmModel(self.startprob_, self.transmat_, self.means_, self.variances_)

    def _store(self, model: _core.GaussianHmmModel) -> None:
        self.startprob_ = np.array(model.start)
        self.transmat_ = np.array(model.transition)
        self.means_ = np.array(model.means)
        self.variances_ = np.array(model.variances)

    @classmethod
    def from_model(cls, model: _core.GaussianHmmModel, **kwargs) -> "GaussianHMM":
        hmm = cls(n_states=model.states, **kwargs)
        hmm._store(model)
        return hmm

    # -- hmmlearn's interface
    def fit(self, X, lengths=None, init: _core.GaussianHmmModel | None = None) -> "GaussianHMM":
        """Baum-Welch from `init`, or from the current parameters if fitted, or from the default start."""
        sequences = split_sequences(X, lengths)
        start = init if init is not None else (self.model_ if hasattr(self, "means_") else None)
        result = _core.hmm_fit(sequences, self._settings(), start)
        self._store(result.model)
        self.log_likelihoods_ = list(result.log_likelihoods)
        self.converged_ = result.converged
        self.n_iter_ = result.iterations
        return self

    def score(self, X, lengths=None) -> float:
        model = self.model_
        return float(sum(_core.hmm_log_likelihood(model, s) for s in split_sequences(X, lengths)))

    def decode(self, X, lengths=None) -> tuple[float, np.ndarray]:
        model = self.model_
        total, states = 0.0, []
        for s in split_sequences(X, lengths):
            logprob, path = _core.hmm_viterbi(model, s)
            total += logprob
            states.append(np.asarray(path))
        return total, np.concatenate(states) if states else np.zeros(0, dtype=np.int32)

    def predict(self, X, lengths=None) -> np.ndarray:
        return self.decode(X, lengths)[1]

    def sample(self, n_samples: int = 1, random_state: int = 0) -> tuple[np.ndarray, np.ndarray]:
        X, states = _core.hmm_sample(self.model_, int(n_samples), int(random_state))
        return np.asarray(X), np.asarray(states)

    def generate(self, smoothing: float | None = None, max_length: int = 100000) -> np.ndarray:
        settings = _core.GenerationSettings()
        settings.smoothing = self.smoothing if smoothing is None else float(smoothing)
        settings.max_length = int(max_length)
        return np.asarray(_core.hmm_generate(self.model_, settings))

    def distance(self, X_self, other: "GaussianHMM", X_other) -> float:
        """Symmetric per-frame log-likelihood distance (Kulic et al.), each model with its own data."""
        return float(_core.hmm_distance(self.model_, split_sequences(X_self), other.model_, split_sequences(X_other)))
