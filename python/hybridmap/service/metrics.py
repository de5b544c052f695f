"""Prometheus metrics of the service (text format at GET /metrics)."""

from __future__ import annotations

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram, generate_latest
from prometheus_client.exposition import CONTENT_TYPE_LATEST

LATENCY_BUCKETS = (0.005, 0.01, 0.015, 0.025, 0.04, 0.06, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0)


class Metrics:
    content_type = CONTENT_TYPE_LATEST

    def __init__(self) -> None:
        self.registry = CollectorRegistry()
        r = self.registry
        self.requests = Counter("hybridmap_requests", "HTTP requests by endpoint and status code",
                                ["endpoint", "status"], registry=r)
        self.latency = Histogram("hybridmap_localize_latency_seconds",
                                 "Latency of answered localization requests (whole request)",
                                 ["scene", "input"], buckets=LATENCY_BUCKETS, registry=r)
        self.queries = Counter("hybridmap_localizations", "Localized queries by scene and outcome",
                               ["scene", "registered"], registry=r)
        self.registered_fraction = Gauge("hybridmap_registered_fraction",
                                         "Fraction of localized queries that registered, since start",
                                         ["scene"], registry=r)
        self.reloads = Counter("hybridmap_map_reloads", "Map loads by scene and result (ok / failed)",
                               ["scene", "result"], registry=r)
        self.map_info = Gauge("hybridmap_map_info", "The map version in service (value 1)",
                              ["scene", "version"], registry=r)
        self.map_points = Gauge("hybridmap_map_points", "Points of the map in service", ["scene"], registry=r)
        self.map_bytes = Gauge("hybridmap_map_bytes", "Bytes of the map file in service", ["scene"], registry=r)
        self._counts: dict[str, list[int]] = {}

    def record_query(self, scene: str, registered: bool) -> None:
        self.queries.labels(scene, "true" if registered else "false").inc()
        counts = self._counts.setdefault(scene, [0, 0])
        counts[0] += 1
        counts[1] += int(registered)
        self.registered_fraction.labels(scene).set(counts[1] / counts[0])

    def record_load(self, scene: str, version: str, ok: bool, map_points: int = 0, map_bytes: int = 0) -> None:
        self.reloads.labels(scene, "ok" if ok else "failed").inc()
        if ok:
            for labels in list(self.map_info._metrics):  # one version per scene
                if labels[0] == scene:
                    self.map_info.remove(*labels)
            self.map_info.labels(scene, version).set(1)
            self.map_points.labels(scene).set(map_points)
            self.map_bytes.labels(scene).set(map_bytes)

    def render(self) -> bytes:
        return generate_latest(self.registry)
