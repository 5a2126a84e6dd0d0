"""`primctl show tree|graph|primitive N|pose FILE@FRAME`: pictures of a saved knowledge base and of recordings."""

from __future__ import annotations

import os
import time

from primctl.kb.store import KnowledgeBaseError, open_knowledge_base
from primctl.kinematics.body import default_body
from primctl.view import graphs
from primctl.kb.generation import knowledge_base_body, robot_of
from primctl.view.poses import Poses, primitive_poses, recording_pose
from primctl.view.robot_poses import robot_primitive_poses, robot_recording_pose, robot_renderer


def _extension(output) -> str:
    return os.path.splitext(os.fspath(output))[1].lstrip(".").lower()


def _require(output, allowed, what) -> str:
    ext = _extension(output)
    if ext not in allowed:
        listed = [f".{a}" for a in allowed]
        formats = f"{', '.join(listed[:-1])} or {listed[-1]}" if len(listed) > 1 else listed[0]
        raise ValueError(f"{output}: {what} is written as {formats}")
    return ext


def learned_state(kb_path) -> graphs.LearnedState:
    """The knowledge base's tree and graph, with its last segment's primitive marked recognized (if it was) and
    its newest group marked just formed."""
    kb = open_knowledge_base(kb_path)
    try:
        with kb.reading():  # the tree and the segments of one state
            restored = kb.restore()
            rows = kb.segment_rows()
        if restored is None:
            raise KnowledgeBaseError(f"{kb_path}: nothing learned yet")
        state = graphs.LearnedState.from_restored(restored)
    finally:
        kb.close()
    learned = [r for r in rows if r["learned"]]
    if learned and learned[-1]["recognized"]:
        state.recognized = learned[-1]["node"]
    if len(state.nodes) > 1:
        state.formed = {max(state.nodes)}
    return state


def show_tree(kb_path, output) -> str:
    _require(output, graphs.FORMATS, "a tree")
    return graphs.write(graphs.tree_dot(learned_state(kb_path)), output)


def show_graph(kb_path, output) -> str:
    _require(output, graphs.FORMATS, "a graph")
    return graphs.write(graphs.graph_dot(learned_state(kb_path)), output)


def _renderer(body):
    from primctl.view.skeleton import SkeletonRenderer  # OpenGL (OSMesa): imported by the pictures of the body only

    return SkeletonRenderer(body)


def show_primitive(kb_path, primitive: int, output, body=None) -> tuple[str, dict]:
    """An animated GIF (.gif) or a strip of six frames (.png) of the primitive's generated motion: on the robot's
    meshes for a robot knowledge base (primctl learn --robot), else on the body."""
    from primctl.view.skeleton import save_gif, save_png, strip, strip_frames  # OpenGL (OSMesa): as in _renderer

    ext = _require(output, ("gif", "png"), "a primitive")
    robot = robot_of(kb_path)
    if robot is not None:
        poses, renderer = robot_primitive_poses(kb_path, primitive, robot), robot_renderer(robot)
    else:
        body = body or knowledge_base_body(kb_path) or default_body()  # (a BVH file's skeleton when it learned one)
        poses, renderer = primitive_poses(kb_path, primitive, body), _renderer(body)
    try:
        picks = None if ext == "gif" else strip_frames(len(poses.link_frames))  # a strip draws only its own
        pictures, figures = animate(poses, body, renderer, picks)
    finally:
        renderer.close()
    if ext == "gif":
        save_gif(pictures, output, figures["rate"])
    else:
        save_png(strip(pictures), output)
    return os.fspath(output), figures


def animate(poses, body, renderer=None, frames=None, progress=None) -> tuple[list, dict]:
    """The frames (indices; default every one) of a motion drawn, the camera fixed on its mean pelvis position and
    as far back as the whole motion needs to stay in the picture (SkeletonRenderer.fit); progress(frames drawn so
    far) is called after each (the live view shows it while a playback is made)."""
    own = renderer is None
    renderer = renderer or _renderer(body)
    distance = renderer.distance
    try:
        target = poses.link_frames[:, 0, :3, 3].mean(axis=0)
        renderer.fit(poses.link_frames, target)
        started = time.perf_counter()
        n = len(poses.link_frames)
        drawn = range(n) if frames is None else frames
        pictures = []
        for k in drawn:
            pictures.append(renderer.render(poses.link_frames[k], target=target,
                                            caption=f"{poses.label}  {k / poses.rate:4.2f} s"))
            if progress is not None:
                progress(len(pictures))
        elapsed = time.perf_counter() - started
    finally:
        renderer.distance = distance  # (a renderer drawing other motions after this one starts from its own)
        if own:
            renderer.close()
    return pictures, {"frames": n, "seconds": n / poses.rate, "render_fps": len(pictures) / max(elapsed, 1e-9),
                      "rate": poses.rate}


def show_pose(spec: str, output, body=None, markers=None, robot=None) -> tuple[str, Poses]:
    """A picture (.png) of one frame of a recording; for C3D markers the measured markers (red), the fitted
    body's (blue) and a line between the two of each (the fit's error). With a robot: the frame retargeted to
    it, drawn on its meshes."""
    from primctl.view.skeleton import save_png  # OpenGL (OSMesa): as in _renderer

    _require(output, ("png",), "a pose")
    if robot is not None:
        poses, renderer = robot_recording_pose(spec, robot, body, markers), robot_renderer(robot)
    else:
        poses = recording_pose(spec, body, markers=markers)
        renderer = _renderer(poses.body)
    try:
        picture = renderer.render(poses.link_frames[0], None if poses.markers is None else poses.markers[0],
                                  caption=poses.label,
                                  model_markers=None if poses.model_markers is None else poses.model_markers[0])
    finally:
        renderer.close()
    return save_png(picture, output), poses
