"""HTTP API and web page of the localization service.

    GET  /                              the web page (static/index.html)
    GET  /healthz                       200 when every published scene has a map in service, else 503
    GET  /metrics                       Prometheus text
    GET  /v1/scenes                     scenes, map versions, bytes, points
    GET  /v1/scenes/{scene}/map         the map's top-down view (points, mapping cameras) for the page
    POST /v1/scenes/{scene}/localize    a photo or its features -> pose, inliers, map version, timings

A localization request is one of
  - a JPEG / PNG photo: multipart field `image`, or the raw body with
    Content-Type image/jpeg or image/png; SIFT runs on the server with the
    mapping settings (EXIF focal when present);
  - features, as JSON {"keypoints": [[x, y], ...] | base64 float32,
    "descriptors": [[128 ints], ...] | base64 uint8, "width": W, "height": H}
    or as multipart fields `keypoints` (raw little-endian float32 [N, 2]) and
    `descriptors` (raw uint8 [N, 128]) with `width` / `height`;
optionally with a camera: `camera` = {"model", "width", "height", "params"}
(COLMAP order; a known camera) or `focal_px` (a known focal, principal point at
the centre). Features without a camera are localized with a guessed focal
(P4Pf), as the workflow does for photos without EXIF.

Bad requests get a 4xx with a one-line {"error": reason}: 404 unknown scene,
413 upload or image too large, 415 not a JPEG / PNG, 400 malformed features
or camera, 401 missing / invalid API key, 403 key not valid for the scene;
503 when a scene has no map in service. Uploads are bounded
(--max-upload-mb; bodies are read in chunks and refused once over the limit).

Native localization runs in a thread pool of --workers threads (the native
code releases the GIL, and every thread shares the one loaded map); SIFT runs
in a process pool of the same size (pycolmap holds the GIL while it
extracts). The event loop only reads bodies and writes responses.
"""

from __future__ import annotations

import asyncio
import binascii
import concurrent.futures
import dataclasses
import json
import logging
import multiprocessing
import os
import time
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any

import numpy as np
import pybase64
from fastapi import FastAPI, Request
from fastapi.responses import FileResponse, JSONResponse, Response
from fastapi.staticfiles import StaticFiles
from starlette.datastructures import UploadFile

from ..api import DESCRIPTOR_SIZE, Camera
from ..features import FeatureOptions, ImageError, check_image
from .metrics import Metrics
from .registry import MapRegistry

LOGGER = logging.getLogger("hybridmap.service")
STATIC = Path(__file__).resolve().parent / "static"
IMAGE_TYPES = ("image/jpeg", "image/png")


@dataclasses.dataclass(frozen=True)
class ServiceConfig:
    maps_dir: Path
    root: Path | None = None
    workers: int = 2
    auth: dict[str, tuple[str, ...]] | None = None  # scene (or "*") -> API keys; None: no auth
    max_upload_bytes: int = 20 * 1024 * 1024
    max_pixels: int = 40_000_000
    max_features: int = 65536
    poll_interval: float = 1.0
    feature_options: FeatureOptions | None = None


class ApiError(Exception):
    def __init__(self, status: int, reason: str, headers: dict[str, str] | None = None):
        super().__init__(reason)
        self.status, self.reason, self.headers = status, reason, headers


def load_auth(path: str | Path) -> dict[str, tuple[str, ...]]:
    """keys.yaml: `{scene: [key, ...], "*": [key, ...]}`; "*" keys open every scene."""
    import yaml

    with open(path) as handle:
        data = yaml.safe_load(handle) or {}
    if not isinstance(data, dict) or not all(
        isinstance(keys, list) and all(isinstance(k, str) and k for k in keys) for keys in data.values()
    ):
        raise ValueError(f"{path}: expected a mapping of scene names to lists of API keys")
    return {str(scene): tuple(keys) for scene, keys in data.items()}


# ---------------------------------------------------------------- request parsing (worker threads)


