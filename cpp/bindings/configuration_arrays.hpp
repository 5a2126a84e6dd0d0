#pragma once
// Sequences of body configurations as numpy arrays: base positions (n, 3), base rotations (n, 3, 3) and joints
// (n, J), float64, read into and written from kinematics::Configuration. Conversion only.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include "primctl/common/error.hpp"
#include "primctl/kinematics/body_model.hpp"

namespace primctl::bindings {

namespace py = pybind11;
using DoubleArray = py::array_t<double, py::array::c_style | py::array::forcecast>;

// The frame count n, after checking the three arrays' shapes against each other and `joint_count`.
inline py::ssize_t configuration_count(const DoubleArray& base_positions, const DoubleArray& base_rotations,
                                       const DoubleArray& joints, int joint_count) {
    require(joints.ndim() == 2 && joints.shape(1) == joint_count, "joints must have shape (n, ", joint_count, ")");
    const auto n = joints.shape(0);
    require(base_positions.ndim() == 2 && base_positions.shape(0) == n && base_positions.shape(1) == 3,
            "base_positions must have shape (n, 3)");
    require(base_rotations.ndim() == 3 && base_rotations.shape(0) == n && base_rotations.shape(1) == 3 &&
                base_rotations.shape(2) == 3,
            "base_rotations must have shape (n, 3, 3)");
    return n;
}

// Frame i of the arrays into `c` (sized for the model); safe without the GIL.
inline void read_configuration(const DoubleArray& base_positions, const DoubleArray& base_rotations,
                               const DoubleArray& joints, py::ssize_t i, kinematics::Configuration& c) {
    for (int r = 0; r < 3; ++r) {
        c.base.position[r] = base_positions.at(i, r);
        for (int k = 0; k < 3; ++k) c.base.rotation(r, k) = base_rotations.at(i, r, k);
    }
    for (Index j = 0; j < c.joints.size(); ++j) c.joints[j] = joints.at(i, j);
}

// The three output arrays of n configurations of J joints, written frame by frame (without the GIL).
class ConfigurationArrays {
public:
    ConfigurationArrays(py::ssize_t n, py::ssize_t joints)
        : joints_({n, joints}), positions_({n, py::ssize_t(3)}), rotations_({n, py::ssize_t(3), py::ssize_t(3)}),
          jo_(joints_.mutable_unchecked<2>()), po_(positions_.mutable_unchecked<2>()),
          ro_(rotations_.mutable_unchecked<3>()) {}

    void write(py::ssize_t i, const kinematics::Configuration& c) {
        for (py::ssize_t j = 0; j < jo_.shape(1); ++j) jo_(i, j) = c.joints[j];
        for (int r = 0; r < 3; ++r) {
            po_(i, r) = c.base.position[r];
            for (int k = 0; k < 3; ++k) ro_(i, r, k) = c.base.rotation(r, k);
        }
    }

    // Adds "joints", "base_positions" and "base_rotations" to `out`.
    void into(py::dict& out) const {
        out["joints"] = joints_;
        out["base_positions"] = positions_;
        out["base_rotations"] = rotations_;
    }

private:
    py::array_t<double> joints_, positions_, rotations_;
    py::detail::unchecked_mutable_reference<double, 2> jo_, po_;
    py::detail::unchecked_mutable_reference<double, 3> ro_;
};

}  // namespace primctl::bindings
