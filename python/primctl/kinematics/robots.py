"""Robots to retarget to: a URDF (of a package installed from PyPI, example-robot-data, or any file) with its
meshes, and its retarget map (TOML: which human key body each robot link follows, with what weights, and the
feet's sole points; docs/retargeting.md), loaded as a core BodyModel and RetargetMap.

`load_robot("talos")` (or romeo, icub, g1: the maps shipped in primctl/data/robots/), `load_robot("MAP.toml")`,
or `load_robot("FILE.urdf")` with its map beside it as FILE.toml."""

from __future__ import annotations

import dataclasses
import os
import pathlib
import re
import sys
import warnings
import xml.etree.ElementTree as ET
from urllib.parse import unquote
from xml.sax.saxutils import escape, unescape

import numpy as np

from primctl import _core
from primctl.kinematics.bvh_names import body_side, key_links
from primctl.kinematics.rotations import euler
from primctl.kinematics.urdf_text import parse_urdf, read_urdf_text
from primctl.mocap.errors import InputWarning
from primctl.printable import shown
from primctl.tomlfile import is_finite_number, read_toml

ROBOT_MAPS = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "data", "robots")
KNOWN_ROBOTS = ("talos", "romeo", "icub", "g1")
# Where package://NAME/... URIs are looked for, beside $ROS_PACKAGE_PATH and $PRIMCTL_PACKAGE_PATH: the share
# folder the cmeel wheels (example-robot-data) install into.
CMEEL_SHARE = os.path.join("cmeel.prefix", "share")
ALIGNMENTS = {"auto": _core.KeyBodyAlign.auto, "bone": _core.KeyBodyAlign.bone,
              "parent": _core.KeyBodyAlign.parent, "rest": _core.KeyBodyAlign.rest}


class RobotError(ValueError):
    """A robot description or retarget map that cannot be used; the message names the file and field."""


class UnknownRobot(RobotError):
    """A robot name that is neither a known robot nor a file."""


@dataclasses.dataclass
class MeshVisual:
    link: int             # index into the model's link_names
    origin: np.ndarray    # 4 x 4 in the link's frame
    path: str             # mesh file (STL, DAE, OBJ); "" for a shape
    scale: np.ndarray     # (3,)
    color: tuple | None   # RGB of the URDF material, if any
    shape: tuple | None = None  # a URDF shape instead of a file: ("box", (x, y, z)), ("cylinder", (radius, length)),
    #                             ("sphere", (radius,)), metres


# A URDF shape's numbers: its attributes, each of how many numbers.
SHAPES = {"box": (("size", 3),), "cylinder": (("radius", 1), ("length", 1)), "sphere": (("radius", 1),)}


@dataclasses.dataclass
class Mimic:
    master: int           # index of the joint it follows
    multiplier: float
    offset: float


