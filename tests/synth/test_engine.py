"""The engine end to end, run in its own venv (``.venv-synth``: MuJoCo renders there) through subprocesses: a few
frames written, the same bytes whatever the split (processes, one frame alone, a Dask cluster), labels inside the
frame and the gripper, the camera agreeing with the geometry, and the folder read back by the service's Cornell
reader. Skipped, with the reason, where ``make .venv-synth/.installed`` could not build that venv."""

from __future__ import annotations

import csv
import json
import os
import re
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import tifffile

from synth.collision import GripperGeometry

REPO = Path(__file__).resolve().parents[2]
SYNTH_PYTHON = REPO / ".venv-synth" / "bin" / "python"
FRAMES = 3
SEED = 11
RETHINK = GripperGeometry.preset("rethink_electric")


def _env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["MUJOCO_GL"] = "egl"
    return env


def _require_synth_venv() -> None:
    if not (REPO / ".venv-synth" / ".installed").exists():
        pytest.skip(f"no engine venv at {SYNTH_PYTHON.parents[1]} (make .venv-synth/.installed builds it; needs PyPI)")


def _run_in_synth_venv(*args: str, timeout_s: float = 120) -> subprocess.CompletedProcess:
    """``python -m args…`` in the engine's venv; skips (with the reason) where there is none or it cannot render."""
    _require_synth_venv()
    command = [str(SYNTH_PYTHON), "-m", *args]
    done = subprocess.run(command, cwd=REPO, env=_env(), capture_output=True, text=True, timeout=timeout_s, check=False)
    if done.returncode != 0 and "EGL" in done.stderr:
        pytest.skip(f"the engine venv cannot render headless here: {done.stderr.strip().splitlines()[-1]}")
    assert done.returncode == 0, done.stderr[-3000:]
    return done


def _generate(out: Path, *extra: str) -> dict:
    done = _run_in_synth_venv("synth", "--out", str(out), "--quiet", *extra)
    return json.loads(done.stdout.strip().splitlines()[-1])


