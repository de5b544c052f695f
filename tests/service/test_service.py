"""The localization service over real HTTP on 127.0.0.1: photo and feature
uploads, every bad request, API keys, and a hot reload while requests are in
flight. Bounded: every request has a timeout, every loop a count."""

import base64
import concurrent.futures
import io
import json
import shutil
import threading
import time

import h5py
import httpx
import numpy as np
import pytest
from PIL import Image

from hybridmap.api import iter_queries

from publish_map import switch_current
from serving import published, publish, running_server, server, tiny_results  # noqa: F401 - fixtures

TIMEOUT = httpx.Timeout(120.0)


@pytest.fixture(scope="module")
def query(tiny_results):
    """Query 0 of the tiny scene: its features and the localize binary's pose."""
    index, name, camera, keypoints, descriptors = next(iter(iter_queries(tiny_results / "queries.h5")))
    line = next(l for l in (tiny_results / "poses.txt").read_text().splitlines() if l.startswith(name))
    return {
        "name": name,
        "camera": camera,
        "keypoints": keypoints,
        "descriptors": descriptors,
        "pose": np.array([float(v) for v in line.split()[1:]]),
        "image": tiny_results / "data" / "queries" / name,
    }


def features_json(query, **extra):
    return {
        "keypoints": base64.b64encode(query["keypoints"].astype("<f4").tobytes()).decode(),
        "descriptors": base64.b64encode(query["descriptors"].tobytes()).decode(),
        "camera": query["camera"].to_dict(),
        **extra,
    }


def post(url, scene="tiny", **kwargs):
    return httpx.post(f"{url}/v1/scenes/{scene}/localize", timeout=TIMEOUT, **kwargs)


def assert_error(response, status, words):
    assert response.status_code == status, response.text
    reason = response.json()["error"]
    assert "\n" not in reason and words in reason, reason


def test_scenes_health_metrics(server, published):
    scenes = httpx.get(f"{server}/v1/scenes", timeout=TIMEOUT).json()["scenes"]
    assert [s["scene"] for s in scenes] == ["tiny"]
    current = (published / "maps" / "tiny" / "current").resolve().stem
    tiny = scenes[0]
    assert tiny["loaded"] and tiny["version"] == current
    assert tiny["bytes"] > 0 and tiny["points"] == tiny["full_points"] + tiny["compressed_points"] > 0
    assert httpx.get(f"{server}/healthz", timeout=TIMEOUT).json()["status"] == "ok"
    view = httpx.get(f"{server}/v1/scenes/tiny/map", timeout=TIMEOUT).json()
    assert view["map_version"] == current and view["full"] and view["cameras"]["centres"]
    assert "hybridmap_map_reloads_total" in httpx.get(f"{server}/metrics", timeout=TIMEOUT).text


def test_features_equal_the_binary(server, query):
    for body in (
        features_json(query),
        {
            **features_json(query),
            "keypoints": query["keypoints"].tolist(),
            "descriptors": query["descriptors"].tolist(),
        },
    ):
        response = post(server, json=body)
        assert response.status_code == 200, response.text
        result = response.json()
        assert result["registered"] and result["input"] == "features"
        got = np.array(result["cam_from_world"]["qvec"] + result["cam_from_world"]["tvec"])
        np.testing.assert_allclose(got, query["pose"], atol=1e-9)
        assert len(result["inliers"]["keypoints"]) == result["num_inliers"] > 0
        assert len(result["inliers"]["points3D"]) == result["num_inliers"]
        assert 0 < result["num_unique_inliers"] <= min(result["num_inliers"], result["num_unique_matches"])
        assert {"words", "matching", "ransac", "localize", "request"} <= set(result["timings_ms"])
    # Multipart with raw binary parts, no camera: guessed from the given size.
    files = {
        "keypoints": ("kp.bin", query["keypoints"].astype("<f4").tobytes()),
        "descriptors": ("desc.bin", query["descriptors"].tobytes()),
    }
    response = post(server, files=files, data={"width": "400", "height": "300"})
    assert response.status_code == 200, response.text
    assert response.json()["camera"]["source"] == "guessed"
    # An .npz archive (plain and compressed), the camera as a JSON member: the same pose.
    for save in (np.savez, np.savez_compressed):
        response = post(server, content=npz(save, query), headers={"Content-Type": "application/x-npz"})
        assert response.status_code == 200, response.text
        result = response.json()
        assert result["registered"] and result["input"] == "features" and result["camera"]["source"] == "known"
        got = np.array(result["cam_from_world"]["qvec"] + result["cam_from_world"]["tvec"])
        np.testing.assert_allclose(got, query["pose"], atol=1e-9)


def npz(save, query, **members) -> bytes:
    buffer = io.BytesIO()
    arrays = {
        "keypoints": query["keypoints"].astype(np.float32),
        "descriptors": query["descriptors"],
        "camera": json.dumps(query["camera"].to_dict()),
    }
    save(buffer, **{**arrays, **members})
    return buffer.getvalue()