@dataclasses.dataclass
class Robot:
    name: str
    spec: str                        # what names it for load_robot: a known robot's name, or its map's path
    urdf_path: str
    urdf: str
    map_path: str
    model: _core.BodyModel
    map: _core.RetargetMap
    velocity_limits: np.ndarray      # per joint, rad/s (0: none given)
    mimics: dict[int, Mimic]         # joint index -> what it follows

    @property
    def joint_names(self) -> list[str]:
        return list(self.model.joint_names)

    @property
    def lower_limits(self) -> np.ndarray:
        return np.asarray(self.model.lower_limits)

    @property
    def upper_limits(self) -> np.ndarray:
        return np.asarray(self.model.upper_limits)

    def with_mimics(self, joints: np.ndarray) -> np.ndarray:
        """Joint values (n, J) with each mimic joint set from its master (multiplier * master + offset, within
        its limits)."""
        out = np.array(joints, dtype=np.float64, copy=True)
        for j, mimic in self.mimics.items():
            out[:, j] = np.clip(mimic.multiplier * out[:, mimic.master] + mimic.offset, self.lower_limits[j],
                                self.upper_limits[j])
        return out

    def following(self, human) -> "Robot":
        """The robot with its map's human links named as `human` (kinematics.body.Body) names them: itself for a
        body that has them all (the CMU body model, or a map written for this skeleton), else, for a BVH
        skeleton's body, the map's CMU links translated to its joints (bvh_names.key_links; MocapFormatError
        naming the file when its joints are not those body parts)."""
        links = set(human.model.link_names)
        if human.hierarchy is None or all(b.human_link in links for b in self.map.bodies):
            return self
        named = key_links(human.hierarchy)
        unknown = sorted({b.human_link for b in self.map.bodies if b.human_link not in links | named.keys()})
        if unknown:
            raise RobotError(f"{shown(self.map_path)}: its key bodies follow {', '.join(unknown)}, which "
                             f"{shown(human.source)}'s skeleton has no joint of and which is not one of the body "
                             f"parts a BVH skeleton's joints are read as ({', '.join(sorted(named))})")
        bodies = [_core.KeyBody(b.name, b.human_link if b.human_link in links else named[b.human_link],
                                b.robot_link, b.parent, b.position_weight, b.orientation_weight, b.align)
                  for b in self.map.bodies]
        return dataclasses.replace(self, map=_core.RetargetMap(bodies, list(self.map.feet),
                                                               self.map.velocity_limits))

    def retargeter(self, human_model, settings=None, human_rest=None) -> _core.Retargeter:
        """A retargeter from `human_model` (a core BodyModel, e.g. the CMU body) to this robot; human_rest: the
        human's pose matched with the robot's rest (a core Configuration; None: the model's zero pose)."""
        try:
            return _core.Retargeter(human_model, self.model, self.map, settings or _core.RetargetSettings(),
                                    human_rest)
        except _core.CoreError as error:
            raise RobotError(f"{shown(self.map_path)}: {error}") from None

    def joint_axes_at_rest(self) -> dict[str, tuple[str, np.ndarray, np.ndarray]]:
        """Each movable joint's kind ("r" revolute, "t" prismatic), its axis in the world and its place at the
        model's zero pose, by name. The joint's link is the highest one a small move of the joint alone moves;
        the axis is that link's own (BodyModel.joint_axis) turned into the world."""
        count = len(self.joint_names)
        rest, _ = _core.forward_kinematics(self.model, np.zeros((1, 3)), np.eye(3)[None], np.zeros((1, count)))
        rest = rest[0]
        found = {}
        for j, name in enumerate(self.joint_names):
            nudged = np.zeros((1, count))
            nudged[0, j] = 1e-3
            frames, _ = _core.forward_kinematics(self.model, np.zeros((1, 3)), np.eye(3)[None], nudged)
            moved = {k for k in range(len(rest)) if np.abs(frames[0, k] - rest[k]).max() > 1e-9}
            top = [k for k in moved if self.model.parent_link(k) not in moved]
            if len(top) != 1:
                continue
            link = top[0]
            turned = np.abs(frames[0, link, :3, :3] - rest[link, :3, :3]).max() > 1e-9
            found[name] = ("r" if turned else "t", rest[link, :3, :3] @ np.asarray(self.model.joint_axis(link)),
                           rest[link, :3, 3].copy())
        return found

    def foot_links(self) -> list[int]:
        """The link index of each foot (left, right) in the model's link_names."""
        names = list(self.model.link_names)
        links = {b.name: b.robot_link for b in self.map.bodies}
        return [names.index(links[foot.body]) for foot in self.map.feet]

    def lowest_sole(self, frames: np.ndarray) -> np.ndarray:
        """(n,) the height of the lowest sole point of either foot in each pose (n, links, 4, 4)."""
        lowest = np.full(len(frames), np.inf)
        for foot, link in zip(self.map.feet, self.foot_links()):
            for point in foot.sole:
                lowest = np.minimum(lowest, frames[:, link, 2, :3] @ np.asarray(point) + frames[:, link, 2, 3])
        return lowest

    def visuals(self) -> list[MeshVisual]:
        """The mesh visuals of the robot's links, their files resolved (a mesh that cannot be found is left out
        with a warning naming it)."""
        return mesh_visuals(self.urdf, list(self.model.link_names), os.path.dirname(self.urdf_path), self.urdf_path)