def _files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The same three frames made in one process and in two; frame 1 alone; two frames of another seed."""
    root = tmp_path_factory.mktemp("synth")
    folders = {name: root / name for name in ("serial", "two_workers", "frame1", "other_seed")}
    summary = _generate(folders["serial"], "--frames", str(FRAMES), "--seed", str(SEED))
    assert summary["frames"] == FRAMES and summary["frames_without_positives"] == 0
    _generate(folders["two_workers"], "--frames", str(FRAMES), "--seed", str(SEED), "--workers", "2")
    _generate(folders["frame1"], "--frames", "1", "--start", "1", "--seed", str(SEED))
    _generate(folders["other_seed"], "--frames", "2", "--seed", str(SEED + 1))
    return folders


def test_same_seed_same_bytes_whatever_the_processes(runs: dict[str, Path]) -> None:
    serial, split = _files(runs["serial"]), _files(runs["two_workers"])
    assert list(serial) == list(split)
    assert [name for name in serial if serial[name] != split[name]] == []


def test_one_frame_made_alone_equals_its_batchs(runs: dict[str, Path]) -> None:
    alone = {name: data for name, data in _files(runs["frame1"]).items() if name.startswith("pcd")}
    suffixes = ("cneg.txt", "cpos.txt", "d.tiff", "r.png", "scene.json")
    assert sorted(alone) == [f"pcd100001{suffix}" for suffix in suffixes]
    batch = _files(runs["serial"])
    assert [name for name, data in alone.items() if batch[name] != data] == []


def test_another_seed_makes_other_frames(runs: dict[str, Path]) -> None:
    first, other = _files(runs["serial"]), _files(runs["other_seed"])
    for k in range(2):
        for suffix in ("r.png", "d.tiff", "cpos.txt"):
            assert first[f"pcd10000{k}{suffix}"] != other[f"pcd10000{k}{suffix}"]


def test_the_folder_is_in_cornells_layout_with_its_tables(runs: dict[str, Path]) -> None:
    folder = runs["serial"]
    samples = [f"pcd{100000 + k}" for k in range(FRAMES)]
    for sample in samples:
        for suffix in ("r.png", "d.tiff", "cpos.txt", "cneg.txt"):
            assert (folder / f"{sample}{suffix}").is_file()
    description = json.loads((folder / "dataset.json").read_text())
    assert description["name"] == "synth" and re.fullmatch(r"[a-z][a-z0-9_-]{0,39}", description["name"])
    assert (description["depth_kind"], description["synthetic"]) == ("z", True)
    provenance = description["provenance"]
    assert provenance["complete"] is True and provenance["seed"] == SEED and provenance["frames"] == FRAMES
    assert provenance["gripper"]["name"] == "rethink_electric"
    assert provenance["gripper"]["max_opening_m"] == RETHINK.max_opening_m
    assert provenance["settings"]["labels"]["jaw_m"] == 0.03
    assert set(provenance["object_sources"]) == {"shapes", "pybullet", "robosuite"}
    assert provenance["object_sources"]["pybullet"] >= 1000
    counts = provenance["counts"]
    with (folder / "objects.csv").open(newline="") as handle:
        objects = list(csv.DictReader(handle))
    with (folder / "intrinsics.csv").open(newline="") as handle:
        intrinsics = list(csv.DictReader(handle))
    assert [r["sample"] for r in objects] == samples and [r["sample"] for r in intrinsics] == samples
    assert all(re.fullmatch(r"(shape|pybullet|robosuite)-[a-z0-9_-]+", r["object"]) for r in objects)
    assert list(intrinsics[0]) == ["sample", "fx", "fy", "cx", "cy"]
    positives = sum(len((folder / f"{s}cpos.txt").read_text().splitlines()) // 4 for s in samples)
    assert counts["positives"] == positives and counts["frames"] == FRAMES
    for row in intrinsics:
        scene = json.loads((folder / f"{row['sample']}scene.json").read_text())
        assert scene["camera"]["intrinsics"] == [float(row[k]) for k in ("fx", "fy", "cx", "cy")]
        depth = tifffile.imread(folder / f"{row['sample']}d.tiff")
        assert depth.dtype == np.float32
        assert scene["camera"]["size"] == list(depth.shape[::-1])
        finite = depth[np.isfinite(depth)]
        assert finite.size > 0.5 * depth.size and finite.min() > 0.2 and finite.max() < 5.0  # metres, camera z
        assert 0.0 <= scene["camera"]["tilt_deg"] <= 30.0


def _rectangles(path: Path) -> np.ndarray:
    values = np.array([[float(v) for v in line.split()] for line in path.read_text().splitlines() if line.strip()])
    return values.reshape(-1, 4, 2)


def test_every_label_fits_the_frame_and_the_gripper(runs: dict[str, Path]) -> None:
    """Corners inside the image; the opening, read back in metres as the service reads it (pixels × z / f, z the
    median depth of the middle of the closing line: between the contacts, which span at least 40 % of an opening),
    within the gripper's range; the jaw 3 cm."""
    folder = runs["serial"]
    with (folder / "intrinsics.csv").open(newline="") as handle:
        cameras = {r["sample"]: [float(r[k]) for k in ("fx", "fy", "cx", "cy")] for r in csv.DictReader(handle)}
    seen = measured = 0
    for sample, (fx, fy, _, _) in cameras.items():
        depth = tifffile.imread(folder / f"{sample}d.tiff")
        height, width = depth.shape
        for kind, low in (("cpos", RETHINK.min_opening_m), ("cneg", 0.0)):
            for rect in _rectangles(folder / f"{sample}{kind}.txt"):
                seen += 1
                assert (rect >= 0).all() and (rect[:, 0] <= width - 1).all() and (rect[:, 1] <= height - 1).all()
                closing, jaw = rect[1] - rect[0], rect[2] - rect[1]
                along = rect[0] + jaw / 2 + np.linspace(0.3, 0.7, 9)[:, None] * closing
                strip = depth[np.rint(along[:, 1]).astype(int), np.rint(along[:, 0]).astype(int)]
                if not np.isfinite(strip).any():
                    continue  # the sensor model lost that strip (a dark object, a shadow): no depth to read it at
                measured += 1
                z = np.nanmedian(strip)
                opening_m = np.hypot(closing[0] / fx, closing[1] / fy) * z
                jaw_m = np.hypot(jaw[0] / fx, jaw[1] / fy) * z
                assert low * 0.97 <= opening_m <= RETHINK.max_opening_m * 1.03, (sample, kind, opening_m)
                assert jaw_m == pytest.approx(0.03, rel=0.05)
    assert seen >= FRAMES * 4 and measured >= 0.8 * seen


