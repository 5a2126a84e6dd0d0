// Bindings of primctl/kinematics: conversion only. Marker arrays cross as (M, 3) (one frame) or (n, M, 3).
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>
#include <pybind11/typing.h>

#include "primctl/common/error.hpp"
#include "primctl/kinematics/body_model.hpp"
#include "primctl/kinematics/calibration.hpp"
#include "primctl/kinematics/joint_centres.hpp"
#include "primctl/kinematics/marker_ik.hpp"
#include "configuration_arrays.hpp"
#include "settings_binding.hpp"

namespace py = pybind11;
using namespace primctl;
using namespace primctl::kinematics;

namespace {

using Array = bindings::DoubleArray;

Eigen::Matrix3Xd markers_of(const Array& a, size_t expected) {
    require(a.ndim() == 2 && a.shape(1) == 3, "markers must have shape (M, 3), got ndim ", a.ndim());
    require(static_cast<size_t>(a.shape(0)) == expected, "markers: got ", a.shape(0), " rows, the marker set has ",
            expected);
    Eigen::Matrix3Xd m(3, a.shape(0));
    for (py::ssize_t i = 0; i < a.shape(0); ++i)
        for (int r = 0; r < 3; ++r) m(r, i) = a.at(i, r);
    return m;
}

// A joint-centre rule over every frame: frames (n, 8, 3) of the markers `names` -> (n, 3, 3), the three centres.
template <typename Rule>
py::array_t<double> centres_of(const Array& frames, const char* names, Rule rule) {
    require(frames.ndim() == 3 && frames.shape(1) == 8 && frames.shape(2) == 3, "frames must have shape (n, 8, 3): ",
            names);
    const Eigen::Map<const RowMatrix> rows(frames.data(), frames.shape(0), 24);
    const RowMatrix centres = rule(rows);
    py::array_t<double> out({frames.shape(0), py::ssize_t(3), py::ssize_t(3)});
    std::copy(centres.data(), centres.data() + centres.size(), out.mutable_data());
    return out;
}

// forward_kinematics over n configurations: every link's world frame and every marker's position.
py::typing::Tuple<py::array_t<double>, py::array_t<double>> forward_kinematics_arrays(
    const BodyModel& model, const Array& base_positions, const Array& base_rotations, const Array& joints) {
    const auto n = bindings::configuration_count(base_positions, base_rotations, joints, model.joint_count());
    const auto L = static_cast<py::ssize_t>(model.link_names().size());
    const auto M = static_cast<py::ssize_t>(model.markers().size());
    py::array_t<double> frames({n, L, py::ssize_t(4), py::ssize_t(4)});
    py::array_t<double> markers({n, M, py::ssize_t(3)});
    auto f = frames.mutable_unchecked<4>();
    auto mk = markers.mutable_unchecked<3>();
    {
        py::gil_scoped_release release;
        ForwardKinematics fk(model);
        Configuration c = model.neutral();
        for (py::ssize_t i = 0; i < n; ++i) {
            bindings::read_configuration(base_positions, base_rotations, joints, i, c);
            fk.compute(c);
            for (py::ssize_t l = 0; l < L; ++l) {
                const Eigen::Matrix4d t = fk.link_frame(static_cast<int>(l)).matrix();
                for (int r = 0; r < 4; ++r)
                    for (int k = 0; k < 4; ++k) f(i, l, r, k) = t(r, k);
            }
            for (py::ssize_t q = 0; q < M; ++q)
                for (int r = 0; r < 3; ++r) mk(i, q, r) = fk.markers()(r, q);
        }
    }
    return py::make_tuple(frames, markers);
}

// calibrate on arrays: the trial's and the landmarks' frames as the core takes them, without the GIL.
CalibrationResult calibrate_arrays(const BodyModel& model, const Array& frames,
                                   const CalibrationSettings& settings, const IkSettings& ik,
                                   const Vector& standing_joints, const std::vector<Marker>& landmarks,
                                   const std::optional<Array>& landmark_frames,
                                   const std::vector<std::pair<std::string, std::string>>& feet,
                                   const std::vector<HingeMarker>& hinge_markers) {
    require(frames.ndim() == 3 && frames.shape(2) == 3, "frames must have shape (n, M, 3), got ndim ",
            frames.ndim());
    const Eigen::Map<const RowMatrix> rows(frames.data(), frames.shape(0), frames.shape(1) * 3);
    RowMatrix points;
    if (!landmarks.empty()) {
        require(landmark_frames.has_value() && landmark_frames->ndim() == 3 && landmark_frames->shape(2) == 3,
                "landmark_frames must have shape (n, landmarks, 3)");
        points = Eigen::Map<const RowMatrix>(landmark_frames->data(), landmark_frames->shape(0),
                                             landmark_frames->shape(1) * 3);
    }
    py::gil_scoped_release release;
    return calibrate(model, rows, settings, ik, standing_joints, landmarks, points, feet, hinge_markers);
}

// MarkerIk.solve_sequence: the frames tracked in order, each one's pose and fit into arrays.
py::dict solve_sequence(MarkerIk& self, const Array& observed, Configuration& state) {
    require(observed.ndim() == 3 && observed.shape(2) == 3, "observed must have shape (n, M, 3)");
    const auto n = observed.shape(0), M = observed.shape(1);
    require(static_cast<size_t>(M) == self.model().markers().size(), "observed has ", M,
            " markers per frame, the marker set ", self.model().markers().size());
    bindings::ConfigurationArrays solved(n, self.model().joint_count());
    py::array_t<double> rms(n), max_error(n), errors({n, M});
    py::array_t<int> status(n), iterations(n), used(n), worst(n);
    auto er = errors.mutable_unchecked<2>();
    {
        py::gil_scoped_release release;
        Eigen::Matrix3Xd frame(3, M);
        for (py::ssize_t i = 0; i < n; ++i) {
            for (py::ssize_t q = 0; q < M; ++q)
                for (int r = 0; r < 3; ++r) frame(r, q) = observed.at(i, q, r);
            const IkResult res = self.track(frame, state);
            status.mutable_at(i) = static_cast<int>(res.status);
            iterations.mutable_at(i) = res.iterations;
            used.mutable_at(i) = res.markers_used;
            rms.mutable_at(i) = res.rms;
            max_error.mutable_at(i) = res.max_error;
            worst.mutable_at(i) = res.worst_marker;
            for (py::ssize_t q = 0; q < M; ++q) er(i, q) = self.marker_errors()[q];
            solved.write(i, state);
        }
    }
    py::dict out;
    solved.into(out);
    out["status"] = status;
    out["iterations"] = iterations;
    out["markers_used"] = used;
    out["rms"] = rms;
    out["max_error"] = max_error;
    out["worst_marker"] = worst;
    out["marker_errors"] = errors;
    return out;
}

// The body model, its poses and their forward kinematics.
void bind_body_model(py::module_& m) {
    py::class_<Marker>(m, "Marker")
        .def(py::init([](std::string name, std::string link, Eigen::Vector3d offset, double weight, double prior) {
                 return Marker{std::move(name), std::move(link), offset, weight, prior};
             }),
             py::arg("name"), py::arg("link"), py::arg("offset"), py::arg("weight") = 1.0, py::arg("prior") = 1.0,
             "offset: (3,) metres in the link frame; prior: factor on calibration.offset_prior_frames")
        .def_readonly("name", &Marker::name)
        .def_readonly("link", &Marker::link)
        .def_readonly("offset", &Marker::offset)
        .def_readonly("weight", &Marker::weight)
        .def_readonly("prior", &Marker::prior);

    py::class_<Configuration>(m, "Configuration", "Floating-base pose and joint values.")
        .def(py::init<>())
        .def_property(
            "base_position", [](const Configuration& c) { return c.base.position; },
            [](Configuration& c, const Eigen::Vector3d& p) { c.base.position = p; })
        .def_property(
            "base_rotation", [](const Configuration& c) { return c.base.rotation; },
            [](Configuration& c, const Eigen::Matrix3d& r) { c.base.rotation = r; })
        .def_readwrite("joints", &Configuration::joints);

    py::class_<JointMimic>(m, "JointMimic", "A mimic joint: value = multiplier * master + offset (joint indices).")
        .def_readonly("joint", &JointMimic::joint)
        .def_readonly("master", &JointMimic::master)
        .def_readonly("multiplier", &JointMimic::multiplier)
        .def_readonly("offset", &JointMimic::offset);

    py::class_<BodyModel>(m, "BodyModel", "A URDF body (floating base at the root link) with its marker set.")
        .def_static("from_urdf", &BodyModel::from_urdf, py::arg("urdf_xml"), py::arg("source") = "<urdf>")
        .def_static("from_urdf_file", &BodyModel::from_urdf_file, py::arg("path"))
        .def_property_readonly("name", &BodyModel::name)
        .def_property_readonly("root_link", &BodyModel::root_link)
        .def_property_readonly("joint_names", &BodyModel::joint_names)
        .def_property_readonly("lower_limits", &BodyModel::lower_limits)
        .def_property_readonly("upper_limits", &BodyModel::upper_limits)
        .def_property_readonly("link_names", &BodyModel::link_names)
        .def("parent_link", &BodyModel::parent_link, py::arg("link"))
        .def("set_markers", &BodyModel::set_markers, py::arg("markers"))
        .def("set_coupled_joints", &BodyModel::set_coupled_joints, py::arg("pairs"),
             "Pairs of joint indices the IK holds to bend alike (ik.coupling_mm_per_deg), one below the other.")
        .def("couple_spine", &BodyModel::couple_spine,
             "couples a CMU skeleton's spine (the same axis of lowerback-upperback and upperback-thorax), as every "
             "reader of a human body model does")
        .def_property_readonly("coupled_joints", &BodyModel::coupled_joints)
        .def_property_readonly("mimics", &BodyModel::mimics,
                               "The URDF's mimic joints, each following a joint that mimics none.")
        .def_property_readonly("markers", &BodyModel::markers)
        .def("neutral", &BodyModel::neutral)
        .def("joint_axis", &BodyModel::joint_axis, py::arg("link"),
             "The axis of the link's joint in the link's own frame, (3,); zero for a fixed joint and the root.")
        .def("origin_in_parent", &BodyModel::origin_in_parent, py::arg("link"),
             "Where the link's joint sits in its parent link's frame, (3,) metres.")
        .def("scaled", &BodyModel::scaled, py::arg("link_scales"),
             "A copy with link l's children joints moved to link_scales[l] (one per link, float64) times their place.");

    m.def("forward_kinematics", &forward_kinematics_arrays, py::arg("model"), py::arg("base_positions"),
          py::arg("base_rotations"), py::arg("joints"),
          "World frames of every link (n, links, 4, 4) and marker positions (n, markers, 3) for n configurations.");
}

// The marker IK, its settings and results.
void bind_marker_ik(py::module_& m) {
    py::enum_<IkStatus>(m, "IkStatus")
        .value("converged", IkStatus::kConverged)
        .value("max_iterations", IkStatus::kMaxIterations)
        .value("too_few_markers", IkStatus::kTooFewMarkers)
        .value("poor_fit", IkStatus::kPoorFit);

    bindings::bind_settings<IkSettings>(m, "IkSettings", "Settings of the marker IK (see marker_ik.hpp).");

    py::class_<IkResult>(m, "IkResult")
        .def_readonly("status", &IkResult::status)
        .def_readonly("iterations", &IkResult::iterations)
        .def_readonly("markers_used", &IkResult::markers_used)
        .def_readonly("rms", &IkResult::rms)
        .def_readonly("max_error", &IkResult::max_error)
        .def_readonly("worst_marker", &IkResult::worst_marker);

    py::class_<MarkerIk>(m, "MarkerIk", "Levenberg-Marquardt marker IK, warm-started frame to frame.")
        .def(py::init<const BodyModel&, const IkSettings&>(), py::arg("model"), py::arg("settings") = IkSettings{})
        .def(
            "solve",
            [](MarkerIk& self, const Array& observed, Configuration& state) {
                const Eigen::Matrix3Xd o = markers_of(observed, self.model().markers().size());
                return self.solve(o, state);
            },
            py::arg("observed"), py::arg("state"), "observed (M, 3) float64, NaN rows occluded; updates state.")
        // A copy: a property's default, a view of the solver's buffer, changes under whoever kept it at the next solve.
        .def_property_readonly(
            "marker_errors", [](const MarkerIk& self) { return Vector(self.marker_errors()); },
            "After solve(): each marker's distance to the model's (M,) metres, NaN unused.")
        .def(
            "initialize",
            [](MarkerIk& self, const Array& observed, Configuration& state) {
                return self.initialize(markers_of(observed, self.model().markers().size()), state);
            },
            py::arg("observed"), py::arg("state"))
        .def(
            "rigid_fit",
            [](MarkerIk& self, const Array& observed, Configuration& state) {
                return self.rigid_fit(markers_of(observed, self.model().markers().size()), state);
            },
            py::arg("observed"), py::arg("state"),
            "The base placed by Kabsch on the visible markers, joints as they are; False when fewer than 3 are seen.")
        .def("solve_sequence", &solve_sequence, py::arg("observed"), py::arg("state"),
             "Solves n frames (n, M, 3) in order from `state` (updated); returns a dict of arrays: joints (n, J), "
             "base_positions (n, 3), base_rotations (n, 3, 3), status, iterations, markers_used, worst_marker (n,) "
             "int, rms, max_error (n,) metres, marker_errors (n, M) metres (NaN: not used).")
        .def("set_joint_coupling", &MarkerIk::set_joint_coupling, py::arg("pairs"), py::arg("weight"),
             "Adds weight (q_a - q_b)^2 to the cost for each pair (a, b) of joint indices, one below the other.")
        .def("set_pose_prior", &MarkerIk::set_pose_prior, py::arg("weights"),
             "Adds sum_j weights[j] q_j^2 to the cost (weights (joints,) float64, m^2 per rad^2; zeros: none).")
        .def("jacobian", &MarkerIk::jacobian, py::arg("state"),
             "3M x (6 + joints) marker Jacobian: base translation, base rotation vector, joints.");
}

// Subject calibration: its settings and results, the foot's frame, the calibrated model.
void bind_calibration(py::module_& m) {
    bindings::bind_settings<CalibrationSettings>(m, "CalibrationSettings",
                                                 "Settings of subject calibration (see calibration.hpp).");

    py::class_<CalibrationResult>(m, "CalibrationResult", "A subject's fitted marker offsets and segment scales.")
        .def_readonly("markers", &CalibrationResult::markers)
        .def_readonly("link_scales", &CalibrationResult::link_scales)
        .def_readonly("frame_error_before_mm", &CalibrationResult::frame_error_before_mm)
        .def_readonly("frame_error_after_mm", &CalibrationResult::frame_error_after_mm)
        .def_readonly("marker_error_before_mm", &CalibrationResult::marker_error_before_mm)
        .def_readonly("marker_error_after_mm", &CalibrationResult::marker_error_after_mm)
        .def_readonly("round_median_mm", &CalibrationResult::round_median_mm)
        .def_readonly("link_origins", &CalibrationResult::link_origins)
        .def_readonly("landmark_error_after_mm", &CalibrationResult::landmark_error_after_mm)
        .def_readonly("fitted_frames", &CalibrationResult::fitted_frames)
        .def_readonly("feet", &CalibrationResult::feet)
        .def_readonly("hinge_markers", &CalibrationResult::hinge_markers)
        .def_readonly("lower_limits", &CalibrationResult::lower_limits)
        .def_readonly("upper_limits", &CalibrationResult::upper_limits);
    py::class_<HingeMarker>(m, "HingeMarker", "A marker held at its distance from a hinge along its axis "
                                              "(calibration.hpp).")
        .def(py::init([](std::string marker, std::string link, double distance) {
                 return HingeMarker{std::move(marker), std::move(link), distance};
             }),
             py::arg("marker"), py::arg("link"), py::arg("distance"))
        .def_readwrite("marker", &HingeMarker::marker)
        .def_readwrite("link", &HingeMarker::link)
        .def_readwrite("distance", &HingeMarker::distance);
    py::class_<HingeMarkerFit>(m, "HingeMarkerFit", "What calibration did with a HingeMarker (calibration.hpp).")
        .def_readonly("marker", &HingeMarkerFit::marker)
        .def_readonly("given_mm", &HingeMarkerFit::given_mm)
        .def_readonly("fitted_mm", &HingeMarkerFit::fitted_mm)
        .def_readonly("reason", &HingeMarkerFit::reason);
    py::class_<FootFrame>(m, "FootFrame", "How calibration set a foot's pitch (align_foot).")
        .def_readonly("link", &FootFrame::link)
        .def_readonly("turned_deg", &FootFrame::turned_deg)
        .def_readonly("reason", &FootFrame::reason);
    m.def(
        "align_foot",
        [](const BodyModel& model, std::vector<Marker> markers, const std::string& heel, const std::string& toe) {
            const FootFrame frame = align_foot(model, markers, heel, toe);
            return py::make_tuple(markers, frame);
        },
        py::arg("model"), py::arg("markers"), py::arg("heel"), py::arg("toe"),
        "(markers, FootFrame): the markers with the foot's turned about its joint so that the heel-to-toe line is "
        "square to the shank at the zero pose, as Plug-in Gait's plantarflexion offset (calibration.hpp).");

    m.def(
        "calibrate", &calibrate_arrays,
        py::arg("model"), py::arg("frames"), py::arg("settings") = CalibrationSettings{}, py::arg("ik") = IkSettings{},
        py::arg("standing_joints") = Vector(), py::arg("landmarks") = std::vector<Marker>(),
        py::arg("landmark_frames") = py::none(), py::arg("feet") = std::vector<std::pair<std::string, std::string>>(),
        py::arg("hinge_markers") = std::vector<HingeMarker>(),
        "Fits the marker offsets and segment scales of `model` to a trial: frames (n, M, 3) float64 metres in the "
        "model's marker order, NaN occluded; standing_joints (joints,) float64: 1 for the joints a static trial "
        "holds at the zero pose (settings.standing_prior_mm_per_deg), empty for none; landmarks: Markers whose "
        "offsets are held (joint centres), observed in landmark_frames (n, landmarks, 3) float64 metres; feet: "
        "(heel, toe) marker names of each foot whose pitch align_foot sets (the result's feet); hinge_markers: "
        "HingeMarkers held at their distance along their hinge's axis (settings.hinge_marker_prior_frames; the "
        "result's hinge_markers).");
    m.def("calibrated_model", &calibrated_model, py::arg("model"), py::arg("result"),
          "The model scaled and given the fitted markers.");
}

// Plug-in Gait's joint centres from the markers and the subject's measurements.
void bind_joint_centres(py::module_& m) {
    py::class_<LegMeasurements>(m, "LegMeasurements", "A leg's Plug-in Gait measurements, mm (0: not measured).")
        .def(py::init<>())
        .def_readwrite("leg_length_mm", &LegMeasurements::leg_length_mm)
        .def_readwrite("asis_trochanter_mm", &LegMeasurements::asis_trochanter_mm)
        .def_readwrite("knee_width_mm", &LegMeasurements::knee_width_mm)
        .def_readwrite("ankle_width_mm", &LegMeasurements::ankle_width_mm);
    py::class_<LegCentreSettings>(m, "LegCentreSettings", "The subject's measurements for the leg centres "
                                                          "(joint_centres.hpp).")
        .def(py::init<>())
        .def_readwrite("inter_asis_mm", &LegCentreSettings::inter_asis_mm)
        .def_readwrite("left", &LegCentreSettings::left)
        .def_readwrite("right", &LegCentreSettings::right)
        .def_readwrite("marker_diameter_mm", &LegCentreSettings::marker_diameter_mm)
        .def_readwrite("default_knee_width_mm", &LegCentreSettings::default_knee_width_mm)
        .def_readwrite("default_ankle_width_mm", &LegCentreSettings::default_ankle_width_mm);
    m.def(
        "leg_centres",
        [](const Array& frames, bool left, const LegCentreSettings& settings) {
            return centres_of(frames, "LASI, RASI, LPSI, RPSI, THI, KNE, TIB, ANK",
                              [&](const auto& rows) { return leg_centres(rows, left, settings); });
        },
        py::arg("frames"), py::arg("left"), py::arg("settings") = LegCentreSettings{},
        "Plug-in Gait's hip, knee and ankle centres of one leg in every frame: frames (n, 8, 3) metres (LASI, "
        "RASI, LPSI, RPSI and the leg's THI, KNE, TIB, ANK; NaN missing) -> (n, 3, 3): hip, knee, ankle.");
    py::class_<ArmMeasurements>(m, "ArmMeasurements", "An arm's Plug-in Gait measurements, mm (0: not measured).")
        .def(py::init<>())
        .def_readwrite("shoulder_offset_mm", &ArmMeasurements::shoulder_offset_mm)
        .def_readwrite("elbow_width_mm", &ArmMeasurements::elbow_width_mm)
        .def_readwrite("wrist_width_mm", &ArmMeasurements::wrist_width_mm);
    py::class_<ArmCentreSettings>(m, "ArmCentreSettings", "The subject's measurements for the arm centres "
                                                          "(joint_centres.hpp).")
        .def(py::init<>())
        .def_readwrite("left", &ArmCentreSettings::left)
        .def_readwrite("right", &ArmCentreSettings::right)
        .def_readwrite("marker_diameter_mm", &ArmCentreSettings::marker_diameter_mm)
        .def_readwrite("default_shoulder_offset_mm", &ArmCentreSettings::default_shoulder_offset_mm)
        .def_readwrite("default_elbow_width_mm", &ArmCentreSettings::default_elbow_width_mm)
        .def_readwrite("default_wrist_width_mm", &ArmCentreSettings::default_wrist_width_mm);
    m.def(
        "arm_centres",
        [](const Array& frames, bool left, const ArmCentreSettings& settings) {
            return centres_of(frames, "C7, T10, CLAV, STRN, SHO, ELB, WRA, WRB",
                              [&](const auto& rows) { return arm_centres(rows, left, settings); });
        },
        py::arg("frames"), py::arg("left"), py::arg("settings") = ArmCentreSettings{},
        "Plug-in Gait's shoulder, elbow and wrist centres of one arm in every frame: frames (n, 8, 3) metres (C7, "
        "T10, CLAV, STRN and the arm's SHO, ELB, WRA, WRB; NaN missing) -> (n, 3, 3): shoulder, elbow, wrist.");
    m.def("elbow_marker_distance", &elbow_marker_distance, py::arg("settings"), py::arg("left"),
          "The elbow marker's distance from the elbow's centre along the flexion axis, metres: half the elbow's "
          "width (the arm's measurement, else the adults' typical) plus the marker's radius.");
}

}  // namespace

void bind_kinematics(py::module_& m) {
    bind_body_model(m);
    bind_marker_ik(m);
    bind_calibration(m);
    bind_joint_centres(m);
}
