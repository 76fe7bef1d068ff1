"""Object sources (a user's folder refused with a message naming it), drawn objects, labels on a hand-made scene and
the depth sensor model; numpy only, in the main venv."""

from __future__ import annotations

import contextlib
import math
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from synth.antipodal import ContactPairs
from synth.camera import PRESETS, Camera, look_at
from synth.collision import GripperGeometry
from synth.labels import LabelSettings, corners, label_scene, lever_arms
from synth.library import LibraryError, ObjectLibrary, user_entries
from synth.noise import NoiseSettings, add_depth_noise, axial_sigma_m, projector_shadow
from synth.shapes import box_mesh

REPO = Path(__file__).resolve().parents[2]
CUBE_OBJ = "".join(f"v {x} {y} {z}\n" for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)) + "".join(
    f"f {q}\n" for q in ("1 2 4 3", "5 7 8 6", "1 5 6 2", "3 4 8 7", "1 3 7 5", "2 6 8 4")
)


def _folder(tmp_path: Path, files: dict[str, str]) -> Path:
    folder = tmp_path / "meshes"
    folder.mkdir()
    for name, text in files.items():
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        (folder / name).write_text(text)
    return folder


@pytest.mark.parametrize(
    ("files", "outcome"),
    [
        ({"cube.obj": CUBE_OBJ, "nested/again.OBJ": CUBE_OBJ}, contextlib.nullcontext()),
        (None, pytest.raises(LibraryError, match=r"--objects folder not found \(or not a folder\): .*missing")),
        ({}, pytest.raises(LibraryError, match=r"--objects folder .*meshes holds no \.obj or \.stl meshes")),
        ({"notes.txt": "hello"}, pytest.raises(LibraryError, match=r"holds no \.obj or \.stl meshes")),
        (
            {"cube.obj": CUBE_OBJ, "bad.obj": "v 0 0 0\nf 1 2 3\n"},
            pytest.raises(LibraryError, match=r"--objects folder .*meshes: cannot use bad\.obj: .*do not exist"),
        ),
        (
            {
                "flat.stl": "solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\n"
                "endloop\nendfacet\nendsolid x\n"
            },
            pytest.raises(LibraryError, match=r"cannot use flat\.stl: .*a solid needs at least 4"),
        ),
    ],
    ids=["good", "missing", "empty", "no-meshes", "unreadable-obj", "flat-stl"],
)
def test_a_user_folder_is_read_whole_or_refused(tmp_path: Path, files, outcome) -> None:
    folder = tmp_path / "missing" if files is None else _folder(tmp_path, files)
    with outcome:
        entries = user_entries(folder)
        assert [e.name for e in entries] == ["cube", "nested/again"]


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda tmp: tmp / "nowhere", "--objects folder not found"),
        (lambda tmp: _folder(tmp, {}), "holds no .obj or .stl meshes"),
        (lambda tmp: _folder(tmp, {"broken.obj": "v 0 0 zero\n"}), "cannot use broken.obj"),
    ],
    ids=["missing", "empty", "unreadable"],
)
def test_the_command_refuses_a_bad_objects_folder(tmp_path: Path, make, message: str) -> None:
    """``python -m synth`` checks the folder before it imports MuJoCo, so this runs in any venv with numpy."""
    folder = make(tmp_path)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    done = subprocess.run(
        [sys.executable, "-m", "synth", "--frames", "1", "--out", str(tmp_path / "out"), "--objects", str(folder)],
        cwd=REPO, env=env, capture_output=True, text=True, timeout=60, check=False,
    )  # fmt: skip
    assert done.returncode == 2, done.stderr
    assert message in done.stderr and str(folder) in done.stderr
    assert not (tmp_path / "out").exists()


def test_user_meshes_are_drawn_rescaled_with_ids_naming_mesh_and_size(tmp_path: Path) -> None:
    folder = _folder(tmp_path, {"cube.obj": CUBE_OBJ})
    library = ObjectLibrary(("user",), folder)
    assert library.weights == {"user": 1.0}
    rng = np.random.default_rng(0)
    drawn = [library.draw(rng) for _ in range(20)]
    for item in drawn:
        sides = np.sort(item.shape.surface.extents)
        assert 0.02 - 1e-9 <= sides[1] <= 0.085 + 1e-9  # the cube (2 file units) scaled to a holdable size
        step = round(math.log(sides[2] / 0.01) / math.log(1.2))
        assert item.object_id == f"user-cube-s{step:02d}"
        assert 0.03 <= item.mass_kg <= 0.6 and 0.5 <= item.friction <= 1.2
    again = ObjectLibrary(("user",), folder).draw(np.random.default_rng(0))
    assert again.object_id == drawn[0].object_id and again.rgba == drawn[0].rgba


