// Bindings of primctl/graph: conversion only.
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <string>

#include "primctl/graph/primitive_graph.hpp"

namespace py = pybind11;
using namespace primctl;
using namespace primctl::graph;

void bind_graph(py::module_& m) {
    py::class_<Edge>(m, "GraphEdge")
        .def(py::init([](int from, int to, Index count) { return Edge{from, to, count}; }), py::arg("from_"),
             py::arg("to"), py::arg("count"))
        .def_readonly("from_", &Edge::from)
        .def_readonly("to", &Edge::to)
        .def_readonly("count", &Edge::count);

    py::class_<Successor>(m, "GraphSuccessor", "A primitive likely to follow another, and how likely.")
        .def_readonly("node", &Successor::node)
        .def_readonly("probability", &Successor::probability)
        .def("__repr__", [](const Successor& s) {
            return "<GraphSuccessor " + std::to_string(s.node) + " " + std::to_string(s.probability) + ">";
        });

    py::class_<PrimitiveGraph>(m, "PrimitiveGraph", "Which primitive follows which.")
        .def(py::init<>())
        .def("add_node", &PrimitiveGraph::add_node, py::arg("node"))
        .def("has_node", &PrimitiveGraph::has_node, py::arg("node"))
        .def("observe", &PrimitiveGraph::observe, py::arg("from_"), py::arg("to"))
        .def_property_readonly("nodes", &PrimitiveGraph::nodes)
        .def_property_readonly("edges", &PrimitiveGraph::edges)
        .def("count", &PrimitiveGraph::count, py::arg("from_"), py::arg("to"))
        .def("probability", &PrimitiveGraph::probability, py::arg("from_"), py::arg("to"))
        .def("most_likely_next", &PrimitiveGraph::most_likely_next, py::arg("from_"), py::arg("count"),
             py::arg("prior") = 1.0, py::arg("base") = std::map<int, double>{})
        .def("most_likely_path", &PrimitiveGraph::most_likely_path, py::arg("from_"), py::arg("to"))
        .def("sample_walk", &PrimitiveGraph::sample_walk, py::arg("start"), py::arg("steps"), py::arg("seed"))
        .def_static("restore", &PrimitiveGraph::restore, py::arg("nodes"), py::arg("edges"));
}
