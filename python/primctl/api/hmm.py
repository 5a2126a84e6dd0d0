"""Gaussian HMMs in hmmlearn's idiom, computed by the C++ core (primctl._core):

    model = primctl.GaussianHMM(n_components=10).fit(X, lengths)
    model.score(X, lengths); model.predict(X); model.predict_proba(X); model.sample(200, random_state=1)

The parameters and attributes have hmmlearn's names: n_components, covariance_type ('diag', the only kind the
core has), min_covar, n_iter, tol, random_state; learned attributes end in `_`: startprob_ (K,), transmat_
(K, K), means_ (K, D), covars_ (K, D, D) as hmmlearn shows diagonal covariances (set it with (K, D) variances
or (K, D, D) diagonal matrices); log_likelihoods_ (per Baum-Welch iteration), converged_, n_iter_. What differs
from hmmlearn: the default topology is left-to-right (topology='ergodic' for hmmlearn's), tol is the gain of
the mean log-likelihood per frame (hmmlearn: of the total), fit() starts from the current parameters once fitted
(unless n_components or the data's dimension changed since; hmmlearn: init_params decides), and generate() and
distance() are the primitives' own (Kulic et al.). get_params() and set_params() follow scikit-learn, so that
sklearn.base.clone() copies the settings only.
"""

from __future__ import annotations

import inspect
import numbers

import numpy as np

from primctl import _core
from primctl.api import arguments

_TOPOLOGIES = {"left-to-right": _core.Topology.left_to_right, "ergodic": _core.Topology.ergodic}
_GENERATION = _core.setting_ranges()["generation"]  # smoothing, max_length
COVARIANCE_TYPES = ("diag",)  # the core's HMMs have diagonal covariances only
MAX_STATES = 10000
MAX_INT = 2 ** 31 - 1  # the core counts frames and iterations in int


def _seed(random_state) -> int:
    """The core's seed for a random_state: None (a fresh one), an integer in [0, 2^64 - 1], a numpy Generator or
    RandomState (which gives one)."""
    if random_state is None:
        random_state = np.random.default_rng()
    if isinstance(random_state, np.random.Generator):
        return int(random_state.integers(0, 2 ** 63))
    if isinstance(random_state, np.random.RandomState):
        return int(random_state.randint(0, 2 ** 31))
    if isinstance(random_state, bool) or not isinstance(random_state, numbers.Integral):
        raise TypeError(f"random_state must be None, an integer seed (0 to 2^64 - 1), a numpy Generator or "
                        f"RandomState, got {random_state!r}")
    return arguments.seed(random_state, "random_state")


class NotFittedError(ValueError, AttributeError):
    """A model used before it has parameters (scikit-learn's NotFittedError is a ValueError and AttributeError
    too)."""


def split_sequences(X, lengths=None) -> list[np.ndarray]:
    """hmmlearn's (X, lengths) convention: X stacks the sequences, lengths their frame counts (whole numbers, 150
    or 150.0, >= 0, summing to len(X)). A frame that is not finite is refused naming its row of X."""
    X = arguments.frames(X, "dimension", one_column=False)
    bad = np.flatnonzero(~np.isfinite(X).all(axis=1))
    if len(bad):
        raise ValueError(f"X[{bad[0]}] is not finite ({X[bad[0]].tolist()}): "
                         f"{len(bad)} frame{'s' if len(bad) > 1 else ''} of X "
                         f"{'are' if len(bad) > 1 else 'is'} not")
    if lengths is None:
        return [X]
    if isinstance(lengths, (str, bytes)) or not np.iterable(lengths):
        raise TypeError(f"lengths must be a sequence of frame counts, got {lengths!r}")
    given = [_plain(n) for n in lengths]
    if not all(isinstance(n, numbers.Real) and not isinstance(n, bool) for n in given):
        raise TypeError(f"lengths must be whole numbers of frames, got {given}")
    if not all(float(n).is_integer() for n in given):  # (150.5, a NaN, an infinity: never truncated)
        raise ValueError(f"lengths {given} must be whole numbers of frames")
    lengths = [int(n) for n in given]
    if any(n < 0 for n in lengths) or sum(lengths) != len(X):
        raise ValueError(f"lengths {lengths} must be >= 0 and sum to the {len(X)} frames of X")
    edges = np.cumsum([0] + lengths)
    return [X[a:b] for a, b in zip(edges[:-1], edges[1:])]


