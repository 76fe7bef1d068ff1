"""The engine's numpy parts, in the main venv (no MuJoCo): meshes and their readers, rays, antipodal pairs, the
gripper's collision check, the camera, the labels' rectangles and the package's import boundary."""

from __future__ import annotations

import ast
import contextlib
import math
import struct
from pathlib import Path

import numpy as np
import pytest

from synth.antipodal import sample_contact_pairs, sample_in_cone
from synth.camera import PRESETS, Camera, draw_camera, look_at, rotation_to_quat_wxyz
from synth.collision import FREE, OTHER, OWN, PALM, TABLE, GripperGeometry, check_grasps, grasp_frames
from synth.labels import corners
from synth.meshes import MeshError, TriMesh, read_mesh_parts
from synth.raycast import line_extremes, segments_blocked
from synth.shapes import SHAPE_KINDS, box_mesh, capsule_mesh, cylinder_mesh, draw_shape, torus_mesh

REPO = Path(__file__).resolve().parents[2]
RETHINK = GripperGeometry.preset("rethink_electric")


def signed_volume(mesh: TriMesh) -> float:
    """Divergence theorem over the faces: positive for a closed mesh wound outwards."""
    tri = mesh.triangles
    return float(np.einsum("fk,fk->f", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6.0)


@pytest.mark.parametrize(
    ("mesh", "volume"),
    [
        (box_mesh((0.02, 0.03, 0.01)), 0.04 * 0.06 * 0.02),
        (cylinder_mesh(0.02, 0.05), math.pi * 0.02**2 * 0.1),
        (capsule_mesh(0.01, 0.03), math.pi * 0.01**2 * 0.06 + 4 / 3 * math.pi * 0.01**3),
        (torus_mesh(0.04, 0.01), 2 * math.pi**2 * 0.04 * 0.01**2),
    ],
    ids=["box", "cylinder", "capsule", "torus"],
)
def test_primitives_are_closed_and_wound_outwards(mesh: TriMesh, volume: float) -> None:
    assert signed_volume(mesh) == pytest.approx(volume, rel=0.04)  # the 32-gons' facets: < 2 % (torus 4 %)
    # Closed: every edge is shared by exactly two faces, once each way.
    edges = np.concatenate([mesh.faces[:, [0, 1]], mesh.faces[:, [1, 2]], mesh.faces[:, [2, 0]]])
    assert len({tuple(e) for e in edges.tolist()}) == len(edges)
    assert {tuple(e) for e in edges.tolist()} == {tuple(e) for e in edges[:, ::-1].tolist()}


def test_volume_centroid_is_the_solids_centre_of_mass() -> None:
    """An L of two boxes, 10 × 2 × 2 cm along x and 2 × 8 × 2 cm along y, joined at the corner without overlap: its
    centre of mass is the boxes' centres weighted by volume, not its bounding box's centre."""
    arm_a = box_mesh((0.05, 0.01, 0.01), (0.05, 0.01, 0.01))
    arm_b = box_mesh((0.01, 0.04, 0.01), (0.01, 0.06, 0.01))
    ell = TriMesh.concatenate([arm_a, arm_b])
    expected = (0.1 * np.array([0.05, 0.01, 0.01]) + 0.08 * np.array([0.01, 0.06, 0.01])) / 0.18
    assert ell.volume_centroid == pytest.approx(expected, abs=1e-9)
    assert not np.allclose(ell.volume_centroid, ell.bounds.mean(axis=0), atol=0.005)
    shifted = cylinder_mesh(0.02, 0.05).transformed(np.eye(3), np.array([0.1, -0.2, 0.3]))
    assert shifted.volume_centroid == pytest.approx([0.1, -0.2, 0.3], abs=1e-9)


@pytest.mark.parametrize("kind", SHAPE_KINDS)
def test_every_shape_kind_is_solid_and_names_its_size(kind: str) -> None:
    shape = draw_shape(np.random.default_rng(3), kind)
    assert signed_volume(shape.surface) > 0
    assert shape.collision
    assert shape.size_key.startswith(f"{kind}-") and shape.size_key.endswith("cm")
    assert np.allclose(shape.surface.bounds.sum(axis=0), 0.0, atol=1e-9)  # centred on its box
    assert shape.surface.extents.max() < 0.26


def test_surface_samples_lie_on_the_box_with_outward_normals() -> None:
    half = np.array([0.02, 0.03, 0.01])
    points, normals = box_mesh(half).sample_surface(np.random.default_rng(0), 500)
    on_face = np.isclose(np.abs(points) / half, 1.0, atol=1e-9)
    assert on_face.any(axis=1).all()
    assert (np.einsum("nk,nk->n", normals, points) > 0).all()
    assert np.allclose(np.linalg.norm(normals, axis=1), 1.0)


@pytest.mark.parametrize(
    ("vertices", "faces", "outcome"),
    [
        (np.zeros((3, 3)), [[0, 1, 2]], contextlib.nullcontext()),
        (np.zeros((3, 2)), [[0, 1, 2]], pytest.raises(ValueError, match=r"vertices must be \(n, 3\)")),
        (np.zeros((3, 3)), [[0, 1, 3]], pytest.raises(ValueError, match="face indices must lie in")),
        (np.zeros((3, 3)), [[0, 1]], pytest.raises(ValueError, match=r"faces must be \(m, 3\)")),
    ],
)
def test_trimesh_checks_its_arrays(vertices, faces, outcome) -> None:
    with outcome:
        TriMesh(vertices, np.asarray(faces))


def test_obj_groups_become_parts_and_a_nan_part_is_dropped(tmp_path: Path) -> None:
    box = box_mesh((1.0, 2.0, 3.0))
    lines = ["o good"] + [f"v {x} {y} {z}" for x, y, z in box.vertices]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in box.faces]
    lines += ["o bad"] + ["v nan nan nan"] * 4 + ["f -4 -3 -2", "f -4 -2 -1", "f -3 -2 -1", "f -4 -3 -1"]
    path = tmp_path / "two.obj"
    path.write_text("\n".join(lines) + "\n")
    parts = read_mesh_parts(path, strict=False)
    assert [name for name, _ in parts] == ["good"]
    assert signed_volume(parts[0][1]) == pytest.approx(48.0)
    with pytest.raises(MeshError, match=r"two\.obj: part 'bad' cannot be simulated: non-finite vertices"):
        read_mesh_parts(path, strict=True)


