"""The public Python API (docs/api.md) given what a notebook gives it: numpy scalars and arrays of every kind, values
of the wrong type, objects used after close, pickled, shown. Each bad argument is a Python exception naming the
argument; nothing is truncated, converted or ignored without a word."""

import pickle

import numpy as np
import pytest

import primctl
from primctl import data


@pytest.fixture(scope="module")
def kb_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("kb") / "kb.sqlite"
    primctl.learn([data.recording("13_30")], kb=path)
    return path


def _model():
    model = primctl.GaussianHMM(n_components=3, topology="ergodic")
    model.startprob_ = np.array([0.6, 0.3, 0.1])
    model.transmat_ = np.array([[0.9, 0.05, 0.05], [0.1, 0.8, 0.1], [0.05, 0.15, 0.8]])
    model.means_ = np.array([[0.0, 0.0], [3.0, 3.0], [-3.0, 3.0]])
    model.covars_ = np.full((3, 2), 0.5)
    return model


# -- learn


@pytest.mark.parametrize("rate", [0, -120, float("nan"), "120", True])
def test_learn_refuses_a_frame_rate_no_stream_has_naming_it(rate):
    # frame_rate=0 learned 13_30 into segments of a few frames, "120" as if it were 120: the command line's
    # --frame-rate takes 1 to 10000 Hz only.
    with pytest.raises(ValueError, match=r"learn\(\): frame_rate = .* is not a frame rate in \[1, 10000\] Hz"):
        primctl.learn(data.recording("13_30"), frame_rate=rate)


@pytest.mark.parametrize("recordings, named", [
    (np.zeros((100, 3)), "recordings is a numpy array"),
    ([data.recording("13_30"), np.zeros((100, 3))], r"recordings\[1\] is a numpy array"),
    (None, "recordings must be"),
    (3, "recordings must be"),
    ([3], r"recordings\[0\] is int"),
])
def test_learn_refuses_what_is_not_a_recording_file_naming_it(recordings, named):
    # 'expected str, bytes or os.PathLike object, not ndarray', "'NoneType' object is not iterable"
    with pytest.raises(TypeError, match=named):
        primctl.learn(recordings)


def test_learn_takes_a_path_given_as_bytes():
    # a bytes path was taken for a list of recordings, one per byte
    learned = primctl.learn(bytes(data.recording("13_30")))
    assert learned.segments and learned.segments[0].source == str(data.recording("13_30"))


def test_learned_boundaries_of_a_recording_given_twice_is_refused():
    # the boundaries of both passes were given as one list, going back to the start halfway
    recording = data.recording("13_30")
    learned = primctl.learn([recording, recording])
    with pytest.raises(ValueError, match=r"given 2 times"):
        learned.boundaries(recording)
    with pytest.raises(ValueError, match=r"13_3\.amc\.gz was not given to learn\(\) \(its recordings: "):
        learned.boundaries("13_3.amc.gz")  # a name mistyped gave [] as a recording of one segment does


def test_learned_shows_a_short_summary_in_a_notebook():
    learned = primctl.learn(data.recording("13_30"))
    shown = repr(learned)
    assert len(shown) < 300 and f"({len(learned.segments)} segments of 1 recording, " in shown, shown
    assert "SegmentRecord" not in shown


@pytest.mark.parametrize("node, error, message", [
    ("1", TypeError, "node must be an integer"),
    (1.0, TypeError, "node must be an integer"),
    (True, TypeError, "node must be an integer"),
    (0, ValueError, "node 0 is the root of the tree"),
])
def test_learned_hmm_of_what_is_no_node(node, error, message):
    learned = primctl.learn(data.recording("13_30"))
    with pytest.raises(error, match=message):
        learned.hmm(node)


# -- KnowledgeBase


@pytest.mark.parametrize("primitive", ["1", 1.0, True])
def test_a_primitive_that_is_no_integer_is_refused_naming_it(kb_path, primitive):
    # "'<' not supported between instances of 'int' and 'str'", pybind11's list of signatures, and True taken as 1
    with primctl.KnowledgeBase(kb_path) as kb:
        for call, name in ((kb.generate, "primitive"), (kb.hmm, "primitive"),
                           (lambda p: kb.sequence(p, sample=2), "start"), (lambda p: kb.sequence(1, to=p), "to")):
            with pytest.raises(TypeError, match=f"{name} must be an integer"):
                call(primitive)
        motion = kb.generate(np.int64(kb.primitives[0]))
        assert len(motion.frames) > 0 and motion.frames.shape[1] == len(motion.channels)


