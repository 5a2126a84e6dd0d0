"""Subject calibration on real captures: marker error and joint angles before and after, in one run.

    .venv/bin/python benchmarks/bench_calibration.py [--cmu-c3d F --cmu-amc F --cmu-asf F] [--pig-static F
        --pig-movement F] [--seconds 10] [--per-joint] [--plot angles.png]

CMU (a take with CMU's own skeleton fit of it): the shipped subject-86 model with the marker set the take's labels
match (cmu41) is calibrated on the take's first `--seconds`, then the IK runs over the whole file with the generic
and with the calibrated subject: marker error (per-frame RMS) median / 95th percentile, frames converged, IK time
per frame, and the joint angles against the AMC (aligned by cross-correlating the left knee), per joint group
(`--per-joint`: per DOF, with in brackets the constant part of the difference, its median signed value, and what
varies with the motion once it is taken away); how far the humeri are turned from CMU's in the world with CMU's
elbow straight and bent; the calibrated subject with the feet as fitted (without the rule of the feet's pitch,
calibrate_body(foot_frames=False)) and without the elbow markers' rule (calibration.hinge_marker_prior_frames 0: the
elbow's centre along its flexion axis where the fit alone puts it), and the elbow markers' distance from the elbow's
centre along the axis; and how well each fit holds the markers of a joint group's links: each marker's distance from
its fixed point in its link (the median over the take of where it is in the link's frame) under the fit's poses,
median over the group's markers and frames, for the calibrated subject and for the AMC's poses through CMU's own
skeleton of the subject (the ASF); the thorax's frame and its bone against CMU's in the world (the two skeletons'
rest geometry differs: a frame turned by as much describes the same thorax), the humeri's channels as fitted, with
the fit's clavicles at rest (CMU's fits never move theirs) and relative to CMU's clavicle (the parent's frame
convention taken out), and each fit's shoulder, elbow and wrist centres against Plug-in Gait's upper-body rules on
the markers; and a row with the elbow joints placed at Plug-in Gait's elbow centres in the calibration (the
landmarks of a static trial, without its standing prior); and a row with CMU's own skeleton of the subject (the ASF)
as the model, the take's set placed on it and its segment lengths held, so that the angles compare in one rest
geometry, and one with its lengths calibrated too (`--plot`: a picture of a few joints' angles over the take, the
AMC's and those of the generic set, the calibrated subject and CMU's skeleton scaled). Plug-in Gait: calibrated on
the static trial, as any trial and as a static one (`calibrate --static`: the standing prior, then also the hip
joints placed at Plug-in Gait's hip centres and the elbow and wrist joints at its arm centres, from the markers
alone and with the subject's measurements the file stores; the shoulder centres too), the IK of the movement trial.
Defaults: the captures bundled in python/primctl/data/c3d/ (the CMU take trimmed to its first 15 s; give the
full-length files for the whole take's figures)."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from primctl import _core, data
from primctl.evaluation.joint_angles import GROUPS, angle_differences, signed_differences
from primctl.kinematics.body import Body, Configurations, body_from_skeleton, forward, motion_configurations
from primctl.kinematics.fitting import fit_report, solve_markers
from primctl.kinematics.markerset import MARKER_SETS, marker_set
from primctl.kinematics.rotations import rotation_angle_deg
from primctl.kinematics.subject import ARM_CENTRES, THORAX_MARKERS, arm_centre_settings, calibrate_body
from primctl.mocap import read_amc
from primctl.mocap.asf import read_asf
from primctl.mocap.c3d_file import read_subject_measurements
from primctl.sources import MarkerOptions
from primctl.sources.files import Recording


def configurations(solved: dict) -> Configurations:
    return Configurations(solved["base_positions"], solved["base_rotations"], solved["joints"])


def rest_frames(body: Body) -> np.ndarray:
    """The body's link frames (links, 4, 4) at its zero pose."""
    return forward(body, Configurations(np.zeros((1, 3)), np.eye(3)[None], np.zeros((1, len(body.joint_names)))))[0][0]


def fitted(body: Body, positions: np.ndarray):
    started = time.perf_counter()
    solved = solve_markers(body, positions)
    elapsed = time.perf_counter() - started
    return solved, fit_report(body.marker_names, positions, solved), 1e3 * elapsed / len(positions)


