// Bindings of primctl/hmm: conversion only. Sequences cross as float64 (T, D) arrays.
#include <optional>

#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "primctl/common/error.hpp"
#include "primctl/hmm/exemplar_generation.hpp"
#include "primctl/hmm/gaussian_hmm.hpp"
#include "settings_binding.hpp"

namespace py = pybind11;
using namespace primctl;
using namespace primctl::hmm;

namespace {

using SequenceArray = py::array_t<double, py::array::c_style | py::array::forcecast>;

// Keeps the numpy arrays alive while the core reads them through Eigen maps.
struct Sequences {
    std::vector<SequenceArray> arrays;
    std::vector<ConstSequence> views;
    explicit Sequences(const std::vector<SequenceArray>& input) : arrays(input) {
        views.reserve(arrays.size());
        for (size_t i = 0; i < arrays.size(); ++i) {
            const auto& a = arrays[i];
            require(a.ndim() == 2, "sequence ", i, " must be a 2-D array (frames, dimension), got ", a.ndim(),
                    " dimensions");
            views.emplace_back(Eigen::Map<const RowMatrix>(a.data(), a.shape(0), a.shape(1)));
        }
    }
};

ConstSequence view(const SequenceArray& a) {
    require(a.ndim() == 2, "a sequence must be a 2-D array (frames, dimension), got ", a.ndim(), " dimensions");
    return Eigen::Map<const RowMatrix>(a.data(), a.shape(0), a.shape(1));
}

}  // namespace