def package_roots() -> list[str]:
    """Folders that hold packages named in package:// URIs (or are such a package's own), in the order they are
    searched."""
    roots = []
    for variable in ("PRIMCTL_PACKAGE_PATH", "ROS_PACKAGE_PATH"):
        roots += [p for p in os.environ.get(variable, "").split(os.pathsep) if p]
    roots += [os.path.join(entry, CMEEL_SHARE) for entry in sys.path if entry]
    return [r for r in dict.fromkeys(roots) if os.path.isdir(r)]


def resolve_uri(uri: str, base: str) -> str | None:
    """The file a URDF's mesh or robot URI names: package://NAME/PATH (in a package root), file://PATH, or a
    path relative to `base`; None if it is not found."""
    if uri.startswith("package://"):
        rest = uri[len("package://"):].lstrip("/")
        package, _, inside = rest.partition("/")
        for root in package_roots():
            # (a root holding the package, or, as ROS_PACKAGE_PATH may list it, the package's own folder)
            for candidate in (os.path.join(root, rest), os.path.join(root, inside)
                              if os.path.basename(os.path.normpath(root)) == package else ""):
                if candidate and os.path.exists(candidate):
                    return candidate
        return None
    if uri.startswith("file://"):
        uri = uri[len("file://"):]
        if not os.path.exists(uri) and os.path.exists(unquote(uri)):  # (percent-encoded, as a URI is)
            uri = unquote(uri)
    path = uri if os.path.isabs(uri) else os.path.join(base, uri)
    return path if os.path.exists(path) else None


def urdf_with_file_uris(urdf: str, base: str, missing: list | None = None) -> str:
    """The URDF with each mesh's filename that resolve_uri finds here written as a file:// URI of that file (what
    a viewer outside ROS, Foxglove's, can load); a mesh not found keeps its URI (added to `missing`)."""
    def resolved(match):
        # (the attribute's value as XML escapes it; the URI percent-encodes what a URI cannot hold: ' ', '#', '%')
        uri = unescape(match.group(3), {"&quot;": '"', "&apos;": "'"})
        path = resolve_uri(uri, base)
        if path is None and missing is not None and uri not in missing:
            missing.append(uri)
        return match.group(0) if path is None else \
            f'{match.group(1)}"{escape(pathlib.Path(os.path.abspath(path)).as_uri(), {chr(34): "&quot;"})}"'

    return re.sub(r"""(<mesh\b[^>]*\bfilename\s*=\s*)(["'])(.*?)\2""", resolved, urdf)


def urdf_of_model(urdf: str, model) -> str:
    """The URDF as the core's model has it: a root link it left out (a `world` link floating the body) removed
    with its joint, the text kept as it is otherwise."""
    root = parse_urdf(urdf)
    links = set(model.link_names)
    out_links = [link for link in root.findall("link") if link.get("name") not in links]
    if not out_links:
        return urdf
    out_joints = [joint for joint in root.findall("joint") if joint.find("child") is not None
                  and joint.find("child").get("link") == model.root_link]
    for element in out_links + out_joints:
        root.remove(element)
    return ET.tostring(root, encoding="unicode")


def missing_meshes_note(robot, missing: list[str]) -> str:
    """What a session for Foxglove says of a robot's meshes not found here (urdf_with_file_uris' `missing`)."""
    return (f"note: {len(missing)} of {robot.name}'s meshes are not found here ({', '.join(missing[:3])}"
            f"{', ...' if len(missing) > 3 else ''}): Foxglove draws their links without them (a package:// URI "
            f"is looked for in $PRIMCTL_PACKAGE_PATH, $ROS_PACKAGE_PATH and the installed cmeel packages)")


