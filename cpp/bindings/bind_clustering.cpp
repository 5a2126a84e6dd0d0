// Bindings of primctl/clustering: conversion only.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "primctl/clustering/primitive_tree.hpp"
#include "primctl/common/error.hpp"
#include "settings_binding.hpp"

namespace py = pybind11;
using namespace primctl;
using namespace primctl::clustering;

void bind_clustering(py::module_& m) {
    bindings::bind_settings<TreeSettings>(m, "TreeSettings",
                                          "Settings of the primitive tree (see primitive_tree.hpp).");

    py::class_<Exemplar, ExemplarPtr>(m, "Exemplar", "A learned segment: its data (T, D) and its HMM.")
        .def(py::init([](Index segment, RowMatrix data, hmm::GaussianHmm model, double own_log_likelihood) {
                 model.validate();
                 require(data.cols() == model.dimension(), "exemplar ", segment, ": data has ", data.cols(),
                         " values per frame, its model ", model.dimension());
                 auto e = std::make_shared<Exemplar>();
                 e->segment = segment;
                 e->data = std::move(data);
                 e->model = std::move(model);
                 e->own_log_likelihood = own_log_likelihood;
                 return ExemplarPtr(e);
             }),
             py::arg("segment"), py::arg("data"), py::arg("model"), py::arg("own_log_likelihood"))
        .def_readonly("segment", &Exemplar::segment)
        .def_readonly("data", &Exemplar::data)
        .def_readonly("model", &Exemplar::model)
        .def_readonly("own_log_likelihood", &Exemplar::own_log_likelihood);

    py::class_<Node>(m, "TreeNode")
        .def(py::init<>())
        .def_readwrite("id", &Node::id)
        .def_readwrite("parent", &Node::parent)
        .def_readwrite("depth", &Node::depth)
        .def_readwrite("children", &Node::children)
        .def_readwrite("has_model", &Node::has_model)
        .def_readwrite("model", &Node::model)
        .def_readwrite("radius", &Node::radius)
        .def_readwrite("formation_cutoff", &Node::formation_cutoff)
        .def_readwrite("placements", &Node::placements)
        .def_readwrite("revision", &Node::revision)
        .def_readwrite("pool", &Node::pool)
        .def_readwrite("members", &Node::members)
        .def_readwrite("distance_history", &Node::distance_history);

    py::class_<Placement>(m, "Placement")
        .def_readonly("segment", &Placement::segment)
        .def_readonly("node", &Placement::node)
        .def_readonly("distance", &Placement::distance)
        .def_readonly("recognized", &Placement::recognized)
        .def_readonly("learned", &Placement::learned)
        .def_readonly("new_nodes", &Placement::new_nodes);

    py::class_<PrimitiveTree>(m, "PrimitiveTree", "Incremental tree of HMM-encoded primitives.")
        .def(py::init<const TreeSettings&>(), py::arg("settings"))
        .def(
            "insert",
            [](PrimitiveTree& self, Index segment, const RowMatrix& data) {
                py::gil_scoped_release release;
                return self.insert(segment, data);
            },
            py::arg("segment"), py::arg("data"), "Encodes and places a (T, D) float64 segment.")
        .def("encode", &PrimitiveTree::encode, py::arg("segment"), py::arg("data"))
        .def("distance_between", &PrimitiveTree::distance_between, py::arg("a"), py::arg("b"))
        .def("distance_to_group", [](const PrimitiveTree& self, const Exemplar& e, int node) {
            return self.distance_to_group(e, self.node(node));
        }, py::arg("exemplar"), py::arg("node"))
        .def_property_readonly("nodes", &PrimitiveTree::nodes)
        .def("node", &PrimitiveTree::node, py::arg("id"))
        .def("is_leaf", &PrimitiveTree::is_leaf, py::arg("id"))
        .def_property_readonly("dimension", &PrimitiveTree::dimension)
        .def_property_readonly("kept_exemplars", &PrimitiveTree::kept_exemplars,
                               "Distinct segments held by the tree's pools and member lists.")
        .def_property_readonly("settings", &PrimitiveTree::settings)
        .def_static("restore", &PrimitiveTree::restore, py::arg("settings"), py::arg("dimension"), py::arg("nodes"),
                    "Rebuilds a saved tree from its nodes (ids in order, root first).");
}