def test_obj_quads_are_split_into_triangles(tmp_path: Path) -> None:
    signs = [(x, y, z) for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]
    quads = ["1 2 4 3", "5 7 8 6", "1 5 6 2", "3 4 8 7", "1 3 7 5", "2 6 8 4"]
    path = tmp_path / "cube.obj"
    path.write_text("".join(f"v {x} {y} {z}\n" for x, y, z in signs) + "".join(f"f {q}\n" for q in quads))
    (_, mesh), = read_mesh_parts(path, strict=True)  # fmt: skip
    assert len(mesh.faces) == 12
    assert signed_volume(mesh) == pytest.approx(8.0)


@pytest.mark.parametrize("binary", [True, False], ids=["binary", "ascii"])
def test_stl_reads_back_the_same_solid(tmp_path: Path, binary: bool) -> None:
    box = box_mesh((0.5, 1.0, 1.5))
    tri = box.triangles
    path = tmp_path / "box.stl"
    if binary:
        records = b"".join(struct.pack("<12fH", *np.zeros(3), *t.ravel(), 0) for t in tri)
        path.write_bytes(b"\0" * 80 + struct.pack("<I", len(tri)) + records)
    else:
        facets = "".join(
            "facet normal 0 0 0\nouter loop\n"
            + "".join(f"vertex {x} {y} {z}\n" for x, y, z in t)
            + "endloop\nendfacet\n"
            for t in tri
        )
        path.write_text(f"solid box\n{facets}endsolid box\n")
    (_, mesh), = read_mesh_parts(path, strict=True)  # fmt: skip
    assert len(mesh.vertices) == 8  # the corners, welded
    assert signed_volume(mesh) == pytest.approx(6.0)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", "no vertices"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\n", "no faces"),
        ("v 0 0 zero\n", r":1: could not convert string to float"),
        ("v 0 0 0\nf 1 2 3\n", "refers to vertices that do not exist"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", r"1 faces \(a solid needs at least 4\)"),
    ],
)
def test_unreadable_obj_is_refused_naming_the_file(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "broken.obj"
    path.write_text(text)
    with pytest.raises(MeshError, match=message) as caught:
        read_mesh_parts(path, strict=True)
    assert "broken.obj" in str(caught.value)


def test_lines_meet_a_box_at_its_faces() -> None:
    half = np.array([0.02, 0.03, 0.01])
    tri = box_mesh(half).triangles
    origins = np.array([[0.0, 0.0, 0.0], [0.005, -0.01, 0.0], [1.0, 1.0, 1.0]])
    directions = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
    t_min, face_min, t_max, face_max = line_extremes(origins, directions, tri)
    assert t_min[:2] == pytest.approx([-0.02, -0.02])
    assert t_max[:2] == pytest.approx([0.02, 0.04])
    assert np.isnan(t_min[2]) and face_min[2] == -1 and face_max[2] == -1
    blocked = segments_blocked(np.array([[-1.0, 0, 0], [-1.0, 0, 0.5]]), np.array([[1.0, 0, 0], [1.0, 0, 0.5]]), tri)
    assert blocked.tolist() == [True, False]


def test_directions_fall_inside_the_cone() -> None:
    rng = np.random.default_rng(1)
    axis = rng.normal(size=(2000, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    directions = sample_in_cone(rng, axis, math.radians(15))
    angles = np.degrees(np.arccos(np.clip(np.einsum("nk,nk->n", axis, directions), -1, 1)))
    assert angles.max() <= 15.0 + 1e-9
    assert np.allclose(np.linalg.norm(directions, axis=1), 1.0)
    assert np.median(angles) == pytest.approx(15 / math.sqrt(2), abs=0.6)  # uniform on the cap: half its area


@pytest.mark.parametrize("cone_deg", [3.0, 15.0])
def test_antipodal_pairs_on_a_box_of_known_size(cone_deg: float) -> None:
    """A 40 × 60 × 20 mm box: every antipodal pair runs within the cone of a face normal, and closes across the
    box's side along that normal (its width, projected on the normal, is the side); with a 3° cone the width itself
    is the side within 2 mm."""
    sides = np.array([0.04, 0.06, 0.02])
    box = box_mesh(sides / 2)
    pairs = sample_contact_pairs(box, np.random.default_rng(7), samples=600, cone_half_angle_rad=math.radians(cone_deg))
    good = pairs.subset(pairs.antipodal)
    assert len(good) > 300  # flat faces: every sampled direction finds the parallel face (bar edge effects)
    along = np.abs(good.axis).argmax(axis=1)  # the face normal the axis follows
    cos_to_normal = np.abs(good.axis[np.arange(len(good)), along])
    assert (cos_to_normal >= math.cos(math.radians(cone_deg)) - 1e-12).all()
    assert good.width * cos_to_normal == pytest.approx(sides[along], abs=1e-9)
    if cone_deg <= 3.0:
        assert good.width == pytest.approx(sides[along], abs=0.002)
    # The contacts are on opposite faces and their normals oppose each other.
    assert np.einsum("nk,nk->n", good.n1, good.n2) == pytest.approx(-1.0)


def test_no_antipodal_pair_closes_across_a_wedge_tip() -> None:
    """A thin triangular prism (a 60° wedge): a pair closing across the slanted faces needs a cone of at least 30°,
    so with 15° only pairs across the wedge's length or height survive, never across its sloping sides."""
    a, h, length = 0.03, 0.026, 0.08
    ends = [np.array([[-a / 2, 0, z], [a / 2, 0, z], [0, h, z]]) for z in (-length / 2, length / 2)]
    vertices = np.concatenate(ends)
    faces = np.array([[0, 2, 1], [3, 4, 5], [0, 1, 4], [0, 4, 3], [1, 2, 5], [1, 5, 4], [2, 0, 3], [2, 3, 5]])
    wedge = TriMesh(vertices, faces)
    pairs = sample_contact_pairs(wedge, np.random.default_rng(2), samples=800, cone_half_angle_rad=math.radians(15))
    good = pairs.subset(pairs.antipodal)
    assert len(good)
    assert (np.abs(good.axis[:, 2]) > math.cos(math.radians(15)) - 1e-12).all()  # only along the prism's length


def test_same_generator_state_gives_the_same_pairs() -> None:
    mesh = torus_mesh(0.04, 0.01)
    first = sample_contact_pairs(mesh, np.random.default_rng(5), samples=200, cone_half_angle_rad=0.26)
    again = sample_contact_pairs(mesh, np.random.default_rng(5), samples=200, cone_half_angle_rad=0.26)
    other = sample_contact_pairs(mesh, np.random.default_rng(6), samples=200, cone_half_angle_rad=0.26)
    assert np.array_equal(first.c1, again.c1) and np.array_equal(first.width, again.width)
    assert not np.array_equal(first.c1[:10], other.c1[:10])


def _points(mesh: TriMesh, seed: int = 0) -> np.ndarray:
    return mesh.sample_surface(np.random.default_rng(seed), 4000)[0]


def _grasp(c1, c2, margin: float = 0.02):
    c1, c2 = np.atleast_2d(c1).astype(float), np.atleast_2d(c2).astype(float)
    width = np.linalg.norm(c2 - c1, axis=1)
    return grasp_frames(c1, c2), width, np.minimum(width + margin, RETHINK.max_opening_m)


@pytest.mark.parametrize(
    ("case", "expected"),
    [
        ("box_across_its_width", FREE),
        ("thin_plate", TABLE),
        ("neighbour_between_the_fingers", OTHER),
        ("step_under_the_contacts", OWN),
        ("tall_box_grasped_low", PALM),
    ],
)
def test_gripper_collisions(case: str, expected: int) -> None:
    """Top-down grasps on solids resting on the table (z = 0), contacts where the jaws would close."""
    others = np.empty((0, 3))
    if case == "box_across_its_width":
        own = box_mesh((0.05, 0.02, 0.02), (0, 0, 0.02))
        c1, c2 = (0.0, -0.02, 0.02), (0.0, 0.02, 0.02)
    elif case == "thin_plate":
        own = box_mesh((0.05, 0.02, 0.002), (0, 0, 0.002))
        c1, c2 = (0.0, -0.02, 0.002), (0.0, 0.02, 0.002)
    elif case == "neighbour_between_the_fingers":
        own = box_mesh((0.05, 0.015, 0.02), (0, 0, 0.02))
        others = _points(box_mesh((0.005, 0.005, 0.02), (0.0, 0.022, 0.02)))
        c1, c2 = (0.0, -0.015, 0.03), (0.0, 0.015, 0.03)
    elif case == "step_under_the_contacts":  # a narrow block on a wide slab: the fingers reach down onto the slab
        own = TriMesh.concatenate(
            [box_mesh((0.05, 0.03, 0.004), (0, 0, 0.004)), box_mesh((0.05, 0.015, 0.02), (0, 0, 0.028))]
        )
        c1, c2 = (0.0, -0.015, 0.014), (0.0, 0.015, 0.014)
    else:
        own = box_mesh((0.02, 0.02, 0.1), (0, 0, 0.1))
        c1, c2 = (0.0, -0.02, 0.03), (0.0, 0.02, 0.03)
    frames, width, opening = _grasp(c1, c2)
    reason = check_grasps(frames, width, opening, RETHINK, _points(own), others, 0.0)
    assert reason.tolist() == [expected]


def test_grasp_frame_comes_down_within_the_axis_tilt() -> None:
    tilt = math.radians(15)
    c1 = np.array([[0.0, 0.0, 0.02]])
    c2 = c1 + 0.04 * np.array([[math.cos(tilt), 0.0, math.sin(tilt)]])
    frames = grasp_frames(c1, c2)
    assert frames.approach[0] @ np.array([0, 0, -1.0]) == pytest.approx(math.cos(tilt))
    assert frames.approach[0] @ frames.axis[0] == pytest.approx(0.0, abs=1e-12)
    assert frames.plate[0, 2] == pytest.approx(0.0, abs=1e-12)  # the plates stay level


def test_camera_projects_and_looks_at_its_target() -> None:
    rng = np.random.default_rng(4)
    target = np.array([0.05, -0.02, 0.0])
    for _ in range(50):
        preset = PRESETS[list(PRESETS)[int(rng.integers(len(PRESETS)))]]
        camera = draw_camera(rng, target, preset, distance_m=(0.5, 1.2), tilt_max_deg=30.0, roll_max_deg=180.0)
        u, v, z = camera.project(target[None])[0]
        assert (u, v) == pytest.approx(
            ((preset.width - 1) / 2, (preset.height - 1) / 2), abs=preset.principal_jitter_px + 1e-6
        )
        assert 0.5 <= z <= 1.2
        tilt = math.degrees(math.acos(-camera.rotation[2, 2]))
        assert tilt <= min(30.0, preset.tilt_max_deg or 90.0) + 1e-9
        assert camera.rotation.T @ camera.rotation == pytest.approx(np.eye(3), abs=1e-12)
        assert np.linalg.det(camera.rotation) == pytest.approx(1.0)
        assert abs(camera.fx / preset.focal_px - 1) <= preset.focal_jitter + 1e-3


def test_rotation_to_quaternion_round_trips() -> None:
    rng = np.random.default_rng(8)
    for _ in range(100):
        q = rng.normal(size=4)
        w, x, y, z = q / np.linalg.norm(q)
        r = np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
            ]
        )
        assert rotation_to_quat_wxyz(r) == pytest.approx(np.sign(w) * np.array([w, x, y, z]), abs=1e-9)


def test_a_point_right_of_and_below_the_view_lands_right_of_and_below_the_centre() -> None:
    rotation = look_at(np.array([0.0, 0.0, 1.0]), np.zeros(3), 0.0)
    camera = Camera(PRESETS["kinect_v1"], 640, 480, 525.0, 525.0, 319.5, 239.5, rotation, np.array([0.0, 0.0, 1.0]))
    x_right, y_down = rotation[:, 0], rotation[:, 1]
    u, v, z = camera.project((0.1 * x_right + 0.05 * y_down)[None])[0]
    assert (u, v, z) == pytest.approx((319.5 + 52.5, 239.5 + 26.25, 1.0))


def test_corners_follow_the_services_rectangle_convention() -> None:
    """The engine copies the corner arithmetic of ``app/core/rectangles.py``; the service's reader must get the same
    rectangle back from the four corners it writes."""
    from app.core.rectangles import GraspRectangle

    params = np.array([[320.0, 240.0, 0.3, 60.0, 25.0], [100.5, 50.25, -1.2, 33.0, 40.0]])
    for row, vertices in zip(params, corners(params), strict=True):
        back = GraspRectangle.from_cornell(vertices)
        assert back.as_array() == pytest.approx(row)
        assert np.linalg.norm(vertices[1] - vertices[0]) == pytest.approx(row[3])  # v0→v1: the opening


def _imports(folder: Path) -> set[str]:
    names = set()
    for path in folder.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                names |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names.add(node.module.split(".")[0])
    return names


def test_the_engine_and_the_service_do_not_import_each_other() -> None:
    assert not {"app", "clients"} & _imports(REPO / "synth")
    assert "synth" not in _imports(REPO / "app")