def _numbers(element, attribute: str, default: str, count: int, source: str, where: str) -> list[float]:
    """An attribute's `count` numbers (a mesh's scale, a colour's rgba, an origin's xyz); RobotError naming the
    URDF, where the element is and the attribute when it holds anything else."""
    text = element.get(attribute, default)
    try:
        values = [float(v) for v in text.split()]
    except ValueError:
        values = []
    if len(values) != count or not all(np.isfinite(values)):
        raise RobotError(f"{shown(source)}: {where}: {attribute}=\"{shown(text, 60)}\" must be {count} numbers "
                         f"separated by spaces")
    return values


def _origin(element, source: str, where: str) -> np.ndarray:
    origin = np.eye(4)
    if element is not None:
        origin[:3, 3] = _numbers(element, "xyz", "0 0 0", 3, source, f"{where} <origin>")
        origin[:3, :3] = euler(_numbers(element, "rpy", "0 0 0", 3, source, f"{where} <origin>"), "XYZ")  # URDF rpy
    return origin


def mesh_visuals(urdf: str, link_names, base: str, source: str = "the URDF") -> list[MeshVisual]:
    """The mesh visuals of the links named, and their boxes, cylinders and spheres (a mesh not found is left out,
    warned of naming `source`)."""
    root = parse_urdf(urdf)
    colors = {}
    for material in root.findall("material"):
        color = material.find("color")
        if color is not None and material.get("name"):
            colors[material.get("name")] = tuple(_numbers(color, "rgba", "0.7 0.7 0.7 1", 4, source,
                                                          f"material {material.get('name')!r} <color>")[:3])
    index = {name: k for k, name in enumerate(link_names)}
    out, missing = [], []
    for link in root.iter("link"):
        k = index.get(link.get("name"))
        if k is None:
            continue
        for visual in link.findall("visual"):
            where = f"link {link.get('name')!r} <visual>"
            mesh, shape = visual.find("geometry/mesh"), None
            if mesh is None:
                found = next((g for g in visual.findall("geometry/*") if g.tag in SHAPES), None)
                if found is None:
                    continue
                shape = (found.tag, tuple(v for attribute, count in SHAPES[found.tag] for v in
                                          _numbers(found, attribute, "", count, source, f"{where} <{found.tag}>")))
                path, scale = "", np.ones(3)
            else:
                path = resolve_uri(mesh.get("filename", ""), base)
                if path is None:
                    missing.append(mesh.get("filename", ""))
                    continue
                scale = np.array(_numbers(mesh, "scale", "1 1 1", 3, source, f"{where} <mesh>"))
            material = visual.find("material")
            color = None
            if material is not None:
                rgba = material.find("color")
                color = (tuple(_numbers(rgba, "rgba", "0.7 0.7 0.7 1", 4, source, f"{where} <material> <color>")[:3])
                         if rgba is not None else colors.get(material.get("name")))
            out.append(MeshVisual(k, _origin(visual.find("origin"), source, where), path, scale, color, shape))
    if missing:
        warnings.warn(InputWarning(
            f"{shown(source)}: {len(missing)} of its {len(missing) + len(out)} meshes are not found here (e.g. "
            f"{shown(missing[0])}): their links are drawn without them (a package:// URI is looked for in "
            f"$PRIMCTL_PACKAGE_PATH, $ROS_PACKAGE_PATH and the installed cmeel packages)"), stacklevel=2)
    return out


def mimic_joints(model) -> dict[int, Mimic]:
    """The URDF's mimic joints as the core read them (each following a joint that mimics none)."""
    return {m.joint: Mimic(m.master, m.multiplier, m.offset) for m in model.mimics}


def unknown_robot(spec: str) -> str:
    """What is wrong with a --robot value that names no robot (a known one, FILE.urdf or MAP.toml), "" if none."""
    if spec in KNOWN_ROBOTS or spec.lower().endswith((".urdf", ".toml")):
        return ""
    if spec.lower().endswith(".xacro"):
        return (f"{shown(spec)}: a xacro file: expand it first (xacro FILE.urdf.xacro > FILE.urdf) and give the URDF, "
                f"with its map FILE.toml beside it")
    return (f"unknown robot '{shown(spec)}' (known: {', '.join(KNOWN_ROBOTS)}; or FILE.urdf with its retarget map "
            f"FILE.toml beside it, or MAP.toml)")