def test_sequence_sample_and_seed_are_checked_naming_them(kb_path):
    with primctl.KnowledgeBase(kb_path) as kb:
        start = kb.primitives[0]
        with pytest.raises(ValueError, match=r"sample = -1 is out of range \[0, 10000\]"):
            kb.sequence(start, sample=-1)  # was the core's "steps must be >= 0"
        with pytest.raises(ValueError, match=r"seed = -1 is out of range \[0, 2\^64 - 1\]"):
            kb.sequence(start, sample=2, seed=-1)
        with pytest.raises(TypeError, match="sample must be an integer"):
            kb.sequence(start, sample=2.5)


def test_a_closed_knowledge_base_says_so(kb_path):
    kb = primctl.KnowledgeBase(kb_path)
    kb.close()
    assert "closed" in repr(kb)  # repr raised sqlite3.ProgrammingError in a notebook
    for use in (lambda: kb.primitives, lambda: kb.tree, lambda: kb.channels, lambda: kb.generate(1),
                lambda: kb.sessions(), lambda: kb.__enter__()):
        with pytest.raises(ValueError, match=f"{kb_path}: this KnowledgeBase is closed"):
            use()
    kb.close()  # closing twice is harmless, as for a file


def test_a_knowledge_base_named_file_colon_is_that_file(tmp_path, monkeypatch):
    # SQLite reads a name that begins with "file:" as a URI: learn(kb="file:x.sqlite") wrote x.sqlite (its lock and
    # checks on file:x.sqlite), and reading a copy of a knowledge base named so made an empty x.sqlite
    monkeypatch.chdir(tmp_path)
    learned = primctl.learn(data.recording("13_30"), kb="file:x.sqlite")
    assert (tmp_path / "file:x.sqlite").stat().st_size > 0 and not (tmp_path / "x.sqlite").exists()
    with primctl.KnowledgeBase("file:x.sqlite") as kb:
        assert kb.primitives == learned.primitives
    assert not (tmp_path / "x.sqlite").exists()


def test_a_knowledge_base_named_by_bytes(tmp_path):
    # "can't concat str to bytes", for learn(kb=b"...") and KnowledgeBase(b"...") alike
    path = bytes(tmp_path / "bytes.sqlite")
    learned = primctl.learn(data.recording("13_30"), kb=path)
    with primctl.KnowledgeBase(path) as kb:
        assert kb.path == str(tmp_path / "bytes.sqlite") and kb.primitives == learned.primitives


@pytest.mark.parametrize("node", [2 ** 40, -2 ** 40])
def test_a_node_no_tree_numbers_is_out_of_range(kb_path, node):
    # pybind11's "incompatible function arguments" of has_node() and node()
    with primctl.KnowledgeBase(kb_path) as kb:
        for call in (kb.hmm, lambda n: kb.sequence(n, sample=2), lambda n: kb.sequence(1, to=n)):
            with pytest.raises(ValueError, match=rf"= {node} is out of range \[1, 2147483647\]"):
                call(node)
    with pytest.raises(ValueError, match=rf"node = {node} is out of range"):
        primctl.learn(data.recording("13_30")).hmm(node)


def _learned_state(learned):
    """Everything a Learned holds, as plain values."""
    nodes = [(n.id, n.parent, n.depth, list(n.children), n.has_model, n.radius, n.formation_cutoff, n.placements,
              n.revision, [e.segment for e in n.pool], [e.segment for e in n.members], list(n.distance_history))
             for n in learned.tree.nodes]
    models = {p: (learned.hmm(p).means_.tolist(), learned.hmm(p).covars_.tolist(), learned.hmm(p).transmat_.tolist())
              for p in learned.primitives + learned.groups}
    exemplars = {e.segment: (e.data.tolist(), e.own_log_likelihood) for n in learned.tree.nodes for e in n.pool}
    return (nodes, models, exemplars, learned.tree.dimension, learned.tree.settings.max_kept_exemplars,
            list(learned.graph.nodes), [(e.from_, e.to, e.count) for e in learned.graph.edges], learned.segments,
            learned.report, learned.sources, learned.primitives, learned.groups, repr(learned))


