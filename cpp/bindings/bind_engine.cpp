// Bindings of primctl/engine: conversion only.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "primctl/common/error.hpp"
#include "primctl/engine/learner.hpp"
#include "primctl/engine/marker_learner.hpp"
#include "primctl/engine/snapshot.hpp"
#include "primctl/kinematics/calibration.hpp"
#include "primctl/kinematics/retarget.hpp"
#include "settings_binding.hpp"

namespace py = pybind11;
using namespace primctl;
using namespace primctl::engine;

namespace {
using FrameArray = py::array_t<double, py::array::c_style | py::array::forcecast>;

// What spans the settings structs: their ranges by table, and their text for primd's configuration file.
template <typename... Settings>
void bind_setting_tables(py::module_& m) {
    m.def(
        "setting_ranges",
        [] {
            py::dict out;
            (..., [&] {
                py::dict table;
                for (const auto& r : setting_ranges<Settings>()) table[py::str(r.name)] = r;
                out[table_of<Settings>().name] = table;
            }());
            return out;
        },
        "The core's allowed ranges, {'segmentation' | 'tree' | 'recognition' | 'learner' | 'generation' | 'ik' | "
        "'calibration' | 'retarget': {setting: SettingRange}}: "
        "the settings structs refuse values outside them (primctl::Error naming the setting, value and range).");
    (m.def("settings_text", [](const Settings& settings) { return settings_text(settings); }, py::arg("settings"),
           "The settings as primd's configuration file takes them: one '<table>.<name> = <value>' line per field."),
     ...);
}
}  // namespace

