"""Benchmark of the localization service (`hybridmap serve`) on a real scene's map.

Publishes the scene's map as the nightly rebuild does (into a temporary
maps/), starts the service on 127.0.0.1, and drives it with N concurrent
clients (default 1, 4, 16), each on one keep-alive connection, for a bounded
number of requests:
  - features uploaded: the scene's query features (queries.h5) as JSON with
    base64 arrays and the query's camera (what a client extracting its own
    SIFT sends), the same as multipart/form-data with raw binary parts
    (`multipart` rows) and as an .npz archive (`npz` rows, Content-Type
    application/x-npz: nothing to decode, what the README recommends);
  - images uploaded: the query photos (JPEG), SIFT on the server (bounded to
    --image-requests, these take seconds each on 2 cores);
then, with 4 clients on npz features, publishes a new version of the map a
quarter of the way in, goes on until the new version has answered a quarter
of the requests too, and counts the requests that fail across the switch.

Reports per run p50 / p99 latency, throughput, errors, the server's resident
memory with no map and with the map loaded, and the reload. The map comes from
--results (default /work/cache/op/results/{scene}/map.h5; if only the stage
inputs are there, it is compressed with the schema's defaults). Last line:

    clients=4 p50_ms=.. p99_ms=.. rps=.. errors=.. reload_failed=..

(npz features uploaded, 4 clients). Target: p50 <= 25 ms, p99 <= 60 ms, zero
errors, zero failed across the reload, on 2 cores.

    .venv/bin/python tests/benchmarks/bench_service.py [--scene fountain] [--requests 400]
"""

import argparse
import base64
import http.client
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import h5py
import numpy as np

ROOT = Path(__file__).resolve().parents[2]
for _path in ("python", "ops", "workflow/lib"):
    sys.path.insert(0, str(ROOT / _path))

from hybridmap.api import iter_queries  # noqa: E402

CACHE = Path("/work/cache/op/results")
SHARED = ROOT.parent / "shared" / "data"
IMAGE_FOLDERS = {
    "fountain": "strecha-fountain-P11",
    "entry": "strecha-entry-P10",
    "temple": "middlebury-templeRing",
    "dtu": "dtu-scan37",
}


def prepare_map(results: Path, work: Path, budget: float | None) -> Path:
    if (results / "map.h5").is_file():
        return results / "map.h5"
    inputs = {name: results / f"{name}.h5" for name in ("scene", "descriptors", "words", "vocabulary")}
    missing = [str(p) for p in inputs.values() if not p.is_file()]
    if missing:
        raise SystemExit(f"no map.h5 in {results} and no stage inputs to build one: missing {missing}")
    output = work / "map.h5"
    command = [
        str(ROOT / "plugins" / "build" / "bin" / "compress"),
        *[f"--{k}={v}" for k, v in inputs.items()],
        f"--output={output}",
        # The schema's default budget (1.5%) unless --budget says otherwise.
        *([f"--compression.budget={budget}"] if budget is not None else []),
    ]
    print("compressing:", " ".join(command), flush=True)
    subprocess.run(command, check=True, capture_output=True)
    return output


def publish(root: Path, scene: str, map_path: Path, vocabulary: Path) -> str:
    from publish_map import PublishOptions, publish as publish_map

    options = PublishOptions.from_config({})
    return publish_map(scene, map_path, None, options, root=root, force=True, vocabulary_path=vocabulary).current


def start_server(maps: Path, port: int, workers: int, log: Path) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(ROOT / "python")}
    process = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "hybridmap",
            "serve",
            "--maps",
            str(maps),
            "--port",
            str(port),
            "--workers",
            str(workers),
            "--poll-interval",
            "0.5",
            "--log-level",
            "warning",
        ],
        stdout=open(log, "w"),
        stderr=subprocess.STDOUT,
        env=env,
    )
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:
        if process.poll() is not None:
            raise SystemExit(f"server exited: {log.read_text()[-2000:]}")
        try:
            status, _ = request(port, "GET", "/healthz")
            if status == 200:
                return process
        except OSError:
            pass
        time.sleep(0.3)
    process.kill()
    raise SystemExit("server did not start")