def _sent_back(learned):
    return learned


def test_a_learned_result_pickles_and_its_copy_goes_on_learning_as_it_does():
    # "cannot pickle 'primctl._core.PrimitiveTree' object": a notebook sending learn()'s result to multiprocessing,
    # saving it with pickle or copying it (copy.deepcopy) could not.
    import concurrent.futures
    import copy
    import multiprocessing

    learned = primctl.learn(data.recording("86_01"))
    assert learned.primitives and learned.groups and learned.graph.edges
    with concurrent.futures.ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("fork")) as pool:
        returned = pool.submit(_sent_back, learned).result(timeout=300)
    twins = [pickle.loads(pickle.dumps(learned)), copy.deepcopy(learned), returned]
    for twin in twins:
        assert _learned_state(twin) == _learned_state(learned)
    # The copies are whole trees, not views of the original: the next segment is placed in each as in it.
    segment = learned.tree.node(learned.primitives[0]).pool[0]
    number = max(s.number for s in learned.segments) + 1
    placed = [(p.node, p.distance, p.recognized, p.learned, list(p.new_nodes))
              for p in (t.tree.insert(number, segment.data) for t in [*twins, learned])]
    assert placed == [placed[-1]] * len(placed)
    assert _learned_state(twins[0])[:3] == _learned_state(learned)[:3]


def test_a_knowledge_base_pickles_as_its_file(kb_path):
    # "cannot pickle 'sqlite3.Connection' object": a reader holds no lock, so a copy opens the file again
    with primctl.KnowledgeBase(kb_path) as kb:
        copy = pickle.loads(pickle.dumps(kb))
        try:
            assert copy.path == kb.path and copy.primitives == kb.primitives
        finally:
            copy.close()


# -- GaussianHMM


@pytest.mark.parametrize("params, error, message", [
    ({"n_components": 0}, ValueError, r"n_components = 0 is out of range \[1, "),
    ({"n_components": 2.5}, TypeError, "n_components must be an integer, got 2.5"),
    ({"n_components": "3"}, TypeError, "n_components must be an integer, got '3'"),
    ({"n_components": True}, TypeError, "n_components must be an integer, got True"),
    ({"n_iter": -1}, ValueError, r"n_iter = -1 is out of range \[0, "),
    ({"tol": float("nan")}, ValueError, r"tol = nan is no gain a fit can fall below"),
    ({"tol": "1e-3"}, TypeError, "tol must be a number, got '1e-3'"),
    ({"min_covar": 0}, ValueError, r"min_covar = 0 is not a finite number > 0"),
    ({"min_covar": "1e-3"}, TypeError, "min_covar must be a number, got '1e-3'"),
])
def test_hmm_parameters_are_checked_naming_them(params, error, message):
    # 2.5 states were 2, '3' were 3, tol=nan ran every iteration; 0 and -1 failed in fit() naming the core's
    # fields (states, max_iterations, variance_floor)
    with pytest.raises(error, match=message):
        primctl.GaussianHMM(**params)
    model = primctl.GaussianHMM(n_components=4)
    with pytest.raises(error, match=message):
        model.set_params(**params)
    assert model.get_params() == primctl.GaussianHMM(n_components=4).get_params()  # a refused value changes nothing
    assert primctl.GaussianHMM(n_iter=10 ** 6).n_iter == 10 ** 6  # (many iterations are the user's to ask for)
    assert primctl.GaussianHMM(tol=-np.inf).tol == -np.inf  # (every iteration, asked for: hmmlearn takes it)
    primctl.GaussianHMM(n_components=np.int64(3), n_iter=np.int32(5), tol=np.float32(1e-3)).fit(
        np.random.default_rng(0).normal(size=(60, 2)))