def map_path_of(spec: str) -> str:
    """The retarget map a --robot value names: a known robot's shipped map, MAP.toml, or FILE.toml beside
    FILE.urdf. UnknownRobot for anything else, naming the known robots."""
    if spec in KNOWN_ROBOTS:
        return os.path.join(ROBOT_MAPS, f"{spec}.toml")
    lower = spec.lower()
    unknown = unknown_robot(spec)
    if unknown:
        raise UnknownRobot(unknown)
    if lower.endswith((".toml", ".urdf")) and not os.path.exists(spec):
        raise RobotError(f"{shown(spec)}: no such file")
    if lower.endswith(".toml"):
        return spec
    if lower.endswith(".urdf"):
        beside = spec[:-5] + ".toml"
        if not os.path.exists(beside):
            raise RobotError(f"{shown(spec)}: no retarget map beside it ({shown(beside)}); write one as "
                             f"docs/retargeting.md describes (the shipped ones: {ROBOT_MAPS})")
        return beside
    raise UnknownRobot(unknown_robot(spec))


def _require(condition: bool, path: str, message: str) -> None:
    if not condition:
        raise RobotError(f"{shown(path)}: {message}")


# The largest weight a map may give (the shipped maps: 0 to 3 per metre or radian). Past about 1e150 the
# squared residuals overflow and the solver stops where it starts, a result no check catches.
MAX_WEIGHT = 1e6


def _number(table: dict, key: str, default: float, where: str, path: str) -> float:
    value = table.get(key, default)
    _require(is_finite_number(value) and 0 <= value <= MAX_WEIGHT, path,
             f"{where}.{key} must be a number in [0, {MAX_WEIGHT:g}], got {value!r}")
    return float(value)


def _is_name(value) -> bool:
    """A key body's or link's name: one word, as primd's configuration carries it (live/engine_config.py)."""
    return isinstance(value, str) and bool(value) and not any(c.isspace() for c in value)


def _name(table: dict, key: str, where: str, path: str) -> None:
    value = table.get(key)
    _require(_is_name(value), path, f"{where}.{key} must be a name (one word, without spaces), got {value!r}")


def _read_map(path: str) -> tuple[dict, list, list]:
    data = read_toml(path, RobotError)
    robot = data.get("robot")
    _require(isinstance(robot, dict) and isinstance(robot.get("urdf"), str), path,
             "needs a [robot] table with urdf = \"package://...\" or a path to the URDF")
    name = robot.get("name", "")
    _require(isinstance(name, str) and name.isprintable() and name == name.strip(), path,
             f"robot.name must be a name on one line, without spaces around it, got {name!r}")
    unknown = set(data) - {"robot", "body", "foot"}
    _require(not unknown, path, f"unknown table(s) {sorted(unknown)} (known: robot, body, foot)")
    bodies, feet = data.get("body"), data.get("foot")
    _require(isinstance(bodies, list) and len(bodies) >= 2, path,
             "needs [[body]] entries (at least the root and one more)")
    _require(isinstance(feet, list) and len(feet) == 2, path, "needs exactly two [[foot]] entries (left, then right)")
    key_bodies = []
    for k, body in enumerate(bodies):
        where = f"body[{k}]"
        _require(isinstance(body, dict), path, f"{where} must be a table")
        for key in ("name", "human", "robot"):
            _name(body, key, where, path)
        extra = set(body) - {"name", "human", "robot", "parent", "position_weight", "orientation_weight", "align"}
        _require(not extra, path, f"{where} ({body['name']}): unknown field(s) {sorted(extra)}")
        align = body.get("align", "auto")
        _require(align in ALIGNMENTS, path, f"{where}.align must be one of {sorted(ALIGNMENTS)}, got {align!r}")
        parent = body.get("parent", "")
        _require(parent == "" or _is_name(parent), path, f"{where}.parent must be a key body's name, got {parent!r}")
        key_bodies.append(_core.KeyBody(body["name"], body["human"], body["robot"], parent,
                                        _number(body, "position_weight", 1.0, where, path),
                                        _number(body, "orientation_weight", 0.0, where, path), ALIGNMENTS[align]))
    soles = []
    for k, foot in enumerate(feet):
        where = f"foot[{k}]"
        _require(isinstance(foot, dict) and _is_name(foot.get("body")), path, f"{where}.body must be a key body")
        sole = foot.get("sole")
        ok = isinstance(sole, list) and sole and all(
            isinstance(p, list) and len(p) == 3 and all(is_finite_number(v) for v in p) for p in sole)
        _require(ok, path, f"{where}.sole must be a list of [x, y, z] points (finite numbers: metres, in the foot "
                           f"link's frame)")
        soles.append(_core.Foot(foot["body"], [np.array(p, dtype=float) for p in sole]))
    _check_feet_sides(key_bodies, soles, path)
    return robot, key_bodies, soles


