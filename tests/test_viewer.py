"""Recorded meshcat playback (pinftc.viewer.record_html / RunScene / SceneRecorder).

The recorded animation is checked against the two-link arm's closed-form forward kinematics
(docs/method.md §7: planar arm, r1 = r2 = 1 m, joint axes -y, q measured from the horizontal),
not against the viewer's own output; fault colouring against the fault list (S2-S3).
"""

from __future__ import annotations

import dataclasses
import math
import re

import meshcat
import numpy as np
import pytest
import umsgpack
from _truths import elbow_position, tip_position
from _viewer_support import animation_clips, html_commands, synthetic_result, track

from pinftc import paper_scenario, simulate
from pinftc.errors import ModelError, OutputError, ParameterError, PinftcWarning, UnknownJointError
from pinftc.viewer import SceneRecorder, frame_schedule, record_html
from pinftc.viewer.recording import MESHCAT_JS
from pinftc.viewer.scene import FAULT_COLOR, RunScene, fault_onsets

ROBOT = "/meshcat/pinftc/robot"
F32 = 1e-6
"""Recordings store floats in single precision (what three.js keeps): 2^-24 x 2 m ~ 1e-7."""
GHOST = "/meshcat/pinftc/reference"


# ---------------------------------------------------------------------------- frames
def test_frame_schedule_is_real_time_and_picks_nearest_samples():
    t = np.arange(0.0, 1.0 + 1e-12, 1e-3)
    sched = frame_schedule(t, 30.0)
    assert len(sched) == 31  # 0, 1/30, ..., 30/30 s
    np.testing.assert_allclose(sched.times, np.arange(31) / 30.0, atol=0, rtol=0)
    for time, idx in zip(sched.times, sched.indices, strict=True):
        assert idx == int(np.argmin(np.abs(t - time)))
    # Irregular samples: still the nearest one.
    t2 = np.sort(np.concatenate([[0.0, 2.0], np.random.default_rng(3).uniform(0, 2, 500)]))
    sched2 = frame_schedule(t2, 60.0)
    assert sched2.times[-1] == pytest.approx(2.0)
    for time, idx in zip(sched2.times, sched2.indices, strict=True):
        assert abs(t2[idx] - time) == pytest.approx(np.min(np.abs(t2 - time)))


@pytest.mark.parametrize("fps", [0.0, -5.0, math.nan, math.inf, 1000.0])
def test_frame_schedule_rejects_bad_fps(fps):
    with pytest.raises(ParameterError, match="fps"):
        frame_schedule(np.linspace(0, 1, 11), fps)


def test_frame_schedule_rejects_bad_times():
    with pytest.raises(ParameterError, match="increasing"):
        frame_schedule(np.array([0.0, 0.2, 0.1]), 30.0)
    with pytest.raises(ParameterError, match="non-empty"):
        frame_schedule(np.array([]), 30.0)


# ---------------------------------------------------------------------------- faults
def test_fault_onsets_per_joint(two_link):
    faults = [
        {"joints": ["joint2"], "onset": 3.0},
        {"joints": [1], "onset": 2.0},  # same joint by index, earlier
    ]
    res = synthetic_result(faults=faults)
    np.testing.assert_array_equal(fault_onsets(res, two_link), [math.inf, 2.0])
    res_all = synthetic_result(faults=[{"joints": None, "onset": 1.5}])
    np.testing.assert_array_equal(fault_onsets(res_all, two_link), [1.5, 1.5])
    res_none = synthetic_result(faults=[])
    assert np.all(np.isinf(fault_onsets(res_none, two_link)))


def test_fault_on_unknown_joint_is_named(two_link):
    res = synthetic_result(faults=[{"joints": ["elbow"], "onset": 1.0}])
    with pytest.raises(UnknownJointError, match="elbow"):
        fault_onsets(res, two_link)


# ---------------------------------------------------------------------------- recording
@pytest.fixture(scope="module")
def two_link_recording(tmp_path_factory):
    res = synthetic_result(duration=2.0, faults=[{"joints": ["joint2"], "onset": 1.0}])
    path = record_html(res, tmp_path_factory.mktemp("rec") / "sub" / "two_link.html")
    return res, path, html_commands(path)