def test_photo_upload(server, query):
    response = post(server, files={"image": (query["name"], query["image"].read_bytes(), "image/jpeg")})
    assert response.status_code == 200, response.text
    result = response.json()
    assert result["registered"] and result["input"] == "image" and result["num_inliers"] >= 12
    assert result["rejection"] is None
    assert result["image_size"] == [400, 300] and result["timings_ms"]["features"] > 0
    # Raw body, with the known camera as a focal: the pose is close to the binary's.
    response = post(
        server, content=query["image"].read_bytes(), headers={"Content-Type": "image/jpeg"}, params={"focal_px": "360"}
    )
    assert response.status_code == 200, response.text
    result = response.json()
    assert result["registered"] and result["focal_known"]
    assert np.linalg.norm(np.array(result["cam_from_world"]["tvec"]) - query["pose"][4:]) < 0.5


def png(width, height):
    buffer = io.BytesIO()
    Image.fromarray(np.zeros((height, width), np.uint8)).save(buffer, "PNG")
    return buffer.getvalue()


def test_bad_requests(server, query):
    def timed(call):
        start = time.monotonic()
        response = call()
        assert time.monotonic() - start < 10
        return response

    assert_error(timed(lambda: post(server, scene="nowhere", json=features_json(query))), 404, "unknown scene")
    assert_error(
        timed(lambda: post(server, files={"image": ("x.jpg", b"GIF89a" + b"\0" * 100)})), 415, "not a JPEG or PNG"
    )
    assert_error(
        timed(lambda: post(server, content=b"hello", headers={"Content-Type": "image/png"})), 415, "not a JPEG or PNG"
    )
    assert_error(
        timed(lambda: post(server, content=b"x" * (1024 * 1024 + 10), headers={"Content-Type": "image/jpeg"})),
        413,
        "upload too large",
    )

    def chunks():  # no Content-Length: refused while streaming
        for _ in range(40):
            yield b"y" * 65536

    assert_error(
        timed(lambda: post(server, content=chunks(), headers={"Content-Type": "image/jpeg"})), 413, "upload too large"
    )
    assert_error(
        timed(lambda: post(server, files={"image": ("big.png", png(600, 400), "image/png")})), 413, "image too large"
    )
    assert_error(
        timed(lambda: post(server, json={**features_json(query), "keypoints": "@@not base64@@"})),
        400,
        "malformed features",
    )
    assert_error(
        timed(lambda: post(server, json={**features_json(query), "keypoints": [[1.0, 2.0, 3.0]]})),
        400,
        "malformed features",
    )
    short = base64.b64encode(query["keypoints"][:-1].astype("<f4").tobytes()).decode()
    assert_error(timed(lambda: post(server, json={**features_json(query), "keypoints": short})), 400, "keypoints but")
    assert_error(
        timed(
            lambda: post(server, json={**features_json(query), "descriptors": query["descriptors"][:, :64].tolist()})
        ),
        400,
        "wrong descriptor size",
    )
    wrong = base64.b64encode(np.zeros((len(query["keypoints"]), 64), np.uint8).tobytes()).decode()
    assert_error(timed(lambda: post(server, json={**features_json(query), "descriptors": wrong})), 400, "descriptor")
    assert_error(timed(lambda: post(server, json={"keypoints": [], "descriptors": []})), 400, "width")
    assert_error(timed(lambda: post(server, json={"descriptors": []})), 400, "malformed features")
    assert_error(
        timed(lambda: post(server, content=b"{not json", headers={"Content-Type": "application/json"})), 400, "not JSON"
    )
    assert_error(
        timed(lambda: post(server, content=b"abc", headers={"Content-Type": "text/plain"})),
        415,
        "unsupported Content-Type",
    )
    assert_error(
        timed(lambda: post(server, json={**features_json(query), "camera": {"model": "PINHOLE"}})),
        400,
        "malformed camera",
    )
    x_npz = {"Content-Type": "application/x-npz"}
    assert_error(timed(lambda: post(server, content=b"PK\x03\x04junk", headers=x_npz)), 400, "not a readable .npz")
    assert_error(
        timed(
            lambda: post(server, content=npz(np.savez, query, descriptors=query["descriptors"][:, :64]), headers=x_npz)
        ),
        400,
        "wrong descriptor size",
    )
    # A decompression bomb: 1 KB of upload that would expand to 80 MB.
    bomb = npz(np.savez_compressed, query, descriptors=np.zeros((640_000, 128), np.uint8))
    assert len(bomb) < 1024 * 1024
    assert_error(timed(lambda: post(server, content=bomb, headers=x_npz)), 413, "expands to")
    # The server is still healthy and fast after all of them.
    start = time.monotonic()
    assert post(server, json=features_json(query)).status_code == 200
    assert time.monotonic() - start < 10
    metrics = httpx.get(f"{server}/metrics", timeout=TIMEOUT).text
    assert 'hybridmap_requests_total{endpoint="localize",status="413"}' in metrics