@pytest.mark.parametrize("lengths, error, message", [
    ([150.5, 149.5], ValueError, r"lengths \[150.5, 149.5\] must be whole numbers of frames"),
    (["150", "150"], TypeError, r"lengths must be whole numbers of frames"),
    (300, TypeError, r"lengths must be a sequence of frame counts, got 300"),
    ([-1, 301], ValueError, r"lengths \[-1, 301\] must be >= 0 and sum to the 300 frames of X"),
])
def test_lengths_are_whole_numbers_of_frames(lengths, error, message):
    model = _model()
    X, _ = model.sample(300, random_state=1)
    with pytest.raises(error, match=message):
        model.score(X, lengths)
    assert model.score(X, np.array([100, 200])) == pytest.approx(model.score(X, [100, 200]))
    assert model.score(X, np.array([100.0, 200.0])) == pytest.approx(model.score(X, [100, 200]))


def test_a_frame_that_is_not_finite_is_named_by_its_row_of_x():
    # the core named the frame within its sequence: frame 50 of the second for row 150 of X
    model = _model()
    X, _ = model.sample(300, random_state=1)
    X[150, 1] = np.nan
    for call in (model.score, model.score_samples, model.predict_proba, model.decode, model.predict):
        with pytest.raises(ValueError, match=r"X\[150\] is not finite"):
            call(X, [100, 200])
    with pytest.raises(ValueError, match=r"X\[150\] is not finite"):
        primctl.GaussianHMM(n_components=2).fit(X, [100, 200])


@pytest.mark.parametrize("kwargs, error, message", [
    ({"n_samples": -1}, ValueError, r"n_samples = -1 is out of range \[0, "),
    ({"n_samples": 5.5}, TypeError, "n_samples must be an integer, got 5.5"),
    ({"n_samples": 2 ** 40}, ValueError, r"n_samples = 1099511627776 is out of range"),
    ({"n_samples": 3, "random_state": -1}, ValueError, r"random_state = -1 is out of range \[0, 2\^64 - 1\]"),
    ({"n_samples": 3, "random_state": "x"}, TypeError, "random_state must be None, an integer seed"),
    ({"n_samples": 3, "random_state": 1.5}, TypeError, "random_state must be None, an integer seed"),
])
def test_sample_checks_its_arguments_naming_them(kwargs, error, message):
    # pybind11's "incompatible function arguments" with its list of signatures, or 5.5 frames drawn as 5
    with pytest.raises(error, match=message):
        _model().sample(**kwargs)
    assert _model().sample(np.int64(3), random_state=np.uint64(2 ** 63))[0].shape == (3, 2)


# -- Segmenter


def test_segmenter_set_params_follows_scikit_learn():
    segmenter = primctl.Segmenter(frame_rate=120)
    assert segmenter.set_params(window_length=35, frame_rate=60) is segmenter
    assert segmenter.get_params()["window_length"] == 35 and segmenter.get_params()["frame_rate"] == 60
    assert segmenter._core_settings(2).window_length == 35 and segmenter._core_settings(2).downsample == 2
    with pytest.raises(ValueError, match=r"unknown segmenter settings \['windowlength'\]"):
        segmenter.set_params(windowlength=3)
    with pytest.raises(ValueError, match=r"segmentation.window_length = 1 is out of range"):
        segmenter.set_params(window_length=1)
    assert segmenter.get_params()["window_length"] == 35  # a refused setting changes nothing
    assert repr(segmenter) == "Segmenter(frame_rate=60, window_length=35)"


def test_segmenter_takes_numpy_integers_as_settings():
    # "segmentation.window_length must be int, got np.int64(40)": a value from np.arange, a grid search
    X = np.cumsum(np.random.default_rng(0).normal(size=(300, 2)), axis=0)
    for width in np.arange(20, 50, 10):
        assert primctl.Segmenter(window_length=width).fit_predict(X) == \
            primctl.Segmenter(window_length=int(width)).fit_predict(X)
    segmenter = primctl.Segmenter(window_length=np.int64(40), switch_cost=np.float32(3))
    assert type(segmenter.get_params()["window_length"]) is int and type(segmenter.get_params()["switch_cost"]) is float
    assert repr(segmenter) == "Segmenter(window_length=40, switch_cost=3.0)"