def test_recording_is_one_self_contained_file(two_link_recording):
    _, path, _ = two_link_recording
    html = path.read_text(encoding="utf-8")
    js = MESHCAT_JS.read_text(encoding="utf-8").replace("</script", "<\\/script")
    assert js in html, "meshcat's main.min.js must be inlined verbatim"
    page = html.replace(js, "")
    # Nothing outside the inlined viewer refers to another file or host.
    assert not re.search(r"<(script|link|img|iframe)[^>]*(src|href)\s*=", page, flags=re.I)
    assert "http" not in page and "fetch(" not in page
    assert page.count("<script>") == 2
    assert list(path.parent.iterdir()) == [path], "no temporary file left beside it"


def test_animation_follows_closed_form_kinematics(two_link_recording):
    res, _, commands = two_link_recording
    clips = animation_clips(commands)
    for node, angles in ((ROBOT, res.q), (GHOST, res.q_ref)):
        for geom, truth in (("link2_1", tip_position), ("link1_1", elbow_position)):
            times, positions = track(clips[f"{node}/{geom}"], ".position")
            nearest = [int(np.argmin(np.abs(res.t - t))) for t in times]
            np.testing.assert_allclose(
                np.array(positions),
                truth(angles[nearest]),
                rtol=0,
                atol=F32,
                err_msg=f"{node}/{geom}",
            )
    # Orientation of link 2: a rotation of q1 + q2 about -y (three.js order x, y, z, w).
    times, quats = track(clips[f"{ROBOT}/link2_1"], ".quaternion")
    theta = np.array([res.q[int(np.argmin(np.abs(res.t - t)))].sum() for t in times])
    expected = np.stack(
        [np.zeros_like(theta), -np.sin(theta / 2), np.zeros_like(theta), np.cos(theta / 2)], 1
    )
    np.testing.assert_allclose(
        np.abs(np.sum(np.array(quats) * expected, axis=1)), 1.0, rtol=0, atol=F32
    )


def test_animation_plays_at_real_time(two_link_recording):
    res, _, commands = two_link_recording
    clips = animation_clips(commands)
    clip = clips[f"{ROBOT}/link2_1"]
    assert clip["fps"] == 30.0
    times, _ = track(clip, ".position")
    np.testing.assert_allclose(times, np.arange(61) / 30.0)  # 2 s, frame k at k/30 s
    (anim,) = [c for c in commands if c["type"] == "set_animation"]
    assert anim["options"] == {"play": True, "repetitions": 1}
    assert commands[-1] is anim, "the animation must come after the objects it binds to"


def test_faulty_link_turns_red_at_onset(two_link_recording):
    res, _, commands = two_link_recording
    clips = animation_clips(commands)
    colour = {
        p: c for p, c in clips.items() if any(t["name"] == ".material.color" for t in c["tracks"])
    }
    # Only joint2's link (its cylinder and its point mass) changes colour.
    assert sorted(colour) == [
        f"{ROBOT}/link2_0/scaled/<object>",
        f"{ROBOT}/link2_1/scaled/<object>",
    ]
    times, values = track(colour[f"{ROBOT}/link2_0/scaled/<object>"], ".material.color")
    values = np.array(values)
    before, after = values[times < 1.0], values[times >= 1.0]
    np.testing.assert_allclose(
        before, [[0.6, 0.6, 0.65]] * len(before), rtol=0, atol=F32
    )  # URDF grey
    np.testing.assert_allclose(after, [FAULT_COLOR] * len(after), rtol=0, atol=F32)
    assert times[times >= 1.0][0] == pytest.approx(1.0)
    assert times[times < 1.0].max() > 1.0 - 1.0 / 30  # a step, within one display frame
    # The marker sphere on joint2 appears at the onset, and is hidden at the start.
    times, shown = track(clips["/meshcat/pinftc/fault/joint2/<object>"], ".visible")
    assert [s for t, s in zip(times, shown, strict=True) if t < 1.0] == [False, False]
    assert all(s for t, s in zip(times, shown, strict=True) if t >= 1.0)
    assert not any("fault/joint1" in p for p in clips)
    initial = [
        c
        for c in commands
        if c["type"] == "set_property" and c["path"].endswith("fault/joint2/<object>")
    ]
    assert [c["value"] for c in initial] == [False]


def test_no_fault_means_no_marker(tmp_path):
    res = synthetic_result(duration=0.5, faults=[])
    commands = html_commands(record_html(res, tmp_path / "healthy.html"))
    clips = animation_clips(commands)
    assert not any("/fault/" in p for p in clips)
    assert not any(t["name"] == ".material.color" for c in clips.values() for t in c["tracks"])