def test_each_label_carries_its_grasp_in_the_world(runs: dict[str, Path]) -> None:
    """``scene.json``'s ``labels_world``: a row per rectangle of ``cpos``/``cneg``, in their order, whose contacts'
    midpoint projects (camera_to_world, intrinsics) onto the rectangle's centre, with a unit closing axis and a
    positive's width within the gripper's range; the objects of primitives list them (what a physics trial builds)."""
    folder = runs["serial"]
    checked = 0
    for path in sorted(folder.glob("pcd*scene.json")):
        meta = json.loads(path.read_text())
        sample = meta["sample"]
        fx, fy, cx, cy = meta["camera"]["intrinsics"]
        world_to_camera = np.linalg.inv(np.asarray(meta["camera"]["camera_to_world"]))
        for kind, name in (("cpos", "positives"), ("cneg", "negatives")):
            rectangles, rows = _rectangles(folder / f"{sample}{kind}.txt"), meta["labels_world"][name]
            assert len(rows) == len(rectangles)
            for rect, row in zip(rectangles, rows, strict=True):
                x, y, z = world_to_camera[:3, :3] @ np.asarray(row[:3]) + world_to_camera[:3, 3]
                assert (fx * x / z + cx, fy * y / z + cy) == pytest.approx(tuple(rect.mean(axis=0)), abs=0.01)
                assert np.linalg.norm(row[3:6]) == pytest.approx(1.0, abs=1e-5)
                if kind == "cpos":
                    assert RETHINK.min_opening_m - 1e-6 <= row[6] <= RETHINK.max_opening_m
                checked += 1
        for entry in meta["objects"]:
            pieces = entry["primitives"]
            assert pieces is None or all(p["kind"] in ("box", "cylinder", "capsule") for p in pieces)
    assert checked >= FRAMES * 4


def test_the_simulators_camera_preset_renders_exact_intrinsics_and_clean_depth(tmp_path: Path) -> None:
    """``--cameras baxter_sim_head``: the simulated Baxter's head camera (640 × 480, fovy 45°: f = 579.41 px, the
    principal point at the middle) and the renderer's depth with no sensor model (no holes: the table fills the
    view), unlike a Kinect's frame of the same scene seed."""
    folder = tmp_path / "sim"
    _generate(folder, "--frames", "1", "--seed", str(SEED), "--cameras", "baxter_sim_head")
    with (folder / "intrinsics.csv").open(newline="") as handle:
        (row,) = list(csv.DictReader(handle))
    assert float(row["fx"]) == pytest.approx(579.411, abs=1e-3) and float(row["fy"]) == pytest.approx(579.4, rel=0.004)
    assert (float(row["cx"]), float(row["cy"])) == (319.5, 239.5)
    depth = tifffile.imread(folder / f"{row['sample']}d.tiff")
    assert depth.shape == (480, 640) and np.isfinite(depth).all()
    kinect = tmp_path / "kinect"
    _generate(kinect, "--frames", "1", "--seed", str(SEED), "--cameras", "kinect_v1")
    assert not np.isfinite(tifffile.imread(next(kinect.glob("*d.tiff")))).all()


def test_the_rendered_camera_agrees_with_the_labels_geometry() -> None:
    done = _run_in_synth_venv("synth.selfcheck", "--seed", "3", "--frames", "3")
    checks = [json.loads(line) for line in done.stdout.strip().splitlines()]
    assert len(checks) == 3
    for check in checks:
        assert check["table_fraction"] > 0.5, check
        assert check["table_error_m"] < 1e-4, check  # the table's depth where its ray meets z = 0
        assert check["hidden_surface_fraction"] < 0.02, check  # object surfaces drawn where they project