void bind_engine(py::module_& m) {
    py::class_<SettingRange>(m, "SettingRange", "The allowed range of a numeric setting (defined in the core).")
        .def_readonly("name", &SettingRange::name)
        .def_readonly("min", &SettingRange::min)
        .def_readonly("max", &SettingRange::max)
        .def_readonly("min_open", &SettingRange::min_open)
        .def_readonly("max_open", &SettingRange::max_open)
        .def("contains", &SettingRange::contains, py::arg("value"))
        .def_property_readonly("text", &SettingRange::text)
        .def("__repr__", [](const SettingRange& r) { return "<SettingRange " + r.name + " " + r.text() + ">"; });
    bindings::bind_settings<RecognitionSettings>(m, "RecognitionSettings",
                                                 "Settings of recognition while moving (see recognizer.hpp).");
    bindings::bind_settings<LearnerSettings>(m, "LearnerSettings", "Settings of the learner (see learner.hpp).");
    bind_setting_tables<segmentation::SegmenterSettings, clustering::TreeSettings, RecognitionSettings,
                        LearnerSettings, hmm::GenerationSettings, kinematics::IkSettings,
                        kinematics::CalibrationSettings, kinematics::RetargetSettings>(m);

    py::enum_<EventKind>(m, "EventKind")
        .value("segment", EventKind::kSegment)
        .value("primitive_formed", EventKind::kPrimitiveFormed)
        .value("recognized", EventKind::kRecognized)
        .value("transition", EventKind::kTransition)
        .value("recognizing", EventKind::kRecognizing)
        .value("prediction", EventKind::kPrediction);

    py::class_<Event>(m, "Event")
        .def_readonly("kind", &Event::kind)
        .def_readonly("segment", &Event::segment)
        .def_readonly("start", &Event::start)
        .def_readonly("end", &Event::end)
        .def_readonly("decided", &Event::decided)
        .def_readonly("node", &Event::node)
        .def_readonly("parent", &Event::parent)
        .def_readonly("distance", &Event::distance)
        .def_readonly("recognized", &Event::recognized)
        .def_readonly("learned", &Event::learned)
        .def_readonly("from_", &Event::from)
        .def_readonly("to", &Event::to)
        .def_readonly("count", &Event::count)
        .def_readonly("members", &Event::members)
        .def_readonly("frame", &Event::frame)
        .def_readonly("probability", &Event::probability)
        .def_readonly("next", &Event::next);

    py::class_<Learner>(m, "Learner", "Segmentation -> primitive tree -> primitive graph over one stream.")
        .def(py::init<const LearnerSettings&>(), py::arg("settings"))
        .def(py::init<const LearnerSettings&, clustering::PrimitiveTree, graph::PrimitiveGraph, int, Index>(),
             py::arg("settings"), py::arg("tree"), py::arg("graph"), py::arg("last_primitive"),
             py::arg("first_segment"))
        .def(
            "step",
            [](Learner& self, FrameArray frame) {
                require(frame.ndim() == 1, "step() takes one frame (1-D array), got ", frame.ndim(), " dimensions");
                LearnerOutput out;
                py::gil_scoped_release release;
                self.step(frame.data(), static_cast<int>(frame.shape(0)), out);
                return out.events;
            },
            py::arg("frame"), "Feeds one frame (float64, (input_width,)); returns the events it completed.")
        .def(
            "run",
            [](Learner& self, FrameArray frames, py::object on_events) {
                require(frames.ndim() == 2, "run() takes frames as a 2-D array (n, input_width), got ",
                        frames.ndim(), " dimensions");
                std::vector<Event> all;
                LearnerOutput out;
                const int width = static_cast<int>(frames.shape(1));
                for (py::ssize_t i = 0; i < frames.shape(0); ++i) {
                    {
                        py::gil_scoped_release release;
                        self.step(frames.data(i, 0), width, out);
                    }
                    if (out.events.empty()) continue;
                    if (on_events.is_none()) {
                        all.insert(all.end(), out.events.begin(), out.events.end());
                    } else {
                        on_events(static_cast<Index>(i), out.events);
                    }
                }
                return all;
            },
            py::arg("frames"), py::arg("on_events") = py::none(),
            "Feeds (n, input_width) float64 frames. With on_events(frame_index, events) the events are handed over "
            "as they happen (and none returned); otherwise all are returned.")
        .def(
            "finish",
            [](Learner& self) {
                LearnerOutput out;
                py::gil_scoped_release release;
                self.finish(out);
                return out.events;
            },
            "Ends the stream and places the last segments; returns their events.")
        .def_property_readonly("tree", &Learner::tree, py::return_value_policy::reference_internal)
        .def_property_readonly("graph", &Learner::graph, py::return_value_policy::reference_internal)
        .def_property_readonly("segmenter", &Learner::segmenter, py::return_value_policy::reference_internal)
        .def_property_readonly("last_primitive", &Learner::last_primitive)
        .def_property_readonly("next_segment", &Learner::next_segment);

    m.def(
        "write_snapshot",
        [](const clustering::PrimitiveTree& tree, const graph::PrimitiveGraph& graph, int last_primitive,
           Index next_segment) {
            SnapshotDelta delta;
            const auto bytes = write_snapshot(tree, graph, last_primitive, next_segment, delta);
            return py::bytes(reinterpret_cast<const char*>(bytes.data()), bytes.size());
        },
        py::arg("tree"), py::arg("graph"), py::arg("last_primitive"), py::arg("next_segment"),
        "The whole learned state as bytes (the engine's snapshot format).");

    py::class_<SnapshotFollower>(m, "SnapshotReader",
                                 "Follows a stream of snapshots, sharing exemplars between them "
                                 "(engine::SnapshotFollower).")
        .def(py::init<>())
        .def(
            "read",
            [](SnapshotFollower& self, const py::bytes& data) {
                const std::string raw = data;
                State s = self.read(reinterpret_cast<const std::uint8_t*>(raw.data()), raw.size());
                py::dict out;
                out["dimension"] = s.dimension;
                out["last_primitive"] = s.last_primitive;
                out["next_segment"] = s.next_segment;
                out["nodes"] = s.nodes;
                out["edges"] = s.edges;
                return out;
            },
            py::arg("data"), "Decodes one snapshot: dict with dimension, last_primitive, next_segment, nodes, edges.")
        .def_property_readonly("exemplars_held", &SnapshotFollower::exemplars_held);

    py::class_<MarkerLearner>(m, "MarkerLearner", "Marker frames -> IK -> Learner.")
        .def(py::init<const kinematics::BodyModel&, const kinematics::IkSettings&, const LearnerSettings&>(),
             py::arg("model"), py::arg("ik"), py::arg("settings"), py::keep_alive<1, 2>())
        .def(py::init<const kinematics::BodyModel&, const kinematics::IkSettings&, const LearnerSettings&,
                      clustering::PrimitiveTree, graph::PrimitiveGraph, int, Index>(),
             py::arg("model"), py::arg("ik"), py::arg("settings"), py::arg("tree"), py::arg("graph"),
             py::arg("last_primitive"), py::arg("first_segment"), py::keep_alive<1, 2>())
        .def(
            "run",
            [](MarkerLearner& self, FrameArray markers, py::object on_events) {
                require(markers.ndim() == 3 && markers.shape(2) == 3, "run() takes markers as (n, M, 3), got ndim ",
                        markers.ndim());
                const auto n = markers.shape(0), M = markers.shape(1);
                std::vector<Event> all;
                LearnerOutput out;
                Eigen::Matrix3Xd frame(3, M);
                py::array_t<double> rms(n);
                py::array_t<int> status(n);
                for (py::ssize_t i = 0; i < n; ++i) {
                    MarkerStepResult r;
                    {
                        py::gil_scoped_release release;
                        for (py::ssize_t q = 0; q < M; ++q)
                            for (int c = 0; c < 3; ++c) frame(c, q) = markers.at(i, q, c);
                        r = self.step(frame, out);
                    }
                    rms.mutable_at(i) = r.ik.rms;
                    status.mutable_at(i) = static_cast<int>(r.ik.status);
                    if (out.events.empty()) continue;
                    if (on_events.is_none()) all.insert(all.end(), out.events.begin(), out.events.end());
                    else on_events(static_cast<Index>(i), out.events);
                }
                return py::make_tuple(all, rms, status);
            },
            py::arg("markers"), py::arg("on_events") = py::none(),
            "Feeds (n, M, 3) marker frames; returns (events unless on_events, IK rms per frame, IK status per frame).")
        .def(
            "finish",
            [](MarkerLearner& self) {
                LearnerOutput out;
                py::gil_scoped_release release;
                self.finish(out);
                return out.events;
            })
        .def_property_readonly("learner", &MarkerLearner::learner, py::return_value_policy::reference_internal)
        .def_property_readonly("configuration", &MarkerLearner::configuration)
        .def_property_readonly("tracking", &MarkerLearner::tracking);
}