def stop_server(process: subprocess.Popen) -> None:
    process.send_signal(signal.SIGTERM)
    try:
        process.wait(timeout=30)
    except subprocess.TimeoutExpired:
        process.kill()


def request(port, method, path, body=None, headers=None, connection=None):
    conn = connection or http.client.HTTPConnection("127.0.0.1", port, timeout=300)
    conn.request(method, path, body=body, headers=headers or {})
    response = conn.getresponse()
    data = response.read()
    if connection is None:
        conn.close()
    return response.status, data


def cpu_seconds(pid: int) -> float:
    """CPU time of the server and its extraction processes so far."""
    import psutil

    process = psutil.Process(pid)
    total = sum(process.cpu_times()[:2])
    for child in process.children(recursive=True):
        try:
            total += sum(child.cpu_times()[:2])
        except psutil.Error:
            pass
    return total


def rss_mb(pid: int) -> float:
    import psutil

    return psutil.Process(pid).memory_info().rss / 2**20


def multipart_features(keypoints, descriptors, camera) -> tuple[bytes, str]:
    """The features as multipart/form-data with raw binary parts (no base64:
    what a client sends when the upload should cost the server nothing)."""
    boundary = "hybridmap-bench-boundary"
    parts = []
    for name, data, kind in (
        ("keypoints", keypoints.astype("<f4").tobytes(), "application/octet-stream"),
        ("descriptors", descriptors.astype(np.uint8).tobytes(), "application/octet-stream"),
        ("camera", json.dumps(camera.to_dict()).encode(), None),
    ):
        header = f'--{boundary}\r\nContent-Disposition: form-data; name="{name}"'
        header += f'; filename="{name}.bin"\r\nContent-Type: {kind}\r\n\r\n' if kind else "\r\n\r\n"
        parts.append(header.encode() + data + b"\r\n")
    body = b"".join(parts) + f"--{boundary}--\r\n".encode()
    return body, f"multipart/form-data; boundary={boundary}"


def npz_features(keypoints, descriptors, camera) -> tuple[bytes, str]:
    """The features as an .npz archive (np.savez; what the README recommends
    to clients that extract their own SIFT: nothing to decode on the server)."""
    import io

    buffer = io.BytesIO()
    np.savez(
        buffer,
        keypoints=keypoints.astype(np.float32),
        descriptors=descriptors.astype(np.uint8),
        camera=json.dumps(camera.to_dict()),
    )
    return buffer.getvalue(), "application/x-npz"


def run_clients(port, scene, bodies, clients, total, on_progress=None, until=None, max_seconds=300.0):
    """`total` requests spread over `clients` threads, and more while
    `until(versions)` is false (at most `max_seconds`); returns latencies (s),
    errors (non-200 or exceptions), elapsed seconds, versions seen."""
    latencies, errors, versions, native = [], [], [], []
    lock = threading.Lock()
    counter = iter(range(1 << 62))
    path = f"/v1/scenes/{scene}/localize"
    deadline = time.monotonic() + max_seconds

    def client():
        conn = http.client.HTTPConnection("127.0.0.1", port, timeout=300)
        while True:
            with lock:
                k = next(counter)
                more = until is not None and not until(versions) and time.monotonic() < deadline
            if k >= total and not more:
                break
            body, content_type = bodies[k % len(bodies)]
            start = time.perf_counter()
            try:
                status, data = request(port, "POST", path, body, {"Content-Type": content_type}, conn)
                elapsed = time.perf_counter() - start
                with lock:
                    if status == 200:
                        answer = json.loads(data)
                        latencies.append(elapsed)
                        versions.append(answer["map_version"])
                        native.append(answer["timings_ms"]["total"])
                    else:
                        errors.append(f"{status} {data[:120]!r}")
            except (OSError, http.client.HTTPException) as err:
                with lock:
                    errors.append(repr(err))
                conn.close()
                conn = http.client.HTTPConnection("127.0.0.1", port, timeout=300)
            if on_progress:
                on_progress(len(latencies) + len(errors))
        conn.close()

    threads = [threading.Thread(target=client) for _ in range(clients)]
    start = time.perf_counter()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return latencies, errors, time.perf_counter() - start, versions, native