@pytest.mark.parametrize("X, message", [
    (None, r"X must be a \(frames, channels\) array of numbers, got None"),
    (3.0, r"X must be a \(frames, channels\) array of numbers, got 3.0"),
    (np.zeros((100, 0)), r"X has no channels: shape \(100, 0\)"),
])
def test_segmenter_refuses_what_is_no_signal(X, message):
    # None and 3.0 were segmented as one frame; no channel was blamed on input.exclude_joints
    with pytest.raises(ValueError, match=message):
        primctl.Segmenter().fit(X)


def test_a_signal_too_large_for_the_kernel_width_rule_is_refused_clearly():
    # "kernel_width must be a positive number, got inf"
    X = np.cumsum(np.random.default_rng(0).normal(size=(400, 2)), axis=0) * 1e200
    with pytest.raises(ValueError, match="the signal's values are too large for the segmenter: .* scale the signal"):
        primctl.Segmenter().fit(X)


def test_fit_after_set_params_n_components_fits_that_many_states():
    # fit() went on from the current 3 states, while the model said n_components=5
    X = np.random.default_rng(0).normal(size=(200, 2))
    model = primctl.GaussianHMM(n_components=3, topology="ergodic").fit(X)
    model.set_params(n_components=5).fit(X)
    assert model.means_.shape == (5, 2) and model.transmat_.shape == (5, 5)
    model.fit(np.random.default_rng(1).normal(size=(200, 3)))  # other data, of another dimension: afresh too
    assert model.means_.shape == (5, 3)
    warm = primctl.GaussianHMM(n_components=5, topology="ergodic", n_iter=1).fit(X)
    means = warm.means_.copy()
    assert not np.allclose(warm.fit(X).means_, means)  # the same settings: from where it was, as before


def test_the_state_path_of_an_impossible_sequence_is_refused():
    # decode() and predict() gave state 0 at every frame, with log P = -inf, while score_samples refused it
    far = np.full((3, 2), 1e200)
    for call in (_model().decode, _model().predict):
        with pytest.raises(ValueError, match="impossible under this model .* no best state path"):
            call(far)
    assert _model().score(far) == -np.inf  # (its likelihood is an answer: none)


def test_distance_names_the_model_whose_data_is_empty():
    X, _ = _model().sample(50, random_state=1)
    with pytest.raises(ValueError, match="the first model's data has no frames"):  # was "the second model's"
        _model().distance(np.zeros((0, 2)), _model(), X)
    with pytest.raises(ValueError, match="the second model's data has no frames"):
        _model().distance(X, _model(), np.zeros((0, 2)))


def test_every_public_name_of_the_api_says_what_it_does():
    # help(primctl.GaussianHMM) had no word on the class; predict, set_params, KnowledgeBase.tree none either
    import inspect

    missing = []
    for cls in (primctl.Segmenter, primctl.GaussianHMM, primctl.KnowledgeBase, primctl.Learned):
        if not cls.__doc__:
            missing.append(cls.__name__)
        for name, value in vars(cls).items():
            if name.startswith("_"):
                continue
            function = value.fget if isinstance(value, property) else getattr(value, "__func__", value)
            if (callable(function) or isinstance(value, property)) and not inspect.getdoc(function):
                missing.append(f"{cls.__name__}.{name}")
    assert missing == []


def test_predict_before_fit_or_after_a_failed_fit_is_not_fitted():
    # a fit that failed left the boundaries of the one before, which predict() gave as this X's
    X = np.cumsum(np.random.default_rng(0).normal(size=(300, 2)), axis=0)
    segmenter = primctl.Segmenter()
    with pytest.raises(primctl.NotFittedError, match=r"call fit\(X\) first"):
        segmenter.predict()
    assert segmenter.fit(X).predict()[-1] == 300
    with pytest.raises(ValueError, match="too large"):
        segmenter.fit(X * 1e200)
    with pytest.raises(primctl.NotFittedError):
        segmenter.predict()
    assert not hasattr(segmenter, "boundaries_")


