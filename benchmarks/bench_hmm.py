"""HMM training speed: primctl's C++ Baum-Welch against hmmlearn on the same data, in the same run.

    .venv/bin/python benchmarks/bench_hmm.py [--repeats 5]

Then the state posteriors (score_samples / predict_proba, forward-backward) of the fitted model, both from the
same parameters: the largest difference printed must be ~1e-10, the ratio compares equal work.

Data: real segments of the bundled CMU recordings (the segmenter's input features: joint angles in radians at
30 Hz, without the channels that do not move in this recording), cut into 2 s pieces; 10-state left-to-right
models as the primitive tree trains them. Both fit from the same initial model, same iteration budget, both
maximum likelihood (hmmlearn's priors off, a negligible variance floor), so both compute the same EM steps:
the log-likelihoods printed must agree, and the ratio compares equal work.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from hmmlearn import hmm as hmmlearn_hmm

from primctl import GaussianHMM, _core, data
from primctl.config import Config
from primctl.mocap import read_amc
from primctl.pipeline.segmentation import processed_rate, segmenter_settings


def pieces(seconds: float = 2.0, count: int = 6) -> list[np.ndarray]:
    motion = read_amc(data.recording("86_01"))
    settings = segmenter_settings(motion, Config())
    processed, _ = _core.preprocess(np.ascontiguousarray(motion.frames), settings)
    processed = processed[:, processed.std(axis=0) > 1e-3]
    length = int(seconds * processed_rate(motion.frame_rate, settings))
    return [processed[i * length:(i + 1) * length] for i in range(count)]


def main() -> None:
    parser = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()))
    parser.add_argument("--repeats", type=int, default=5, help="best of this many runs of each fit")
    parser.add_argument("--iterations", type=int, default=20, help="Baum-Welch iterations per fit")
    args = parser.parse_args()
    sequences = pieces()
    X = np.vstack(sequences)
    lengths = [len(s) for s in sequences]
    K = 10
    floor = 1e-12
    ours = GaussianHMM(n_components=K, n_iter=args.iterations, tol=-np.inf, min_covar=floor)
    start = _core.hmm_initial_model(sequences, ours._settings())

    def run_ours():
        return GaussianHMM(n_components=K, n_iter=args.iterations, tol=-np.inf, min_covar=floor).fit(
            X, lengths, init=start)

    def run_reference():
        ref = hmmlearn_hmm.GaussianHMM(n_components=K, covariance_type="diag", init_params="", params="stmc",
                                       n_iter=args.iterations, tol=-np.inf, min_covar=floor, covars_prior=0.0,
                                       covars_weight=1.0, implementation="log")
        ref.startprob_, ref.transmat_, ref.means_ = start.start, start.transition, start.means
        ref.covars_ = start.variances
        return ref.fit(X, lengths)

    timings = {}
    for name, run in (("primctl", run_ours), ("hmmlearn", run_reference)):
        best = float("inf")
        for _ in range(args.repeats):
            began = time.perf_counter()
            model = run()
            best = min(best, time.perf_counter() - began)
        timings[name] = (best, model.score(X, lengths))
    print(f"fit: {len(sequences)} sequences, {len(X)} frames x {X.shape[1]} dims, {K} left-to-right states, "
          f"{args.iterations} iterations (best of {args.repeats}); primctl's products on "
          f"{_core.hmm_kernel_instruction_set()}")
    # The arithmetic of one EM iteration over all states: log emissions and statistics, each K x 2D per frame.
    mflop = 2 * 2 * K * 2 * X.shape[1] * len(X) / 1e6
    for name, (seconds, score) in timings.items():
        print(f"  {name:<9} {seconds * 1e3:8.1f} ms   log-likelihood {score:12.1f}   "
              f"{seconds / max(args.iterations, 1) * 1e6:6.0f} us per iteration ({mflop:.1f} Mflop dense)")
    ratio = timings["hmmlearn"][0] / timings["primctl"][0]
    equal_or_better = timings["primctl"][1] >= timings["hmmlearn"][1] - 1e-9 * abs(timings["hmmlearn"][1])
    print(f"ratio hmmlearn/primctl: {ratio:.1f}x  (primctl log-likelihood {'>=' if equal_or_better else '<'} "
          f"hmmlearn's; goal >= 20x, issue 16)")
    posteriors(run_ours(), X, lengths, args.repeats)


def posteriors(model: GaussianHMM, X, lengths, repeats: int) -> None:
    ref = hmmlearn_hmm.GaussianHMM(n_components=model.n_components, covariance_type="diag", init_params="",
                                   implementation="scaling")
    ref.startprob_, ref.transmat_, ref.means_ = model.startprob_, model.transmat_, model.means_
    ref.covars_ = np.array([np.diag(c) for c in model.covars_])
    results = {}
    for name, run in (("primctl", model.score_samples), ("hmmlearn", ref.score_samples)):
        best = float("inf")
        for _ in range(repeats):
            began = time.perf_counter()
            results[name] = run(X, lengths)
            best = min(best, time.perf_counter() - began)
        results[name] = (best, *results[name])
    difference = float(np.abs(results["primctl"][2] - results["hmmlearn"][2]).max())
    print(f"score_samples (posteriors by forward-backward), best of {repeats}: primctl "
          f"{results['primctl'][0] * 1e3:.2f} ms, hmmlearn {results['hmmlearn'][0] * 1e3:.2f} ms, ratio "
          f"{results['hmmlearn'][0] / results['primctl'][0]:.1f}x; largest posterior difference {difference:.1e}, "
          f"log-likelihoods {results['primctl'][1]:.3f} / {results['hmmlearn'][1]:.3f}")


if __name__ == "__main__":
    main()
