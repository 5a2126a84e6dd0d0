"""Writes the wire layouts of the LCM message types as C++ field tables (run by CMake at build time).

    wire_layouts.py OUTPUT.hpp lcmtypes/*.lcm

The layouts come from the same .lcm files lcm-gen reads, so the bounds-checking walker (cpp/primd/wire.hpp)
and the generated decoders cannot disagree on what a message looks like. The grammar used by primctl's
messages is small and this parser accepts exactly that: `package p;`, one `struct name { ... }` per file,
`const type NAME = value[, NAME = value];`, `type name;`, `type name[dim]...[dim];` with a dimension a number
or an earlier integer field. Anything else (nested types, enums) fails the build rather than being guessed.

Limits, by naming convention, taken from the constants of the same struct (the table refers to the generated
C++ constant, so the value is the one lcm-gen emitted):
- an integer field used as an array size, `num_x` (or `x`): MAX_X, e.g. num_markers -> MAX_MARKERS,
  size -> MAX_SIZE;
- a string field `name`, or the elements of a string array `names`: MAX_NAME(S), else MAX_TEXT (bytes, the
  terminating NUL not counted).
A size field or string without a limit is an error: nothing read from the wire is unbounded."""

import re
import sys
from pathlib import Path

PRIMITIVES = {
    "int8_t": ("kInt8", 1), "int16_t": ("kInt16", 2), "int32_t": ("kInt32", 4), "int64_t": ("kInt64", 8),
    "float": ("kFloat", 4), "double": ("kDouble", 8), "boolean": ("kBoolean", 1), "byte": ("kByte", 1),
    "string": ("kString", 0),
}
INTEGERS = {"int8_t", "int16_t", "int32_t", "int64_t"}
MAX_DIMS = 4
MAX_FIELDS = 64  # the walker keeps the integers it read on the stack (wire.cpp, Walk::kMaxFields)


def fail(path, message):
    sys.exit(f"{path}: {message}")


def parse(path):
    text = Path(path).read_text()
    text = re.sub(r"/\*.*?\*/", " ", text, flags=re.S)
    text = re.sub(r"//[^\n]*", " ", text)
    m = re.fullmatch(r"\s*package\s+(\w+)\s*;\s*struct\s+(\w+)\s*\{(.*)\}\s*", text, flags=re.S)
    if not m:
        fail(path, "expected 'package p; struct name { ... }'")
    package, name, body = m.groups()
    constants, fields = [], []
    for statement in (s.strip() for s in body.split(";")):
        if not statement:
            continue
        c = re.fullmatch(r"const\s+(\w+)\s+(.*)", statement, flags=re.S)
        if c:
            for part in c.group(2).split(","):
                k = re.fullmatch(r"\s*(\w+)\s*=\s*\S+\s*", part)
                if not k:
                    fail(path, f"cannot read the constant '{part.strip()}'")
                constants.append(k.group(1))
            continue
        f = re.fullmatch(r"(\w+)\s+(\w+)\s*((?:\[\s*\w+\s*\]\s*)*)", statement)
        if not f:
            fail(path, f"cannot read the field '{statement}'")
        type_, field, dims = f.group(1), f.group(2), re.findall(r"\[\s*(\w+)\s*\]", f.group(3))
        if type_ not in PRIMITIVES:
            fail(path, f"field '{field}' has type '{type_}': the walker knows primitive types only")
        if len(dims) > MAX_DIMS:
            fail(path, f"field '{field}' has {len(dims)} dimensions, at most {MAX_DIMS}")
        fields.append((type_, field, dims))
    if len(fields) > MAX_FIELDS:
        fail(path, f"{len(fields)} fields, the walker takes at most {MAX_FIELDS}")
    return package, name, constants, fields


def count_limit(field, constants):
    stem = field[4:] if field.startswith("num_") else field
    candidate = "MAX_" + stem.upper()
    return candidate if candidate in constants else None


def string_limit(field, constants):
    for candidate in ("MAX_" + field.upper(), "MAX_" + field.upper().rstrip("S"), "MAX_TEXT"):
        if candidate in constants:
            return candidate
    return None


def table(path, package, name, constants, fields):
    index = {f: i for i, (_, f, _) in enumerate(fields)}
    size_fields = {d for _, _, dims in fields for d in dims if not d.isdigit()}
    rows = []
    for i, (type_, field, dims) in enumerate(fields):
        kind, _ = PRIMITIVES[type_]
        limit = "-1"
        if field in size_fields:
            if type_ not in INTEGERS or dims:
                fail(path, f"'{field}' sizes an array but is not an integer scalar")
            constant = count_limit(field, constants)
            if constant is None:
                fail(path, f"array size '{field}' has no limit: add a constant MAX_"
                     f"{(field[4:] if field.startswith('num_') else field).upper()}")
            limit = f"static_cast<std::int64_t>({package}::{name}::{constant})"
        if type_ == "string":
            constant = string_limit(field, constants)
            if constant is None:
                fail(path, f"string '{field}' has no limit: add a constant MAX_TEXT (or MAX_{field.upper()})")
            limit = f"static_cast<std::int64_t>({package}::{name}::{constant})"
        dim_cells = []
        for d in dims:
            if d.isdigit():
                dim_cells.append(f"{{{d}, -1}}")
            else:
                if d not in index or index[d] >= i:
                    fail(path, f"'{field}' is sized by '{d}', which is not an earlier field")
                dim_cells.append(f"{{0, {index[d]}}}")
        dim_cells += ["{0, -1}"] * (MAX_DIMS - len(dims))
        rows.append(f'    {{"{field}", Kind::{kind}, {len(dims)}, {{{", ".join(dim_cells)}}}, {limit}}},')
    return rows


def main():
    output, sources = sys.argv[1], sys.argv[2:]
    types = [(path, *parse(path)) for path in sorted(sources)]
    out = [
        "// Generated by cpp/primd/wire_layouts.py from lcmtypes/*.lcm at build time: do not edit.",
        "#pragma once",
        '#include "wire.hpp"',
    ]
    out += [f'#include "{package}/{name}.hpp"' for _, package, name, _, _ in types]
    out += ["", "namespace primd::wire {", ""]
    names = []
    for path, package, name, constants, fields in types:
        out.append(f"inline const Field {name}_fields[] = {{")
        out += table(path, package, name, constants, fields)
        out.append("};")
        out += [
            "template <>",
            f"inline const Layout& layout_of<{package}::{name}>() {{",
            f'    static const Layout layout{{"{name}", &{package}::{name}::getHash, {name}_fields, '
            f"{len(fields)}}};",
            "    return layout;",
            "}",
            "",
        ]
        names.append(f"{package}::{name}")
    out.append("// Every message type, for tests that go through them all.")
    out.append("inline std::vector<const Layout*> all_layouts() {")
    out.append("    return {" + ", ".join(f"&layout_of<{n}>()" for n in names) + "};")
    out += ["}", "", "}  // namespace primd::wire", ""]
    Path(output).parent.mkdir(parents=True, exist_ok=True)
    text = "\n".join(out)
    Path(output).write_text(text)


if __name__ == "__main__":
    main()