def test_sources_that_are_not_there_are_refused(tmp_path: Path) -> None:
    with pytest.raises(LibraryError, match="unknown or no object sources"):
        ObjectLibrary(("teapots",))
    with pytest.raises(LibraryError, match="go together"):
        ObjectLibrary(("shapes", "user"))


def _flat_camera(height_m: float = 0.8) -> Camera:
    position = np.array([0.0, 0.0, height_m])
    return Camera(
        PRESETS["kinect_v1"], 640, 480, 525.0, 525.0, 319.5, 239.5, look_at(position, np.zeros(3), 0.3), position
    )


def test_labels_on_a_box_fit_the_frame_and_the_gripper() -> None:
    """A 12 × 4 × 3 cm box on the table under a camera 80 cm above: positives close across its 4 cm width (the
    long axis cannot fit the 7.9 cm gripper), openings are the width plus the margin, all inside the frame."""
    box = box_mesh((0.06, 0.02, 0.015), (0.0, 0.0, 0.015))
    camera = _flat_camera()
    depth = np.full((480, 640), 0.8, dtype=np.float32)
    gripper = GripperGeometry.preset("rethink_electric")
    settings = LabelSettings()
    labels = label_scene([box], camera, depth, gripper, settings, np.random.default_rng(0))
    assert 1 <= len(labels.positives) <= settings.max_positives
    assert len(labels.negatives) >= 1
    for params in (labels.positives, labels.negatives):
        c = corners(params)
        assert (c >= 0).all() and (c[..., 0] <= 639).all() and (c[..., 1] <= 479).all()
        opening_m = params[:, 3] * 0.8 / 525.0
        assert (opening_m <= gripper.max_opening_m + 1e-9).all()
        assert params[:, 4] * 0.8 / 525.0 == pytest.approx(settings.jaw_m)
    opening_m = labels.positives[:, 3] * 0.8 / 525.0
    assert opening_m == pytest.approx(0.04 + settings.margin_m, abs=0.004)  # the 15° cone: widths up to 4.1 cm
    # The box's short axis is world y; in the image it runs along the projection of world y.
    y_image = camera.project(np.array([[0, 0.01, 0.015]]))[0, :2] - camera.project(np.array([[0, 0, 0.015]]))[0, :2]
    expected = math.atan2(y_image[1], y_image[0])
    diff = np.abs((labels.positives[:, 2] - expected + math.pi / 2) % math.pi - math.pi / 2)
    assert np.degrees(diff).max() < 16.0


def test_labels_for_a_top_down_executor_sit_where_its_pads_close() -> None:
    """``executor="top_down"``: on an 8 cm tall box, every label's contacts lie in the band the robot's pads close
    on (2.5 cm under the top, over 2 cm of pad: 3.5–5.5 cm up), and pairs elsewhere are counted as dropped."""
    box = box_mesh((0.02, 0.03, 0.04), (0.0, 0.0, 0.04))
    camera = _flat_camera()
    depth = np.full((480, 640), 0.8, dtype=np.float32)
    gripper = GripperGeometry.preset("rethink_electric")
    settings = LabelSettings(executor="top_down")
    labels = label_scene([box], camera, depth, gripper, settings, np.random.default_rng(0))
    assert len(labels.positives) >= 1 and labels.counts["off_executor_height"] > 0
    for grasps in (labels.positive_grasps, labels.negative_grasps):
        assert ((grasps[:, 2] >= 0.08 - 0.025 - 1e-9) & (grasps[:, 2] <= 0.08 - 0.025 + 0.02 + 1e-9)).all()
    # Without the executor the same box is labelled at any height, and nothing is dropped for it.
    anywhere = label_scene([box], camera, depth, gripper, LabelSettings(), np.random.default_rng(0))
    assert "off_executor_height" not in anywhere.counts
    assert (anywhere.positive_grasps[:, 2] < 0.055).any() or (anywhere.positive_grasps[:, 2] > 0.075).any()
    with pytest.raises(ValueError, match="executor"):
        LabelSettings(executor="sideways")


