"""Which joint of a BVH skeleton is which part of the body, so that a robot's retarget map, written for the CMU
body model's links (root, thorax, head, lhumerus, lradius, lwrist, lfemur, ltibia, lfoot and the right ones), is
followed by a BVH recording's own skeleton.

BVH names its joints as its exporter does: LeftUpLeg / LeftLeg / LeftFoot (CMU's BVH conversions, LAFAN1,
Mixamo's `mixamorig:` ones), LeftThigh / LeftShin, L_Thigh, thigh_l, `Bip01 L Thigh` (3ds Max), lfemur (primctl's
own BVH of an ASF skeleton). A name is read as a side (a word or prefix Left / Right / L / R, a suffix _l / _r)
and a part (what is left, lower case, without separators or a namespace before `:`); the parts of each body part
are below, in order of preference. The thorax is not named alike by any two exporters (Spine1, Spine2, Chest,
UpperChest, thorax): it is the deepest joint above both upper arms and the head. The root is the file's ROOT.
"""

from __future__ import annotations

import re

from primctl.mocap.bvh import BvhHierarchy
from primctl.mocap.errors import MocapFormatError

# Body parts by the CMU link they stand for: the words a BVH joint of that part is named with, best first (a wrist
# joint before a hand: CMU's lwrist, which the maps follow, is where the hand turns; the hand beyond it is lhand;
# an ankle before a foot: SMPL's L_Foot is its toes', below L_Ankle; a shoulder last: Mixamo's LeftShoulder is its
# collarbone, above LeftArm, Biovision's and SMPL's the upper arm's joint, below LeftCollar / L_Collar).
PARTS = {
    "humerus": ("humerus", "upperarm", "uparm", "arm", "shoulder"),
    "radius": ("radius", "forearm", "lowerarm", "lowarm", "elbow"),
    "wrist": ("wrist", "hand"),
    "femur": ("femur", "upleg", "upperleg", "thigh", "hip"),
    "tibia": ("tibia", "leg", "lowerleg", "lowleg", "shin", "calf", "knee"),
    "foot": ("ankle", "foot"),
}
WORDS = {"humerus": "upper arm", "radius": "forearm", "wrist": "hand", "femur": "thigh", "tibia": "shin",
         "foot": "foot"}
SIDES = {"l": "left", "r": "right"}
# Each limb from the body outward: a joint of a part must lie below the joint of the part before it.
LIMBS = (("humerus", "radius", "wrist"), ("femur", "tibia", "foot"))


# The CMU/ASF bones that carry their side as a first letter ("lfemur", "rhumerus").
SIDED_BONES = ("hipjoint", "femur", "tibia", "foot", "toes", "clavicle", "humerus", "radius", "wrist", "hand",
               "fingers", "thumb")


def body_side(link_name: str) -> str | None:
    """'left', 'right' or None (the body's middle) of a link, from its name: the CMU/ASF bones ("lfemur",
    "rhumerus_rz_link"), "Left"/"Right" in BVH and URDF names ("LeftUpLeg", "leg_left_1_link"), or "l"/"r" as a
    word of its own ("l_hip_1", "r_shoulder")."""
    lower = link_name.lower()
    for side, letter in (("left", "l"), ("right", "r")):
        if lower.startswith(letter) and lower[1:].split("_")[0] in SIDED_BONES:
            return side
    words = re.findall(r"[A-Z]?[a-z0-9]+|[A-Z]+(?![a-z])", link_name)
    words = [w.lower() for part in words for w in part.split("_") if w]
    for side, letter in (("left", "l"), ("right", "r")):
        if side in words or letter in words or any(w.startswith(side) for w in words):
            return side
    return None


def side_and_part(name: str) -> tuple[str | None, str]:
    """('l', 'r' or None, the part) of a joint's name: 'mixamorig:LeftForeArm' -> ('l', 'forearm'),
    'Bip01 R Thigh' -> ('r', 'thigh'), 'thigh_l' -> ('l', 'thigh'), 'lhumerus' -> ('l', 'humerus')."""
    words = [w.lower() for w in re.split(r"[^A-Za-z0-9]+", name.rsplit(":", 1)[-1]) if w]
    side = next((w[0] for w in words if w in ("l", "r", "left", "right")), None)
    words = [w for w in words if w not in ("l", "r", "left", "right")]
    known = {p for parts in PARTS.values() for p in parts}
    while len(words) > 1 and "".join(words) not in known and not any("".join(words).startswith(s)
                                                                    for s in ("left", "right")):
        words = words[1:]  # a rig's name before the part's: "Bip01", "Character1"
    part = "".join(words)
    if side is None:
        for prefix in ("left", "right", "l", "r"):
            if part.startswith(prefix) and part[len(prefix):] in known:
                return prefix[0], part[len(prefix):]
        for suffix in ("left", "right"):
            if part.endswith(suffix) and part[:-len(suffix)] in known:
                return suffix[0], part[:-len(suffix)]
    return side, part


def key_links(hierarchy: BvhHierarchy) -> dict[str, str]:
    """{CMU link: the BVH joint that is that part} for root, thorax, head (when it has one) and each side's
    humerus, radius, wrist, femur, tibia and foot. MocapFormatError naming the file and the parts not found (or
    found out of their limb's order), with the joints it has."""
    names = [j.name for j in hierarchy.joints]
    parent = {j.name: j.parent for j in hierarchy.joints}

    def ancestors(name: str) -> list[str]:
        out = []
        while parent.get(name) is not None:
            name = parent[name]
            out.append(name)
        return out

    read = {name: side_and_part(name) for name in names}
    found: dict[str, str] = {"root": hierarchy.root.name}
    missing = []
    for side in SIDES:
        for limb in LIMBS:
            above = None
            for part in limb:
                # The best-named joint of this side and part below the limb's joint before it, nearest the root.
                candidates = [(PARTS[part].index(p), k, n) for k, n in enumerate(names) for s, p in [read[n]]
                              if s == side and p in PARTS[part] and (above is None or above in ancestors(n))]
                if not candidates:
                    missing.append(f"{SIDES[side]} {WORDS[part]}")
                    above = None
                    continue
                above = found[side + part] = min(candidates)[2]
    heads = [n for n in names if read[n] == (None, "head")]
    if heads:
        found["head"] = heads[0]
    # (A skeleton without a head is read for the maps that follow none: Robot.following names it for the others.)
    if "lhumerus" in found and "rhumerus" in found:
        above_all = [a for a in ancestors(found["lhumerus"]) if a in ancestors(found["rhumerus"])
                     and ("head" not in found or a in ancestors(found["head"]))]
        if above_all:
            found["thorax"] = above_all[0]
        else:
            missing.append("thorax (the joint above both upper arms and the head)")
    if missing:
        listed = ", ".join(names[:40]) + (f" and {len(names) - 40} more" if len(names) > 40 else "")
        raise MocapFormatError(hierarchy.path, None, f"its skeleton has no joint read as the {', the '.join(missing)}, "
                               f"of the body parts a robot's map follows (joints named like LeftForeArm, L_Forearm, "
                               f"forearm_l, lradius; its joints: {listed}); name them in the map's `human` fields "
                               f"instead")
    return found