def test_fault_on_all_joints_colours_both_links(tmp_path):
    res = synthetic_result(duration=0.5, faults=[{"joints": None, "onset": 0.2}])
    clips = animation_clips(html_commands(record_html(res, tmp_path / "all.html", fps=60)))
    coloured = {p.split("/")[4] for p, c in clips.items() if "material" in str(c["tracks"])}
    assert coloured == {"link1_0", "link1_1", "link2_0", "link2_1"}
    assert clips[f"{ROBOT}/link1_0"]["fps"] == 60.0


def test_ghost_has_no_base_and_is_translucent(two_link_recording):
    _, _, commands = two_link_recording
    ghosts = [c for c in commands if c["type"] == "set_object" and c["path"].startswith(GHOST)]
    assert {c["path"].split("/")[4] for c in ghosts} == {"link1_0", "link1_1", "link2_0", "link2_1"}
    for c in ghosts:
        (material,) = c["object"]["materials"]
        assert material["transparent"] and 0 < material["opacity"] < 1


def test_camera_and_scene_are_centred_on_the_motion(two_link_recording):
    res, _, commands = two_link_recording
    shifts = {
        c["path"]: np.array(c["matrix"]).reshape(4, 4).T
        for c in commands
        if c["type"] == "set_transform" and c["path"] in ("/meshcat/pinftc", "/Grid", "/Axes")
    }
    assert set(shifts) == {"/meshcat/pinftc", "/Grid", "/Axes"}
    pts = np.concatenate([tip_position(res.q), elbow_position(res.q), np.zeros((1, 3))])
    centre = -shifts["/meshcat/pinftc"][:3, 3]
    assert np.all(centre >= pts.min(axis=0) - 0.1) and np.all(centre <= pts.max(axis=0) + 0.1)
    (cam,) = [c for c in commands if c["path"] == "/Cameras/default/rotated/<object>"]
    position = np.array(cam["value"])
    # A planar arm in x-z is seen from the side: the camera is far out along -y (three.js +z).
    assert position[2] > 3 * abs(position[0])


# ---------------------------------------------------------------------------- geometry switch
def test_geometry_switch_on_panda(tmp_path):
    faults = [{"joints": ["panda_joint4"], "onset": 0.1}]
    res = synthetic_result("panda", nv=7, duration=0.2, faults=faults)
    sizes = {}
    formats = {}
    for kind in ("visual", "collision", "auto"):
        path = record_html(res, tmp_path / f"panda_{kind}.html", geometry=kind)
        sizes[kind] = path.stat().st_size
        commands = html_commands(path)
        formats[kind] = {
            c["object"]["geometries"][0].get("format") or c["object"]["geometries"][0]["type"]
            for c in commands
            if c["type"] == "set_object" and c["path"].startswith(ROBOT)
        }
    print(f"panda recording sizes [bytes]: {sizes}")
    assert formats["visual"] == {"dae"}
    # panda's collision model: .stl meshes plus boxes for the fingers.
    assert formats["collision"] == formats["auto"] == {"stl", "BoxGeometry"}
    assert sizes["auto"] == pytest.approx(sizes["collision"], rel=0.01)
    # Raw mesh files: 10.6 MB of visual .dae vs 0.12 MB of collision .stl (gzip in the page).
    assert sizes["visual"] > 3 * sizes["auto"]


def test_geometry_errors(tmp_path, two_link):
    res = synthetic_result(duration=0.2)
    with pytest.raises(ParameterError, match="auto, collision, visual"):
        record_html(res, tmp_path / "x.html", geometry="meshes")
    with pytest.raises(ModelError, match="no collision geometry"):
        record_html(res, tmp_path / "x.html", robot=two_link, geometry="collision")
    with pytest.raises(ParameterError, match="fps"):
        record_html(res, tmp_path / "x.html", fps=0)
    assert not (tmp_path / "x.html").exists()


def test_robot_rebuilt_from_scenario_or_named_error(tmp_path, two_link):
    res = synthetic_result(duration=0.2)
    scene = RunScene(res)
    assert scene.robot.name == "two_link" and scene.robot.joint_names == two_link.joint_names
    res.scenario = {"faults": []}
    with pytest.raises(ModelError, match="names no robot"):
        record_html(res, tmp_path / "x.html")
    record_html(res, tmp_path / "x.html", robot=two_link)  # an explicit robot still works


def test_arrays_must_fit_the_robot(tmp_path, panda):
    res = synthetic_result(duration=0.2)
    with pytest.raises(ParameterError, match=r"result\.q"):
        record_html(res, tmp_path / "x.html", robot=panda)