def _check_feet_sides(bodies, feet, path: str) -> None:
    """The feet are listed left, then right: the core reads the body's left and right from them, so that a map
    whose first foot follows the human's right foot (the feet listed the other way, or every side's key bodies on
    the human's other side) meets every side check and retargets the take as its mirror image. Refused where the
    human link's name says its side (CMU's lfoot, a BVH's LeftFoot)."""
    human = {b.name: b.human_link for b in bodies}
    for k, (foot, side) in enumerate(zip(feet, ("left", "right"))):
        said = body_side(human.get(foot.body, ""))
        _require(said in (None, side), path,
                 f"foot[{k}] ({foot.body}) is the {side} foot (the feet are listed left, then right), but its key "
                 f"body follows the human's {human[foot.body]}, a {said} one: list the left foot first, and the "
                 f"robot's left key bodies on the human's left links")


def _urdf_of(table: dict, map_path: str) -> str | None:
    """The URDF a map's [robot] table names (package:// or relative to the map), None if it is not found."""
    return resolve_uri(table["urdf"], os.path.dirname(os.path.abspath(map_path)))


def robot_files(spec: str) -> list[tuple[str, str]]:
    """The files a --robot value has primctl read, as far as they are found: (what, path) of its retarget map
    and of the URDF the map names, for the check that no output overwrites them (load_robot says what is wrong
    with a file that is missing or malformed)."""
    try:
        map_path = map_path_of(spec)
    except RobotError:
        return []
    beside = f" (beside {spec})" if os.path.abspath(map_path) != os.path.abspath(spec) and spec not in KNOWN_ROBOTS \
        else ""
    files = [(f"--robot's retarget map{beside}", map_path)]
    try:
        table = read_toml(map_path, RobotError).get("robot")
    except RobotError:
        return files
    if isinstance(table, dict) and isinstance(table.get("urdf"), str):
        urdf_path = _urdf_of(table, map_path)
        if urdf_path is not None:
            files.append((f"--robot's URDF (named by {map_path})", urdf_path))
    return files