def _decode_array(value: Any, dtype: np.dtype, columns: int, what: str) -> np.ndarray:
    if isinstance(value, str):
        try:
            raw = pybase64.b64decode(value, validate=True)
        except (binascii.Error, ValueError):
            raise ApiError(400, f"malformed features: {what} is not valid base64") from None
        return _from_bytes(raw, dtype, columns, what)
    if isinstance(value, (bytes, bytearray)):
        return _from_bytes(bytes(value), dtype, columns, what)
    if not isinstance(value, list):
        raise ApiError(400, f"malformed features: {what} must be a list of rows or a base64 string")
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ApiError(400, f"malformed features: {what} must be a list of rows of numbers") from None
    if array.size == 0:
        array = array.reshape(0, columns)
    if array.ndim != 2:
        raise ApiError(400, f"malformed features: {what} must be a 2-D list, got shape {list(array.shape)}")
    if array.shape[1] != columns:
        if what == "descriptors":
            raise ApiError(400, f"wrong descriptor size: {array.shape[1]}, expected {DESCRIPTOR_SIZE} (SIFT)")
        raise ApiError(400, f"malformed features: {what} rows must have {columns} values, got {array.shape[1]}")
    return array


def _from_bytes(raw: bytes, dtype: np.dtype, columns: int, what: str) -> np.ndarray:
    if raw[:6] == b"\x93NUMPY":
        import io

        try:
            array = np.load(io.BytesIO(raw), allow_pickle=False)
        except Exception:
            raise ApiError(400, f"malformed features: {what} is not a readable .npy array") from None
        if array.ndim != 2:
            raise ApiError(400, f"malformed features: {what} must be 2-D, got shape {list(array.shape)}")
        if array.shape[1] != columns:
            if what == "descriptors":
                raise ApiError(400, f"wrong descriptor size: {array.shape[1]}, expected {DESCRIPTOR_SIZE} (SIFT)")
            raise ApiError(400, f"malformed features: {what} must have {columns} columns")
        return array
    item = np.dtype(dtype).itemsize * columns
    if len(raw) % item:
        if what == "descriptors" and len(raw) % np.dtype(dtype).itemsize == 0:
            raise ApiError(400, f"wrong descriptor size: {len(raw)} bytes is not a multiple of {DESCRIPTOR_SIZE}")
        raise ApiError(400, f"malformed features: {what} has {len(raw)} bytes, not a multiple of {item}")
    return np.frombuffer(raw, dtype=np.dtype(dtype).newbyteorder("<")).reshape(-1, columns)


def _int_field(fields: dict[str, Any], name: str) -> int | None:
    value = fields.get(name)
    if value is None or value == "":
        return None
    try:
        number = int(value)
    except (TypeError, ValueError):
        raise ApiError(400, f"malformed camera: {name} must be an integer, got {str(value)[:40]!r}") from None
    if number <= 0:
        raise ApiError(400, f"malformed camera: {name} must be positive, got {number}")
    return number


def _camera(fields: dict[str, Any], width: int | None, height: int | None) -> Camera | None:
    """The camera a request gives (`camera` object or `focal_px`), else None."""
    camera = fields.get("camera")
    if isinstance(camera, str) and camera:
        try:
            camera = json.loads(camera)
        except ValueError:
            raise ApiError(400, "malformed camera: `camera` is not JSON") from None
    if camera:
        if not isinstance(camera, dict):
            raise ApiError(400, "malformed camera: expected {model, width, height, params}")
        try:
            return Camera(
                str(camera["model"]),
                int(camera["width"]),
                int(camera["height"]),
                tuple(float(p) for p in camera["params"]),
                str(camera.get("source", "known")),
            )
        except (KeyError, TypeError, ValueError) as err:
            raise ApiError(400, f"malformed camera: {str(err).splitlines()[0]}") from None
    focal = fields.get("focal_px")
    if focal not in (None, ""):
        try:
            focal = float(focal)
        except (TypeError, ValueError):
            raise ApiError(400, "malformed camera: focal_px must be a number") from None
        if not np.isfinite(focal) or focal <= 0:
            raise ApiError(400, "malformed camera: focal_px must be positive")
        if width is None or height is None:
            raise ApiError(400, "malformed camera: focal_px needs width and height")
        return Camera.guess(width, height, focal, source="known")
    return None