void bind_hmm(py::module_& m) {
    py::enum_<Topology>(m, "Topology")
        .value("left_to_right", Topology::kLeftToRight)
        .value("ergodic", Topology::kErgodic);

    py::class_<GaussianHmm>(m, "GaussianHmmModel", "Parameters of a diagonal-Gaussian HMM.")
        .def(py::init<>())
        .def(py::init([](Vector start, Matrix transition, RowMatrix means, RowMatrix variances) {
                 GaussianHmm model{std::move(start), std::move(transition), std::move(means), std::move(variances)};
                 model.validate();
                 return model;
             }),
             py::arg("start"), py::arg("transition"), py::arg("means"), py::arg("variances"),
             "start (K,), transition (K, K), means (K, D), variances (K, D), all float64; validated.")
        .def_readwrite("start", &GaussianHmm::start)
        .def_readwrite("transition", &GaussianHmm::transition)
        .def_readwrite("means", &GaussianHmm::means)
        .def_readwrite("variances", &GaussianHmm::variances)
        .def_property_readonly("states", &GaussianHmm::states)
        .def_property_readonly("dimension", &GaussianHmm::dimension)
        .def("validate", &GaussianHmm::validate);

    py::class_<TrainingSettings>(m, "HmmTrainingSettings")
        .def(py::init<>())
        .def_readwrite("states", &TrainingSettings::states)
        .def_readwrite("topology", &TrainingSettings::topology)
        .def_readwrite("max_iterations", &TrainingSettings::max_iterations)
        .def_readwrite("tolerance", &TrainingSettings::tolerance)
        .def_readwrite("variance_floor", &TrainingSettings::variance_floor);

    py::class_<FitResult>(m, "HmmFitResult")
        .def_readonly("model", &FitResult::model)
        .def_readonly("log_likelihoods", &FitResult::log_likelihoods)
        .def_readonly("iterations", &FitResult::iterations)
        .def_readonly("converged", &FitResult::converged);

    m.def(
        "hmm_fit",
        [](const std::vector<SequenceArray>& sequences, const TrainingSettings& settings,
           const GaussianHmm* initial) {
            Sequences data(sequences);
            py::gil_scoped_release release;
            return fit(data.views, settings, initial);
        },
        py::arg("sequences"), py::arg("settings"), py::arg("initial") = nullptr,
        "Baum-Welch on a list of (T, D) float64 sequences, from `initial` or the default initial model.");
    m.def("hmm_kernel_instruction_set", &kernel_instruction_set,
          "The instruction set of the HMM's products: 'avx2+fma' where the processor has both, else 'baseline'.");
    m.def(
        "hmm_initial_model",
        [](const std::vector<SequenceArray>& sequences, const TrainingSettings& settings) {
            Sequences data(sequences);
            return initial_model(data.views, settings);
        },
        py::arg("sequences"), py::arg("settings"));
    m.def(
        "hmm_log_likelihood",
        [](const GaussianHmm& model, const SequenceArray& sequence) { return log_likelihood(model, view(sequence)); },
        py::arg("model"), py::arg("sequence"), "log P(sequence | model) for a (T, D) float64 sequence.");
    m.def(
        "hmm_log_emission",
        [](const GaussianHmm& model, const SequenceArray& sequence) {
            Matrix out;
            log_emission(model, view(sequence), out);
            return out;
        },
        py::arg("model"), py::arg("sequence"), "(T, K) float64 log densities of each frame under each state.");
    m.def(
        "hmm_posteriors",
        [](const GaussianHmm& model, const SequenceArray& sequence) {
            Matrix out;
            const ConstSequence frames = view(sequence);
            double total;
            {
                py::gil_scoped_release release;
                total = posteriors(model, frames, out);
            }
            return py::make_tuple(total, out);
        },
        py::arg("model"), py::arg("sequence"),
        "(log P(sequence | model), (T, K) float64 state posteriors P(s_t = k | sequence)) by forward-backward; "
        "the posteriors are (0, K) when the sequence is impossible under the model (log P = -inf).");
    m.def(
        "hmm_viterbi",
        [](const GaussianHmm& model, const SequenceArray& sequence) {
            const Decoding d = viterbi(model, view(sequence));
            return py::make_tuple(d.log_probability, py::array_t<int>(d.states.size(), d.states.data()));
        },
        py::arg("model"), py::arg("sequence"), "(log probability of the best path, int32 states (T,)).");
    bindings::bind_settings<GenerationSettings>(m, "GenerationSettings",
                                                "Settings of hmm_generate (see gaussian_hmm.hpp).");
    m.def(
        "hmm_generate",
        [](const GaussianHmm& model, const GenerationSettings& settings) { return generate(model, settings); },
        py::arg("model"), py::arg("settings") = GenerationSettings{},
        "Deterministic generation: (T, D) float64 low-pass-filtered state means.");
    m.def(
        "dtw_distance",
        [](const SequenceArray& a, const SequenceArray& b) {
            const ConstSequence x = view(a), y = view(b);
            py::gil_scoped_release release;
            return dtw_distance(x, y);
        },
        py::arg("a"), py::arg("b"),
        "DTW distance of two float64 sequences (T1, D) and (T2, D): the mean Euclidean distance per aligned pair "
        "of frames along the cheapest alignment (exemplar_generation.hpp).");
    m.def(
        "medoid_exemplar",
        [](const std::vector<SequenceArray>& exemplars) {
            const Sequences data(exemplars);
            py::gil_scoped_release release;
            return medoid_exemplar(data.views);
        },
        py::arg("exemplars"), "Index of the sequence (list of (T_i, D) float64) whose DTW distances to the others "
                              "sum least.");
    m.def(
        "generate_from_exemplars",
        [](const GaussianHmm& model, const std::vector<SequenceArray>& exemplars, int medoid,
           std::optional<SequenceArray> carried, const GenerationSettings& settings) {
            const Sequences data(exemplars);
            std::optional<ConstSequence> carried_view;
            if (carried) carried_view.emplace(view(*carried));
            ExemplarGeneration g;
            {
                py::gil_scoped_release release;
                g = generate_from_exemplars(model, data.views, medoid, carried_view ? &*carried_view : nullptr,
                                            settings);
            }
            py::dict out;
            out["frames"] = g.frames;
            out["carried"] = g.carried;
            out["states"] = py::array_t<int>(g.states.size(), g.states.data());
            out["medoid"] = g.medoid;
            return out;
        },
        py::arg("model"), py::arg("exemplars"), py::arg("medoid"), py::arg("carried") = py::none(),
        py::arg("settings") = GenerationSettings{},
        "The medoid exemplar (index into exemplars, (T_i, D) float64) time-warped to the exemplars' mean duration "
        "of each state: dict frames (T, D), carried (T, E) (the optional (R, E) values that go with the medoid, "
        "warped alike), states int32 (T,), medoid.");
    m.def(
        "hmm_sample",
        [](const GaussianHmm& model, int length, std::uint64_t seed) {
            std::vector<int> states;
            RowMatrix x = sample(model, length, seed, &states);
            return py::make_tuple(x, py::array_t<int>(states.size(), states.data()));
        },
        py::arg("model"), py::arg("length"), py::arg("seed"), "(frames (length, D) float64, states int32).");
    m.def(
        "hmm_distance",
        [](const GaussianHmm& model_1, const std::vector<SequenceArray>& data_1, const GaussianHmm& model_2,
           const std::vector<SequenceArray>& data_2) {
            Sequences a(data_1), b(data_2);
            return distance(model_1, a.views, model_2, b.views);
        },
        py::arg("model_1"), py::arg("data_1"), py::arg("model_2"), py::arg("data_2"),
        "Symmetric per-frame log-likelihood distance between two models, each with its own data.");
}
