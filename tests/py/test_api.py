"""The public Python API (primctl.Segmenter, learn, KnowledgeBase, GaussianHMM; docs/api.md): docs/api.md's
example runs as written, each name gives what the command line gives for the same input, and GaussianHMM has
hmmlearn's names and scikit-learn's get_params / set_params semantics."""

import json
import re

import numpy as np
import pytest

import primctl
from conftest import REPO, run_primctl
from primctl import _core, data
from primctl.config import load_config
from primctl.mocap import read_amc
from primctl.pipeline.segmentation import segment_motion, select_channels


def api_doc_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", (REPO / "docs" / "api.md").read_text(), flags=re.S)


def test_the_example_of_docs_api_md_runs_as_written(tmp_path, monkeypatch, capsys):
    blocks = api_doc_blocks()
    assert len(blocks) >= 4, "docs/api.md's example was not found"
    monkeypatch.chdir(tmp_path)
    namespace = {"__name__": "docs_api"}
    for block in blocks:  # in order, in one namespace, as a notebook runs its cells
        exec(compile(block, "docs/api.md", "exec"), namespace)
    printed = capsys.readouterr().out
    assert "segments; the first ends at frame" in printed and "primitive " in printed
    assert (tmp_path / "kb.sqlite").stat().st_size > 0


