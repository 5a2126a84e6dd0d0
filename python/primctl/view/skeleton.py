"""The body drawn offscreen with OSMesa (no display needed): the URDF's visuals (cylinders as capsules, spheres,
boxes) placed by the core's forward kinematics, a floor grid, a camera that follows the pelvis, markers on top
when they are the input. Pictures come out as numpy RGB arrays, PNG files, GIFs or strips of frames."""

from __future__ import annotations

import dataclasses
import io
import os

import numpy as np
from PIL import Image, ImageDraw

if os.environ.get("PYOPENGL_PLATFORM", "osmesa") != "osmesa":
    raise ImportError(f"primctl draws with OSMesa; PYOPENGL_PLATFORM is {os.environ['PYOPENGL_PLATFORM']!r}")
os.environ["PYOPENGL_PLATFORM"] = "osmesa"

from OpenGL import GL, arrays, osmesa  # noqa: E402

from primctl.kinematics.bvh_names import body_side  # noqa: E402
from primctl.kinematics.rotations import euler  # noqa: E402
from primctl.kinematics.urdf_text import parse_urdf  # noqa: E402
from primctl.outputs import atomic_output  # noqa: E402
from primctl.view.palette import text_font  # noqa: E402

BONE = (0.86, 0.80, 0.70)
JOINT = (0.55, 0.60, 0.72)
# Left and right limbs told apart (the body's middle keeps BONE): blue-green left, amber right, neither a marker's
# red or blue.
LEFT_BONE = (0.30, 0.66, 0.70)
RIGHT_BONE = (0.93, 0.62, 0.25)
LEFT_JOINT = (0.20, 0.50, 0.55)
RIGHT_JOINT = (0.78, 0.48, 0.16)
MARKER = (0.90, 0.10, 0.10)
MODEL_MARKER = (0.15, 0.35, 0.90)
BACKGROUND = (0.97, 0.97, 0.98)
# A robot's world is z-up (URDF), this view's y-up: (x, y, z) -> (y, z, x) turns a robot facing x toward the
# viewer's +z, as the CMU body faces.
Z_UP_TO_Y_UP = np.array([[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]])


def z_up_view(heading: float) -> np.ndarray:
    """The transform of a z-up world whose body faces `heading` (radians about z from x) into this view."""
    turn = np.eye(4)
    c, s = np.cos(-heading), np.sin(-heading)
    turn[:2, :2] = [[c, -s], [s, c]]
    return Z_UP_TO_Y_UP @ turn


@dataclasses.dataclass
class Visual:
    link: int              # index into the model's link_names
    origin: np.ndarray     # 4 x 4, in the link's frame
    kind: str              # "cylinder", "sphere" or "box"
    size: np.ndarray       # cylinder (radius, length), sphere (radius,), box (x, y, z)


def urdf_visuals(urdf: str, link_names) -> list[Visual]:
    """The visuals of the links the model has (URDF text)."""
    index = {name: k for k, name in enumerate(link_names)}
    out = []
    for link in parse_urdf(urdf).iter("link"):
        k = index.get(link.get("name"))
        if k is None:
            continue
        for visual in link.iter("visual"):
            origin = np.eye(4)
            o = visual.find("origin")
            if o is not None:
                origin[:3, 3] = [float(v) for v in o.get("xyz", "0 0 0").split()]
                origin[:3, :3] = euler([float(v) for v in o.get("rpy", "0 0 0").split()], "XYZ")  # URDF rpy
            geometry = visual.find("geometry")
            if geometry is None:
                continue
            for shape in geometry:
                if shape.tag == "cylinder":
                    out.append(Visual(k, origin, "cylinder", np.array([float(shape.get("radius")),
                                                                       float(shape.get("length"))])))
                elif shape.tag == "sphere":
                    out.append(Visual(k, origin, "sphere", np.array([float(shape.get("radius"))])))
                elif shape.tag == "box":
                    out.append(Visual(k, origin, "box", np.array([float(v) for v in shape.get("size").split()])))
    return out


