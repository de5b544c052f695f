"""render_synthetic: files and formats, determinism, geometric consistency of
the rendered photos with the written ground truth, and a COLMAP reconstruction
of the tiny scene.

The geometric checks re-implement ray/plane intersection and projection here
(from gt/scene.json and the text files only) instead of calling the renderer,
so a wrong pose convention, pixel convention or texture mapping shows up.
"""

import json
import logging
import re
import runpy
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from PIL import Image

import render_synthetic
from render_synthetic import SyntheticOptions, render_scene
from text_formats import read_intrinsics, read_poses

SCRIPT = Path(render_synthetic.__file__)
# The tiny scene of the brief: renders in about a second.
TINY = SyntheticOptions(num_mapping=6, num_queries=2, width=320, height=240, texture_size=1024)
# Smaller still, for tests that only need files to exist.
MICRO = SyntheticOptions(num_mapping=3, num_queries=1, width=96, height=64, texture_size=256)


@pytest.fixture(scope="module")
def tiny_scene(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("synthetic-tiny")
    render_scene(TINY, out)
    return out


def load_gray(path: Path) -> np.ndarray:
    return np.asarray(Image.open(path).convert("L"), dtype=np.float64)


def image_path(root: Path, name: str) -> Path:
    return root / ("queries" if name.startswith("query_") else "images") / name


# ------------------------------------------------------------ options


def test_options_reject_invalid_values_naming_the_field():
    for field, value in [
        ("num_mapping", 2),
        ("num_queries", -1),
        ("width", 10),
        ("height", 10),
        ("num_planes", 0),
        ("num_planes", 7),
        ("focal_factor", 0.0),
        ("texture_size", 100),
        ("jpeg_quality", 101),
        ("num_mapping", 4.5),
        ("seed", True),
    ]:
        with pytest.raises(ValueError, match=field):
            SyntheticOptions(**{field: value})


def test_negative_seed_is_valid_and_distinct():
    mapping_neg, _ = render_synthetic.camera_layout(SyntheticOptions(seed=-1))
    mapping_pos, _ = render_synthetic.camera_layout(SyntheticOptions(seed=1))
    assert not np.allclose(mapping_neg[0].rotation, mapping_pos[0].rotation)


def test_queries_sit_between_neighbouring_mapping_cameras():
    options = SyntheticOptions()
    mapping, queries = render_synthetic.camera_layout(options)
    centres = np.array([c.center for c in mapping])
    spacing = np.linalg.norm(np.diff(centres, axis=0), axis=1).mean()
    for query in queries:
        nearest = np.sort(np.argsort(np.linalg.norm(centres - query.center, axis=1))[:2])
        assert nearest[1] - nearest[0] == 1, nearest
        a, b = centres[nearest]
        t = (query.center - a) @ (b - a) / ((b - a) @ (b - a))
        assert 0.0 < t < 1.0
        assert np.linalg.norm(query.center - (a + t * (b - a))) < 0.5 * spacing
        # Perturbed, but still looking at the scene like its neighbours.
        axis = query.rotation[2]
        assert min(np.degrees(np.arccos(np.clip(axis @ m.rotation[2], -1, 1))) for m in mapping) < 10.0
        assert not any(np.allclose(query.rotation, m.rotation, atol=1e-3) for m in mapping)


def test_cli_parses_every_option():
    options, out, threads = render_synthetic._parse_args(
        ["out", "--num-mapping", "5", "--focal-factor", "1.1", "--seed", "3", "--threads", "2"]
    )
    assert out == Path("out") and threads == 2
    assert options == SyntheticOptions(num_mapping=5, focal_factor=1.1, seed=3)
    help_text = subprocess.run(
        [sys.executable, str(SCRIPT), "--help"], capture_output=True, text=True, check=True
    ).stdout
    for field in ("--num-mapping", "--num-queries", "--texture-size", "--jpeg-quality", "--num-planes"):
        assert field in help_text


# ------------------------------------------------------------ files and formats


def test_writes_every_file_in_the_documented_formats(tiny_scene):
    mapping = [f"map_{k:03d}.jpg" for k in range(TINY.num_mapping)]
    queries = [f"query_{k:03d}.jpg" for k in range(TINY.num_queries)]
    assert sorted(p.name for p in (tiny_scene / "images").iterdir()) == mapping
    assert sorted(p.name for p in (tiny_scene / "queries").iterdir()) == queries
    assert not list(tiny_scene.rglob("*.tmp")), "temporary files left behind"
    for name in mapping + queries:
        with Image.open(image_path(tiny_scene, name)) as im:
            assert im.format == "JPEG" and im.mode == "RGB" and im.size == (TINY.width, TINY.height)

    poses = read_poses(tiny_scene / "gt" / "poses.txt")
    cameras = read_intrinsics(tiny_scene / "gt" / "intrinsics.txt")
    assert list(poses) == mapping + queries
    assert list(cameras) == mapping + queries
    f = TINY.focal_factor * TINY.width
    for cam in cameras.values():
        assert (cam.model, cam.width, cam.height) == ("PINHOLE", TINY.width, TINY.height)
        assert cam.params == pytest.approx((f, f, TINY.width / 2, TINY.height / 2))

    scene = json.loads((tiny_scene / "gt" / "scene.json").read_text())
    assert scene["format_version"] == 1
    assert len(scene["planes"]) == TINY.num_planes
    corners = np.concatenate([np.array(p["corners"]) for p in scene["planes"]])
    assert scene["extent"] == pytest.approx(np.linalg.norm(corners.max(0) - corners.min(0)))
    assert 5.0 < scene["extent"] < 40.0
    # Non-planar structure: the plane normals span 3D.
    normals = np.array([p["normal"] for p in scene["planes"]])
    assert np.linalg.matrix_rank(normals, tol=0.1) == min(3, len(normals))
    for name, centre in scene["camera_centers"].items():
        assert np.allclose(poses[name].center(), centre, atol=1e-9)


# ------------------------------------------------------------ determinism


def test_same_seed_gives_identical_output_and_other_seed_differs(tiny_scene, tmp_path):
    render_scene(TINY, tmp_path / "again")
    for rel in ("gt/poses.txt", "gt/intrinsics.txt", "gt/scene.json"):
        assert (tmp_path / "again" / rel).read_bytes() == (tiny_scene / rel).read_bytes(), rel
    for rel in ("images/map_000.jpg", "images/map_005.jpg", "queries/query_001.jpg"):
        assert np.array_equal(load_gray(tmp_path / "again" / rel), load_gray(tiny_scene / rel)), rel

    other = SyntheticOptions(**{**TINY.__dict__, "seed": 1})
    render_scene(other, tmp_path / "other")
    assert (tmp_path / "other" / "gt/poses.txt").read_bytes() != (tiny_scene / "gt/poses.txt").read_bytes()
    difference = np.abs(
        load_gray(tmp_path / "other" / "images/map_000.jpg") - load_gray(tiny_scene / "images/map_000.jpg")
    )
    assert difference.mean() > 10.0


def test_rerender_with_fewer_images_removes_stale_ones(tmp_path):
    render_scene(SyntheticOptions(**{**MICRO.__dict__, "num_mapping": 4, "num_queries": 2}), tmp_path)
    render_scene(MICRO, tmp_path)
    assert sorted(p.name for p in (tmp_path / "images").iterdir()) == ["map_000.jpg", "map_001.jpg", "map_002.jpg"]
    assert sorted(p.name for p in (tmp_path / "queries").iterdir()) == ["query_000.jpg"]
    assert list(read_poses(tmp_path / "gt" / "poses.txt")) == [
        "map_000.jpg",
        "map_001.jpg",
        "map_002.jpg",
        "query_000.jpg",
    ]


# ------------------------------------------------------------ geometry


class GroundTruth:
    """Independent ray casting and projection from the written ground truth."""

    def __init__(self, root: Path):
        self.poses = read_poses(root / "gt" / "poses.txt")
        self.cameras = read_intrinsics(root / "gt" / "intrinsics.txt")
        self.planes = json.loads((root / "gt" / "scene.json").read_text())["planes"]

    def project(self, name: str, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """COLMAP pixel coordinates (N, 2) and depths of world points (N, 3)."""
        fx, fy, cx, cy = self.cameras[name].params
        pose = self.poses[name]
        x = X @ pose.rotation().T + pose.tvec
        return np.stack([fx * x[:, 0] / x[:, 2] + cx, fy * x[:, 1] / x[:, 2] + cy], axis=1), x[:, 2]

    def cast(self, name: str, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Nearest plane index (-1: sky) and world point for pixel coordinates (N, 2)."""
        fx, fy, cx, cy = self.cameras[name].params
        pose = self.poses[name]
        d_cam = np.stack([(uv[:, 0] - cx) / fx, (uv[:, 1] - cy) / fy, np.ones(len(uv))], axis=1)
        d = d_cam @ pose.rotation()  # R^T d_cam per row
        C = pose.center()
        best = np.full(len(uv), np.inf)
        index = np.full(len(uv), -1)
        for k, plane in enumerate(self.planes):
            n, o = np.array(plane["normal"]), np.array(plane["origin"])
            with np.errstate(divide="ignore", invalid="ignore"):
                t = ((o - C) @ n) / (d @ n)
            X = C + t[:, None] * d
            a = (X - o) @ np.array(plane["axis_u"])
            b = (X - o) @ np.array(plane["axis_v"])
            hit = (t > 0) & (t < best) & (a >= 0) & (a <= plane["size_u"]) & (b >= 0) & (b <= plane["size_v"])
            best[hit], index[hit] = t[hit], k
        return index, C + best[:, None] * d


def bilinear(image: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Sample at COLMAP pixel coordinates (pixel (i, j) has its centre at (j + 0.5, i + 0.5))."""
    x, y = uv[:, 0] - 0.5, uv[:, 1] - 0.5
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = x - x0, y - y0
    top = image[y0, x0] * (1 - fx) + image[y0, x0 + 1] * fx
    bottom = image[y0 + 1, x0] * (1 - fx) + image[y0 + 1, x0 + 1] * fx
    return top * (1 - fy) + bottom * fy


def ncc(a: np.ndarray, b: np.ndarray) -> float:
    a, b = a - a.mean(), b - b.mean()
    return float((a * b).sum() / np.sqrt((a * a).sum() * (b * b).sum()))


def test_renderer_rays_go_through_gt_pixel_centres(tiny_scene):
    """Pixel (row i, column j) is rendered along the ray of u = j + 0.5, v = i + 0.5."""
    gt = GroundTruth(tiny_scene)
    mapping, queries = render_synthetic.camera_layout(TINY)
    planes = render_synthetic.scene_planes(TINY.num_planes)
    rng = np.random.default_rng(0)
    for cam in (mapping[1], queries[0]):
        jj, ii = rng.integers(0, TINY.width, 200), rng.integers(0, TINY.height, 200)
        origin, dirs = render_synthetic.pixel_rays(cam, TINY.focal, TINY.width / 2, TINY.height / 2, jj + 0.5, ii + 0.5)
        index, dist, _, _ = render_synthetic.cast_rays(planes, origin, dirs)
        hit = index >= 0
        assert hit.mean() > 0.5
        X = origin + dist[hit, None] * dirs[hit]
        uv, depth = gt.project(cam.name, X)
        assert np.all(depth > 0)
        assert np.abs(uv - np.stack([jj[hit] + 0.5, ii[hit] + 0.5], axis=1)).max() < 1e-6
        # And the independent caster in this file agrees on which plane is hit.
        gt_index, gt_X = gt.cast(cam.name, np.stack([jj + 0.5, ii + 0.5], axis=1).astype(float))
        assert np.array_equal(gt_index, index)
        assert np.abs(gt_X[hit] - X).max() < 1e-6


def test_sub_pixel_samples_are_centred_on_colmap_pixel_centres():
    width, height = 7, 5
    S = render_synthetic.kSupersampling
    u, v = render_synthetic.sample_coordinates(np.arange(width * height), width)
    u, v = u.reshape(height, width, S * S), v.reshape(height, width, S * S)
    jj, ii = np.meshgrid(np.arange(width), np.arange(height))
    assert np.allclose(u.mean(axis=2), jj + 0.5) and np.allclose(v.mean(axis=2), ii + 0.5)
    assert np.all((u > jj[..., None]) & (u < jj[..., None] + 1) & (v > ii[..., None]) & (v < ii[..., None] + 1))
    assert len(set(zip(u[0, 0], v[0, 0]))) == S * S


def test_rendered_pixels_follow_the_colmap_pixel_convention():
    """Render a plane textured with a bilinear function of the plane coordinates
    and compare every pixel with the value the test computes at (j + 0.5, i + 0.5)
    by its own ray casting: the fitted image offset must be far below the
    half-pixel ambiguity. (A bilinear function survives bilinear lookup, box mip
    levels and symmetric supersampling exactly; its gradient varies across the
    image, so a shift cannot pass for a brightness offset.)"""
    options = SyntheticOptions(width=160, height=120, focal_factor=150 / 160, texture_size=256)
    plane = render_synthetic.Plane(
        "ramp",
        np.array([-4.0, 5.0, -3.0]),
        np.array([1.0, 0.0, 0.0]),
        np.array([0.0, 0.0, 1.0]),
        8.0,
        6.0,
        (1.0, 1.0, 1.0),
    )

    def ramp(a, b):
        return 0.1 + 0.8 * (a / plane.size_u) * (b / plane.size_v)

    rows, cols = 192, 256
    a = (np.arange(cols) + 0.5) / cols * plane.size_u
    b = (1.0 - (np.arange(rows) + 0.5) / rows) * plane.size_v
    texture = ramp(a[None, :], b[:, None]).astype(np.float32)
    scene = render_synthetic.Scene([plane], [render_synthetic.mip_pyramid(texture)])
    center = np.array([0.4, 0.0, 0.3])
    R = render_synthetic.look_at(center, np.array([0.0, 5.0, 0.0]))
    camera = render_synthetic.CameraPose("ramp.jpg", R, -R @ center, 1.0)
    rendered = render_synthetic.render_image(scene, camera, options).astype(np.float64)

    # Expected linear value per pixel from this file's own ray casting.
    f, cx, cy = options.focal, options.width / 2, options.height / 2
    jj, ii = np.meshgrid(np.arange(options.width), np.arange(options.height))
    d = np.stack([(jj + 0.5 - cx) / f, (ii + 0.5 - cy) / f, np.ones(jj.shape)], axis=-1) @ R
    t = (plane.origin[1] - center[1]) / d[..., 1]
    X = center + t[..., None] * d
    expected = ramp(X[..., 0] - plane.origin[0], X[..., 2] - plane.origin[2])
    shade = render_synthetic._plane_shading(plane)
    observed = (rendered[..., 0] / 255.0) ** 1.6 / shade  # undo display gamma and shading
    inner = (slice(4, -4), slice(4, -4))
    gu, gv = np.gradient(expected, axis=1), np.gradient(expected, axis=0)
    A = np.stack([gu[inner].ravel(), gv[inner].ravel(), np.ones(gu[inner].size)], axis=1)
    (du, dv, bias), *_ = np.linalg.lstsq(A, (observed - expected)[inner].ravel(), rcond=None)
    # observed(u) = expected(u + du): |du|, |dv| would be 0.5 for a u = j convention.
    assert abs(du) < 0.05 and abs(dv) < 0.05, (du, dv)
    assert abs(bias) < 0.01


def test_plane_texture_is_where_the_ground_truth_puts_it(tiny_scene):
    """A patch of the back facade seen in two photos: mapping one photo onto the
    other through the GT poses and plane (ray cast + reprojection) aligns the
    texture to a small fraction of a pixel."""
    gt = GroundTruth(tiny_scene)
    facade = [p["name"] for p in gt.planes].index("back_facade")
    pairs = [("map_001.jpg", "map_003.jpg"), ("map_004.jpg", "query_001.jpg"), ("map_002.jpg", "map_000.jpg")]
    for name_a, name_b in pairs:
        image_a = load_gray(image_path(tiny_scene, name_a))
        image_b = load_gray(image_path(tiny_scene, name_b))
        # Window in A around the facade point (1, 4, 2.2).
        centre, _ = gt.project(name_a, np.array([[1.0, 4.0, 2.2]]))
        j0, i0 = np.floor(centre[0]).astype(int)
        jj, ii = np.meshgrid(np.arange(j0 - 24, j0 + 24), np.arange(i0 - 24, i0 + 24))
        uv_a = np.stack([jj.ravel() + 0.5, ii.ravel() + 0.5], axis=1).astype(float)
        values_a = image_a[ii.ravel(), jj.ravel()]
        index_a, _ = gt.cast(name_a, uv_a)
        assert np.all(index_a == facade), f"{name_a}: window not entirely on the facade"

        def score(shift):
            index, X = gt.cast(name_a, uv_a + shift)
            uv_b, depth = gt.project(name_b, X)
            assert np.all(index == facade) and np.all(depth > 0)
            assert np.all((uv_b > 2) & (uv_b < np.array([TINY.width, TINY.height]) - 2)), (
                f"{name_b}: window leaves image"
            )
            index_b, _ = gt.cast(name_b, uv_b)
            assert np.all(index_b == facade), f"{name_b}: window occluded"
            return ncc(values_a, bilinear(image_b, uv_b))

        shifts = np.arange(-1.5, 1.51, 0.25)
        scores = np.array([[score(np.array([dx, dy])) for dx in shifts] for dy in shifts])
        best_dy, best_dx = np.unravel_index(np.argmax(scores), scores.shape)
        assert scores.max() > 0.9, (name_a, name_b, scores.max())
        assert abs(shifts[best_dx]) <= 0.25 and abs(shifts[best_dy]) <= 0.25, (
            name_a,
            name_b,
            shifts[best_dx],
            shifts[best_dy],
        )
        # The texture is distinctive: a 1.5 px misalignment is clearly worse.
        assert scores.max() - min(scores[0, 6], scores[-1, 6], scores[6, 0], scores[6, -1]) > 0.1


def test_sky_where_no_plane_is_hit(tiny_scene):
    """Rays that miss every plane (per the GT) see a smooth sky; hits see texture."""
    gt = GroundTruth(tiny_scene)
    name = "map_000.jpg"
    rgb = np.asarray(Image.open(tiny_scene / "images" / name), dtype=np.float64)
    jj, ii = np.meshgrid(np.arange(TINY.width), np.arange(TINY.height))
    uv = np.stack([jj.ravel() + 0.5, ii.ravel() + 0.5], axis=1).astype(float)
    index, _ = gt.cast(name, uv)
    index = index.reshape(TINY.height, TINY.width)
    sky = index < 0
    # Stay a JPEG block away from silhouettes (antialiasing, JPEG ringing).
    margin = 8
    interior = np.ones_like(sky)
    for dy in range(-margin, margin + 1):
        for dx in range(-margin, margin + 1):
            interior &= np.roll(np.roll(sky, dy, 0), dx, 1) == sky
    interior[:margin], interior[-margin:], interior[:, :margin], interior[:, -margin:] = False, False, False, False
    assert (sky & interior).sum() > 500, "expected some sky in the first mapping photo"
    blue_minus_red = rgb[..., 2] - rgb[..., 0]
    assert np.median(blue_minus_red[sky & interior]) > 10
    gray = rgb.mean(axis=2)
    laplacian = np.abs(
        4 * gray - np.roll(gray, 1, 0) - np.roll(gray, -1, 0) - np.roll(gray, 1, 1) - np.roll(gray, -1, 1)
    )
    assert np.percentile(laplacian[sky & interior], 99) < 4
    assert np.mean(laplacian[~sky & interior]) > 3 * np.mean(laplacian[sky & interior])


# ------------------------------------------------------------ entry points


def test_snakemake_entry_writes_scene_and_log(tmp_path):
    root = tmp_path / "data"
    smk = SimpleNamespace(
        params=SimpleNamespace(options={k: v for k, v in MICRO.__dict__.items()}),
        output=SimpleNamespace(images=str(root / "images"), poses=str(root / "gt" / "poses.txt")),
        log=[str(tmp_path / "render.log")],
    )
    runpy.run_path(str(SCRIPT), init_globals={"snakemake": smk})
    assert len(read_poses(root / "gt" / "poses.txt")) == MICRO.num_mapping + MICRO.num_queries
    log = (tmp_path / "render.log").read_text()
    assert f"rendered image {MICRO.num_mapping + MICRO.num_queries}/{MICRO.num_mapping + MICRO.num_queries}" in log


# ------------------------------------------------------------ COLMAP


def umeyama(src: np.ndarray, tgt: np.ndarray):
    """Similarity (s, R, t) minimising |s R src + t - tgt|^2."""
    mu_s, mu_t = src.mean(0), tgt.mean(0)
    a, b = src - mu_s, tgt - mu_t
    U, D, Vt = np.linalg.svd(b.T @ a / len(src))
    S = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    R = U @ S @ Vt
    s = np.trace(np.diag(D) @ S) / (a * a).sum(1).mean()
    return s, R, mu_t - s * R @ mu_s


def reconstruct(scene: Path, tmp_path: Path, match) -> tuple[object, list[str], float]:
    """COLMAP on a rendered scene's mapping photos with the known intrinsics
    (`match(pycolmap, database, matching_options)` pairs them); returns the
    largest model, the photo names and each registered centre's distance to
    the ground truth after a Sim3 fit, as a fraction of the scene extent."""
    pycolmap = pytest.importorskip("pycolmap")
    cameras = read_intrinsics(scene / "gt" / "intrinsics.txt")
    poses = read_poses(scene / "gt" / "poses.txt")
    names = sorted(p.name for p in (scene / "images").glob("*.jpg"))
    database = tmp_path / "database.db"
    extraction = pycolmap.FeatureExtractionOptions()
    extraction.num_threads = 2
    pycolmap.extract_features(
        database,
        scene / "images",
        image_names=names,
        camera_mode=pycolmap.CameraMode.SINGLE,
        reader_options=pycolmap.ImageReaderOptions(
            camera_model="PINHOLE", camera_params=",".join(f"{v:.17g}" for v in cameras[names[0]].params)
        ),
        extraction_options=extraction,
        device=pycolmap.Device.cpu,
    )
    matching = pycolmap.FeatureMatchingOptions()
    matching.num_threads = 2
    match(pycolmap, database, matching)
    mapping = pycolmap.IncrementalPipelineOptions()
    mapping.num_threads = 2
    mapping.random_seed = 0
    (tmp_path / "sparse").mkdir()
    models = pycolmap.incremental_mapping(database, scene / "images", tmp_path / "sparse", options=mapping)
    assert models, "no model reconstructed"
    model = max(models.values(), key=lambda m: m.num_reg_images())
    registered = [im for im in model.images.values() if im.has_pose]
    src = np.array([im.projection_center() for im in registered])
    tgt = np.array([poses[im.name].center() for im in registered])
    s, R, t = umeyama(src, tgt)
    error = np.linalg.norm(s * src @ R.T + t - tgt, axis=1)
    extent = json.loads((scene / "gt" / "scene.json").read_text())["extent"]
    return model, names, error / extent


def test_colmap_reconstructs_the_tiny_scene(tiny_scene, tmp_path):
    def exhaustive(pycolmap, database, matching):
        pycolmap.match_exhaustive(database, matching_options=matching, device=pycolmap.Device.cpu)

    model, names, error = reconstruct(tiny_scene, tmp_path, exhaustive)
    assert model.num_reg_images() >= 0.9 * len(names)
    assert model.num_points3D() >= 300
    assert error.max() < 0.01, error


# ------------------------------------------------------------ street preset

# A tiny street: 2 facades (the automatic count for 12 cameras), small photos.
STREET = SyntheticOptions(
    preset="street", num_mapping=12, num_queries=2, width=256, height=192, texture_size=512, supersampling=1
)


@pytest.fixture(scope="module")
def street_scene(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("synthetic-street")
    render_scene(STREET, out)
    return out


def pixel_grid(width: int, height: int, step: int) -> np.ndarray:
    jj, ii = np.meshgrid(np.arange(step // 2, width, step), np.arange(step // 2, height, step))
    return np.stack([jj.ravel() + 0.5, ii.ravel() + 0.5], axis=1).astype(float)


def test_street_options_are_checked():
    with pytest.raises(ValueError, match="preset"):
        SyntheticOptions(preset="city")
    with pytest.raises(ValueError, match="num_facades"):
        SyntheticOptions(num_facades=3)  # courtyard has no facades to count
    with pytest.raises(ValueError, match="supersampling"):
        SyntheticOptions(supersampling=0)
    assert STREET.street_facades == 2
    assert SyntheticOptions(preset="street", num_mapping=100).street_facades == 13
    assert SyntheticOptions(preset="street", num_mapping=100, num_facades=5).street_facades == 5


def test_street_writes_its_layout_and_ground_truth(street_scene):
    scene = json.loads((street_scene / "gt" / "scene.json").read_text())
    names = [p["name"] for p in scene["planes"]]
    assert scene["street"]["facades"] == ["facade_000", "facade_001"]
    assert {"ground_000", "ground_001"} <= set(names)
    assert scene["options"]["preset"] == "street"
    poses = read_poses(street_scene / "gt" / "poses.txt")
    assert len(poses) == STREET.num_mapping + STREET.num_queries
    assert sorted(p.name for p in (street_scene / "images").iterdir()) == [f"map_{k:03d}.jpg" for k in range(12)]
    # The cameras walk along the street in order, at eye height, 8-11 m from the facades.
    centres = np.array([poses[f"map_{k:03d}.jpg"].center() for k in range(12)])
    steps = np.linalg.norm(np.diff(centres, axis=0), axis=1)
    assert np.all(steps > 0.3) and np.all(steps < 2.0), steps
    assert np.all(np.abs(centres[:, 2] - 1.7) < 0.3)
    for cam in range(12):
        distances = []
        for plane in scene["planes"]:
            if plane["name"].startswith("facade_"):
                n, o = np.array(plane["normal"]), np.array(plane["origin"])
                distances.append(abs((centres[cam] - o) @ n))
        assert 7.0 < min(distances) < 11.5, distances


def test_street_cameras_see_facades_at_moderate_angles_and_overlap(street_scene):
    """Every photo is mostly facade (seen within 45 deg of its normal on
    average), and the facade points a photo sees are seen by the next photo
    too (ray cast in one, projected into the other, not occluded there)."""
    gt = GroundTruth(street_scene)
    grid = pixel_grid(STREET.width, STREET.height, 8)
    facades = [k for k, p in enumerate(gt.planes) if p["name"].startswith("facade_")]
    mapping = [f"map_{k:03d}.jpg" for k in range(STREET.num_mapping)]
    for name, following in zip(mapping, mapping[1:]):
        index, X = gt.cast(name, grid)
        on_facade = np.isin(index, facades)
        assert on_facade.mean() > 0.5, (name, on_facade.mean())
        centre = gt.poses[name].center()
        normals = np.array([gt.planes[k]["normal"] for k in index[on_facade]])
        rays = X[on_facade] - centre
        cos = np.abs(np.sum(normals * rays, axis=1)) / np.linalg.norm(rays, axis=1)
        assert np.degrees(np.arccos(np.median(cos))) < 45.0
        # Seen again in the following photo: inside the image, in front, and unoccluded.
        uv, depth = gt.project(following, X[on_facade])
        inside = (depth > 0) & np.all((uv >= 0) & (uv < [STREET.width, STREET.height]), axis=1)
        back_index, back_X = gt.cast(following, uv[inside])
        unoccluded = np.linalg.norm(back_X - X[on_facade][inside], axis=1) < 1e-6
        assert np.array_equal(back_index[unoccluded], index[on_facade][inside][unoccluded])
        assert unoccluded.sum() > 0.6 * on_facade.sum(), (name, following, unoccluded.sum(), on_facade.sum())


def test_street_photos_match_the_ground_truth(street_scene):
    """Facade texture seen by two neighbouring photos aligns through the GT
    poses and planes (NCC of a window mapped from one photo to the other)."""
    gt = GroundTruth(street_scene)
    facades = [k for k, p in enumerate(gt.planes) if p["name"].startswith("facade_")]
    for name_a, name_b in [
        ("map_003.jpg", "map_004.jpg"),
        ("map_007.jpg", "map_009.jpg"),
        ("map_005.jpg", "query_000.jpg"),
    ]:
        image_a, image_b = load_gray(image_path(street_scene, name_a)), load_gray(image_path(street_scene, name_b))
        # 32x32 windows of A on one facade and unoccluded inside B, left to right.
        scores = []
        for left in range(8, STREET.width - 40, 24):
            jj, ii = np.meshgrid(np.arange(left, left + 32), np.arange(80, 112))
            uv_a = np.stack([jj.ravel() + 0.5, ii.ravel() + 0.5], axis=1).astype(float)
            index, X = gt.cast(name_a, uv_a)
            if not (np.all(np.isin(index, facades)) and len(set(index)) == 1):
                continue
            uv_b, depth = gt.project(name_b, X)
            if not (np.all(depth > 0) and np.all((uv_b > 2) & (uv_b < [STREET.width - 2, STREET.height - 2]))):
                continue
            index_b, X_b = gt.cast(name_b, uv_b)
            if np.all(index_b == index) and np.abs(X_b - X).max() < 1e-6:
                scores.append(ncc(image_a[ii.ravel(), jj.ravel()], bilinear(image_b, uv_b)))
        assert len(scores) >= 2, (name_a, name_b, "too few common windows")
        assert min(scores) > 0.8, (name_a, name_b, scores)


def test_street_facades_have_their_own_textures():
    """No two planes share a texture: the correlation of their common corner
    is near zero, and each texture has contrast."""
    scene = render_synthetic.build_scene(STREET)
    scene.acquire(list(range(len(scene.planes))))
    textures = [pyramid[0] for pyramid in scene.pyramids]
    rows, cols = min(t.shape[0] for t in textures), min(t.shape[1] for t in textures)
    for a in range(len(textures)):
        assert textures[a].std() > 0.05
        for b in range(a):
            assert abs(ncc(textures[a][:rows, :cols].ravel(), textures[b][:rows, :cols].ravel())) < 0.2, (a, b)


def test_street_is_deterministic_from_the_seed(street_scene, tmp_path):
    render_scene(STREET, tmp_path / "again")
    for rel in ("gt/poses.txt", "gt/intrinsics.txt", "gt/scene.json"):
        assert (tmp_path / "again" / rel).read_bytes() == (street_scene / rel).read_bytes(), rel
    for rel in ("images/map_000.jpg", "images/map_011.jpg", "queries/query_001.jpg"):
        assert np.array_equal(load_gray(tmp_path / "again" / rel), load_gray(street_scene / rel)), rel
    other = SyntheticOptions(**{**STREET.__dict__, "seed": 5, "num_mapping": 3, "num_queries": 0})
    assert not np.allclose(
        render_synthetic.street_layout(other)[1][0].corners(), render_synthetic.street_layout(STREET)[1][0].corners()
    )


def test_street_texture_cache_keeps_the_budget():
    """With a tiny budget only the planes of the current photo stay in memory,
    and a dropped texture comes back identical when it is needed again."""
    scene = render_synthetic.build_scene(STREET)
    scene.cache_bytes = 1
    scene.acquire([0])
    first = scene.pyramids[0][0].copy()
    scene.acquire([1, 2])
    assert scene.pyramids[0] is None and scene.pyramids[1] is not None
    scene.acquire([0])
    assert np.array_equal(scene.pyramids[0][0], first)


def test_culling_does_not_change_the_image():
    """visible_planes is exact: a photo rendered with every plane tested
    against every ray (no boxes) is identical."""
    scene = render_synthetic.build_scene(STREET)
    mapping, _ = render_synthetic.camera_layout(STREET)
    cam = mapping[6]
    boxes = render_synthetic.visible_planes(scene.planes, cam, STREET.focal, STREET.width, STREET.height)
    assert 0 < len(boxes) < len(scene.planes) or len(scene.planes) <= 5
    grid = pixel_grid(STREET.width, STREET.height, 1)
    origin, dirs = render_synthetic.pixel_rays(cam, STREET.focal, STREET.width / 2, STREET.height / 2, *grid.T)
    full = render_synthetic.cast_rays(scene.planes, origin, dirs)
    culled = render_synthetic.cast_rays(
        scene.planes, origin, dirs, render_synthetic._rays_in_boxes(boxes, np.arange(len(grid)), STREET.width, 1)
    )
    for a, b in zip(full, culled):
        assert np.array_equal(a, b)


def test_colmap_reconstructs_the_tiny_street(street_scene, tmp_path):
    """Sequential matching (the path has no loops) registers every photo of
    the tiny street, and the centres fit the ground truth after a Sim3."""

    def sequential(pycolmap, database, matching):
        pairing = pycolmap.SequentialPairingOptions()
        pairing.overlap = 4
        pycolmap.match_sequential(
            database, matching_options=matching, pairing_options=pairing, device=pycolmap.Device.cpu
        )

    model, names, error = reconstruct(street_scene, tmp_path, sequential)
    assert model.num_reg_images() == len(names)
    assert error.max() < 0.005, error


def test_street_renders_the_same_photos_in_two_processes(street_scene, tmp_path):
    """Two render processes (contiguous blocks of the path) write the same
    files as one, and the log counts every photo once."""
    logger = render_synthetic.LOGGER
    handler = logging.FileHandler(tmp_path / "render.log")
    logger.addHandler(handler)
    logger.setLevel(logging.INFO)
    try:
        render_scene(STREET, tmp_path / "two", processes=2)
    finally:
        logger.removeHandler(handler)
        handler.close()
    for folder in ("images", "queries", "gt"):
        names = sorted(p.name for p in (street_scene / folder).iterdir())
        assert sorted(p.name for p in (tmp_path / "two" / folder).iterdir()) == names
        for name in names:
            assert (tmp_path / "two" / folder / name).read_bytes() == (street_scene / folder / name).read_bytes(), name
    total = STREET.num_mapping + STREET.num_queries
    counts = re.findall(r"rendered image (\d+)/(\d+)", (tmp_path / "render.log").read_text())
    assert sorted(int(k) for k, _ in counts) == list(range(1, total + 1))