def test_the_api_names_are_primctl_attributes_and_imported_only_when_used():
    import subprocess
    import sys

    code = ("import sys, primctl\nbefore = 'primctl.api' in sys.modules\nprimctl.Segmenter\n"
            "print(before, 'primctl.api' in sys.modules, sorted(set(primctl.__all__) - set(dir(primctl))))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert result.stdout.split() == ["False", "True", "[]"], result.stdout + result.stderr
    with pytest.raises(AttributeError, match="no attribute 'Segmentr'"):
        primctl.Segmentr  # noqa: B018


# -- Segmenter


def test_segmenter_gives_the_boundaries_primctl_segment_gives(tmp_path):
    """The same recording, channels and settings as `primctl segment`: the same boundaries."""
    motion = read_amc(data.recording("13_30"))
    config = load_config(None)
    channels = select_channels(motion, config)
    expected = segment_motion(motion, config).boundaries
    X = motion.frames[:, channels] * config.input.angle_scale
    segmenter = primctl.Segmenter(frame_rate=motion.frame_rate)
    ends = segmenter.fit(X).predict()
    assert len(expected) > 3
    np.testing.assert_array_equal(segmenter.boundaries_, expected)
    assert ends == [*map(int, expected), len(X)]  # ruptures' convention: segment ends, the last len(X)
    report = tmp_path / "seg.json"
    run_primctl("segment", data.recording("13_30"), "--report", report)
    starts = [s["start"] for s in json.loads(report.read_text())["segments"]]
    assert starts[1:] == list(map(int, expected))


def test_segmenter_settings_are_checked_as_a_settings_file_is():
    with pytest.raises(ValueError, match=r"segmentation.window_length = 1 is out of range"):
        primctl.Segmenter(window_length=1)
    with pytest.raises(ValueError, match=r"unknown segmenter settings \['windowlength'\]"):
        primctl.Segmenter(windowlength=40)
    with pytest.raises(ValueError, match="call fit"):
        primctl.Segmenter().predict()
    params = primctl.Segmenter(frame_rate=120, switch_cost=3.0).get_params()
    assert params["frame_rate"] == 120 and params["switch_cost"] == 3.0 and "window_length" in params


@pytest.mark.parametrize("rate", [0, -120, 0.5, float("nan"), float("inf"), 1e9, "120", True])
def test_a_segmenter_frame_rate_no_stream_has_is_refused_naming_it(rate):
    # frame_rate=0 segmented at one frame per processed frame without a word, nan ended in "cannot convert float
    # NaN to integer": the rate is checked as a recording's is (1 to 10,000 Hz).
    with pytest.raises(ValueError, match=r"Segmenter\(\): frame_rate = .* is not a frame rate in \[1, 10000\] Hz"):
        primctl.Segmenter(frame_rate=rate)


def test_segmenter_downsamples_to_the_processing_rate_unless_told():
    X = np.random.default_rng(0).normal(size=(50, 2))
    assert primctl.Segmenter(frame_rate=120)._core_settings(2).downsample == 4
    assert primctl.Segmenter(frame_rate=120, downsample=2)._core_settings(2).downsample == 2
    assert primctl.Segmenter(frame_rate=120).fit(X).counters_.processed_frames == 50 // 4


# -- learn, KnowledgeBase


def test_learn_gives_the_tree_graph_and_segments_primctl_learn_saves(tmp_path):
    recordings = [data.recording("86_01"), data.recording("13_30")]
    learned = primctl.learn(recordings, kb=tmp_path / "api.sqlite")
    run_primctl("learn", *recordings, "--report", tmp_path / "cli.json")
    cli = json.loads((tmp_path / "cli.json").read_text())
    assert learned.report["segments"] == cli["segments"]
    assert [(s.start, s.end, s.node) for s in learned.segments] == \
        [(s["start"], s["end"], s["node"]) for s in cli["segments"]]
    leaves = sorted(n["id"] for n in cli["nodes"] if n["primitive"])
    assert learned.primitives == leaves and not set(learned.groups) & set(leaves)
    assert learned.boundaries(recordings[1]) == [s["start"] for s in cli["segments"]
                                                 if s["source"] == str(recordings[1])][1:]
    with primctl.KnowledgeBase(tmp_path / "api.sqlite") as kb:
        assert kb.primitives == learned.primitives
        assert len(kb.tree.nodes) == len(learned.tree.nodes)
        assert [(e.from_, e.to, e.count) for e in kb.graph.edges] == \
            [(e.from_, e.to, e.count) for e in learned.graph.edges]
        primitive = kb.primitives[0]
        generated = kb.generate(primitive)
        run_primctl("generate", "--kb", tmp_path / "api.sqlite", "--primitive", primitive, "-o", tmp_path / "p.csv")
        header = (tmp_path / "p.csv").read_text().splitlines()[0].split(",")
        assert header[-2:] == ["primitive", "name"]  # each frame's primitive and its name (none given here)
        written = np.loadtxt(tmp_path / "p.csv", delimiter=",", skiprows=1, usecols=range(len(header) - 2))
        np.testing.assert_allclose(written[:, 1:], generated.frames, atol=1e-5)
        assert kb.hmm(primitive).means_.shape[1] == len(kb.channels)
        assert "primitives (the leaves, marked *)" in kb.describe()
        assert [(s["start"], s["end"], s["final_node"]) for s in kb.report()["segments"]] == \
            [(s.start, s.end, s.final_node) for s in learned.segments]  # (the kb keeps where they are now)
        if learned.groups:
            group = learned.groups[0]
            with pytest.raises(ValueError, match=f"node {group} is a group of primitives, not a primitive"):
                kb.generate(group)
        with pytest.raises(ValueError, match="to= .* or sample="):
            kb.sequence(primitive)


# -- GaussianHMM


def _fitted_model(seed=3, K=3, D=2):
    rng = np.random.default_rng(seed)
    model = primctl.GaussianHMM(n_components=K, topology="ergodic")
    model.startprob_ = rng.dirichlet(np.ones(K))
    model.transmat_ = rng.dirichlet(np.ones(K) * 2, size=K)
    model.means_ = rng.normal(0, 2, (K, D))
    model.covars_ = rng.uniform(0.3, 1.2, (K, D))
    return model


def test_predict_proba_and_score_samples_match_hmmlearn():
    hmmlearn = pytest.importorskip("hmmlearn.hmm")
    model = _fitted_model()
    X, _ = model.sample(400, random_state=2)
    lengths = [150, 250]
    ref = hmmlearn.GaussianHMM(n_components=3, covariance_type="diag", init_params="")
    ref.startprob_, ref.transmat_, ref.means_ = model.startprob_, model.transmat_, model.means_
    ref.covars_ = np.array([np.diag(c) for c in model.covars_])
    ref.n_features = 2  # (hmmlearn learns it in fit)
    np.testing.assert_allclose(ref.covars_, model.covars_)  # the same (K, D, D) view of diagonal covariances
    logprob, posteriors = model.score_samples(X, lengths)
    ref_logprob, ref_posteriors = ref.score_samples(X, lengths)
    assert logprob == pytest.approx(ref_logprob, rel=1e-10)
    np.testing.assert_allclose(posteriors, ref_posteriors, atol=1e-9)
    np.testing.assert_allclose(model.predict_proba(X, lengths), ref.predict_proba(X, lengths), atol=1e-9)
    np.testing.assert_array_equal(model.predict(X, lengths), ref.predict(X, lengths))


def test_get_params_and_set_params_follow_scikit_learn():
    model = primctl.GaussianHMM(n_components=4, n_iter=7, random_state=5)
    params = model.get_params()
    assert params == {"n_components": 4, "covariance_type": "diag", "min_covar": 1e-4, "topology": "left-to-right",
                      "n_iter": 7, "tol": 1e-4, "random_state": 5, "smoothing": 2.0}
    # clone's contract: the constructor given get_params() rebuilds the same settings and no learned state
    X = np.random.default_rng(1).normal(size=(120, 2))
    model.fit(X)
    copy = type(model)(**model.get_params())
    assert copy.get_params() == params and not hasattr(copy, "means_") and hasattr(model, "means_")
    assert model.set_params(n_components=2, tol=1e-3) is model
    assert model.get_params()["n_components"] == 2 and model.get_params()["tol"] == 1e-3
    with pytest.raises(ValueError, match=r"invalid parameter 'n_states' for GaussianHMM \(valid: n_components"):
        model.set_params(n_states=3)
    assert "n_components=2" in repr(model) and "covariance_type" not in repr(model)


def test_sklearn_clone_copies_the_settings_only():
    base = pytest.importorskip("sklearn.base")
    model = _fitted_model()
    copy = base.clone(model)
    assert copy.get_params() == model.get_params() and not hasattr(copy, "means_")


def test_covariance_types_other_than_diag_are_refused_clearly():
    for kind in ("full", "spherical", "tied"):
        with pytest.raises(ValueError, match=f"covariance_type='{kind}' is not available: primctl's HMMs have "
                                             f"diagonal covariances only"):
            primctl.GaussianHMM(covariance_type=kind)
    model = primctl.GaussianHMM()
    with pytest.raises(ValueError, match="covariance_type='full' is not available"):
        model.set_params(covariance_type="full")
    with pytest.raises(ValueError, match="full covariance matrices"):
        model.covars_ = np.array([[[1.0, 0.2], [0.2, 1.0]]])
    with pytest.raises(ValueError, match="algorithm='map' is not available"):
        _fitted_model().decode(np.zeros((3, 2)), algorithm="map")


def test_an_unfitted_model_names_what_to_do_with_methods_that_exist():
    """Issue 15: the message said 'call fit() or set_params_from()'; there is no set_params_from."""
    model = primctl.GaussianHMM(n_components=2)
    with pytest.raises(primctl.NotFittedError) as refused:
        model.score(np.zeros((4, 2)))
    message = str(refused.value)
    assert "set_params_from" not in message and "fit(X, lengths)" in message
    for name in re.findall(r"(\w+)\(", message):
        assert hasattr(model, name), name
    for attribute in re.findall(r"\b(\w+_)\b", message):
        assert attribute in ("startprob_", "transmat_", "means_", "covars_"), attribute
    assert isinstance(refused.value, ValueError) and isinstance(refused.value, AttributeError)


def test_sample_repeats_with_a_seed_and_uses_the_model_random_state():
    model = _fitted_model()
    a, states_a = model.sample(50, random_state=4)
    b, states_b = model.sample(50, random_state=4)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(states_a, states_b)
    model.set_params(random_state=4)
    np.testing.assert_array_equal(model.sample(50)[0], a)
    assert a.shape == (50, 2) and set(np.unique(states_a)) <= {0, 1, 2}


def test_posteriors_of_an_impossible_sequence_are_refused():
    model = _fitted_model()
    far = np.full((3, 2), 1e200)  # its squared distance to every mean overflows: no state produces it
    logprob, gamma = _core.hmm_posteriors(model.to_core(), far)
    assert logprob == -np.inf and gamma.shape == (0, 3)
    with pytest.raises(ValueError, match="impossible under this model"):
        model.predict_proba(far)
