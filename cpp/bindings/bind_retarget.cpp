// Bindings of primctl/kinematics/retarget.hpp: conversion only. Sequences cross as (n, ...) float64 arrays.
#include <optional>
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "primctl/common/error.hpp"
#include "primctl/kinematics/retarget.hpp"
#include "configuration_arrays.hpp"
#include "settings_binding.hpp"

namespace py = pybind11;
using namespace primctl;
using namespace primctl::kinematics;

using Array = bindings::DoubleArray;

void bind_retarget(py::module_& m) {
    bindings::bind_settings<RetargetSettings>(m, "RetargetSettings", "Settings of the retargeter (see retarget.hpp).");

    py::enum_<KeyBody::Align>(m, "KeyBodyAlign")
        .value("auto", KeyBody::Align::kAuto)
        .value("bone", KeyBody::Align::kBone)
        .value("parent", KeyBody::Align::kParent)
        .value("rest", KeyBody::Align::kRest);

    py::class_<KeyBody>(m, "KeyBody", "A human link whose motion a robot link follows.")
        .def(py::init([](std::string name, std::string human_link, std::string robot_link, std::string parent,
                         double position_weight, double orientation_weight, KeyBody::Align align) {
                 return KeyBody{std::move(name), std::move(human_link), std::move(robot_link), std::move(parent),
                                position_weight, orientation_weight, align};
             }),
             py::arg("name"), py::arg("human_link"), py::arg("robot_link"), py::arg("parent") = "",
             py::arg("position_weight") = 1.0, py::arg("orientation_weight") = 0.0,
             py::arg("align") = KeyBody::Align::kAuto)
        .def_readonly("name", &KeyBody::name)
        .def_readonly("human_link", &KeyBody::human_link)
        .def_readonly("robot_link", &KeyBody::robot_link)
        .def_readonly("parent", &KeyBody::parent)
        .def_readonly("position_weight", &KeyBody::position_weight)
        .def_readonly("orientation_weight", &KeyBody::orientation_weight)
        .def_readonly("align", &KeyBody::align);

    py::class_<Foot>(m, "Foot", "A key body standing on the floor; sole points (k, 3) in its robot link's frame.")
        .def(py::init([](std::string body, const std::vector<Eigen::Vector3d>& sole) {
                 return Foot{std::move(body), sole};
             }),
             py::arg("body"), py::arg("sole"))
        .def_readonly("body", &Foot::body)
        .def_readonly("sole", &Foot::sole);

    py::class_<RetargetMap>(m, "RetargetMap", "Key bodies, feet and velocity limits of one robot's retargeting.")
        .def(py::init([](std::vector<KeyBody> bodies, std::vector<Foot> feet, const Vector& velocity_limits) {
                 return RetargetMap{std::move(bodies), std::move(feet), velocity_limits};
             }),
             py::arg("bodies"), py::arg("feet"), py::arg("velocity_limits"))
        .def_readonly("bodies", &RetargetMap::bodies)
        .def_readonly("feet", &RetargetMap::feet)
        .def_readonly("velocity_limits", &RetargetMap::velocity_limits);

    m.def(
        "joint_bounds",
        [](const BodyModel& robot, const Vector& velocity_limits) {
            const JointBounds bounds = joint_bounds(robot, velocity_limits);
            return py::make_tuple(bounds.lower, bounds.upper, bounds.velocity);
        },
        py::arg("robot"), py::arg("velocity_limits"),
        "(lower, upper, velocity) per joint: its limits (velocity 0: none), a master's narrowed so that its mimic "
        "joints stay within theirs (what the retargeter bounds each joint by; generated motion too).");
    m.def("joint_velocity_limits", &joint_velocity_limits, py::arg("urdf_xml"), py::arg("model"),
          py::arg("source") = "<urdf>",
          "Velocity limit of each joint of `model` (its joint order) as the URDF gives it; 0 where it gives none.");

    py::class_<Retargeter>(m, "Retargeter", "Human body motion to robot joint motion, frame by frame.")
        .def(py::init([](const BodyModel& human, const BodyModel& robot, const RetargetMap& map,
                         const RetargetSettings& settings, const std::optional<Configuration>& human_rest) {
                 return std::make_unique<Retargeter>(human, robot, map, settings,
                                                     human_rest ? &*human_rest : nullptr);
             }),
             py::arg("human"), py::arg("robot"), py::arg("map"), py::arg("settings") = RetargetSettings{},
             py::arg("human_rest") = std::nullopt, py::keep_alive<1, 2>(), py::keep_alive<1, 3>(),
             "human_rest: the human pose matched with the robot's rest (a Configuration; none: its zero pose)")
        .def_property_readonly("scales", &Retargeter::scales, "per key body: robot / human rest length")
        .def_property_readonly("active_joints", &Retargeter::active_joints, "robot joints the IK moves")
        .def("reset", &Retargeter::reset, "the next frame starts from the robot's rest pose again")
        .def(
            "run",
            [](Retargeter& self, const Array& base_positions, const Array& base_rotations, const Array& joints) {
                const BodyModel& human = self.human();
                const auto n =
                    bindings::configuration_count(base_positions, base_rotations, joints, human.joint_count());
                const auto B = static_cast<py::ssize_t>(self.map().bodies.size());
                bindings::ConfigurationArrays robot(n, self.robot().joint_count());
                py::array_t<double> errors({n, B}), targets({n, B, py::ssize_t(3)}), penetration(n);
                py::array_t<bool> planted({n, py::ssize_t(2)});
                py::array_t<int> iterations(n);
                auto eo = errors.mutable_unchecked<2>();
                auto to = targets.mutable_unchecked<3>();
                auto pl = planted.mutable_unchecked<2>();
                {
                    py::gil_scoped_release release;
                    Configuration human_state = human.neutral();
                    RetargetOutput output = self.make_output();
                    for (py::ssize_t i = 0; i < n; ++i) {
                        bindings::read_configuration(base_positions, base_rotations, joints, i, human_state);
                        self.step(human_state, output);
                        robot.write(i, output.robot);
                        for (py::ssize_t k = 0; k < B; ++k) {
                            eo(i, k) = output.position_errors[k];
                            for (int r = 0; r < 3; ++r) to(i, k, r) = output.targets(r, k);
                        }
                        pl(i, 0) = output.planted[0] != 0;
                        pl(i, 1) = output.planted[1] != 0;
                        penetration.mutable_at(i) = output.floor_penetration;
                        iterations.mutable_at(i) = output.iterations;
                    }
                }
                py::dict out;
                robot.into(out);
                out["position_errors"] = errors;
                out["targets"] = targets;
                out["planted"] = planted;
                out["floor_penetration"] = penetration;
                out["iterations"] = iterations;
                return out;
            },
            py::arg("base_positions"), py::arg("base_rotations"), py::arg("joints"),
            "Retargets n human configurations (base (n, 3), (n, 3, 3); joints (n, human joints), radians) in order, "
            "continuing from the previous call; returns a dict: joints (n, robot joints), base_positions, "
            "base_rotations, position_errors (n, key bodies) m, targets (n, key bodies, 3), planted (n, 2) bool, "
            "floor_penetration (n,) m, iterations (n,) int.");
}