def _features_request(fields: dict[str, Any], max_features: int) -> tuple[np.ndarray, np.ndarray, Camera]:
    if "keypoints" not in fields or "descriptors" not in fields:
        raise ApiError(400, "malformed features: need both `keypoints` and `descriptors` (or an `image`)")
    keypoints = _decode_array(fields["keypoints"], np.float32, 2, "keypoints")
    descriptors = _decode_array(fields["descriptors"], np.uint8, DESCRIPTOR_SIZE, "descriptors")
    if len(keypoints) != len(descriptors):
        raise ApiError(400, f"malformed features: {len(keypoints)} keypoints but {len(descriptors)} descriptors")
    if len(keypoints) > max_features:
        raise ApiError(413, f"too many features: {len(keypoints)} > {max_features}")
    if not np.isfinite(keypoints).all():
        raise ApiError(400, "malformed features: keypoints must be finite")
    if descriptors.dtype != np.uint8:
        if descriptors.size and (
            descriptors.min() < 0 or descriptors.max() > 255 or not np.array_equal(descriptors, np.round(descriptors))
        ):
            raise ApiError(400, "malformed features: descriptors must be integers in [0, 255] (COLMAP's uint8 SIFT)")
        descriptors = descriptors.astype(np.uint8)
    keypoints = np.ascontiguousarray(keypoints, dtype=np.float32)
    width, height = _int_field(fields, "width"), _int_field(fields, "height")
    camera = _camera(fields, width, height)
    if camera is None:
        if width is None or height is None:
            raise ApiError(400, "malformed features: give the image `width` and `height` (or a `camera`)")
        camera = Camera.guess(width, height)
    return keypoints, np.ascontiguousarray(descriptors), camera


# ---------------------------------------------------------------- feature extraction (worker processes)


def _init_extraction_worker(parent: int) -> None:
    """Imports pycolmap once, and exits the worker if the service dies (a
    killed service must not leave extraction processes behind)."""
    import os
    import threading

    import pycolmap  # noqa: F401

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(0)

    threading.Thread(target=watch, daemon=True).start()


def _extract_in_worker(data: bytes, options: FeatureOptions | None, max_pixels: int) -> dict[str, Any]:
    from ..features import extract_features

    start = time.perf_counter()
    features = extract_features(data, options, max_pixels=max_pixels)
    return {
        "keypoints": features.keypoints,
        "descriptors": features.descriptors,
        "camera": features.camera,
        "width": features.width,
        "height": features.height,
        "ms": 1e3 * (time.perf_counter() - start),
    }


# ---------------------------------------------------------------- the app