def test_a_copy_from_get_params_segments_alike():
    # get_params() said downsample=1.0 while 4 was in use (120 Hz to 30), so sklearn.base.clone() and
    # Segmenter(**get_params()) gave a segmenter that averaged nothing and found other boundaries
    X = np.cumsum(np.random.default_rng(0).normal(size=(1200, 2)), axis=0)
    segmenter = primctl.Segmenter(frame_rate=120, window_length=40)
    assert segmenter.get_params()["downsample"] is None
    copy = primctl.Segmenter(**segmenter.get_params())
    assert copy._core_settings(2).downsample == segmenter._core_settings(2).downsample == 4
    assert copy.fit_predict(X) == segmenter.fit_predict(X)
    assert repr(copy) == "Segmenter(frame_rate=120, window_length=40)"
    told = primctl.Segmenter(frame_rate=120, downsample=2)
    assert primctl.Segmenter(**told.get_params())._core_settings(2).downsample == 2
    assert told.set_params(downsample=None)._core_settings(2).downsample == 4


@pytest.mark.parametrize("X", [[["a", "b"]], [[1.0, 2.0], [3.0]], None, 2.0])
def test_what_holds_no_frames_of_numbers_is_refused_naming_x(X):
    # "could not convert string to float: 'a'", numpy's "inhomogeneous shape", "got shape (1,)" for None
    with pytest.raises(ValueError, match=r"X must be a \(frames, channels\) array of numbers"):
        primctl.Segmenter().fit(X)
    with pytest.raises(ValueError, match=r"X must be a \(frames, dimension\) array of numbers"):
        _model().score(X)


def test_parameters_of_other_than_n_components_states_are_refused():
    # set_params(n_components=5) on a model of 3 states scored, decoded and sampled with the 3 without a word
    model = _model().set_params(n_components=5)
    X, _ = _model().sample(20, random_state=1)
    for call in (model.score, model.predict_proba, model.predict, lambda X: model.sample(3)):
        with pytest.raises(ValueError, match="are of 3 states and n_components is 5"):
            call(X)
    assert model.set_params(n_components=3).score(X) == pytest.approx(_model().score(X))


def test_a_fitted_segmenter_pickles_and_shows_its_counters():
    # "cannot pickle 'primctl._core.SegmenterCounters' object" (joblib, multiprocessing, copy.deepcopy)
    import copy

    X = np.cumsum(np.random.default_rng(0).normal(size=(300, 2)), axis=0)
    segmenter = primctl.Segmenter(window_length=35).fit(X)
    for twin in (pickle.loads(pickle.dumps(segmenter)), copy.deepcopy(segmenter)):
        assert twin.predict() == segmenter.predict() and repr(twin) == repr(segmenter)
        assert twin.counters_.processed_frames == segmenter.counters_.processed_frames == 300
    assert repr(segmenter.counters_).startswith("SegmenterCounters(frames=300, invalid_frames=0, processed_frames=300")


@pytest.mark.parametrize("smoothing, error, message", [
    ("2", TypeError, "smoothing must be a number, got '2'"),
    (True, TypeError, "smoothing must be a number, got True"),
    (5000, ValueError, r"smoothing = 5000 is out of range \[0, 1000\]"),
])
def test_generation_smoothing_is_a_number_of_frames_in_range(kb_path, smoothing, error, message):
    # "2" was parsed, True was 1 frame; GaussianHMM(smoothing=5000) was taken and refused by generate() only
    with primctl.KnowledgeBase(kb_path) as kb:
        with pytest.raises(error, match=message):
            kb.generate(kb.primitives[0], smoothing=smoothing)
        model = kb.hmm(kb.primitives[0])
    with pytest.raises(error, match=message):
        model.generate(smoothing=smoothing)
    with pytest.raises(error, match=message):
        primctl.GaussianHMM(smoothing=smoothing)
    with pytest.raises(TypeError, match="max_length must be an integer, got 2.5"):  # was 2 frames
        model.generate(max_length=2.5)


def test_training_data_too_large_for_an_hmm_is_refused_saying_so():
    # "variances must be positive and finite", of variances nobody gave
    X = np.random.default_rng(0).normal(size=(50, 2)) * 1e200
    with pytest.raises(ValueError, match="the training data's values are too large for an HMM .* scale them down"):
        primctl.GaussianHMM(n_components=2).fit(X)