def line(label: str, report: dict, ms: float) -> str:
    e = report["marker_error_mm"]
    return (f"  {label:<25} marker error median {e['median']:6.1f} mm, p95 {e['p95']:6.1f} mm; "
            f"{100 * report['converged_fraction']:5.1f} % converged; IK {ms:.3f} ms/frame")


def marker_spread_mm(frames: np.ndarray, link_names: list[str], markers: np.ndarray, marker_links: list[str]) -> dict:
    """{group: median distance (mm) of the markers on the group's links (GROUPS) from their fixed point in the
    link} given the link frames of a fit (n, links, 4, 4) and the markers (n, M, 3) of the same frames."""
    spread = {}
    for group, bones in GROUPS.items():
        distances = []
        for k, link in enumerate(marker_links):
            if link not in bones or link not in link_names:
                continue
            frame = frames[:, link_names.index(link)]
            local = np.einsum("nji,nj->ni", frame[:, :3, :3], markers[:, k] - frame[:, :3, 3])
            seen = np.isfinite(local).all(axis=1)
            distances.append(np.linalg.norm(local[seen] - np.median(local[seen], axis=0), axis=1))
        spread[group] = 1e3 * float(np.median(np.concatenate(distances))) if distances else float("nan")
    return spread


def humeri_by_elbow(ours: np.ndarray, our_links: list[str], reference: np.ndarray, reference_links: list[str],
                    flexion: dict[str, np.ndarray]) -> str:
    """How far each humerus of the fit is turned from the reference's in the world (the angle of the rotation
    between the two link frames, median, degrees), in the frames where the reference's elbow is straight (under 45
    degrees of flexion) and bent: the humerus' twist is what the elbow's hinge pins."""
    out = []
    for side in "lr":
        a = ours[:, our_links.index(side + "humerus"), :3, :3]
        b = reference[:, reference_links.index(side + "humerus"), :3, :3]
        angle = rotation_angle_deg(a, b)
        for label, chosen in (("straight", flexion[side] < 45), ("bent", flexion[side] >= 45)):
            if chosen.any():
                out.append(f"{side}humerus {label} ({int(chosen.sum())} frames) {np.median(angle[chosen]):.1f}")
    return ", ".join(out)


def _rotations(frames: np.ndarray, links: list[str], link: str) -> np.ndarray:
    return frames[:, links.index(link), :3, :3]