def summary(latencies, errors, elapsed, versions=(), native=()):
    ms = np.array(latencies) * 1e3 if latencies else np.array([np.nan])
    return {
        "p50_ms": float(np.percentile(ms, 50)),
        "p99_ms": float(np.percentile(ms, 99)),
        "rps": len(latencies) / elapsed if elapsed > 0 else 0.0,
        "errors": len(errors),
        "n": len(latencies),
        "native_p50_ms": float(np.median(native)) if len(native) else float("nan"),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scene", default="temple", help="fountain, entry, temple or dtu (cached results)")
    parser.add_argument(
        "--budget",
        type=float,
        help="compression.budget if the map must be built (default: the schema's)",
    )
    parser.add_argument("--results", type=Path, help="folder with map.h5 (or its inputs), vocabulary.h5, queries.h5")
    parser.add_argument("--clients", default="1,4,16")
    parser.add_argument("--requests", type=int, default=400, help="feature requests per client count")
    parser.add_argument("--image-requests", type=int, default=8, help="photo requests per client count (1 and 4)")
    parser.add_argument("--reload-requests", type=int, default=400)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--port", type=int, default=8391)
    args = parser.parse_args()
    results = args.results or CACHE / args.scene
    clients = [int(c) for c in args.clients.split(",")]

    work = Path(tempfile.mkdtemp(prefix="bench-service-"))
    try:
        map_path = prepare_map(results, work, args.budget)
        vocabulary = results / "vocabulary.h5"
        queries = list(iter_queries(results / "queries.h5"))
        feature_bodies, multipart_bodies, npz_bodies = [], [], []
        for _, name, camera, keypoints, descriptors in queries:
            if camera is None or not len(keypoints):
                continue
            multipart_bodies.append(multipart_features(keypoints, descriptors, camera))
            npz_bodies.append(npz_features(keypoints, descriptors, camera))
            feature_bodies.append(
                (
                    json.dumps(
                        {
                            "keypoints": base64.b64encode(keypoints.astype("<f4").tobytes()).decode(),
                            "descriptors": base64.b64encode(descriptors.tobytes()).decode(),
                            "camera": camera.to_dict(),
                        }
                    ).encode(),
                    "application/json",
                )
            )
        image_dir = SHARED / IMAGE_FOLDERS.get(args.scene, args.scene) / "images"
        image_bodies = [
            ((image_dir / name).read_bytes(), "image/jpeg") for _, name, *_ in queries if (image_dir / name).is_file()
        ]
        with h5py.File(map_path, "r") as f:
            attrs = {k: f.attrs[k] for k in ("num_full_points", "num_compressed_points", "bytes_used", "method")}
        features = np.mean([len(q[3]) for q in queries])
        print(
            f"scene {args.scene}: map {map_path} ({attrs}), {len(feature_bodies)} queries, "
            f"{features:.0f} features each on average, {len(image_bodies)} photos; workers {args.workers}; "
            f"cores {os.cpu_count()}, load average {os.getloadavg()[0]:.1f}",
            flush=True,
        )

        # Memory: the service started on an empty maps/, then the map published
        # into it and loaded by the background reload.
        root = work / "root"
        (root / "maps").mkdir(parents=True)
        server = start_server(root / "maps", args.port, args.workers, work / "server.log")
        try:
            for _ in range(3):  # a few requests, so that the empty server is warm too
                request(args.port, "GET", "/v1/scenes")
            base_rss = rss_mb(server.pid)
            first = publish(root, args.scene, map_path, vocabulary)
            deadline = time.monotonic() + 120
            while time.monotonic() < deadline:
                scenes = json.loads(request(args.port, "GET", "/v1/scenes")[1])["scenes"]
                if scenes and scenes[0].get("version") == first:
                    break
                time.sleep(0.2)
            else:
                raise SystemExit(f"the map was not loaded: {scenes}")
            for body, content_type in feature_bodies[:4]:  # warm-up
                request(args.port, "POST", f"/v1/scenes/{args.scene}/localize", body, {"Content-Type": content_type})
            loaded_rss = rss_mb(server.pid)
            print(
                f"server memory: {base_rss:.1f} MB without maps, {loaded_rss:.1f} MB with the map: "
                f"{loaded_rss - base_rss:.1f} MB per loaded map (map file {map_path.stat().st_size / 2**20:.2f} MB, "
                f"vocabulary {vocabulary.stat().st_size / 2**20:.2f} MB)",
                flush=True,
            )

            rows = []
            print(
                "native_ms: the localizer's own time per query (server side, median); cpu_ms: server CPU time "
                "per request (all threads and processes), what 2 idle cores would have to spend"
            )
            print(
                f"{'input':<9} {'clients':>7} {'requests':>8} {'p50_ms':>8} {'p99_ms':>8} {'rps':>7} {'errors':>6} "
                f"{'native_ms':>9} {'cpu_ms':>7}"
            )
            for input_kind, bodies, counts, total in (
                ("features", feature_bodies, clients, args.requests),
                ("multipart", multipart_bodies, clients, args.requests),
                ("npz", npz_bodies, clients, args.requests),
                ("images", image_bodies, [c for c in clients if c <= 4], args.image_requests),
            ):
                if not bodies:
                    print(f"{input_kind:<9} (no inputs)")
                    continue
                for c in counts:
                    cpu = cpu_seconds(server.pid)
                    s = summary(*run_clients(args.port, args.scene, bodies, c, total))
                    s["cpu_ms"] = 1e3 * (cpu_seconds(server.pid) - cpu) / max(s["n"] + s["errors"], 1)
                    rows.append((input_kind, c, s))
                    print(
                        f"{input_kind:<9} {c:>7} {s['n']:>8} {s['p50_ms']:>8.1f} {s['p99_ms']:>8.1f} "
                        f"{s['rps']:>7.1f} {s['errors']:>6} {s['native_p50_ms']:>9.1f} {s['cpu_ms']:>7.1f}",
                        flush=True,
                    )

            # Reload under load: publish a new version a quarter of the way in.
            second_map = work / "second.h5"
            shutil.copy(map_path, second_map)
            with h5py.File(second_map, "a") as f:
                f.attrs["bench_note"] = "republished"
            published = threading.Event()

            def on_progress(done):
                if done >= args.reload_requests // 4 and not published.is_set():
                    published.set()
                    threading.Thread(target=publish, args=(root, args.scene, second_map, vocabulary)).start()

            # The run goes on until the new version has answered a quarter of
            # the requests too, so that the switch happens under load.
            def switched_under_load(seen):
                return (
                    bool(seen)
                    and published.is_set()
                    and seen.count(seen[-1]) >= args.reload_requests // 4
                    and seen[-1] != first
                )

            latencies, errors, elapsed, versions, native = run_clients(
                args.port, args.scene, npz_bodies, 4, args.reload_requests, on_progress, until=switched_under_load
            )
            second = json.loads(request(args.port, "GET", "/v1/scenes")[1])["scenes"][0]["version"]
            switched = second != first and second in versions
            reload_summary = summary(latencies, errors, elapsed)
            print(
                f"reload under load (4 clients, {args.reload_requests} requests): {first} -> {second}, "
                f"switched during the run: {switched}, versions seen {sorted(set(versions))}, "
                f"failed {len(errors)}, p99 {reload_summary['p99_ms']:.1f} ms",
                flush=True,
            )
            if errors:
                print("  failures:", errors[:3])
        finally:
            stop_server(server)
        target = next((s for kind, c, s in rows if kind == "npz" and c == 4), None) or rows[0][2]
        print(
            f"clients=4 p50_ms={target['p50_ms']:.1f} p99_ms={target['p99_ms']:.1f} rps={target['rps']:.1f} "
            f"errors={target['errors']} reload_failed={len(errors) + (0 if switched else 1)}"
        )
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
