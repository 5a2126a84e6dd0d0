// Bindings of primctl/segmentation: conversion only.
#include <iterator>
#include <string>
#include <utility>

#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "primctl/common/error.hpp"
#include "primctl/segmentation/online_viterbi.hpp"
#include "primctl/segmentation/segmenter.hpp"
#include "primctl/segmentation/window_distances.hpp"
#include "settings_binding.hpp"

namespace py = pybind11;
using namespace primctl;
using namespace primctl::segmentation;

namespace {

using FrameArray = py::array_t<double, py::array::c_style | py::array::forcecast>;

py::array_t<Index> to_array(const std::vector<Index>& values) {
    py::array_t<Index> out(static_cast<py::ssize_t>(values.size()));
    std::copy(values.begin(), values.end(), out.mutable_data());
    return out;
}

}  // namespace

void bind_segmentation(py::module_& m) {
    bindings::bind_enum<InvalidFramePolicy>(m, "InvalidFramePolicy");

    py::enum_<StepStatus>(m, "StepStatus")
        .value("accepted", StepStatus::kAccepted)
        .value("invalid_skipped", StepStatus::kInvalidSkipped)
        .value("invalid_held", StepStatus::kInvalidHeld);

    bindings::bind_settings<SegmenterSettings>(m, "SegmenterSettings",
                                               "Settings of the streaming segmenter (see segmenter.hpp).");
    m.def(
        "preprocess",
        [](FrameArray frames, const SegmenterSettings& settings) {
            require(frames.ndim() == 2, "preprocess() takes frames as a 2-D array (n, input_width), got ",
                    frames.ndim(), " dimensions");
            Preprocessor preprocessor(preprocessor_settings(settings));
            std::vector<double> values;
            std::vector<Index> sources;
            {
                py::gil_scoped_release release;
                StepStatus status;
                for (py::ssize_t i = 0; i < frames.shape(0); ++i) {
                    const int completed = preprocessor.step(frames.data(i, 0), static_cast<int>(frames.shape(1)),
                                                            status);
                    for (int j = 0; j < completed; ++j) {
                        const Vector& out = preprocessor.processed(j);
                        values.insert(values.end(), out.data(), out.data() + out.size());
                        sources.push_back(preprocessor.source_frame(j));
                    }
                }
            }
            const py::ssize_t width = preprocessor.output_width();
            py::array_t<double> processed({static_cast<py::ssize_t>(sources.size()), width});
            std::copy(values.begin(), values.end(), processed.mutable_data());
            return py::make_tuple(processed, to_array(sources));
        },
        py::arg("frames"), py::arg("settings"),
        "What the segmenter sees: frames (float64, (n, input_width)) after channel selection, scaling, the "
        "invalid-frame policy and resampling (downsampling by time averages, upsampling by interpolation). "
        "Returns (processed (k, channels) float64, source frame of each processed frame int64).");

    // The counters by name, in declaration order: the attributes, the repr and the pickled state.
    static const std::pair<const char*, Index SegmenterCounters::*> counter_fields[] = {
        {"frames", &SegmenterCounters::frames},
        {"invalid_frames", &SegmenterCounters::invalid_frames},
        {"processed_frames", &SegmenterCounters::processed_frames},
        {"points", &SegmenterCounters::points},
        {"windows", &SegmenterCounters::windows},
        {"boundaries", &SegmenterCounters::boundaries},
        {"forced_decisions", &SegmenterCounters::forced_decisions}};
    py::class_<SegmenterCounters> counters(m, "SegmenterCounters");
    for (const auto& [name, field] : counter_fields) counters.def_readonly(name, field);
    counters
        .def("__repr__",
             [](const SegmenterCounters& c) {
                 std::string text = "SegmenterCounters(";
                 for (const auto& [name, field] : counter_fields)
                     text += std::string(text.back() == '(' ? "" : ", ") + name + "=" + std::to_string(c.*field);
                 return text + ")";
             })
        .def(py::pickle(
            [](const SegmenterCounters& c) {
                py::tuple state(std::size(counter_fields));
                size_t k = 0;
                for (const auto& entry : counter_fields) state[k++] = c.*entry.second;
                return state;
            },
            [](const py::tuple& state) {
                require(state.size() == std::size(counter_fields), "SegmenterCounters: a pickled state of ",
                        std::size(counter_fields), " counters, got ", state.size());
                SegmenterCounters c;
                size_t k = 0;
                for (const auto& entry : counter_fields) c.*entry.second = state[k++].cast<Index>();
                return c;
            }));

    py::class_<Segmenter>(m, "Segmenter", "Streaming Kohlmorgen-Lemm segmenter.")
        .def(py::init<const SegmenterSettings&>(), py::arg("settings"))
        .def(
            "step",
            [](Segmenter& self, FrameArray frame) {
                require(frame.ndim() == 1, "step() takes one frame (1-D array), got ", frame.ndim(), " dimensions");
                SegmenterOutput output;
                self.step(frame.data(), static_cast<int>(frame.shape(0)), output);
                return py::make_tuple(to_array(output.boundaries), output.decided_until);
            },
            py::arg("frame"),
            "Feeds one frame (float64, shape (input_width,)). Returns (boundaries decided now as int64 input "
            "frame numbers, decided_until).")
        .def(
            "run",
            [](Segmenter& self, FrameArray frames) {
                require(frames.ndim() == 2, "run() takes frames as a 2-D array (n, input_width), got ",
                        frames.ndim(), " dimensions");
                const auto n = frames.shape(0);
                const int width = static_cast<int>(frames.shape(1));
                std::vector<Index> all;
                {
                    py::gil_scoped_release release;
                    SegmenterOutput output;
                    output.boundaries.reserve(64);
                    for (py::ssize_t i = 0; i < n; ++i) {
                        self.step(frames.data(i, 0), width, output);
                        all.insert(all.end(), output.boundaries.begin(), output.boundaries.end());
                    }
                }
                return to_array(all);
            },
            py::arg("frames"),
            "Feeds many frames (float64, shape (n, input_width)) without the GIL. Returns the boundaries decided "
            "meanwhile (int64 input frame numbers).")
        .def(
            "finish",
            [](Segmenter& self) {
                SegmenterOutput output;
                self.finish(output);
                return to_array(output.boundaries);
            },
            "Ends the stream; returns the remaining boundaries (int64).")
        .def_property_readonly("settings", &Segmenter::settings)
        .def_property_readonly("counters", &Segmenter::counters)
        .def_property_readonly("kernel_width", &Segmenter::kernel_width,
                               "sigma in use (0 before the rule of thumb ran)")
        .def_property_readonly("kernel_width_points", &Segmenter::kernel_width_points,
                               "points the rule of thumb took (those of motion, or all held where too few moved)")
        .def_property_readonly("still_points_passed", &Segmenter::still_points_passed,
                               "points of a still start longer than the held points, passed on without the rule")
        .def_property_readonly("point_dimension", &Segmenter::point_dimension)
        .def_property_readonly("boundary_shift", &Segmenter::boundary_shift);

    py::class_<WindowDistancesSettings>(m, "WindowDistancesSettings")
        .def(py::init<>())
        .def_readwrite("dimension", &WindowDistancesSettings::dimension)
        .def_readwrite("window_length", &WindowDistancesSettings::window_length)
        .def_readwrite("kept_windows", &WindowDistancesSettings::kept_windows)
        .def_readwrite("kernel_width", &WindowDistancesSettings::kernel_width);

    py::class_<WindowDistances>(m, "WindowDistances", "Kernel-density distances between sliding windows.")
        .def(py::init<const WindowDistancesSettings&>(), py::arg("settings"))
        .def(
            "push",
            [](WindowDistances& self, FrameArray point) {
                require(point.ndim() == 1 && point.shape(0) == self.settings().dimension, "point must have shape (",
                        self.settings().dimension, ",), got ", point.ndim() == 1 ? point.shape(0) : -1);
                self.push(point.data());
            },
            py::arg("point"), "Adds one embedded point (float64, shape (dimension,)).")
        .def(
            "distances",
            [](const WindowDistances& self) {
                py::array_t<double> out(self.available());
                self.distances(out.mutable_data());
                return out;
            },
            "Normalised distances of the newest window to the kept ones, lag 0 first (float64).")
        .def_property_readonly("windows_seen", &WindowDistances::windows_seen)
        .def_property_readonly("log_density_scale", &WindowDistances::log_density_scale);

    py::class_<OnlineViterbiSettings>(m, "OnlineViterbiSettings")
        .def(py::init<>())
        .def_readwrite("kept_windows", &OnlineViterbiSettings::kept_windows)
        .def_readwrite("switch_cost", &OnlineViterbiSettings::switch_cost)
        .def_readwrite("max_decision_lag", &OnlineViterbiSettings::max_decision_lag);

    py::class_<OnlineViterbi>(m, "OnlineViterbi", "Online Viterbi over sliding window-states.")
        .def(py::init<const OnlineViterbiSettings&>(), py::arg("settings"))
        .def(
            "step",
            [](OnlineViterbi& self, FrameArray distances) {
                std::vector<Index> decided;
                self.step(distances.data(), static_cast<int>(distances.size()), decided);
                return to_array(decided);
            },
            py::arg("distances"), "distances[L] = d(window t-L, window t); returns switches decided (int64 windows).")
        .def(
            "finish",
            [](OnlineViterbi& self) {
                std::vector<Index> decided;
                self.finish(decided);
                return to_array(decided);
            })
        .def_property_readonly("forced_decisions", &OnlineViterbi::forced_decisions)
        .def_property_readonly("live_nodes", &OnlineViterbi::live_nodes);
}