def _plain(value):
    """A numpy scalar as the Python value it holds (for messages)."""
    return value.item() if isinstance(value, np.generic) else value


class GaussianHMM:
    """A hidden Markov model with diagonal-Gaussian emissions, hmmlearn's GaussianHMM over the C++ core.

    n_components: states (1 to 10000); covariance_type: 'diag' only; min_covar: the variances' floor (> 0);
    topology: 'left-to-right' (the primitives', the default) or 'ergodic' (hmmlearn's); n_iter: most Baum-Welch
    iterations; tol: the gain of the mean log-likelihood per frame that ends them; random_state: sample()'s seed
    (None, an int, a numpy Generator or RandomState); smoothing: generate()'s low-pass width in frames. The
    module's docstring says what differs from hmmlearn."""

    def __init__(self, n_components: int = 10, covariance_type: str = "diag", min_covar: float = 1e-4,
                 topology: str = "left-to-right", n_iter: int = 30, tol: float = 1e-4, random_state=None,
                 smoothing: float = 2.0):
        self.n_components, self.covariance_type, self.min_covar = n_components, covariance_type, min_covar
        self.topology, self.n_iter, self.tol, self.random_state = topology, n_iter, tol, random_state
        self.smoothing = smoothing
        self._check_parameters()

    # -- scikit-learn's estimator interface
    @classmethod
    def _parameter_names(cls) -> list[str]:
        return [name for name in inspect.signature(cls.__init__).parameters if name != "self"]

    def get_params(self, deep: bool = True) -> dict:
        """The constructor's parameters by name (deep: no estimator is nested here)."""
        return {name: getattr(self, name) for name in self._parameter_names()}

    def set_params(self, **params) -> "GaussianHMM":
        """Changes parameters by name, checked as the constructor's (a refused one changes nothing); returns self."""
        valid = self._parameter_names()
        for name in params:
            if name not in valid:
                raise ValueError(f"invalid parameter {name!r} for GaussianHMM (valid: {', '.join(valid)})")
        before = self.get_params()
        for name, value in params.items():
            setattr(self, name, value)
        try:
            self._check_parameters()
        except (TypeError, ValueError):
            for name, value in before.items():  # a refused value changes nothing
                setattr(self, name, value)
            raise
        return self

    def __repr__(self) -> str:
        defaults = {name: p.default for name, p in inspect.signature(type(self).__init__).parameters.items()}
        changed = [f"{name}={value!r}" for name, value in self.get_params().items() if value != defaults[name]]
        return f"GaussianHMM({', '.join(changed)})"

    def _check_parameters(self) -> None:
        """The constructor's parameters, each checked by its name (the core's own checks name its fields)."""
        arguments.integer(self.n_components, "n_components", 1, MAX_STATES)
        arguments.integer(self.n_iter, "n_iter", 0, MAX_INT)
        if np.isnan(arguments.real(self.tol, "tol")):  # (any other: -inf runs every iteration, as hmmlearn's)
            raise ValueError("tol = nan is no gain a fit can fall below: it would run every iteration unasked")
        arguments.number(self.min_covar, "min_covar", positive=True)
        arguments.ranged(self.smoothing, "smoothing", _GENERATION["smoothing"])
        if not isinstance(self.random_state, (type(None), np.random.Generator, np.random.RandomState)):
            _seed(self.random_state)  # (an integer: checked; a generator is drawn from by sample() only)
        if self.covariance_type not in COVARIANCE_TYPES:
            raise ValueError(f"covariance_type={self.covariance_type!r} is not available: primctl's HMMs have "
                             f"diagonal covariances only (covariance_type='diag')")
        if self.topology not in _TOPOLOGIES:
            raise ValueError(f"topology must be one of {sorted(_TOPOLOGIES)}, got {self.topology!r}")

    # -- the C++ objects behind it
    def _settings(self) -> _core.HmmTrainingSettings:
        self._check_parameters()
        settings = _core.HmmTrainingSettings()
        settings.states, settings.topology = int(self.n_components), _TOPOLOGIES[self.topology]
        settings.max_iterations, settings.tolerance = int(self.n_iter), float(self.tol)
        settings.variance_floor = float(self.min_covar)
        return settings

    def _fitted(self) -> bool:
        return all(hasattr(self, name) for name in ("startprob_", "transmat_", "means_", "_covars_"))

    def to_core(self) -> _core.GaussianHmmModel:
        """The parameters as the core's model (validated there: shapes, probabilities, variances), of
        n_components states."""
        model = self._parameters()
        if model.states != self.n_components:
            raise ValueError(f"the parameters (startprob_, transmat_, means_, covars_) are of {model.states} states "
                             f"and n_components is {self.n_components}: fit(X) again for {self.n_components}, or "
                             f"set_params(n_components={model.states})")
        return model

    def _parameters(self) -> _core.GaussianHmmModel:
        if not self._fitted():
            missing = [name.lstrip("_") for name in ("startprob_", "transmat_", "means_", "_covars_")
                       if not hasattr(self, name)]
            raise NotFittedError(f"this GaussianHMM is not fitted yet: call fit(X, lengths) first, or set its "
                                 f"{', '.join(missing)}")
        return _core.GaussianHmmModel(self.startprob_, self.transmat_, self.means_, self._covars_)

    def _store(self, model: _core.GaussianHmmModel) -> None:
        self.startprob_ = np.array(model.start)
        self.transmat_ = np.array(model.transition)
        self.means_ = np.array(model.means)
        self._covars_ = np.array(model.variances)

    @classmethod
    def from_core(cls, model: _core.GaussianHmmModel, **params) -> "GaussianHMM":
        """A GaussianHMM holding the parameters of a core model (a primitive's, from the knowledge base)."""
        hmm = cls(n_components=model.states, **params)
        hmm._store(model)
        return hmm

    @property
    def covars_(self) -> np.ndarray:
        """(K, D, D): each state's diagonal covariance as a matrix, as hmmlearn shows them."""
        if not hasattr(self, "_covars_"):
            raise NotFittedError("this GaussianHMM is not fitted yet: it has no covars_")
        return np.stack([np.diag(v) for v in self._covars_]) if len(self._covars_) else np.zeros((0, 0, 0))

    @covars_.setter
    def covars_(self, value) -> None:
        value = np.asarray(value, dtype=np.float64)
        if value.ndim == 3:
            off_diagonal = value - np.stack([np.diag(np.diag(c)) for c in value])
            if np.any(off_diagonal != 0):
                raise ValueError("covars_: these are full covariance matrices; primctl's HMMs have diagonal "
                                 "covariances only (covariance_type='diag')")
            value = np.stack([np.diag(c) for c in value])
        if value.ndim != 2:
            raise ValueError(f"covars_ must be (n_components, n_features) variances or (n_components, n_features, "
                             f"n_features) diagonal matrices, got shape {value.shape}")
        self._covars_ = value

    @property
    def n_features(self) -> int:
        """The dimension of the frames (means_' columns; 0 before the means are known)."""
        return int(np.shape(self.means_)[1]) if hasattr(self, "means_") else 0

    # -- hmmlearn's interface
    def fit(self, X, lengths=None, init: _core.GaussianHmmModel | None = None) -> "GaussianHMM":
        """Baum-Welch from `init`, or from the current parameters if fitted (with n_components states, of X's
        dimension: after set_params(n_components=...), or on other data, from the default start), or from the
        default start."""
        sequences = split_sequences(X, lengths)
        settings = self._settings()
        start = init
        if start is None and self._fitted():
            current = self._parameters()
            if current.states == settings.states and current.dimension == sequences[0].shape[1]:
                start = current
        result = _core.hmm_fit(sequences, settings, start)
        self._store(result.model)
        self.log_likelihoods_ = list(result.log_likelihoods)
        self.converged_ = result.converged
        self.n_iter_ = result.iterations
        return self

    def score(self, X, lengths=None) -> float:
        """log P(X | model), summed over the sequences."""
        model = self.to_core()
        return float(sum(_core.hmm_log_likelihood(model, s) for s in split_sequences(X, lengths)))

    def score_samples(self, X, lengths=None) -> tuple[float, np.ndarray]:
        """(log P(X | model), (n_samples, n_components) state posteriors), by forward-backward."""
        model = self.to_core()
        total, posteriors = 0.0, []
        for s in split_sequences(X, lengths):
            logprob, gamma = _core.hmm_posteriors(model, s)
            if not np.isfinite(logprob):
                raise ValueError(f"a sequence of {len(s)} frames is impossible under this model (log P = -inf): "
                                 f"it has no state posteriors")
            total += logprob
            posteriors.append(np.asarray(gamma))
        return total, np.vstack(posteriors) if posteriors else np.zeros((0, model.states))

    def predict_proba(self, X, lengths=None) -> np.ndarray:
        """(n_samples, n_components): P(state k at frame t | the frame's sequence)."""
        return self.score_samples(X, lengths)[1]

    def decode(self, X, lengths=None, algorithm: str = "viterbi") -> tuple[float, np.ndarray]:
        """(log probability of the best state path, the path): Viterbi, the one decoder of the core; ValueError for
        a sequence impossible under the model (no path has a probability), as score_samples."""
        if algorithm != "viterbi":
            raise ValueError(f"algorithm={algorithm!r} is not available: the core decodes with 'viterbi' "
                             f"(predict_proba gives the posteriors)")
        model = self.to_core()
        total, states = 0.0, []
        for s in split_sequences(X, lengths):
            logprob, path = _core.hmm_viterbi(model, s)
            if not np.isfinite(logprob):
                raise ValueError(f"a sequence of {len(s)} frames is impossible under this model (log P = -inf): "
                                 f"it has no best state path")
            total += logprob
            states.append(np.asarray(path))
        return total, np.concatenate(states) if states else np.zeros(0, dtype=np.int32)

    def predict(self, X, lengths=None) -> np.ndarray:
        """The most likely state of each frame along the best path (decode()'s path), int32 (n_samples,)."""
        return self.decode(X, lengths)[1]

    def sample(self, n_samples: int = 1, random_state=None) -> tuple[np.ndarray, np.ndarray]:
        """(frames (n_samples, D), states (n_samples,)), drawn by the core from a seed: random_state, else the
        model's random_state, else a fresh one (an int seed, 0 to 2^64 - 1, repeats the draw; a numpy Generator
        or RandomState gives the seed)."""
        n_samples = arguments.integer(n_samples, "n_samples", 0, MAX_INT)
        seed = _seed(self.random_state if random_state is None else random_state)
        X, states = _core.hmm_sample(self.to_core(), n_samples, seed)
        return np.asarray(X), np.asarray(states)

    def generate(self, smoothing: float | None = None, max_length: int = 100000) -> np.ndarray:
        """The primitive's deterministic motion: state means held for their expected durations, low-pass
        filtered (smoothing frames; default the model's)."""
        settings = _core.GenerationSettings()
        settings.smoothing = arguments.ranged(self.smoothing if smoothing is None else smoothing, "smoothing",
                                              _GENERATION["smoothing"])
        settings.max_length = arguments.integer(max_length, "max_length", int(_GENERATION["max_length"].min),
                                                int(_GENERATION["max_length"].max))
        return np.asarray(_core.hmm_generate(self.to_core(), settings))

    def distance(self, X_self, other: "GaussianHMM", X_other) -> float:
        """Symmetric per-frame log-likelihood distance (Kulic et al.), each model with its own data."""
        return float(_core.hmm_distance(self.to_core(), split_sequences(X_self), other.to_core(),
                                        split_sequences(X_other)))