def test_the_simulators_gripper_labels_no_grasp_wider_than_its_fingers_open() -> None:
    """``baxter_sim`` (pads 1.34–5.96 cm apart, as robosuite moves them): on a 7 × 5 × 3 cm box the 7.9 cm preset
    also closes across the 7 cm side, the simulator's gripper only across the 5 cm one."""
    box = box_mesh((0.035, 0.025, 0.015), (0.0, 0.0, 0.015))
    depth = np.full((480, 640), 0.8, dtype=np.float32)
    sim = GripperGeometry.preset("baxter_sim")
    assert (sim.min_opening_m, sim.max_opening_m) == (0.0134, 0.0596)
    widths = {}
    for name in ("rethink_electric", "baxter_sim"):
        gripper = GripperGeometry.preset(name)
        labels = label_scene([box], _flat_camera(), depth, gripper, LabelSettings(), np.random.default_rng(0))
        widths[name] = labels.positive_grasps[:, 6]
        assert len(widths[name]) >= 1 and (widths[name] <= gripper.max_opening_m).all(), name
    assert (widths["rethink_electric"] > 0.065).any()
    assert (widths["baxter_sim"] < 0.055).all()


def test_a_low_object_is_closed_on_as_near_the_table_as_the_fingertips_go() -> None:
    """A 2 cm high stick: 2.5 cm under its top is below the table, so the fingertips stop 1.2 cm up and the pads
    close from there: its labels' contacts lie 1.2–2 cm up, none lower."""
    stick = box_mesh((0.08, 0.01, 0.01), (0.0, 0.0, 0.01))
    labels = label_scene(
        [stick], _flat_camera(), np.full((480, 640), 0.8, dtype=np.float32), GripperGeometry.preset("rethink_electric"),
        LabelSettings(executor="top_down"), np.random.default_rng(0),
    )  # fmt: skip
    grasps = np.concatenate([labels.positive_grasps, labels.negative_grasps])
    assert len(grasps) >= 1 and labels.counts["off_executor_height"] > 0
    assert (grasps[:, 2] >= 0.012 - 1e-9).all() and (grasps[:, 2] <= 0.02 + 1e-9).all()


def test_a_pad_edge_margin_keeps_pairs_off_the_fingertips() -> None:
    """The 2 cm stick again: with ``pad_edge_margin_m`` 4 mm no label lies within 4 mm of the fingertips' 1.2 cm,
    where some did without it; a margin as tall as the pads is refused."""
    stick = box_mesh((0.08, 0.01, 0.01), (0.0, 0.0, 0.01))
    depth = np.full((480, 640), 0.8, dtype=np.float32)
    gripper = GripperGeometry.preset("rethink_electric")
    grasps = {}
    for margin in (0.0, 0.004):
        labels = label_scene(
            [stick], _flat_camera(), depth, gripper, LabelSettings(executor="top_down", pad_edge_margin_m=margin),
            np.random.default_rng(0),
        )  # fmt: skip
        grasps[margin] = np.concatenate([labels.positive_grasps, labels.negative_grasps])
        assert len(labels.positive_grasps) >= 1, margin
    assert (grasps[0.0][:, 2] < 0.012 + 0.004).any()
    assert (grasps[0.004][:, 2] >= 0.012 + 0.004 - 1e-9).all()
    with pytest.raises(ValueError, match="pad_edge_margin_m"):
        LabelSettings(pad_edge_margin_m=0.02)


def test_a_long_stick_is_labelled_near_its_middle_when_the_lever_is_judged() -> None:
    """A 24 × 2 × 2 cm stick (centre of mass at the origin): with ``max_lever_m`` 4 cm every positive closes within
    4 cm of the middle (a little more where the 15° cone tilts the axis off the stick's width) and the pairs beyond
    are counted; without it some positive closes farther out."""
    stick = box_mesh((0.12, 0.01, 0.01), (0.0, 0.0, 0.01))
    depth = np.full((480, 640), 0.8, dtype=np.float32)
    gripper = GripperGeometry.preset("baxter_sim")
    judged = label_scene(
        [stick], _flat_camera(), depth, gripper, LabelSettings(executor="top_down", max_lever_m=0.04),
        np.random.default_rng(0),
    )  # fmt: skip
    free = label_scene(
        [stick], _flat_camera(), depth, gripper, LabelSettings(executor="top_down"), np.random.default_rng(0)
    )
    assert len(judged.positive_grasps) >= 1 and judged.counts["lever_too_long"] > 0
    assert (np.abs(judged.positive_grasps[:, 0]) <= 0.04 / math.cos(math.radians(15.0)) + 0.0005).all()
    assert "lever_too_long" not in free.counts
    assert (np.abs(free.positive_grasps[:, 0]) > 0.05).any()
    with pytest.raises(ValueError, match="max_lever_m"):
        LabelSettings(max_lever_m=0.0)


