// Bindings of primctl/kinematics/retarget.hpp: conversion only. Sequences cross as (n, ...) float64 arrays.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "primctl/common/error.hpp"
#include "primctl/kinematics/retarget.hpp"
#include "settings_binding.hpp"

namespace py = pybind11;
using namespace primctl;
using namespace primctl::kinematics;

namespace {

using Array = py::array_t<double, py::array::c_style | py::array::forcecast>;

}  // namespace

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

    m.def("joint_velocity_limits", &joint_velocity_limits, py::arg("urdf_xml"), py::arg("model"),
          py::arg("source") = "<urdf>",
          "Velocity limit of each joint of `model` (its joint order) as the URDF gives it; 0 where it gives none.");

    py::class_<Retargeter>(m, "Retargeter", "Human body motion to robot joint motion, frame by frame.")
        .def(py::init<const BodyModel&, const BodyModel&, const RetargetMap&, const RetargetSettings&>(),
             py::arg("human"), py::arg("robot"), py::arg("map"), py::arg("settings") = RetargetSettings{},
             py::keep_alive<1, 2>(), py::keep_alive<1, 3>())
        .def_property_readonly("scales", &Retargeter::scales, "per key body: robot / human rest length")
        .def_property_readonly("active_joints", &Retargeter::active_joints, "robot joints the IK moves")
        .def("reset", &Retargeter::reset, "the next frame starts from the robot's rest pose again")
        .def(
            "run",
            [](Retargeter& self, const Array& base_positions, const Array& base_rotations, const Array& joints) {
                const BodyModel& human = self.human();
                const BodyModel& robot = self.robot();
                require(joints.ndim() == 2 && joints.shape(1) == human.joint_count(), "joints must have shape (n, ",
                        human.joint_count(), ")");
                const auto n = joints.shape(0);
                require(base_positions.ndim() == 2 && base_positions.shape(0) == n && base_positions.shape(1) == 3,
                        "base_positions must have shape (n, 3)");
                require(base_rotations.ndim() == 3 && base_rotations.shape(0) == n && base_rotations.shape(1) == 3 &&
                            base_rotations.shape(2) == 3,
                        "base_rotations must have shape (n, 3, 3)");
                const auto J = static_cast<py::ssize_t>(robot.joint_count());
                const auto B = static_cast<py::ssize_t>(self.map().bodies.size());
                py::array_t<double> out_joints({n, J}), out_positions({n, py::ssize_t(3)}),
                    out_rotations({n, py::ssize_t(3), py::ssize_t(3)}), errors({n, B}),
                    targets({n, B, py::ssize_t(3)}), penetration(n);
                py::array_t<bool> planted({n, py::ssize_t(2)});
                py::array_t<int> iterations(n);
                auto jo = out_joints.mutable_unchecked<2>();
                auto po = out_positions.mutable_unchecked<2>();
                auto ro = out_rotations.mutable_unchecked<3>();
                auto eo = errors.mutable_unchecked<2>();
                auto to = targets.mutable_unchecked<3>();
                auto pl = planted.mutable_unchecked<2>();
                {
                    py::gil_scoped_release release;
                    Configuration human_state = human.neutral();
                    RetargetOutput output = self.make_output();
                    for (py::ssize_t i = 0; i < n; ++i) {
                        for (int r = 0; r < 3; ++r) {
                            human_state.base.position[r] = base_positions.at(i, r);
                            for (int k = 0; k < 3; ++k) human_state.base.rotation(r, k) = base_rotations.at(i, r, k);
                        }
                        for (int j = 0; j < human.joint_count(); ++j) human_state.joints[j] = joints.at(i, j);
                        self.step(human_state, output);
                        for (py::ssize_t j = 0; j < J; ++j) jo(i, j) = output.robot.joints[j];
                        for (int r = 0; r < 3; ++r) {
                            po(i, r) = output.robot.base.position[r];
                            for (int k = 0; k < 3; ++k) ro(i, r, k) = output.robot.base.rotation(r, k);
                        }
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
                out["joints"] = out_joints;
                out["base_positions"] = out_positions;
                out["base_rotations"] = out_rotations;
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