class Service:
    def __init__(self, config: ServiceConfig):
        self.config = config
        self.metrics = Metrics()
        self.registry = MapRegistry(config.maps_dir, config.root, config.poll_interval, self._on_load)
        self.threads = concurrent.futures.ThreadPoolExecutor(config.workers, thread_name_prefix="localize")
        self._processes: concurrent.futures.ProcessPoolExecutor | None = None
        if config.auth is not None:
            self._key_scenes: dict[str, set[str]] = {}
            for scene, keys in config.auth.items():
                for key in keys:
                    self._key_scenes.setdefault(key, set()).add(scene)

    def _on_load(self, scene: str, version: str, ok: bool, reason: str) -> None:
        entry = self.registry.get(scene) if ok else None
        self.metrics.record_load(
            scene, version, ok, entry.map.num_points if entry else 0, entry.map.size_bytes if entry else 0
        )

    @property
    def processes(self) -> concurrent.futures.ProcessPoolExecutor:
        if self._processes is None:
            self._processes = concurrent.futures.ProcessPoolExecutor(
                self.config.workers,
                mp_context=multiprocessing.get_context("spawn"),
                initializer=_init_extraction_worker,
                initargs=(os.getpid(),),
            )
        return self._processes

    def close(self) -> None:
        self.registry.stop()
        self.threads.shutdown(wait=False, cancel_futures=True)
        if self._processes is not None:
            self._processes.shutdown(wait=True, cancel_futures=True)

    # ------------------------------------------------------------ checks
    def authorize(self, request: Request, scene: str) -> None:
        if self.config.auth is None:
            return
        key = request.headers.get("x-api-key")
        auth = request.headers.get("authorization", "")
        if key is None and auth.lower().startswith("bearer "):
            key = auth[7:].strip()
        if not key:
            raise ApiError(401, "API key required (X-API-Key header)", {"WWW-Authenticate": "Bearer"})
        scenes = self._key_scenes.get(key)
        if scenes is None:
            raise ApiError(401, "invalid API key", {"WWW-Authenticate": "Bearer"})
        if scene not in scenes and "*" not in scenes:
            raise ApiError(403, f"API key not valid for scene {scene}")

    def scene_entry(self, scene: str):
        entry = self.registry.get(scene)
        if entry is None:
            if self.registry.known(scene) or scene in self.registry.published_scenes():
                raise ApiError(
                    503, f"scene {scene} has no map in service: {self.registry.errors().get(scene, 'loading')}"
                )
            raise ApiError(404, f"unknown scene {scene}")
        return entry

    async def read_body(self, request: Request) -> bytes:
        limit = self.config.max_upload_bytes
        length = request.headers.get("content-length")
        if length is not None:
            try:
                if int(length) > limit:
                    raise ApiError(413, f"upload too large: {int(length)} bytes > {limit}")
            except ValueError:
                raise ApiError(400, "invalid Content-Length") from None
        chunks, size = [], 0
        async for chunk in request.stream():
            size += len(chunk)
            if size > limit:
                raise ApiError(413, f"upload too large: more than {limit} bytes")
            chunks.append(chunk)
        return b"".join(chunks)

    async def parse(self, request: Request, body: bytes) -> tuple[str, dict[str, Any]]:
        """('image', {'image': bytes, ...fields}) or ('features', fields); query
        parameters (e.g. ?focal_px=...) are fields too, the body's win."""
        kind, fields = await self._parse_body(request, body)
        return kind, {**dict(request.query_params), **fields}

    async def _parse_body(self, request: Request, body: bytes) -> tuple[str, dict[str, Any]]:
        content_type = request.headers.get("content-type", "").split(";")[0].strip().lower()
        if content_type in IMAGE_TYPES or content_type == "application/octet-stream":
            return "image", {"image": body}
        if content_type == "application/json":
            try:
                fields = json.loads(body)
            except ValueError:
                raise ApiError(400, "malformed request: body is not JSON") from None
            if not isinstance(fields, dict):
                raise ApiError(400, "malformed request: expected a JSON object")
            if "image" in fields:
                try:
                    fields["image"] = pybase64.b64decode(fields["image"], validate=True)
                except (binascii.Error, ValueError, TypeError):
                    raise ApiError(400, "malformed request: `image` is not base64") from None
                return "image", fields
            return "features", fields
        if content_type == "multipart/form-data":

            async def receive() -> dict[str, Any]:
                return {"type": "http.request", "body": body, "more_body": False}

            replay = Request(request.scope, receive)
            try:
                form = await replay.form(max_files=4, max_fields=32, max_part_size=self.config.max_upload_bytes)
            except Exception as err:
                raise ApiError(400, f"malformed multipart body ({type(err).__name__})") from None
            fields: dict[str, Any] = {}
            for name, value in form.multi_items():
                fields[name] = await value.read() if isinstance(value, UploadFile) else value
            await form.close()
            if "image" in fields:
                if not isinstance(fields["image"], bytes):
                    raise ApiError(415, "not an image: `image` must be a file upload")
                return "image", fields
            return "features", fields
        if not content_type:
            raise ApiError(415, "missing Content-Type: send a JPEG / PNG photo or features")
        raise ApiError(
            415,
            f"unsupported Content-Type {content_type}: send image/jpeg, image/png, "
            "multipart/form-data or application/json",
        )

    # ------------------------------------------------------------ localize
    async def localize(self, request: Request, scene: str) -> dict[str, Any]:
        t0 = time.perf_counter()
        entry = self.scene_entry(scene)
        self.authorize(request, scene)
        body = await self.read_body(request)
        kind, fields = await self.parse(request, body)
        loop = asyncio.get_running_loop()
        timings: dict[str, float] = {}
        image_size = None
        if kind == "image":
            data = fields["image"]
            try:
                _, width, height = check_image(data, self.config.max_pixels)
            except ImageError as err:
                status = 413 if str(err).startswith("image too large") else 415
                raise ApiError(status, str(err)) from None
            image_size = (width, height)
            given = _camera(fields, width, height)
            t1 = time.perf_counter()
            try:
                extracted = await loop.run_in_executor(
                    self.processes, _extract_in_worker, data, self.config.feature_options, self.config.max_pixels
                )
            except ImageError as err:
                raise ApiError(415, str(err)) from None
            timings["features"] = 1e3 * (time.perf_counter() - t1)
            keypoints, descriptors = extracted["keypoints"], extracted["descriptors"]
            camera = given or extracted["camera"]
            if (camera.width, camera.height) != image_size:
                raise ApiError(400, f"malformed camera: {camera.width}x{camera.height}, image is {width}x{height}")
            job = lambda: (keypoints, descriptors, camera, entry.map.localize(keypoints, descriptors, camera))  # noqa: E731
        else:
            max_features = self.config.max_features

            def job():
                kp, desc, cam = _features_request(fields, max_features)
                return kp, desc, cam, entry.map.localize(kp, desc, cam)

        t2 = time.perf_counter()
        try:
            keypoints, descriptors, camera, result = await loop.run_in_executor(self.threads, job)
        except ValueError as err:  # the API's own validation (camera, arrays)
            raise ApiError(400, f"malformed request: {str(err).splitlines()[0]}") from None
        timings["localize"] = 1e3 * (time.perf_counter() - t2)
        self.metrics.record_query(scene, result.registered)
        out = result.to_dict()
        out["timings_ms"].update({k: round(v, 3) for k, v in timings.items()})
        out["timings_ms"]["request"] = round(1e3 * (time.perf_counter() - t0), 3)
        out.update(
            {
                "scene": scene,
                "map_version": entry.version,
                "input": kind,
                "camera": camera.to_dict(),
                "image_size": list(image_size) if image_size else [camera.width, camera.height],
            }
        )
        self.metrics.latency.labels(scene, kind).observe(time.perf_counter() - t0)
        return out