def _side_colours(side: str | None) -> tuple:
    """(bone, joint) colours of a side."""
    return {"left": (LEFT_BONE, LEFT_JOINT), "right": (RIGHT_BONE, RIGHT_JOINT)}.get(side, (BONE, JOINT))


def _sphere_mesh(stacks=10, slices=14):
    tris = []
    for i in range(stacks):
        a0, a1 = np.pi * i / stacks, np.pi * (i + 1) / stacks
        for j in range(slices):
            b0, b1 = 2 * np.pi * j / slices, 2 * np.pi * (j + 1) / slices
            p = [np.array([np.sin(a) * np.cos(b), np.sin(a) * np.sin(b), np.cos(a)])
                 for a, b in ((a0, b0), (a1, b0), (a1, b1), (a0, b1))]
            tris += [p[0], p[1], p[2], p[0], p[2], p[3]]
    v = np.array(tris, dtype=np.float32)
    return v, v.copy()


def _cylinder_mesh(slices=16):
    verts, normals = [], []
    for j in range(slices):
        b0, b1 = 2 * np.pi * j / slices, 2 * np.pi * (j + 1) / slices
        c0, c1 = np.array([np.cos(b0), np.sin(b0), 0]), np.array([np.cos(b1), np.sin(b1), 0])
        lo, hi = np.array([0, 0, -0.5]), np.array([0, 0, 0.5])
        verts += [c0 + lo, c1 + lo, c1 + hi, c0 + lo, c1 + hi, c0 + hi]
        normals += [c0, c1, c1, c0, c1, c0]
    return np.array(verts, dtype=np.float32), np.array(normals, dtype=np.float32)


def _box_mesh():
    verts, normals = [], []
    for axis in range(3):
        for sign in (-1, 1):
            n = np.zeros(3)
            n[axis] = sign
            u, w = np.zeros(3), np.zeros(3)
            u[(axis + 1) % 3], w[(axis + 2) % 3] = 0.5, 0.5
            c = n * 0.5
            quad = [c - u - w, c + u - w, c + u + w, c - u + w]
            verts += [quad[0], quad[1], quad[2], quad[0], quad[2], quad[3]]
            normals += [n] * 6
    return np.array(verts, dtype=np.float32), np.array(normals, dtype=np.float32)


