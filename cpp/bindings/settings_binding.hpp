#pragma once
// The Python classes of the settings structs and their enums, made from the field tables
// (primctl/common/settings_table.hpp): conversion only. python/primctl/config.py makes its dataclasses from
// what fields() says here, so that a field reaches Python by being in its table.
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <type_traits>
#include <vector>

#include "primctl/common/settings_table.hpp"

namespace primctl::bindings {

namespace py = pybind11;

template <typename T>
const char* python_type_name() {
    if constexpr (std::is_same_v<T, int>) return "int";
    else if constexpr (std::is_same_v<T, double>) return "float";
    else if constexpr (std::is_same_v<T, std::vector<int>>) return "list[int]";
    else if constexpr (std::is_same_v<T, std::vector<double>>) return "list[float]";
    else if constexpr (std::is_enum_v<T>) return "str";  // by name (PRIMCTL_ENUM_NAMES)
    else if constexpr (has_settings_table<T>) return "table";
    else static_assert(sizeof(T) == 0, "a settings field of a type Python has no name for");
}

template <typename E>
py::enum_<E> bind_enum(py::module_& m, const char* name) {
    py::enum_<E> out(m, name);
    for (const auto& [value, value_name] : enum_names(E{})) out.value(value_name, value);
    return out;
}

// One property per field (def_readwrite of its member), `table` (its name in configuration files) and
// fields(): [{"name", "type" (int, float, list[int], list[float], str, table), "default" (an enum's by name),
// "range" (SettingRange or None), "choices" ({name: enum value} or None), "table" (a nested table's name or
// None), "doc"}] in declaration order; rules(): [{"name", "at_least"}], the rules between its fields
// (PRIMCTL_SETTINGS_RULES: name >= at_least), in order.
template <typename S>
py::class_<S> bind_settings(py::module_& m, const char* name, const char* doc) {
    py::class_<S> out(m, name, doc);
    out.def(py::init<>());
    for_each_field<S>([&](const auto& f) { out.def_readwrite(f.name, f.member, f.doc); });
    out.attr("table") = table_of<S>().name;
    out.def_static("fields", [] {
        const S defaults{};
        py::list fields;
        for_each_field<S>([&](const auto& f) {
            using T = typename std::decay_t<decltype(f)>::Type;
            const T& value = defaults.*(f.member);
            py::dict d;
            d["name"] = f.name;
            d["type"] = python_type_name<T>();
            d["default"] = py::none();
            d["range"] = f.bounds ? py::cast(range_named(setting_ranges<S>(), f.name)) : py::none();
            d["choices"] = py::none();
            d["table"] = py::none();
            d["doc"] = f.doc;
            if constexpr (has_settings_table<T>) {
                d["table"] = table_of<T>().name;
            } else if constexpr (std::is_enum_v<T>) {
                d["default"] = enum_name(value);
                py::dict choices;
                for (const auto& [v, n] : enum_names(T{})) choices[n] = v;
                d["choices"] = choices;
            } else {
                d["default"] = value;
            }
            fields.append(d);
        });
        return fields;
    });
    out.def_static("rules", [] {
        py::list rules;
        for_each_rule<S>([&](const auto& rule) {
            py::dict d;
            d["name"] = rule.name;
            d["at_least"] = rule.bound_name;
            rules.append(d);
        });
        return rules;
    });
    return out;
}

}  // namespace primctl::bindings