def _angle(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    cosine = np.einsum("ni,ni->n", u, v) / np.linalg.norm(u, axis=1) / np.linalg.norm(v, axis=1)
    return np.rad2deg(np.arccos(np.clip(cosine, -1, 1)))


def _zyx_deg(R: np.ndarray) -> np.ndarray:
    """(rz, ry, rx) degrees of rotations R = Rz Ry Rx (n, 3, 3), the channels of a CMU ball joint."""
    return np.rad2deg(np.stack([np.arctan2(R[:, 1, 0], R[:, 0, 0]), -np.arcsin(np.clip(R[:, 2, 0], -1, 1)),
                                np.arctan2(R[:, 2, 1], R[:, 2, 2])], axis=1))


def humeri_in_cmus_parent(ours: np.ndarray, our_links: list[str], our_rest: np.ndarray, reference: np.ndarray,
                          reference_links: list[str], rest: np.ndarray, amc, joint_names: list[str],
                          joints_deg: np.ndarray, lag: int) -> str:
    """Each humerus' channels against the AMC's (angle_differences, degrees) as the fit gives them; with the fit's
    clavicles taken as at rest (the humerus relative to the fit's thorax, as though its clavicle had not moved: CMU's
    fits hold their clavicles at zero in every frame, so their humeri carry what the shoulder girdle does); and with
    the fit's humerus taken relative to CMU's clavicle: what the humerus' own orientation differs by once the
    parent's frame (the thorax and clavicle, whose convention the two skeletons' rest geometry sets) is CMU's. ours
    and reference: link frames of the aligned frames (the fit's from max(-lag, 0) on); our_rest, rest: the fit's and
    the reference's link frames at their zero pose (the bones' axes, which CMU's ASFs share); joints_deg: the fit's
    joints over the whole take."""
    rows = slice(max(-lag, 0), max(-lag, 0) + len(ours))
    groups = {side + "humerus": (side + "humerus",) for side in "lr"}

    def relative_to(parent_frames, parent_links, parent_rest, parent_of):
        """The fit's humeri channels taken relative to the link parent_of(side) of parent_frames."""
        joints = joints_deg.copy()
        for side in "lr":
            humerus, parent = side + "humerus", parent_links.index(parent_of(side))
            axes = our_rest[our_links.index(humerus), :3, :3].T @ parent_rest[parent, :3, :3]
            local = np.einsum("ij,nkj,nkl->nil", axes, parent_frames[:, parent, :3, :3],
                              _rotations(ours, our_links, humerus))
            for k, dof in enumerate(("rz", "ry", "rx")):
                joints[rows, joint_names.index(f"{humerus}_{dof}")] = _zyx_deg(local)[:, k]
        return joints

    def figures(joints):
        humeri = angle_differences(amc.channel_names, amc.frames, joint_names, joints, groups=groups)[0]
        return humeri, angle_differences(amc.channel_names, amc.frames, joint_names, joints)[0]["arm"]

    (fitted, arm), (at_rest, arm_at_rest), (theirs, arm_theirs) = (
        figures(joints_deg), figures(relative_to(ours, our_links, our_rest, lambda side: "thorax")),
        figures(relative_to(reference, reference_links, rest, lambda side: side + "clavicle")))
    return ", ".join(f"{humerus} {fitted[humerus]:.1f} -> {at_rest[humerus]:.1f} -> {theirs[humerus]:.1f}"
                     for humerus in groups) + f"; the arm group {arm:.2f} -> {arm_at_rest:.2f} -> {arm_theirs:.2f}"


def thorax_frame_and_bone(ours: np.ndarray, our_links: list[str], our_rest: np.ndarray, reference: np.ndarray,
                          reference_links: list[str], reference_rest: np.ndarray) -> str:
    """How far the fit's thorax is from CMU's in the world (median degrees): its frame, and its bone (the line
    from its start to the neck's), against how far apart the two skeletons' thorax bones are in the thorax's
    frame at rest (a frame turned by that much puts the bones alike)."""
    def bone(frames, links, rest):
        k, neck = links.index("thorax"), links.index("lowerneck")
        at_rest = rest[k, :3, :3].T @ (rest[neck, :3, 3] - rest[k, :3, 3])
        return np.einsum("nij,j->ni", frames[:, k, :3, :3], at_rest), at_rest
    (a, rest_a), (b, rest_b) = bone(ours, our_links, our_rest), bone(reference, reference_links, reference_rest)
    frame = rotation_angle_deg(_rotations(ours, our_links, "thorax"), _rotations(reference, reference_links, "thorax"))
    return (f"frame {np.median(frame):.1f}, bone {np.median(_angle(a, b)):.1f}; the skeletons' thorax bones "
            f"{_angle(rest_a[None], rest_b[None])[0]:.1f} apart at rest")


def arm_centres_against_the_rules(fits: dict, markers: np.ndarray, marker_names: list[str]) -> str:
    """Plug-in Gait's shoulder, elbow and wrist centres from the markers (its upper-body rules with adults' sizes,
    _core.arm_centres) against each fit's joint centres (the humerus', radius' and hand's origins): median distance
    (mm, shoulder / elbow / wrist; the elbow's also along the fit's flexion axis, the radius' joint axis), and how far
    the fit's upper arm and forearm point from the rules' (degrees). fits: {label: (link frames, link names, model)}
    of the same frames as the markers."""
    def marker(name):
        return markers[:, marker_names.index(name)]
    thorax = [marker(n) for n in THORAX_MARKERS]
    out = []
    for label, (frames, links, model) in fits.items():
        sides = []
        for side, left in (("L", True), ("R", False)):
            arm = [marker(side + n) for n in ("SHO", "ELB", "WRA", "WRB")]
            rules = _core.arm_centres(np.ascontiguousarray(np.stack(thorax + arm, axis=1)), left,
                                      arm_centre_settings(None))
            fit = [frames[:, links.index(side.lower() + b), :3, 3] for b in ("humerus", "radius", "hand")]
            distance = [1e3 * np.median(np.linalg.norm(fit[k] - rules[:, k], axis=1)) for k in range(3)]
            radius = links.index(side.lower() + "radius")
            axis = frames[:, radius, :3, :3] @ np.asarray(model.joint_axis(radius))
            along = 1e3 * np.nanmedian(np.abs(np.einsum("ni,ni->n", fit[1] - rules[:, 1], axis)))
            upper = np.median(_angle(fit[1] - fit[0], rules[:, 1] - rules[:, 0]))
            forearm = np.median(_angle(fit[2] - fit[1], rules[:, 2] - rules[:, 1]))
            sides.append(f"{side} {distance[0]:.0f} / {distance[1]:.0f} (along its axis {along:.0f}) / "
                         f"{distance[2]:.0f} mm, {upper:.1f} / {forearm:.1f} deg")
        out.append(f"{label} " + ", ".join(sides))
    return "; ".join(out)

# The channels --plot draws: one of each group's that moves most in a take of this kind (hip and knee flexion, the
# elbow's flexion, the humerus' raise, the lower back's bend), CMU's name and what it is.
PLOT_COLOURS = {"generic": "#e15759", "calibrated": "#4e79a7", "CMU's skeleton, scaled": "#59a14f"}
PLOTTED = (("lfemur.rx", "left hip flexion"), ("ltibia.rx", "left knee flexion"), ("lradius.rx", "left elbow flexion"),
           ("lhumerus.rz", "left humerus rz"), ("lowerback.rx", "lower back bend"))


def plot_angles(path: str, amc, fits: dict, frame_rate: float, nearest: str = "calibrated") -> None:
    """A PNG of PLOTTED over the take: CMU's AMC (black) and each fit ({row: (legend, joint names, degrees (n,
    joints), lag, colour)}), one panel per channel, each panel's vertical range its own (printed at its left); the
    AMC's ball joints on the branch of their Euler angles nearest the fit of row `nearest`."""
    from PIL import Image, ImageDraw

    from primctl.view.palette import text_font
    width, left, right, panel, gap, top = 1200, 150, 20, 120, 14, 34
    height = top + len(PLOTTED) * (panel + gap) + 30
    image = Image.new("RGB", (width, height), "white")
    draw = ImageDraw.Draw(image)
    font, small = text_font(13), text_font(11)
    x_of = lambda k, n: left + (width - left - right) * k / max(n - 1, 1)  # noqa: E731 (one use)
    legend = [("CMU's fit (AMC)", "#000000")] + [(label, colour) for label, _, _, _, colour in fits.values()]
    x = left
    for label, colour in legend:
        draw.line([(x, 17), (x + 24, 17)], fill=colour, width=3)
        draw.text((x + 30, 9), label, fill="#222222", font=font)
        x += 40 + int(draw.textlength(label, font=font)) + 20
    n = len(amc.frames)
    for row, (channel, title) in enumerate(PLOTTED):
        y0 = top + row * (panel + gap)
        # The AMC's angles drawn as the rotation they are nearest the fit's (the AMC's humerus takes the other
        # branch of its Euler angles at 24 s), the fits' unwrapped.
        bone, dof = channel.split(".")
        dofs = [d for d in ("rz", "ry", "rx") if f"{bone}.{d}" in amc.channel_names]
        _, names, degrees, lag, _ = fits[nearest]
        n_fit = min(len(amc.frames) - max(lag, 0), len(degrees) - max(-lag, 0))
        fit = np.stack([degrees[max(-lag, 0):][:n_fit, names.index(f"{bone}_{d}")] for d in dofs], axis=1)
        reference = np.stack([amc.frames[max(lag, 0):][:n_fit, amc.channel_names.index(f"{bone}.{d}")]
                              for d in dofs], axis=1)
        theirs = np.full(len(amc.frames), np.nan)
        theirs[max(lag, 0):][:n_fit] = np.unwrap((fit + signed_differences(reference, fit))[:, dofs.index(dof)],
                                                  period=360.0)
        series = [(theirs, 0, "#000000")] + [
            (np.unwrap(degrees[:, names.index(channel.replace(".", "_"))], period=360.0), lag, colour)
            for _, names, degrees, lag, colour in fits.values()]
        low = min(np.nanmin(v) for v, _, _ in series)
        high = max(np.nanmax(v) for v, _, _ in series)
        span = max(high - low, 1.0)
        y_of = lambda v: y0 + panel - (v - low) / span * panel  # noqa: E731
        draw.rectangle([left, y0, width - right, y0 + panel], outline="#bbbbbb")
        draw.text((8, y0 + 4), title, fill="#222222", font=font)
        draw.text((8, y0 + 22), f"({channel})", fill="#666666", font=small)
        draw.text((8, y0 + panel - 30), f"{high:.0f} .. {low:.0f} deg", fill="#666666", font=small)
        for values, lag, colour in series[::-1]:
            # The AMC's frame k is the fit's frame k - lag (angle_differences' alignment).
            k = np.arange(n)
            j = k - lag
            seen = (j >= 0) & (j < len(values))
            points = [(x_of(a, n), y_of(values[b])) for a, b in zip(k[seen][::2], j[seen][::2])
                      if np.isfinite(values[b])]
            draw.line(points, fill=colour, width=1)
    seconds = n / frame_rate
    for t in range(0, int(seconds) + 1, 5):
        x = x_of(t * frame_rate, n)
        draw.line([(x, height - 28), (x, height - 24)], fill="#222222")
        draw.text((x - 6, height - 22), f"{t} s", fill="#222222", font=small)
    image.save(path)


def cmu(args) -> None:
    take = Recording(args.cmu_c3d, MarkerOptions(marker_set=args.cmu_marker_set))
    window = min(take.frames, int(round(args.seconds * take.frame_rate)))
    started = time.perf_counter()
    calibration = calibrate_body(take.body, take.markers[:window], _core.CalibrationSettings(), _core.IkSettings())
    seconds = time.perf_counter() - started
    bundled = Path(args.cmu_c3d).resolve() == data.capture("cmu_135_02").resolve()
    whole = f"the bundled {take.frames / take.frame_rate:.0f} s" if bundled else \
        f"the whole take ({take.frames / take.frame_rate:.0f} s)"
    print(f"{take.name} ({take.body.marker_set}): {take.frames} frames, calibrated on the first {args.seconds:g} s "
          f"({window} frames, {len(calibration.result.round_median_mm) - 1} rounds, {seconds:.1f} s); errors over "
          f"{whole}")
    skeleton = read_asf(args.cmu_asf)
    amc = read_amc(args.cmu_amc, skeleton=skeleton)
    as_fitted = calibrate_body(take.body, take.markers[:window], _core.CalibrationSettings(), _core.IkSettings(),
                               foot_frames=False)
    # The elbows' joints placed at Plug-in Gait's elbow centres (half the adults' elbow width medial of the lateral
    # epicondyle marker, along the flexion axis) in every frame of the window: the landmarks of a static trial's
    # calibration without its standing prior (standing_prior_mm_per_deg 0), which a movement trial does not take.
    moving = _core.CalibrationSettings()
    moving.standing_prior_mm_per_deg = 0.0
    elbows = calibrate_body(take.body, take.markers[:window], moving, _core.IkSettings(), static=True,
                            hip_centres=False, arm_centres=("EJC",))
    # Without the elbow markers' rule (calibration.hinge_marker_prior_frames 0): where the fit alone puts the elbows'
    # centres along their flexion axes.
    unruled = _core.CalibrationSettings()
    unruled.hinge_marker_prior_frames = 0.0
    no_rule = calibrate_body(take.body, take.markers[:window], unruled, _core.IkSettings())
    # CMU's own skeleton of the subject (the ASF the AMC is fitted with) as the model, the take's set placed on it
    # and its segment lengths held (length_prior_frames 1e6): the joint angles then compare in one rest geometry.
    rows = [("generic", take.body), ("calibrated", calibration.body), ("calibrated, feet as fit", as_fitted.body),
            ("calibrated, no elbow rule", no_rule.body), ("calibrated, elbow centres", elbows.body)]
    if take.body.marker_set in MARKER_SETS:  # a shipped set: it is placed on CMU's skeleton as on subject 86's
        own_body = body_from_skeleton(skeleton, markers=marker_set(skeleton, take.body.marker_set))
        assert own_body.marker_names == take.body.marker_names, "the set on both models in one order"
        held = _core.CalibrationSettings()
        held.length_prior_frames = 1e6
        rows.append(("CMU's skeleton of 135",
                     calibrate_body(own_body, take.markers[:window], held, _core.IkSettings()).body))
        # The same skeleton with its lengths calibrated too (the default settings), as `calibrate --model` of
        # `model from-asf`'s URDF does.
        rows.append(("CMU's skeleton, scaled",
                     calibrate_body(own_body, take.markers[:window], _core.CalibrationSettings(),
                                    _core.IkSettings()).body))
    turns = ", ".join(f"{link} {f.get('turned_deg', f.get('not turned'))}" for link, f in calibration.feet.items())
    reference_body = body_from_skeleton(skeleton)
    reference = forward(reference_body, motion_configurations(amc, reference_body, skeleton))[0]
    plotted = {}
    for label, subject in rows:
        solved, report, ms = fitted(subject, take.markers)
        print(line(label, report, ms))
        groups, joints, lag, split = angle_differences(amc.channel_names, amc.frames, subject.joint_names,
                                                       np.rad2deg(solved["joints"]), together="the three together")
        if label in PLOT_COLOURS:
            plotted[label] = (f"{label} ({report['marker_error_mm']['median']:.1f} mm)", subject.joint_names,
                              np.rad2deg(solved["joints"]), lag, PLOT_COLOURS[label])
        compared = min(len(amc.frames) - max(lag, 0), take.frames - max(-lag, 0))
        print("  " + " " * 25 + f" joint angles vs the AMC (median |difference| over {compared} frames, lag "
              f"{lag} frames): " + ", ".join(f"{g} {v:.1f} deg" for g, v in groups.items()))
        if subject is calibration.body:
            print("  " + " " * 25 + f" feet turned about their joint by the rule of their pitch (degrees): {turns}")
        if subject is calibration.body:
            rule = {side: 1e3 * _core.elbow_marker_distance(arm_centre_settings(None), side == "L") for side in "LR"}
            print("  " + " " * 25 + " elbow markers from the elbow's centre along the flexion axis (mm, the rule / "
                  "the generic set / this fit): " + ", ".join(
                      f"{m} {rule[m[0]]:.1f} / {f['given_mm']:.1f} / {f['fitted_mm']:.1f}"
                      for m, f in calibration.elbows.items() if isinstance(f, dict) and "fitted_mm" in f))
        if subject in (calibration.body, no_rule.body, elbows.body):
            frames = forward(subject, configurations(solved))[0]
            ours = marker_spread_mm(frames, list(subject.model.link_names), take.markers,
                                    [m.link for m in subject.model.markers])
            n = min(len(reference) - max(lag, 0), take.frames - max(-lag, 0))
            theirs = marker_spread_mm(reference[max(lag, 0):][:n], list(reference_body.model.link_names),
                                      take.markers[max(-lag, 0):][:n], [m.link for m in subject.model.markers])
            print("  " + " " * 25 + " markers from their fixed point in their links (median mm): this fit "
                  + ", ".join(f"{g} {v:.1f}" for g, v in ours.items()) + "; CMU's (the AMC through the ASF) "
                  + ", ".join(f"{g} {v:.1f}" for g, v in theirs.items()))
            flexion = {side: amc.frames[max(lag, 0):][:n, amc.channel_names.index(f"{side}radius.rx")] for side in "lr"}
            print("  " + " " * 25 + " humeri turned from CMU's in the world (degrees), its elbow straight / bent: "
                  + humeri_by_elbow(frames[max(-lag, 0):][:n], list(subject.model.link_names),
                                    reference[max(lag, 0):][:n], list(reference_body.model.link_names), flexion))
            ours_n, theirs_n = frames[max(-lag, 0):][:n], reference[max(lag, 0):][:n]
            our_links, their_links = list(subject.model.link_names), list(reference_body.model.link_names)
            our_rest, their_rest = (rest_frames(b) for b in (subject, reference_body))
            print("  " + " " * 25 + " the thorax from CMU's in the world (degrees): "
                  + thorax_frame_and_bone(ours_n, our_links, our_rest, theirs_n, their_links, their_rest))
            print("  " + " " * 25 + " humeri's channels vs the AMC (degrees), as fitted -> the fit's clavicles at "
                  "rest (CMU's never move) -> relative to CMU's clavicle: "
                  + humeri_in_cmus_parent(ours_n, our_links, our_rest, theirs_n, their_links, their_rest, amc,
                                          subject.joint_names, np.rad2deg(solved["joints"]), lag))
            print("  " + " " * 25 + " joint centres from Plug-in Gait's arm rules (adults' sizes) on the markers, "
                  "shoulder / elbow / wrist, and the upper arm / forearm directions: "
                  + arm_centres_against_the_rules({"this fit": (ours_n, our_links, subject.model),
                                                   "CMU's": (theirs_n, their_links, reference_body.model)},
                                                  take.markers[max(-lag, 0):][:n], subject.marker_names))
        if args.per_joint:
            for group, bones in GROUPS.items():
                for bone in bones:
                    dofs = [f"{d} {joints[f'{bone}_{d}']:5.1f} ({split[f'{bone}_{d}'][0]:+6.1f} / "
                            f"{split[f'{bone}_{d}'][1]:4.1f})" for d in ("rz", "ry", "rx") if f"{bone}_{d}" in joints]
                    if dofs:
                        print(f"              {group:<6} {bone:<10} " + ", ".join(dofs))


    if args.plot:
        plot_angles(args.plot, amc, plotted, take.frame_rate)
        print(f"wrote {args.plot}: {', '.join(c for c, _ in PLOTTED)} of the AMC and of "
              + ", ".join(legend for legend, *_ in plotted.values()))


def pig(args) -> None:
    static = Recording(args.pig_static, MarkerOptions(marker_set=args.pig_marker_set))
    movement = Recording(args.pig_movement, MarkerOptions(marker_set=args.pig_marker_set))
    settings = _core.CalibrationSettings()
    print(f"{movement.name} ({movement.frames} frames, {movement.body.marker_set}) with the subject calibrated on "
          f"{static.name} ({static.frames} frames): as any trial, and as a static one (the standing prior, "
          f"{settings.standing_prior_mm_per_deg:g} mm/deg)")
    print(line("generic", *fitted(movement.body, movement.markers)[1:]))
    measurements = read_subject_measurements(args.pig_static)
    # calibrated: as any trial; standing: the standing prior alone; static: the standing prior and the joint
    # centres of Plug-in Gait's rules, from the markers alone (Harrington's hips, adults' widths, as for a file
    # without the subject's measurements) and with the lab's measurements (as Vicon's own model placed them): the
    # hips alone, the hips and the elbow and wrist centres (calibrate --static), those and the shoulders.
    all_arms = ("SJC", "EJC", "WJC")
    for label, static_trial, hips, arms, values in (("calibrated", False, False, (), None),
                                                    ("standing", True, False, (), None),
                                                    ("static, no measurements", True, True, ARM_CENTRES, {}),
                                                    ("static, hips only", True, True, (), measurements),
                                                    ("static, shoulders too", True, True, all_arms, measurements),
                                                    ("static", True, True, ARM_CENTRES, measurements)):
        calibration = calibrate_body(static.body, static.markers, settings, _core.IkSettings(), static=static_trial,
                                     measurements=values, hip_centres=hips, arm_centres=arms)
        print(line(label, *fitted(calibration.body, movement.markers)[1:]))


def main() -> None:
    parser = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()))
    parser.add_argument("--cmu-c3d", default=data.capture("cmu_135_02"), help="CMU: the optical capture (C3D)")
    parser.add_argument("--cmu-amc", default=data.CAPTURES / "cmu_135_02.amc.gz",
                        help="CMU: its own fit of the same take (AMC), the angles compared with")
    parser.add_argument("--cmu-asf", default=data.CAPTURES / "cmu_135.asf", help="CMU: the subject's skeleton (ASF)")
    parser.add_argument("--cmu-marker-set", default="cmu41", help="shipped set's name or a TOML file")
    parser.add_argument("--pig-static", default=data.capture("pig_static"),
                        help="Plug-in Gait: the static trial calibrated on")
    parser.add_argument("--pig-movement", default=data.capture("pig_movement"),
                        help="Plug-in Gait: the movement trial fitted with that calibration")
    parser.add_argument("--pig-marker-set", default="plug-in-gait", help="shipped set's name or a TOML file")
    parser.add_argument("--seconds", type=float, default=10.0, help="CMU: calibrate on the first seconds")
    parser.add_argument("--per-joint", action="store_true", help="CMU: the difference of every joint's DOF")
    parser.add_argument("--only", choices=("cmu", "pig"), help="one of the two benchmarks")
    parser.add_argument("--plot", metavar="FILE.png",
                        help="CMU: a picture of a few joint angles over the take, the AMC's and the fits'")
    args = parser.parse_args()
    for path in (args.cmu_c3d, args.cmu_amc, args.cmu_asf, args.pig_static, args.pig_movement):
        if not Path(path).exists():
            sys.exit(f"{path} is missing (give the capture's path)")
    if args.only != "pig":
        cmu(args)
    if args.only != "cmu":
        pig(args)


if __name__ == "__main__":
    main()