def look_at(eye, target, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    f = np.asarray(target, float) - np.asarray(eye, float)
    f /= np.linalg.norm(f)
    s = np.cross(f, up)
    s /= np.linalg.norm(s)
    u = np.cross(s, f)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = s, u, -f
    m[:3, 3] = -m[:3, :3] @ np.asarray(eye, float)
    return m


def perspective(fov_y_deg, aspect, near, far) -> np.ndarray:
    f = 1.0 / np.tan(np.radians(fov_y_deg) / 2)
    m = np.zeros((4, 4))
    m[0, 0], m[1, 1] = f / aspect, f
    m[2, 2], m[2, 3] = (far + near) / (near - far), 2 * far * near / (near - far)
    m[3, 2] = -1.0
    return m


class SkeletonRenderer:
    """Draws one body model. Not thread-safe: use it from one thread (it owns an OSMesa context)."""

    def __init__(self, body, width: int = 480, height: int = 360, supersample: int = 2,
                 azimuth_deg: float = 35.0, elevation_deg: float = 12.0, distance: float = 3.2,
                 thickness: float = 1.6, meshes=None, world=None, aim_height: float = 0.9):
        """meshes: a robot's visual meshes (view.meshes.LinkMesh), drawn instead of the URDF's shapes; world: a
        4 x 4 transform of the link frames into this y-up view (a robot's z-up world: z_up_view); aim_height:
        the camera aims at least this high (metres)."""
        self.body = body
        self.link_meshes = list(meshes or [])
        self.world, self.aim_height = world, aim_height
        self.width, self.height, self.scale = width, height, max(1, int(supersample))
        self.azimuth, self.elevation, self.distance = np.radians(azimuth_deg), np.radians(elevation_deg), distance
        self.thickness = thickness  # bones are drawn this many times their URDF radius, to be seen
        self.visuals = urdf_visuals(body.urdf, body.model.link_names) if body.urdf else []
        self.parents = [body.model.parent_link(k) for k in range(len(body.model.link_names))]
        self.link_colours = [_side_colours(body_side(name)) for name in body.model.link_names]  # (bone, joint)
        w, h = self.width * self.scale, self.height * self.scale
        self.context = osmesa.OSMesaCreateContextExt(osmesa.OSMESA_RGBA, 24, 0, 0, None)
        if not self.context:
            raise RuntimeError("OSMesa could not create a context (is libosmesa6 installed?)")
        self.buffer = arrays.GLubyteArray.zeros((h, w, 4))
        self._current()
        self.meshes = {"sphere": _sphere_mesh(), "cylinder": _cylinder_mesh(), "box": _box_mesh()}
        self._instances = {}
        self._triangles = []  # (vertices, normals, colours) already in the world: the robot's meshes

    def _current(self) -> None:
        w, h = self.width * self.scale, self.height * self.scale
        if not osmesa.OSMesaMakeCurrent(self.context, self.buffer, GL.GL_UNSIGNED_BYTE, w, h):
            raise RuntimeError("OSMesa could not make its context current")

    def close(self) -> None:
        if self.context:
            osmesa.OSMesaDestroyContext(self.context)
            self.context = None

    # -- drawing: every shape of a frame is collected, transformed on the CPU and drawn with one call
    def _draw(self, kind: str, model: np.ndarray, color) -> None:
        self._instances.setdefault(kind, []).append((model, color))

    def _flush(self) -> None:
        chunks_v, chunks_n, chunks_c = [], [], []
        for v, n, c in self._triangles:
            chunks_v.append(v)
            chunks_n.append(n)
            chunks_c.append(c)
        self._triangles = []
        for kind, items in self._instances.items():
            verts, normals = self.meshes[kind]
            models = np.array([m for m, _ in items])                      # (K, 4, 4)
            linear = models[:, :3, :3]
            v = np.matmul(verts, linear.transpose(0, 2, 1)) + models[:, None, :3, 3]
            n = np.matmul(normals, np.linalg.inv(linear))  # rows times the inverse: the inverse transpose
            n /= np.linalg.norm(n, axis=2, keepdims=True) + 1e-12
            c = np.repeat(np.array([col for _, col in items], dtype=np.float32)[:, None, :], len(verts), axis=1)
            chunks_v.append(v.reshape(-1, 3))
            chunks_n.append(n.reshape(-1, 3))
            chunks_c.append(c.reshape(-1, 3))
        self._instances = {}
        if not chunks_v:
            return
        v = np.ascontiguousarray(np.concatenate(chunks_v), dtype=np.float32)
        n = np.ascontiguousarray(np.concatenate(chunks_n), dtype=np.float32)
        c = np.ascontiguousarray(np.concatenate(chunks_c), dtype=np.float32)
        GL.glLoadMatrixd(np.ascontiguousarray(self.view.T))
        GL.glEnableClientState(GL.GL_VERTEX_ARRAY)
        GL.glEnableClientState(GL.GL_NORMAL_ARRAY)
        GL.glEnableClientState(GL.GL_COLOR_ARRAY)
        GL.glVertexPointer(3, GL.GL_FLOAT, 0, v)
        GL.glNormalPointer(GL.GL_FLOAT, 0, n)
        GL.glColorPointer(3, GL.GL_FLOAT, 0, c)
        GL.glDrawArrays(GL.GL_TRIANGLES, 0, len(v))
        GL.glDisableClientState(GL.GL_VERTEX_ARRAY)
        GL.glDisableClientState(GL.GL_NORMAL_ARRAY)
        GL.glDisableClientState(GL.GL_COLOR_ARRAY)

    @staticmethod
    def _scaled(transform, sx, sy, sz):
        return transform @ np.diag([sx, sy, sz, 1.0])

    def _floor(self, centre, floor_y) -> None:
        GL.glDisable(GL.GL_LIGHTING)
        GL.glLoadMatrixd(np.ascontiguousarray(self.view.T))
        step, half = 0.5, 4.0
        cx, cz = np.floor(centre[0] / step) * step, np.floor(centre[2] / step) * step
        GL.glColor3f(0.90, 0.91, 0.93)
        GL.glBegin(GL.GL_QUADS)
        for x, z in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
            GL.glVertex3f(cx + x * half, floor_y - 0.002, cz + z * half)
        GL.glEnd()
        GL.glColor3f(0.70, 0.72, 0.76)
        GL.glBegin(GL.GL_LINES)
        for k in np.arange(-half, half + 1e-9, step):
            GL.glVertex3f(cx + k, floor_y, cz - half)
            GL.glVertex3f(cx + k, floor_y, cz + half)
            GL.glVertex3f(cx - half, floor_y, cz + k)
            GL.glVertex3f(cx + half, floor_y, cz + k)
        GL.glEnd()
        GL.glEnable(GL.GL_LIGHTING)

    def _aim(self, target, floor_y: float) -> None:
        aim = np.array([target[0], max(target[1], floor_y + self.aim_height), target[2]])
        eye = aim + self.distance * np.array([np.sin(self.azimuth) * np.cos(self.elevation), np.sin(self.elevation),
                                              np.cos(self.azimuth) * np.cos(self.elevation)])
        self.view = look_at(eye, aim)
        self.projection = perspective(40.0, self.width / self.height, 0.05, 50.0)

    def fit(self, link_frames: np.ndarray, target, floor_y: float = 0.0, margin: float = 0.04,
            farthest: float = 40.0) -> float:
        """Stands the camera back from `target` (never nearer than its distance) until every link origin of a motion
        (link_frames: frames, links, 4, 4) lies in front of it and within the picture, `margin` of its size from
        each edge: a motion that travels is drawn whole in every frame (a walk that came towards the camera left
        its legs outside the picture). Returns the distance, which render then uses."""
        points = np.asarray(link_frames, float)[..., :3, 3].reshape(-1, 3)
        target = np.asarray(target, float)
        if self.world is not None:  # (as render turns them)
            points = points @ self.world[:3, :3].T + self.world[:3, 3]
            target = self.world[:3, :3] @ target
        low, high = np.array([margin * self.width, margin * self.height]), np.array([(1 - margin) * self.width,
                                                                                      (1 - margin) * self.height])
        while True:
            self._aim(target, floor_y)
            depth = (np.c_[points, np.ones(len(points))] @ (self.projection @ self.view).T)[:, 3]
            if (depth > 0.05).all():
                pixels = self.project(points)
                if (pixels >= low).all() and (pixels <= high).all():
                    return self.distance
            if self.distance >= farthest:
                return self.distance
            self.distance = min(farthest, self.distance * 1.1)

    def project(self, points: np.ndarray) -> np.ndarray:
        """Pixel (column, row) of world points (N, 3) in the last picture rendered (row 0 at the top)."""
        homogeneous = np.c_[np.asarray(points, float), np.ones(len(points))] @ (self.projection @ self.view).T
        ndc = homogeneous[:, :2] / homogeneous[:, 3:4]
        return np.c_[(ndc[:, 0] + 1) / 2 * self.width, (1 - ndc[:, 1]) / 2 * self.height]

    def render(self, link_frames: np.ndarray, markers: np.ndarray | None = None, target=None,
               floor_y: float = 0.0, caption: str | None = None, model_markers: np.ndarray | None = None
               ) -> np.ndarray:
        """RGB image (height, width, 3) of one pose: link frames (links, 4, 4) from forward kinematics,
        markers (M, 3) (NaN rows not drawn), the camera aimed at target (default: the first link, the pelvis).
        With model_markers (M, 3), where the body puts the same markers: those too, each joined to its measured
        marker by a line (the fit's error)."""
        self._current()
        w, h = self.width * self.scale, self.height * self.scale
        if self.world is not None:
            link_frames = self.world @ link_frames
            turn = lambda points: None if points is None else np.asarray(points, float) @ self.world[:3, :3].T
            markers, model_markers = turn(markers), turn(model_markers)
            if target is not None:
                target = self.world[:3, :3] @ np.asarray(target, float)
        target = np.asarray(link_frames[0, :3, 3] if target is None else target, float)
        self._aim(target, floor_y)
        GL.glViewport(0, 0, w, h)
        GL.glClearColor(*BACKGROUND, 1.0)
        GL.glClear(GL.GL_COLOR_BUFFER_BIT | GL.GL_DEPTH_BUFFER_BIT)
        GL.glEnable(GL.GL_DEPTH_TEST)
        GL.glEnable(GL.GL_NORMALIZE)
        GL.glMatrixMode(GL.GL_PROJECTION)
        GL.glLoadMatrixd(np.ascontiguousarray(self.projection.T))
        GL.glMatrixMode(GL.GL_MODELVIEW)
        GL.glEnable(GL.GL_LIGHTING)
        GL.glEnable(GL.GL_LIGHT0)
        GL.glLoadIdentity()  # the light is fixed to the camera: upper left, in front
        GL.glLightfv(GL.GL_LIGHT0, GL.GL_POSITION, (-0.4, 0.8, 1.0, 0.0))
        GL.glLightfv(GL.GL_LIGHT0, GL.GL_DIFFUSE, (0.75, 0.75, 0.75, 1.0))
        GL.glLightModelfv(GL.GL_LIGHT_MODEL_AMBIENT, (0.35, 0.35, 0.35, 1.0))
        GL.glEnable(GL.GL_COLOR_MATERIAL)
        GL.glColorMaterial(GL.GL_FRONT_AND_BACK, GL.GL_AMBIENT_AND_DIFFUSE)
        GL.glLineWidth(float(self.scale))
        self._floor(target, floor_y)
        if self.link_meshes:
            for mesh in self.link_meshes:
                t = link_frames[mesh.link]
                colours = np.broadcast_to(np.asarray(mesh.color, dtype=np.float32), mesh.vertices.shape)
                self._triangles.append((mesh.vertices @ t[:3, :3].T + t[:3, 3], mesh.normals @ t[:3, :3].T, colours))
        elif self.visuals:
            for v in self.visuals:
                t = link_frames[v.link] @ v.origin
                bone, joint = self.link_colours[v.link]
                if v.kind == "cylinder":
                    r, length = v.size[0] * self.thickness, v.size[1]
                    self._draw("cylinder", self._scaled(t, r, r, length), bone)
                    for end in (-0.5, 0.5):  # capsule ends
                        cap = t.copy()
                        cap[:3, 3] = t[:3, 3] + t[:3, 2] * end * length
                        self._draw("sphere", self._scaled(cap, r, r, r), bone)
                elif v.kind == "sphere":
                    self._draw("sphere", self._scaled(t, *([v.size[0] * self.thickness] * 3)), joint)
                else:
                    self._draw("box", self._scaled(t, *v.size), bone)
        else:  # no visuals: sticks between link origins
            for k, p in enumerate(self.parents):
                if p < 0:
                    continue
                a, b = link_frames[p, :3, 3], link_frames[k, :3, 3]
                self._draw_stick(a, b, 0.02, self.link_colours[k][0])
        self._flush()
        if markers is not None:
            GL.glDisable(GL.GL_DEPTH_TEST)  # markers over the body, unlit: plain red dots (the model's blue)
            GL.glDisable(GL.GL_LIGHTING)
            if model_markers is not None:
                self._error_lines(np.asarray(markers, float), np.asarray(model_markers, float))
            for points, color, radius in ((model_markers, MODEL_MARKER, 0.012), (markers, MARKER, 0.018)):
                for m in np.asarray(points if points is not None else [], float):
                    if np.all(np.isfinite(m)):
                        t = np.eye(4)
                        t[:3, 3] = m
                        self._draw("sphere", self._scaled(t, radius, radius, radius), color)
                self._flush()
            GL.glEnable(GL.GL_LIGHTING)
            GL.glEnable(GL.GL_DEPTH_TEST)
        GL.glFinish()
        image = np.ascontiguousarray(np.asarray(self.buffer).reshape(h, w, 4)[::-1, :, :3])  # OSMesa: bottom-up
        if self.scale > 1:
            image = np.asarray(Image.fromarray(image).reduce(self.scale))
        return _caption(image, caption) if caption else image

    def _error_lines(self, measured: np.ndarray, model: np.ndarray) -> None:
        GL.glLoadMatrixd(np.ascontiguousarray(self.view.T))
        GL.glLineWidth(2.0 * self.scale)
        GL.glColor3f(*MARKER)
        GL.glBegin(GL.GL_LINES)
        for a, b in zip(measured, model):
            if np.all(np.isfinite(a)) and np.all(np.isfinite(b)):
                GL.glVertex3f(*a)
                GL.glVertex3f(*b)
        GL.glEnd()
        GL.glLineWidth(float(self.scale))

    def _draw_stick(self, a, b, radius, color) -> None:
        axis = b - a
        length = float(np.linalg.norm(axis))
        if length < 1e-6:
            return
        z = axis / length
        x = np.cross(z, [0.0, 0.0, 1.0] if abs(z[2]) < 0.9 else [1.0, 0.0, 0.0])
        x /= np.linalg.norm(x)
        t = np.eye(4)
        t[:3, 0], t[:3, 1], t[:3, 2], t[:3, 3] = x, np.cross(z, x), z, (a + b) / 2
        self._draw("cylinder", self._scaled(t, radius, radius, length), color)


def _caption(image: np.ndarray, text: str) -> np.ndarray:
    picture = Image.fromarray(image)
    draw = ImageDraw.Draw(picture)
    size = max(12, image.shape[0] // 24)
    font = text_font(size)
    draw.text((10, 8), text, fill=(40, 40, 40), font=font)
    return np.asarray(picture)


def save_png(image: np.ndarray, output) -> str:
    picture = Image.fromarray(image)
    with atomic_output(output, "wb") as handle:
        picture.save(handle, format="PNG")
    return os.fspath(output)


def png_bytes(image: np.ndarray) -> bytes:
    out = io.BytesIO()
    Image.fromarray(image).save(out, format="PNG", compress_level=1)
    return out.getvalue()


def jpeg_bytes(image: np.ndarray, quality: int = 85) -> bytes:
    """The live view's frames: JPEG encodes in about 1 ms where PNG takes about 20."""
    out = io.BytesIO()
    Image.fromarray(image).save(out, format="JPEG", quality=quality)
    return out.getvalue()


def gif_durations(count: int, rate: float) -> list[int]:
    """Milliseconds each of `count` frames at `rate` per second is shown in a GIF. A GIF's delays are whole
    hundredths of a second: each frame ends at the hundredth nearest its true end, so the rounding does not add
    up (at 30 Hz a delay of 33 ms became 3/100 s for every frame: the motion ran 10 % fast)."""
    ends = np.round(np.arange(1, count + 1) * 100.0 / rate).astype(int)
    return [int(10 * d) for d in np.diff(ends, prepend=0)]


def gif_bytes(frames: list, rate: float, fast: bool = True) -> bytes:
    """An animated GIF playing the frames at `rate` per second (gif_durations), looping. Each frame gets its own
    255 colours by Pillow's fast octree (fast; about 4 times faster than its default median cut, which fast=False
    keeps, and the file about half as large: benchmarks/bench_view.py)."""
    out = io.BytesIO()
    pictures = [Image.fromarray(f) for f in frames]
    if fast:
        pictures = [p.quantize(colors=255, method=Image.Quantize.FASTOCTREE) for p in pictures]
    pictures[0].save(out, format="GIF", save_all=True, append_images=pictures[1:],
                     duration=gif_durations(len(pictures), rate), loop=0)
    return out.getvalue()


def save_gif(frames: list, output, rate: float) -> str:
    data = gif_bytes(frames, rate)
    with atomic_output(output, "wb") as handle:
        handle.write(data)
    return os.fspath(output)


def strip(frames: list, count: int = 6) -> np.ndarray:
    """count frames spread over the motion, side by side."""
    return np.concatenate([frames[k] for k in strip_frames(len(frames), count)], axis=1)


def strip_frames(total: int, count: int = 6) -> np.ndarray:
    """The frames a strip of `count` shows out of `total`: spread evenly, first and last included."""
    return np.linspace(0, total - 1, min(count, total)).round().astype(int)
