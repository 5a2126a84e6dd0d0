#pragma once
// A settings struct's fields, listed once in a table next to the struct (PRIMCTL_SETTINGS_TABLE): each field's name,
// member, allowed range and meaning. Everything else that lists a struct's fields follows from that table: the
// names and ranges (setting_names, setting_ranges), the validation (validate), the text form primd's
// configuration file takes (settings_text, read back by cpp/primd/config.cpp), the Python bindings' properties
// (cpp/bindings/settings_binding.hpp) and, through them, the Python configuration (python/primctl/config.py).
// A field the struct gains but its table lacks does not compile: for_each_field counts the struct's fields.
#include <charconv>
#include <cstddef>
#include <optional>
#include <string>
#include <tuple>
#include <type_traits>
#include <utility>
#include <vector>

#include "primctl/common/error.hpp"
#include "primctl/common/setting_range.hpp"

namespace primctl {

// The allowed values of a numeric field (for a list, of each entry); an open end excludes the bound itself.
struct Bounds {
    double min = 0, max = 0;
    bool min_open = false, max_open = false;
};

template <typename S, typename T>
struct Field {
    using Type = T;
    const char* name;
    T S::*member;
    std::optional<Bounds> bounds;  // none for what is not a number: channel indices, choices, nested tables
    const char* doc;
};

template <typename S, typename T>
Field<S, T> field(const char* name, T S::*member, Bounds bounds, const char* doc) {
    return {name, member, bounds, doc};
}
template <typename S, typename T>
Field<S, T> field(const char* name, T S::*member, const char* doc) {
    return {name, member, std::nullopt, doc};
}

// A settings struct's table: its name in configuration files ("segmentation") and its fields in declaration
// order. Written next to the struct, in its namespace, with the two macros below; found by argument-dependent
// lookup as settings_table(TableOf<S>{}), through table_of<S>(). A field whose type has a table of its own
// (LearnerSettings::tree) is that table, nested.
template <typename S>
struct TableOf {};
template <typename... Fields>
struct Table {
    const char* name;
    std::tuple<Fields...> fields;
};
template <typename... Fields>
Table<Fields...> make_table(const char* name, Fields... fields) {
    return {name, {fields...}};
}

// PRIMCTL_SETTINGS_TABLE(Struct, "name", PRIMCTL_SETTING(member, [bounds,] doc), ...): the table of Struct, each
// field named as its member is.
#define PRIMCTL_SETTINGS_TABLE(Struct, table_name, ...)                            \
    inline const auto& settings_table(::primctl::TableOf<Struct>) {                \
        using S = Struct;                                                          \
        static const auto table = ::primctl::make_table(table_name, __VA_ARGS__);  \
        return table;                                                              \
    }
#define PRIMCTL_SETTING(member, ...) ::primctl::field(#member, &S::member, __VA_ARGS__)

template <typename S>
const auto& table_of() {
    return settings_table(TableOf<S>{});
}

// A rule between two fields of one struct, beside their ranges: `name` >= `bound` ("max_exemplars" >=
// "min_group_size"). Checked by validate() and, through the bindings' rules(), by python/primctl/config.py.
template <typename S, typename T>
struct AtLeast {
    const char* name;
    T S::*member;
    const char* bound_name;
    T S::*bound;
};
template <typename S, typename T>
AtLeast<S, T> at_least(const char* name, T S::*member, const char* bound_name, T S::*bound) {
    return {name, member, bound_name, bound};
}

// PRIMCTL_SETTINGS_RULES(Struct, PRIMCTL_AT_LEAST(member, bound), ...): the rules of Struct, written after its
// table; a struct without them has none.
#define PRIMCTL_SETTINGS_RULES(Struct, ...)                                  \
    inline const auto& settings_rules(::primctl::TableOf<Struct>) {          \
        using S = Struct;                                                    \
        static const auto rules = std::make_tuple(__VA_ARGS__);              \
        return rules;                                                        \
    }
#define PRIMCTL_AT_LEAST(member, bound) ::primctl::at_least(#member, &S::member, #bound, &S::bound)

// PRIMCTL_ENUM_NAMES(Enum, {Enum::kA, "a"}, ...): the names of an enum's values, written next to the enum in
// its namespace and found as enum_names(Enum{}). Configuration files and Python spell the values so.
#define PRIMCTL_ENUM_NAMES(Enum, ...)                                               \
    inline const auto& enum_names(Enum) {                                           \
        static constexpr std::pair<Enum, const char*> names[] = {__VA_ARGS__};     \
        return names;                                                               \
    }

namespace detail {

template <typename T, typename = void>
struct HasTable : std::false_type {};
template <typename T>
struct HasTable<T, std::void_t<decltype(settings_table(TableOf<T>{}))>> : std::true_type {};
template <typename T, typename = void>
struct HasRules : std::false_type {};
template <typename T>
struct HasRules<T, std::void_t<decltype(settings_rules(TableOf<T>{}))>> : std::true_type {};

template <typename T>
struct IsList : std::false_type {};
template <typename T>
struct IsList<std::vector<T>> : std::true_type {};

// Converts to anything: S{AnyField{} x N} compiles exactly when the aggregate S has at least N fields.
struct AnyField {
    template <typename T>
    operator T() const;  // never called: only counted in unevaluated context
};
template <typename S, typename Indices, typename = void>
struct BraceConstructible : std::false_type {};
template <typename S, std::size_t... I>
struct BraceConstructible<S, std::index_sequence<I...>, std::void_t<decltype(S{(void(I), AnyField{})...})>>
    : std::true_type {};

template <typename S, std::size_t N = 0>
constexpr std::size_t aggregate_field_count() {
    if constexpr (BraceConstructible<S, std::make_index_sequence<N + 1>>::value)
        return aggregate_field_count<S, N + 1>();
    else
        return N;
}

}  // namespace detail

template <typename T>
constexpr bool has_settings_table = detail::HasTable<T>::value;
template <typename T>
constexpr bool is_setting_list = detail::IsList<T>::value;

// Calls visit(field) for each field of S, in declaration order.
template <typename S, typename Visit>
void for_each_field(Visit&& visit) {
    static_assert(std::is_aggregate_v<S>, "a settings struct is a plain aggregate: its fields are counted");
    const auto& fields = table_of<S>().fields;
    static_assert(std::tuple_size_v<std::decay_t<decltype(fields)>> == detail::aggregate_field_count<S>(),
                  "every field of a settings struct must be in its table (PRIMCTL_SETTINGS_TABLE)");
    std::apply([&](const auto&... each) { (visit(each), ...); }, fields);
}

// Calls visit(rule) for each rule of S (PRIMCTL_SETTINGS_RULES), in order; none for a struct without rules.
template <typename S, typename Visit>
void for_each_rule(Visit&& visit) {
    if constexpr (detail::HasRules<S>::value)
        std::apply([&](const auto&... each) { (visit(each), ...); }, settings_rules(TableOf<S>{}));
}

// Field names of S in declaration order (nested tables included, by their member name).
template <typename S>
const std::vector<std::string>& setting_names() {
    static const std::vector<std::string> names = [] {
        std::vector<std::string> out;
        for_each_field<S>([&](const auto& f) { out.emplace_back(f.name); });
        return out;
    }();
    return names;
}

// The allowed range of each numeric field of S (for a list, of each entry).
template <typename S>
const std::vector<SettingRange>& setting_ranges() {
    static const std::vector<SettingRange> ranges = [] {
        std::vector<SettingRange> out;
        for_each_field<S>([&](const auto& f) {
            if (f.bounds) out.push_back({f.name, f.bounds->min, f.bounds->max, f.bounds->min_open, f.bounds->max_open});
        });
        return out;
    }();
    return ranges;
}

// Throws primctl::Error for the first numeric field out of its range: "window_length = 1 is out of range [2,
// 3000]", "channel_scale[2] = inf is out of range [-1000000, 1000000]"; then for the first rule broken:
// "max_exemplars (3) must be >= min_group_size (6)". Nested tables are their owners' to check.
template <typename S>
const S& validate(const S& settings) {
    for_each_field<S>([&](const auto& f) {
        using T = typename std::decay_t<decltype(f)>::Type;
        if constexpr (std::is_arithmetic_v<T> || is_setting_list<T>) {
            if (!f.bounds) return;
            const SettingRange& range = range_named(setting_ranges<S>(), f.name);
            const T& value = settings.*(f.member);
            if constexpr (is_setting_list<T>) {
                for (size_t i = 0; i < value.size(); ++i)
                    require(range.contains(static_cast<double>(value[i])), f.name, "[", i, "] = ", value[i],
                            " is out of range ", range.text());
            } else {
                require(range.contains(static_cast<double>(value)), f.name, " = ", value, " is out of range ",
                        range.text());
            }
        }
    });
    for_each_rule<S>([&](const auto& rule) {
        require(settings.*(rule.member) >= settings.*(rule.bound), rule.name, " (", settings.*(rule.member),
                ") must be >= ", rule.bound_name, " (", settings.*(rule.bound), ")");
    });
    return settings;
}

// The name of an enum value (PRIMCTL_ENUM_NAMES), and the value of a name (nullopt for none).
template <typename E>
const char* enum_name(E value) {
    for (const auto& [v, name] : enum_names(E{}))
        if (v == value) return name;
    throw Error("an enum value has no name in its PRIMCTL_ENUM_NAMES");
}
template <typename E>
std::optional<E> enum_value(const std::string& name) {
    for (const auto& [v, n] : enum_names(E{}))
        if (name == n) return v;
    return std::nullopt;
}
// "'skip', 'hold'": the names, for messages.
template <typename E>
std::string enum_names_text() {
    std::string out;
    for (const auto& [v, name] : enum_names(E{})) out += std::string(out.empty() ? "'" : ", '") + name + "'";
    return out;
}

namespace detail {
inline std::string value_text(int v) { return std::to_string(v); }
// The shortest text that reads back as the same double (strtod), so that a setting crosses a file unchanged;
// "1.0" rather than "1", as Python writes it, so that a reader sees a number that may have a fraction.
inline std::string value_text(double v) {
    char buffer[64];
    const std::string text(buffer, std::to_chars(buffer, buffer + sizeof buffer, v).ptr);
    return text.find_first_of(".eni") == std::string::npos ? text + ".0" : text;
}
template <typename T>
std::string value_text(const std::vector<T>& values) {
    std::string out;
    for (const auto& v : values) out += (out.empty() ? "" : ",") + value_text(v);
    return out;
}
template <typename E, typename = std::enable_if_t<std::is_enum_v<E>>>
std::string value_text(E v) {
    return enum_name(v);
}

template <typename S>
void append_settings_text(const S& settings, std::string& out) {
    for_each_field<S>([&](const auto& f) {
        const auto& value = settings.*(f.member);
        using T = std::decay_t<decltype(value)>;
        if constexpr (has_settings_table<T>) append_settings_text(value, out);
        else out += std::string(table_of<S>().name) + "." + f.name + " = " + value_text(value) + "\n";
    });
}
}  // namespace detail

// The settings as primd's configuration file takes them, one "<table>.<name> = <value>" line per field (nested
// tables under their own name; lists comma-separated, enums by name, numbers exactly).
template <typename S>
std::string settings_text(const S& settings) {
    std::string out;
    detail::append_settings_text(settings, out);
    return out;
}

}  // namespace primctl
