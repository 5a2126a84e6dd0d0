// The primctl._core extension: one bind_<stage>() per C++ module, nothing else here.
#include <pybind11/pybind11.h>

#include "primctl/common/error.hpp"

namespace py = pybind11;

void bind_segmentation(py::module_& m);
void bind_hmm(py::module_& m);
void bind_clustering(py::module_& m);
void bind_graph(py::module_& m);
void bind_engine(py::module_& m);
void bind_kinematics(py::module_& m);
void bind_retarget(py::module_& m);

PYBIND11_MODULE(_core, m) {
    m.doc() = "primctl's C++ core (segmentation, ...); use it through the primctl package.";
    m.attr("__version__") = PRIMCTL_VERSION;
    py::register_exception<primctl::Error>(m, "CoreError", PyExc_ValueError);
    bind_segmentation(m);
    bind_hmm(m);
    bind_clustering(m);
    bind_graph(m);
    bind_engine(m);
    bind_kinematics(m);
    bind_retarget(m);
}