def _endpoint(path: str) -> str:
    if path.startswith("/v1/scenes/"):
        return "localize" if path.endswith("/localize") else "scene_map"
    return {"/": "page", "/v1/scenes": "scenes", "/healthz": "healthz", "/metrics": "metrics"}.get(
        path, "static" if path.startswith("/static/") else "other"
    )


class CountRequests:
    """ASGI middleware counting every HTTP response by endpoint and status."""

    def __init__(self, app: Any, metrics: Metrics):
        self.app, self.metrics = app, metrics

    async def __call__(self, scope: dict, receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        status = [500]

        async def send_status(message: dict) -> None:
            if message["type"] == "http.response.start":
                status[0] = message["status"]
            await send(message)

        try:
            await self.app(scope, receive, send_status)
        finally:
            self.metrics.requests.labels(_endpoint(scope["path"]), str(status[0])).inc()


def create_app(config: ServiceConfig) -> FastAPI:
    service = Service(config)

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        await asyncio.get_running_loop().run_in_executor(None, service.registry.refresh)
        service.registry.start()
        yield
        service.close()

    app = FastAPI(title="hybridmap localization service", lifespan=lifespan, description=__doc__.split("\n\n")[0])
    app.state.service = service

    app.add_middleware(CountRequests, metrics=service.metrics)

    @app.exception_handler(ApiError)
    async def api_error(request: Request, err: ApiError):
        return JSONResponse({"error": err.reason}, status_code=err.status, headers=err.headers)

    @app.exception_handler(Exception)
    async def internal_error(request: Request, err: Exception):
        LOGGER.exception("internal error on %s", request.url.path)
        return JSONResponse({"error": f"internal error: {type(err).__name__}"}, status_code=500)

    @app.get("/", include_in_schema=False)
    async def page():
        return FileResponse(STATIC / "index.html")

    app.mount("/static", StaticFiles(directory=STATIC), name="static")

    @app.get("/healthz")
    async def healthz():
        published = set(service.registry.published_scenes())
        loaded = service.registry.snapshot()
        missing = sorted(published - set(loaded))
        body = {
            "status": "ok" if not missing else "degraded",
            "scenes": len(loaded),
            "missing": missing,
            "errors": service.registry.errors(),
        }
        return JSONResponse(body, status_code=200 if not missing else 503)

    @app.get("/metrics")
    async def metrics():
        return Response(service.metrics.render(), media_type=Metrics.content_type)

    @app.get("/v1/scenes")
    async def scenes():
        loaded = service.registry.snapshot()
        errors = service.registry.errors()
        out = []
        for scene in sorted(set(loaded) | set(errors) | set(service.registry.published_scenes())):
            entry = loaded.get(scene)
            item = {
                "scene": scene,
                "loaded": entry is not None,
                "error": errors.get(scene),
                "auth": config.auth is not None,
            }
            if entry is not None:
                item.update(entry.map.describe())
                item["loaded_at"] = entry.loaded_at
                item.pop("path", None)
            out.append(item)
        return {"scenes": out}

    @app.get("/v1/scenes/{scene}/map")
    async def scene_map(scene: str, request: Request):
        entry = service.scene_entry(scene)
        service.authorize(request, scene)
        return {"scene": scene, "map_version": entry.version, **entry.map.top_down()}

    @app.post("/v1/scenes/{scene}/localize")
    async def localize(scene: str, request: Request):
        return JSONResponse(await service.localize(request, scene))

    return app