def load_robot(spec: str) -> Robot:
    """The robot a --robot value names (see map_path_of), its URDF loaded by the core (urdfdom + KDL)."""
    map_path = map_path_of(spec)
    table, bodies, feet = _read_map(map_path)
    urdf_path = _urdf_of(table, map_path)
    if urdf_path is None:
        hint = ""
        if table["urdf"].startswith("package://example-robot-data"):
            hint = (" (install primctl's robots extra, example-robot-data: pip install 'primctl[robots]'; "
                    "scripts/setup.sh does)")
        raise RobotError(f"{shown(map_path)}: robot.urdf {shown(table['urdf'])} is not found{hint}")
    if spec.lower().endswith(".urdf") and os.path.realpath(urdf_path) != os.path.realpath(spec):
        # (FILE.urdf with its map beside it: the URDF given is the robot; a map naming another would retarget to
        # that one and keep its limits, not those of the file given)
        raise RobotError(f"{shown(map_path)}: robot.urdf {shown(table['urdf'])} is {shown(urdf_path)}, not "
                         f"{shown(spec)} (--robot); name it there (urdf = \"{os.path.basename(spec)}\"), or give "
                         f"the map as --robot")
    urdf = read_urdf_text(urdf_path, RobotError)
    try:
        model = _core.BodyModel.from_urdf(urdf, urdf_path)
        velocity = np.asarray(_core.joint_velocity_limits(urdf, model, urdf_path))
    except _core.CoreError as error:
        raise RobotError(f"{error}") from None
    # (a URDF's <robot name=" ">: the engine reads its configuration's values trimmed, a blank name as no robot)
    name = table.get("name") or model.name.strip() or os.path.splitext(os.path.basename(urdf_path))[0]
    mimics = mimic_joints(model)
    spec = spec if spec in KNOWN_ROBOTS else os.path.abspath(map_path)
    robot = Robot(name=str(name), spec=spec, urdf_path=urdf_path, urdf=urdf, map_path=map_path, model=model,
                  map=_core.RetargetMap(bodies, feet, velocity), velocity_limits=velocity, mimics=mimics)
    _warn_of_its_measures(robot)
    return robot


# A humanoid's pelvis stands this high over its feet at rest, in metres, from a 30 cm toy to a tall person's
# twice: beyond, the URDF's lengths are most likely in another unit (URDF's are metres).
LEG_LENGTHS = (0.05, 3.0)


def _warn_of_its_measures(robot: Robot) -> None:
    """Warns (InputWarning) of a URDF whose joints have no position range, and of one whose legs are not of a
    humanoid's length in metres."""
    held = [name for name, low, high in zip(robot.joint_names, robot.lower_limits, robot.upper_limits) if low == high]
    if held:
        warnings.warn(InputWarning(
            f"{shown(robot.urdf_path)}: joint{'s' if len(held) > 1 else ''} {', '.join(held[:5])}"
            f"{f' and {len(held) - 5} more' if len(held) > 5 else ''} ha{'ve' if len(held) > 1 else 's'} no position "
            f"range (lower = upper; a <limit> without lower and upper gives 0 and 0): retargeting holds "
            f"{'them' if len(held) > 1 else 'it'} there"), stacklevel=3)
    names = list(robot.model.link_names)
    links = {b.name: names.index(b.robot_link) for b in robot.map.bodies if b.robot_link in names}
    root = robot.map.bodies[0].name
    if root not in links or any(f.body not in links for f in robot.map.feet):
        return  # (the retargeter says which link is missing)
    rest = robot.model.neutral()
    frames, _ = _core.forward_kinematics(robot.model, rest.base_position[None], rest.base_rotation[None],
                                         np.asarray(rest.joints)[None])
    apart = np.mean([frames[0, links[root], :3, 3] - frames[0, links[f.body], :3, 3] for f in robot.map.feet], axis=0)
    legs = float(apart[2])
    low, high = LEG_LENGTHS
    along = int(np.argmax(np.abs(apart)))
    if along != 2 and low <= abs(apart[along]) <= high:  # (a URDF exported with another axis up: Y-up from CAD)
        warnings.warn(InputWarning(
            f"{shown(robot.urdf_path)}: at rest its {robot.map.bodies[0].robot_link} is {apart[along]:.3g} m from "
            f"its feet along {'xyz'[along]} and {legs:.3g} m above them: the robot lies along {'xyz'[along]}, and a "
            f"URDF's up is z (its root turned, e.g. a fixed joint to it from a new root link with rpy)"),
            stacklevel=3)
    elif not low <= legs <= high:
        warnings.warn(InputWarning(
            f"{shown(robot.urdf_path)}: at rest its {robot.map.bodies[0].robot_link} is {legs:.3g} m above its feet "
            f"(a humanoid's: {low:g} to {high:g} m); URDF lengths are metres: is the file in another unit?"),
            stacklevel=3)