def test_unwritable_target_is_an_output_error(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    with pytest.raises(OutputError):
        record_html(synthetic_result(duration=0.2), blocker / "x.html")


# ---------------------------------------------------------------------------- recorder
def test_scene_recorder_follows_meshcat_server_tree_rules():
    rec = SceneRecorder()
    vis = meshcat.Visualizer(window=rec)
    vis["a/b"].set_object(meshcat.geometry.Box([1, 1, 1]))
    vis["a/b"].set_property("visible", False)
    vis["a/b"].set_object(meshcat.geometry.Sphere(1.0))  # replaces: properties cleared
    vis["a"].set_transform(np.eye(4))
    vis["c"].set_object(meshcat.geometry.Sphere(2.0))
    vis["c"].delete()
    blobs = [umsgpack.unpackb(b) for b in rec.blobs()]
    assert [(b["type"], b["path"]) for b in blobs] == [
        ("set_transform", "/meshcat/a"),
        ("set_object", "/meshcat/a/b"),
    ]
    assert blobs[1]["object"]["geometries"][0]["type"] == "SphereGeometry"
    assert "c" not in rec.tree["meshcat"]
    with pytest.raises(OutputError, match="capture_image"):
        from meshcat.commands import CaptureImage

        rec.send(CaptureImage())


# ---------------------------------------------------------------------------- real run
def test_recording_of_a_simulated_run(tmp_path):
    base = paper_scenario(duration=0.3, step=1e-3)
    scenario = dataclasses.replace(
        base, faults=tuple(dataclasses.replace(f, onset=0.1) for f in base.faults)
    )
    res = simulate(scenario, "aftsmc")
    path = record_html(res, tmp_path / "viewer" / "aftsmc.html")
    clips = animation_clips(html_commands(path))
    times, positions = track(clips[f"{ROBOT}/link2_1"], ".position")
    nearest = [int(np.argmin(np.abs(res.t - t))) for t in times]
    np.testing.assert_allclose(np.array(positions), tip_position(res.q[nearest]), rtol=0, atol=F32)
    times, values = track(clips[f"{ROBOT}/link1_0/scaled/<object>"], ".material.color")
    assert np.allclose(values[-1], FAULT_COLOR) and times[
        np.argmax(np.all(np.isclose(values, FAULT_COLOR), axis=1))
    ] == pytest.approx(0.1)
    size = path.stat().st_size
    print(f"two_link 0.3 s recording: {size} bytes")


# ---------------------------------------------------------------------------- ghosts, static parts
def test_base_is_placed_once_not_animated(two_link_recording):
    _, _, commands = two_link_recording
    clips = animation_clips(commands)
    assert f"{ROBOT}/base_link_0" not in clips
    (base,) = [
        c for c in commands if c["type"] == "set_transform" and c["path"] == f"{ROBOT}/base_link_0"
    ]
    # URDF: base cylinder at the origin, rpy = (pi/2, 0, 0).
    matrix = np.array(base["matrix"]).reshape(4, 4).T
    np.testing.assert_allclose(matrix[:3, 3], 0.0, atol=F32)
    np.testing.assert_allclose(matrix[:3, :3], [[1, 0, 0], [0, 0, -1], [0, 1, 0]], atol=F32)


def test_heavy_meshes_get_a_stick_figure_ghost(tmp_path, kinova):
    """kinova's lightest meshes are 7 MB of .dae: the ghost is cylinders between joints."""
    import pinocchio as pin

    res = synthetic_result("kinova", nv=kinova.nv, duration=0.3, faults=[])
    res.q = np.array([kinova.configuration(a) for a in res.q])  # continuous joints: nq = 9
    scene = RunScene(res, kinova, geometry="auto")
    assert scene.ghost_kind == "skeleton"
    path = record_html(res, tmp_path / "kinova.html", robot=kinova, geometry="auto")
    commands = html_commands(path)
    ghost_types = {
        c["object"]["geometries"][0]["type"]
        for c in commands
        if c["type"] == "set_object" and c["path"].startswith(GHOST)
    }
    assert ghost_types == {"CylinderGeometry", "SphereGeometry"}
    # Each ghost joint sphere sits on that joint's origin at the reference posture.
    clips = animation_clips(commands)
    data = kinova.model.createData()
    for j in range(1, kinova.model.njoints):
        times, positions = track(clips[f"{GHOST}/joint{j}"], ".position")
        for t, p in zip(times[::4], positions[::4], strict=True):
            k = int(np.argmin(np.abs(res.t - t)))
            pin.forwardKinematics(kinova.model, data, kinova.configuration(res.q_ref[k]))
            np.testing.assert_allclose(p, data.oMi[j].translation, rtol=0, atol=F32)
    print(f"kinova 0.3 s recording: {path.stat().st_size} bytes")


def test_diverged_run_is_shown_up_to_its_last_finite_sample(tmp_path):
    res = synthetic_result(duration=1.0, faults=[])
    res.q[700:] = np.nan  # t >= 0.7 s
    res.status = "diverged"
    with pytest.warns(PinftcWarning, match="t = 0.7 s"):
        commands = html_commands(record_html(res, tmp_path / "diverged.html"))
    times, positions = track(animation_clips(commands)[f"{ROBOT}/link2_1"], ".position")
    assert times[-1] == pytest.approx(0.699, abs=1.0 / 30)
    assert np.all(np.isfinite(positions))
    res.q[:] = np.nan
    with pytest.raises(ParameterError, match="non-finite first sample"):
        record_html(res, tmp_path / "nan.html")


def test_same_run_gives_a_byte_identical_recording(tmp_path):
    res = synthetic_result(duration=0.3, faults=[{"joints": ["joint2"], "onset": 0.1}])
    first = record_html(res, tmp_path / "a.html").read_bytes()
    second = record_html(res, tmp_path / "b.html").read_bytes()
    assert first == second
    commands = html_commands(tmp_path / "a.html")
    ids = [c["object"]["object"]["uuid"] for c in commands if c["type"] == "set_object"]
    assert len(ids) == len(set(ids)), "object ids must stay unique"
    for c in commands:  # every reference resolves inside its own command
        if c["type"] == "set_object":
            obj = c["object"]
            assert obj["object"]["geometry"] == obj["geometries"][0]["uuid"]
            assert obj["object"]["material"] == obj["materials"][0]["uuid"]


def test_urdf_without_geometry_is_drawn_as_its_skeleton(tmp_path):
    """The two-link URDF stripped of its <visual>s: joints as spheres, links as cylinders."""
    from pinftc import load_robot

    text = load_robot("two_link").urdf_path.read_text()
    bare = re.sub(r"<visual>.*?</visual>", "", text, flags=re.S)
    urdf = tmp_path / "bare" / "urdf" / "bare.urdf"
    urdf.parent.mkdir(parents=True)
    urdf.write_text(bare)
    robot = load_robot(urdf)
    res = synthetic_result(duration=0.5, faults=[{"joints": ["joint1"], "onset": 0.2}])
    with pytest.raises(ModelError, match="no visual geometry"):
        record_html(res, tmp_path / "x.html", robot=robot, geometry="visual")
    commands = html_commands(record_html(res, tmp_path / "bare.html", robot=robot, geometry="auto"))
    clips = animation_clips(commands)
    # Skeleton of the arm: a sphere on joint 2 (the elbow), a 1 m cylinder joint2 -> tip.
    times, elbow = track(clips[f"{ROBOT}/joint2"], ".position")
    nearest = [int(np.argmin(np.abs(res.t - t))) for t in times]
    np.testing.assert_allclose(elbow, elbow_position(res.q[nearest]), rtol=0, atol=F32)
    times, mid = track(clips[f"{ROBOT}/link2"], ".position")
    expected = 0.5 * (elbow_position(res.q[nearest]) + tip_position(res.q[nearest]))
    np.testing.assert_allclose(mid, expected, rtol=0, atol=F32)
    (cyl,) = [
        c for c in commands if c["type"] == "set_object" and c["path"] == f"{ROBOT}/link2/scaled"
    ]
    assert cyl["object"]["geometries"][0]["height"] == pytest.approx(1.0)


def test_fault_ring_circles_the_joint_axis(two_link_recording):
    """The marker is a torus (axis z in three.js) turned onto joint 2's axis, -y (method §7)."""
    res, _, commands = two_link_recording
    (ring,) = [c for c in commands if c["type"] == "set_object" and "/fault/" in c["path"]]
    assert ring["object"]["geometries"][0]["type"] == "TorusGeometry"
    clips = animation_clips(commands)
    times, positions = track(clips["/meshcat/pinftc/fault/joint2"], ".position")
    nearest = [int(np.argmin(np.abs(res.t - t))) for t in times]
    np.testing.assert_allclose(positions, elbow_position(res.q[nearest]), rtol=0, atol=F32)
    _, quats = track(clips["/meshcat/pinftc/fault/joint2"], ".quaternion")
    for x, y, z, w in quats:
        rot = np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
            ]
        )
        np.testing.assert_allclose(abs(rot[:, 2] @ [0.0, -1.0, 0.0]), 1.0, rtol=0, atol=F32)