def test_api_keys(published, tmp_path, query):
    keys = tmp_path / "keys.yaml"
    keys.write_text("tiny: [tiny-key]\nother: [other-key]\n'*': [admin-key]\n")
    with running_server(published / "maps", "--auth", str(keys), log=tmp_path / "server.log") as url:
        body = features_json(query)
        assert_error(post(url, json=body), 401, "API key required")
        assert_error(post(url, json=body, headers={"X-API-Key": "nope"}), 401, "invalid API key")
        assert_error(post(url, json=body, headers={"X-API-Key": "other-key"}), 403, "not valid for scene tiny")
        assert post(url, json=body, headers={"X-API-Key": "tiny-key"}).status_code == 200
        assert post(url, json=body, headers={"Authorization": "Bearer admin-key"}).status_code == 200
        assert httpx.get(f"{url}/v1/scenes/tiny/map", timeout=TIMEOUT).status_code == 401
        assert httpx.get(f"{url}/healthz", timeout=TIMEOUT).status_code == 200


def test_hot_reload_under_load(tiny_results, tmp_path, query):
    """Requests keep flowing while `current` switches to a new version and
    then to a corrupt one: none fails, each sees a whole map, the corrupt
    version is refused and the previous one keeps serving."""
    root = tmp_path / "root"
    root.mkdir()
    first = publish(root, "tiny", tiny_results / "map.h5")
    # The next night's run: a working directory of its own (publishing copies
    # the vocabulary that the map's vocabulary_path names in it).
    second_map = tmp_path / "night2" / "results" / "tiny" / "map.h5"
    second_map.parent.mkdir(parents=True)
    shutil.copy(tiny_results / "map.h5", second_map)
    shared = tmp_path / "night2" / "results" / "_shared"  # vocabulary.policy shared (default)
    shared.mkdir()
    shutil.copy(tiny_results.parent / "_shared" / "vocabulary.h5", shared / "vocabulary.h5")
    with h5py.File(second_map, "a") as f:  # same content, different bytes: a new version
        f.attrs["note"] = "republished"
    body = json.dumps(features_json(query)).encode()
    with running_server(root / "maps", log=tmp_path / "server.log") as url:
        stop = threading.Event()
        seen, failures = [], []

        def client():
            with httpx.Client(timeout=TIMEOUT) as http:
                for _ in range(2000):
                    if stop.is_set():
                        return
                    response = http.post(
                        f"{url}/v1/scenes/tiny/localize", content=body, headers={"Content-Type": "application/json"}
                    )
                    if response.status_code != 200 or not response.json()["registered"]:
                        failures.append(response.text[:200])
                    else:
                        seen.append(response.json()["map_version"])

        with concurrent.futures.ThreadPoolExecutor(3) as pool:
            futures = [pool.submit(client) for _ in range(3)]
            time.sleep(1.0)
            second = publish(root, "tiny", second_map)
            # The version is self-contained: the next night may retrain or
            # remove its working directory's vocabulary.
            (shared / "vocabulary.h5").unlink()

            def version():
                return httpx.get(f"{url}/v1/scenes", timeout=TIMEOUT).json()["scenes"][0]

            deadline = time.monotonic() + 60
            while version()["version"] != second and time.monotonic() < deadline:
                time.sleep(0.1)
            count = len(seen)
            deadline = time.monotonic() + 30
            while len(seen) < count + 10 and time.monotonic() < deadline:
                time.sleep(0.05)
            # A corrupt version (publish refuses one, so as disk damage after
            # publishing): the service refuses it, the second one goes on serving.
            (root / "maps" / "tiny" / "corrupt.h5").write_bytes(b"\x89HDF\r\n\x1a\n" + b"\0" * 4000)
            switch_current(root / "maps" / "tiny", "corrupt")
            deadline = time.monotonic() + 30
            while not version().get("error") and time.monotonic() < deadline:
                time.sleep(0.1)
            count = len(seen)
            deadline = time.monotonic() + 30
            while len(seen) < count + 10 and time.monotonic() < deadline:
                time.sleep(0.05)
            stop.set()
            for future in futures:
                future.result(timeout=120)
        assert not failures, failures[:3]
        assert first in seen and second in seen and set(seen) == {first, second}
        assert seen.index(second) > 0 and seen[-1] == second
        state = version()
        assert state["version"] == second and "corrupt" not in state["version"] and state["error"]
        metrics = httpx.get(f"{url}/metrics", timeout=TIMEOUT).text
        assert 'hybridmap_map_reloads_total{result="ok",scene="tiny"} 2.0' in metrics
        assert 'hybridmap_map_reloads_total{result="failed",scene="tiny"} 1.0' in metrics
        assert httpx.get(f"{url}/healthz", timeout=TIMEOUT).status_code == 200


def test_serves_a_results_folder(tiny_workflow, tmp_path, query):
    """`--maps results` (make run, then make serve MAPS=results): each
    results/{scene}/map.h5 is served, its vocabulary found through the map's
    vocabulary_path relative to the working directory."""
    with running_server(tiny_workflow / "results", log=tmp_path / "server.log") as url:
        scenes = httpx.get(f"{url}/v1/scenes", timeout=TIMEOUT).json()["scenes"]
        assert [s["scene"] for s in scenes] == ["tiny"] and scenes[0]["version"].startswith("map.h5@")
        response = post(url, json=features_json(query))
        assert response.status_code == 200 and response.json()["registered"]