def test_lever_is_the_horizontal_distance_from_the_closing_axis_to_the_centre_of_mass() -> None:
    """Contacts 2 cm apart across y at x = 0.05, a centre of mass at the origin: a lever of 5 cm; the same pair
    closing along x, through the centre of mass's line, has none."""
    across = ContactPairs(
        c1=np.array([[0.05, -0.01, 0.01]]), c2=np.array([[0.05, 0.01, 0.01]]), n1=np.zeros((1, 3)),
        n2=np.zeros((1, 3)), axis=np.array([[0.0, 1.0, 0.0]]), width=np.array([0.02]), angle1=np.zeros(1),
        angle2=np.zeros(1), antipodal=np.ones(1, dtype=bool),
    )  # fmt: skip
    along = replace(across, axis=np.array([[1.0, 0.0, 0.0]]))
    assert lever_arms(across, np.zeros(3)) == pytest.approx([0.05])
    assert lever_arms(along, np.array([0.0, 0.0, 0.3])) == pytest.approx([0.0])


def test_depth_noise_grows_with_distance_squared() -> None:
    settings = NoiseSettings(correlated_fraction=0.0, edge_drop_probability=0.0, blobs_per_megapixel=0.0)
    preset = replace(PRESETS["kinect_v1"], disparity_step_px=1e-5)  # no quantisation to speak of
    rgb = np.full((200, 200, 3), 128, dtype=np.uint8)
    spreads = {}
    for z in (0.6, 1.2):
        noisy = add_depth_noise(np.full((200, 200), z), rgb, preset, 525.0, settings, np.random.default_rng(1))
        assert np.isfinite(noisy).all()
        spreads[z] = float(np.std(noisy.astype(np.float64)))
    expected = axial_sigma_m(1.2, settings) / axial_sigma_m(0.6, settings)
    assert spreads[1.2] / spreads[0.6] == pytest.approx(expected, rel=0.15)
    assert spreads[1.2] == pytest.approx(axial_sigma_m(1.2, settings), rel=0.15)


def test_depth_is_quantised_in_disparity() -> None:
    settings = NoiseSettings(axial_base_m=0.0, axial_quadratic_per_m=0.0, blobs_per_megapixel=0.0)
    preset = PRESETS["kinect_v1"]
    z = np.linspace(0.8, 1.0, 400)[None, :].repeat(10, axis=0)
    noisy = add_depth_noise(z, np.full((10, 400, 3), 128, np.uint8), preset, 525.0, settings, np.random.default_rng(0))
    disparity = 525.0 * preset.baseline_m / noisy.astype(np.float64)
    steps = disparity / preset.disparity_step_px
    assert steps == pytest.approx(np.rint(steps), abs=1e-3)
    assert 10 < len(np.unique(noisy)) < 200  # a step of ~2–3 mm over 20 cm


def test_projector_shadow_falls_beside_the_near_edge_and_dark_surfaces_go_missing() -> None:
    z = np.full((20, 100), 1.0)
    z[:, 40:60] = 0.9  # a box 10 cm nearer: 39.4/0.9 − 39.4/1.0 ≈ 4.4 px of disparity: 4 pixels of shadow
    shadow = projector_shadow(z, 525.0, 0.075, side=1)
    assert shadow[:, 36:40].all() and not shadow[:, :36].any() and not shadow[:, 40:].any()
    mirrored = projector_shadow(z, 525.0, 0.075, side=-1)
    assert mirrored[:, 60:64].all() and not mirrored[:, :60].any() and not mirrored[:, 64:].any()
    rgb = np.full((20, 100, 3), 200, np.uint8)
    rgb[:, 70:90] = 5
    settings = NoiseSettings(blobs_per_megapixel=0.0, edge_drop_probability=0.0)
    noisy = add_depth_noise(z, rgb, PRESETS["kinect_v1"], 525.0, settings, np.random.default_rng(0))
    assert np.isnan(noisy[:, 70:90]).mean() == pytest.approx(settings.dark_drop_probability, abs=0.1)
    assert np.isnan(noisy[:, 5:30]).mean() == 0.0


def test_an_output_folder_is_new_empty_or_a_former_synthetic_dataset(tmp_path: Path) -> None:
    from synth.writer import DatasetWriter

    out = tmp_path / "out"
    writer = DatasetWriter(out, "synth")
    writer.start({"seed": 0})
    (out / "pcd100000r.png").write_bytes(b"x")
    with pytest.raises(ValueError, match=r"is not empty \(2 entries\).*--overwrite"):
        DatasetWriter(out, "synth")
    DatasetWriter(out, "synth", overwrite=True)  # replaces its own kind of folder
    assert sorted(p.name for p in out.iterdir()) == []
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "dataset.json").write_text('{"synthetic": true}')
    (foreign / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match="is not empty"):
        DatasetWriter(foreign, "synth", overwrite=True)  # something else is in it: never deleted
    assert (foreign / "notes.txt").read_text() == "mine"
    with pytest.raises(ValueError, match="dataset name must match"):
        DatasetWriter(tmp_path / "other", "Synth Data")