def test_the_service_reads_the_folder_back(runs: dict[str, Path]) -> None:
    """``CornellDataset`` loads every frame with its positives, as synthetic, with each frame's own camera. Needs the
    reader to accept six-digit sample ids and ``intrinsics.csv`` (the issue's other part)."""
    from app.datasets.cornell import CornellDataset

    folder = runs["serial"]
    dataset = CornellDataset(folder)
    assert dataset.sample_ids == [f"pcd{100000 + k}" for k in range(FRAMES)]
    with (folder / "intrinsics.csv").open(newline="") as handle:
        cameras = {r["sample"]: r for r in csv.DictReader(handle)}
    for sample in dataset:
        assert sample.synthetic
        assert len(sample.positives) == len((folder / f"{sample.sample_id}cpos.txt").read_text().splitlines()) // 4
        assert len(sample.positives) >= 1 and sample.skipped_positives == 0
        assert sample.object_id is not None
        assert sample.frame.intrinsics.fx == pytest.approx(float(cameras[sample.sample_id]["fx"]))
        assert sample.frame.intrinsics.cy == pytest.approx(float(cameras[sample.sample_id]["cy"]))


def test_a_users_meshes_are_simulated_and_labelled(tmp_path: Path) -> None:
    """Two meshes of the user's (an OBJ cube in millimetres, an ASCII STL wedge in inches: units do not matter, every
    mesh is rescaled) as the only source."""
    meshes = tmp_path / "meshes"
    meshes.mkdir()
    cube = "".join(f"v {x} {y} {z}\n" for x in (-20, 20) for y in (-20, 20) for z in (-20, 20))
    cube += "".join(f"f {q}\n" for q in ("1 2 4 3", "5 7 8 6", "1 5 6 2", "3 4 8 7", "1 3 7 5", "2 6 8 4"))
    (meshes / "cube.obj").write_text(cube)
    wedge = [(-1, 0, -2), (1, 0, -2), (0, 1.5, -2), (-1, 0, 2), (1, 0, 2), (0, 1.5, 2)]
    faces = [(0, 2, 1), (3, 4, 5), (0, 1, 4), (0, 4, 3), (1, 2, 5), (1, 5, 4), (2, 0, 3), (2, 3, 5)]
    facets = "".join(
        "facet normal 0 0 0\nouter loop\n"
        + "".join(f"vertex {' '.join(map(str, wedge[i]))}\n" for i in f)
        + "endloop\nendfacet\n"
        for f in faces
    )
    (meshes / "wedge.stl").write_text(f"solid wedge\n{facets}endsolid wedge\n")
    out = tmp_path / "out"
    summary = _generate(out, "--frames", "2", "--seed", "5", "--objects", str(meshes), "--sources", "user")
    assert summary["frames"] == 2 and summary["positives"] >= 2
    with (out / "objects.csv").open(newline="") as handle:
        ids = [row["object"] for row in csv.DictReader(handle)]
    assert all(re.fullmatch(r"user-(cube|wedge)-s\d\d", i) for i in ids), ids
    provenance = json.loads((out / "dataset.json").read_text())["provenance"]
    assert provenance["object_sources"] == {"user": 2}
    assert provenance["settings"]["user_objects"] == str(meshes.resolve())


def test_a_dask_cluster_writes_the_same_bytes(runs: dict[str, Path], tmp_path: Path) -> None:
    """A scheduler and two single-thread workers of the engine's venv on the loopback, started in another folder so
    that the workers import the ``synth`` the client uploads."""
    _require_synth_venv()
    dask = REPO / ".venv-synth" / "bin" / "dask"
    if not dask.exists():
        pytest.skip("no dask command in the engine venv")
    scheduler_file = tmp_path / "scheduler.json"
    env = _env()
    started = [
        subprocess.Popen(
            [str(dask), "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard", "--scheduler-file",
             str(scheduler_file)], cwd=tmp_path, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )
    ]  # fmt: skip
    try:
        deadline = time.monotonic() + 60
        while not scheduler_file.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        address = json.loads(scheduler_file.read_text())["address"]
        started.append(
            subprocess.Popen(
                [str(dask), "worker", "--scheduler-file", str(scheduler_file), "--nworkers", "2", "--nthreads", "1",
                 "--no-dashboard"], cwd=tmp_path, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            )
        )  # fmt: skip
        out = tmp_path / "dask"
        summary = _generate(out, "--frames", str(FRAMES), "--seed", str(SEED), "--scheduler", address)
        assert summary["workers"] == f"dask {address}"
        assert _files(out) == _files(runs["serial"])
    finally:
        for process in reversed(started):
            process.terminate()
        for process in started:
            process.wait(timeout=30)
