"""Structure-from-motion with pycolmap: SIFT, matching (exhaustive, by
retrieval, sequential, vocabulary tree or GPS; `auto` picks exhaustive or
retrieval by the image count), incremental or global (GLOMAP) mapping,
largest model, optional Sim3 alignment to reference poses.

Outputs a COLMAP binary model folder and the COLMAP database, both written
atomically. Unreadable or corrupt images are skipped with a warning that
names the file; a scene without any readable image is an error.

Adding photos: a copy of the last database and model is kept in
`<model>/../state/` (Snakemake deletes a rule's outputs before rerunning it).
When the new image set contains the old one and the feature and matching
settings are unchanged, only the new photos are extracted, only pairs that
involve them are matched (COLMAP skips pairs already in the database), and
the new photos are registered into the previous model (whichever mapper
built it) with triangulation and local bundle adjustment per photo, as
COLMAP's incremental mapper does, but without its final global bundle
adjustment unless `sfm.add_global_bundle_adjustment` is set. With the retrieval
matcher the new photos are matched with their `retrieval_neighbours`
best-ranked old photos and with each other only (retrieval_pairs.py). A
photo replaced by another under the same name (the state keeps the SHA-256
of every photo) or a removed photo rebuilds from scratch, as
`sfm.full_rebuild: true` does.
"""

import argparse
import hashlib
import json
import os
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

# numpy's OpenBLAS on one thread (unless the caller set it): the retrieval
# products are small (an image's descriptors x 64 centres), and threaded BLAS
# on them was 5-8x slower on the 2-core machine (70 ms vs 9 ms per image,
# README "SfM matching and mapping"). Read when numpy loads; COLMAP does not
# use it.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from config_defaults import block_defaults
from retrieval_pairs import RetrievalIndex, RetrievalOptions, build_vocabulary, retrieval_pairs
from scene_sources import IMAGE_EXTENSIONS, list_images
from stage_io import StageError, atomic_output, get_logger, remove_stale_temporaries, run_stage, setup_logging
from text_formats import Camera, FormatError, Pose, check_name, read_intrinsics, read_name_list, read_poses


@dataclass(frozen=True)
class SfmOptions:
    """Mirrors the `sfm` block of schemas/config.schema.yaml (defaults there)."""

    max_image_size: int
    max_num_features: int
    large_set_max_num_features: int
    matcher: str
    exhaustive_max_images: int
    retrieval_neighbours: int
    retrieval_vocabulary_size: int
    spatial_neighbours: int
    sequential_overlap: int
    vocab_tree_path: str | None
    min_registered_fraction: float
    refine_known_intrinsics: bool
    mapper: str
    full_rebuild: bool
    add_global_bundle_adjustment: bool
    seed: int
    mapping_threads: int
    max_alignment_error: float
    max_alignment_rotation_error: float

    @classmethod
    def from_config(cls, block: dict) -> "SfmOptions":
        return cls(**{**block_defaults("sfm"), **block})

    def retrieval(self) -> RetrievalOptions:
        return RetrievalOptions(self.retrieval_neighbours, self.retrieval_vocabulary_size, self.seed)

    def resolved_max_num_features(self, num_images: int) -> int:
        """SIFT features per mapping photo: `max_num_features`, at most
        `large_set_max_num_features` above `exhaustive_max_images` photos."""
        if num_images <= self.exhaustive_max_images:
            return self.max_num_features
        return min(self.max_num_features, self.large_set_max_num_features)

    def resolved_mapping_threads(self, num_threads: int) -> int:
        """Threads of the mapper: `mapping_threads`, or the rule's `num_threads` for 0."""
        return self.mapping_threads or num_threads

    def resolved_matcher(self, num_images: int) -> str:
        """`auto`: exhaustive up to `exhaustive_max_images` mapping images, retrieval above."""
        if self.matcher != "auto":
            return self.matcher
        return "exhaustive" if num_images <= self.exhaustive_max_images else "retrieval"


EXIF_ORIENTATION = 0x0112


def readable_images(scene: str, folder: Path, names: list[str]) -> list[str]:
    """Drops images that do not decode, with a warning naming each. Photos
    whose EXIF orientation asks for a rotation or mirroring are refused:
    COLMAP reads the stored pixels and ignores the tag, so a pose (and a
    known camera) would refer to the unrotated image, not the photo as shown."""
    from PIL import Image

    logger = get_logger()
    good, rotated = [], []
    for name in names:
        try:
            with Image.open(folder / name) as image:
                image.load()
                orientation = image.getexif().get(EXIF_ORIENTATION, 1)
            good.append(name)
        except Exception as err:  # PIL raises many types for corrupt data
            logger.warning("scene %s: skipping unreadable image %s: %s", scene, folder / name, err)
            continue
        if orientation not in (0, 1):
            rotated.append(f"{folder / name} (orientation {orientation})")
    if rotated:
        raise StageError(
            f"scene {scene}: {len(rotated)} photo(s) have an EXIF orientation that rotates or mirrors them: "
            f"{_some(rotated, 3)}; COLMAP ignores the tag, so poses would refer to the stored pixels. "
            "Rotate the pixels and reset the tag first (e.g. `exiftran -ai` or `mogrify -auto-orient`)"
        )
    return good


def file_digests(folder: Path, names: list[str]) -> dict[str, str]:
    """SHA-256 of each file's content, by name."""
    digests = {}
    for name in names:
        with open(folder / name, "rb") as handle:
            digests[name] = hashlib.file_digest(handle, "sha256").hexdigest()
    return digests


def check_query_overlap(
    scene: str, images: Path, image_names: list[str], queries: Path, query_names: list[str]
) -> None:
    """Query photos must not be mapping photos (the same file, or the same
    content under another name): a map scored on its own photos looks perfect."""
    mapping = {(images / name).resolve(): name for name in image_names}
    same = [
        f"{queries / name} = {images / mapping[(queries / name).resolve()]}"
        for name in query_names
        if (queries / name).resolve() in mapping
    ]
    if not same:
        by_size: dict[int, list[str]] = {}
        for name in image_names:
            by_size.setdefault((images / name).stat().st_size, []).append(name)
        candidates = [name for name in query_names if (queries / name).stat().st_size in by_size]
        if candidates:
            query_digests = file_digests(queries, candidates)
            sizes = {(queries / name).stat().st_size for name in candidates}
            same_size = [name for size in sizes for name in by_size[size]]
            mapping_digests = {digest: name for name, digest in file_digests(images, same_size).items()}
            same = [
                f"{queries / name} = {images / mapping_digests[digest]}"
                for name, digest in query_digests.items()
                if digest in mapping_digests
            ]
    if same:
        raise StageError(
            f"scene {scene}: {len(same)} query photo(s) in {queries} are also mapping photos: {_some(same, 3)}; "
            "a map must not be scored on the photos it was built from (to hold some out, list their names "
            "in a `queries` text file)"
        )


def check_image_folder(scene: str, folder: Path | None) -> list[str]:
    if folder is None:
        raise StageError(f"scene {scene}: no `images` folder configured")
    if not folder.is_dir():
        raise StageError(f"scene {scene}: image folder {folder} does not exist or is not a folder")
    names = list_images(folder)
    if not names:
        raise StageError(
            f"scene {scene}: image folder {folder} contains no images "
            f"(looked for {', '.join(sorted(IMAGE_EXTENSIONS))})"
        )
    return checked_names(scene, folder, names)


def checked_names(scene: str, folder: Path, names: list[str]) -> list[str]:
    """`names`, or StageError naming the scene and the first file whose name
    the text outputs cannot hold (a control character; text_formats.check_name)."""
    for name in names:
        try:
            check_name(name, f"image folder {folder}")
        except FormatError as err:
            raise StageError(f"scene {scene}: {err}") from err
    return names


def held_out_names(scene: str, queries: Path | None, image_names: list[str]) -> list[str]:
    """Names listed in a `queries` text file, which must exist among the images."""
    if queries is None or queries.is_dir():
        return []
    if not queries.is_file():
        raise StageError(f"scene {scene}: queries {queries} is neither a folder nor a list file")
    try:
        names = read_name_list(queries)
    except FormatError as err:
        raise StageError(f"scene {scene}: {err}") from err
    missing = sorted(set(names) - set(image_names))
    if missing:
        shown = ", ".join(missing[:10]) + (" ..." if len(missing) > 10 else "")
        raise StageError(
            f"scene {scene}: query list {queries} names {len(missing)} image(s) not in the image folder: {shown}"
        )
    return names


def _some(names: list[str], limit: int = 5) -> str:
    return ", ".join(names[:limit]) + (f" and {len(names) - limit} more" if len(names) > limit else "")


def check_intrinsics_cover(scene: str, path: Path, known: dict[str, Camera], names: list[str]) -> None:
    """Every mapping image must have a camera in `intrinsics` (known cameras
    are held fixed for all images or for none; a partial list is a mistake,
    typically a name spelt differently, such as .JPG for .jpg)."""
    missing = [name for name in names if name not in known]
    if not missing:
        return
    by_folded = {name.casefold(): name for name in known}
    hints = [f"{name} (listed as {by_folded[name.casefold()]})" for name in missing if name.casefold() in by_folded]
    raise StageError(
        f"scene {scene}: {path} has no camera for {len(missing)} of {len(names)} mapping image(s): "
        f"{_some(missing)}" + (f"; names differ only in case: {_some(hints, 3)}" if hints else "")
    )


def check_reference_poses(scene: str, path: Path, reference: dict[str, Pose], names: list[str]) -> None:
    """reference_poses must hold poses of at least 3 mapping images (Sim3)."""
    if not reference:
        raise StageError(f"scene {scene}: reference_poses {path} holds no poses (empty file?)")
    matched = set(reference) & set(names)
    if len(matched) < 3:
        unmatched = sorted(set(reference) - set(names))
        raise StageError(
            f"scene {scene}: reference_poses {path} names only {len(matched)} of the {len(names)} mapping "
            f"image(s); Sim3 alignment needs at least 3 (unmatched names: {_some(unmatched)})"
        )


def extraction_options(options: SfmOptions, num_threads: int, max_num_features: int | None = None):
    """SIFT extraction at `options`; `max_num_features` overrides options.max_num_features
    (mapping photos of a large set, SfmOptions.resolved_max_num_features)."""
    import pycolmap

    extraction = pycolmap.FeatureExtractionOptions()
    extraction.max_image_size = options.max_image_size
    extraction.sift.max_num_features = max_num_features or options.max_num_features
    extraction.num_threads = num_threads
    extraction.use_gpu = False
    return extraction


def extract_features(
    database: Path,
    image_dir: Path,
    names: list[str],
    options: SfmOptions,
    num_threads: int,
    per_image_cameras: bool,
    max_num_features: int | None = None,
) -> None:
    """SIFT features of `names` into `database`; at most `max_num_features` per photo
    (default options.max_num_features)."""
    import pycolmap

    camera_mode = pycolmap.CameraMode.PER_IMAGE if per_image_cameras else pycolmap.CameraMode.AUTO
    # Images (and their cameras) enter the database in name order first:
    # extract_features gives an image its id when its features are written,
    # in the order the extraction threads finish, and the mapper's result
    # depends on the ids. It keeps ids of images already in the database.
    with pycolmap.Database.open(database):
        pass  # creates an empty database, which import_images needs
    pycolmap.import_images(database, image_dir, camera_mode=camera_mode, image_names=sorted(names))
    pycolmap.extract_features(
        database,
        image_dir,
        image_names=names,
        camera_mode=camera_mode,
        extraction_options=extraction_options(options, num_threads, max_num_features),
        device=pycolmap.Device.cpu,
    )


def make_camera(camera: Camera, camera_id: int):
    import pycolmap

    return pycolmap.Camera(
        model=camera.model,
        width=camera.width,
        height=camera.height,
        params=list(camera.params),
        camera_id=camera_id,
        has_prior_focal_length=True,
    )


def apply_known_intrinsics(scene: str, database: Path, intrinsics: dict[str, Camera], intrinsics_path: Path) -> int:
    """Replaces the cameras of listed images by the known ones; returns the count."""
    import pycolmap

    count = 0
    with pycolmap.Database.open(database) as db:
        for image in db.read_all_images():
            known = intrinsics.get(image.name)
            if known is None:
                continue
            guessed = db.read_camera(image.camera_id)
            if (guessed.width, guessed.height) != (known.width, known.height):
                raise StageError(
                    f"scene {scene}: {intrinsics_path} gives {image.name} a size of "
                    f"{known.width}x{known.height}, but the image is {guessed.width}x{guessed.height}"
                )
            db.update_camera(make_camera(known, image.camera_id))
            count += 1
    return count


def matching_options(num_threads: int):
    import pycolmap

    matching = pycolmap.FeatureMatchingOptions()
    matching.num_threads = num_threads
    matching.use_gpu = False
    return matching


def verification_options(seed: int):
    """COLMAP's geometric verification with every pair's RANSAC seeded by
    `seed`: unseeded, a pair's samples come from the random state of
    whichever matching thread takes it, so the verified geometries (and the
    model) changed from run to run."""
    import pycolmap

    verification = pycolmap.TwoViewGeometryOptions()
    verification.ransac.random_seed = seed
    return verification


def check_gps(scene: str, database: Path) -> None:
    """matcher spatial needs an EXIF GPS position (COLMAP's pose prior) for
    every image: an image without one would never be matched."""
    import pycolmap

    with pycolmap.Database.open(database) as db:
        with_prior = {prior.corr_data_id.id for prior in db.read_all_pose_priors()}
        missing = sorted(image.name for image in db.read_all_images() if image.image_id not in with_prior)
        total = db.num_images()
    if missing:
        raise StageError(
            f"scene {scene}: sfm.matcher spatial pairs images by their EXIF GPS position, but "
            f"{len(missing)} of {total} image(s) carry none: {_some(missing)} (COLMAP reads a position from "
            "the EXIF GPS latitude, longitude and altitude tags); use matcher auto or retrieval for photos "
            "without GPS"
        )


def exhaustive_pairs(num_images: int) -> int:
    return num_images * (num_images - 1) // 2


def match_by_retrieval(
    scene: str,
    database: Path,
    options: SfmOptions,
    num_threads: int,
    previous_index: RetrievalIndex | None,
    new_names: list[str] | None,
) -> RetrievalIndex:
    """Ranks the images by tf-idf similarity (retrieval_pairs.py) and matches
    exactly the chosen pairs. `new_names`: only pairs that involve a new image
    (adding photos); `previous_index`: the vocabulary and word counts of the
    previous run, extended here by the new images. Returns the index."""
    import pycolmap

    logger = get_logger()
    retrieval = options.retrieval()
    with pycolmap.Database.open(database) as db:
        # By name (ids follow names only for images extracted together).
        images = sorted(((image.image_id, image.name) for image in db.read_all_images()), key=lambda i: i[1])
        spaced = [name for _, name in images if any(c.isspace() for c in name)]
        if spaced:
            raise StageError(
                f"scene {scene}: matcher retrieval hands COLMAP a pair list with names separated by spaces, "
                f"which {len(spaced)} photo name(s) contain: {_some(spaced, 3)}; rename them or use matcher exhaustive"
            )
        start = time.time()
        index = previous_index
        if index is None:
            try:
                vocabulary = build_vocabulary(db, [i for i, _ in images], retrieval.vocabulary_size, retrieval.seed)
            except ValueError as err:
                raise StageError(f"scene {scene}: {err}") from err
            index = RetrievalIndex.empty(vocabulary)
            logger.info(
                "retrieval vocabulary: a %d x %d word tree from the database's descriptors in %.2f s",
                vocabulary.branching,
                vocabulary.branching,
                time.time() - start,
            )
        start, before = time.time(), len(index.names)
        index.add_images(db, images)
        added = len(index.names) - before
        logger.info(
            "assigned words to %d image(s) in %.2f s (%.1f ms per image)",
            added,
            time.time() - start,
            1000 * (time.time() - start) / max(added, 1),
        )
    pairs = retrieval_pairs(index, retrieval.neighbours, new_names, options.exhaustive_max_images)
    logger.info(
        "retrieval: %d pairs (%s, top %d per image; exhaustive would be %d)",
        len(pairs),
        f"{len(new_names)} new image(s)" if new_names is not None else "all images",
        retrieval.neighbours,
        exhaustive_pairs(len(images)) - (0 if new_names is None else exhaustive_pairs(len(images) - len(new_names))),
    )
    if not pairs:  # no new photos
        return index
    with tempfile.TemporaryDirectory(prefix="retrieval-pairs-") as work_dir:
        pairing = pycolmap.ImportedPairingOptions()
        pairing.match_list_path = Path(work_dir) / "pairs.txt"
        pairing.match_list_path.write_text("".join(f"{a} {b}\n" for a, b in pairs))
        pycolmap.match_image_pairs(
            database,
            matching_options=matching_options(num_threads),
            pairing_options=pairing,
            verification_options=verification_options(options.seed),
            device=pycolmap.Device.cpu,
        )
    return index


def match_features(database: Path, matcher: str, options: SfmOptions, num_threads: int) -> None:
    """The pycolmap matchers that pick their own pairs (not retrieval)."""
    import pycolmap

    common = {
        "matching_options": matching_options(num_threads),
        "verification_options": verification_options(options.seed),
        "device": pycolmap.Device.cpu,
    }
    if matcher == "spatial":
        pairing = pycolmap.SpatialPairingOptions()
        pairing.max_num_neighbors = options.spatial_neighbours
        pycolmap.match_spatial(database, pairing_options=pairing, **common)
    elif matcher == "exhaustive":
        pycolmap.match_exhaustive(database, **common)
    elif matcher == "sequential":
        pairing = pycolmap.SequentialPairingOptions()
        pairing.overlap = options.sequential_overlap
        pycolmap.match_sequential(database, pairing_options=pairing, **common)
    elif matcher == "vocab_tree":
        if not options.vocab_tree_path or not Path(options.vocab_tree_path).is_file():
            raise StageError(
                f"sfm.vocab_tree_path {options.vocab_tree_path!r} is not a file (needed by matcher vocab_tree)"
            )
        pairing = pycolmap.VocabTreePairingOptions()
        pairing.vocab_tree_path = options.vocab_tree_path
        pycolmap.match_vocabtree(database, pairing_options=pairing, **common)
    else:
        raise StageError(f"sfm.matcher: unknown matcher {matcher!r}")


def incremental_options(options: SfmOptions, num_threads: int, fix_intrinsics: bool):
    """COLMAP's incremental pipeline options as the sfm block sets them."""
    import pycolmap

    pipeline = pycolmap.IncrementalPipelineOptions()
    pipeline.num_threads = num_threads
    pipeline.random_seed = options.seed
    if fix_intrinsics:
        pipeline.ba_refine_focal_length = False
        pipeline.ba_refine_principal_point = False
        pipeline.ba_refine_extra_params = False
    return pipeline


def register_new_images(database: Path, previous_model: Path, pipeline):
    """The previous model with the database's unregistered images registered
    into it, each followed by triangulation and COLMAP's local bundle
    adjustment (its image's neighbourhood), as the incremental mapper does per
    image, but without the global bundle adjustment over the whole model that
    `incremental_mapping` runs at the end: on the 1,000-photo street that one
    took over 10 minutes for 20 new photos, against 36 s for this
    (README "Add photos"). Images that cannot be registered stay
    unregistered (sfm.min_registered_fraction then decides)."""
    import pycolmap

    rec = pycolmap.Reconstruction(previous_model)
    cache_options = pycolmap.DatabaseCacheOptions()
    cache_options.min_num_matches = pipeline.min_num_matches
    cache_options.ignore_watermarks = pipeline.ignore_watermarks
    with pycolmap.Database.open(database) as db:
        cache = pycolmap.DatabaseCache.create(db, cache_options)
    mapper = pycolmap.IncrementalMapper(cache)
    mapper.begin_reconstruction(rec)
    mapper_options, triangulation = pipeline.get_mapper(), pipeline.get_triangulation()
    local_bundle_adjustment = pipeline.get_local_bundle_adjustment()
    registered = 0
    while True:
        # Best-connected candidate first; candidates change with each registration.
        image_id = next(
            (
                i
                for i in mapper.find_next_images(mapper_options, False)
                if mapper.register_next_image(mapper_options, i)
            ),
            None,
        )
        if image_id is None:
            break
        mapper.triangulate_image(triangulation, image_id)
        mapper.iterative_local_refinement(
            pipeline.ba_local_max_refinements,
            pipeline.ba_local_max_refinement_change,
            mapper_options,
            local_bundle_adjustment,
            triangulation,
            image_id,
        )
        registered += 1
    mapper.complete_and_merge_tracks(triangulation)
    mapper.filter_points(mapper_options)
    mapper.end_reconstruction(False)
    get_logger().info("registered %d new image(s) into the previous model (local bundle adjustment only)", registered)
    return rec


def map_largest_model(
    scene: str,
    database: Path,
    image_dir: Path,
    work_dir: Path,
    options: SfmOptions,
    num_threads: int,
    fix_intrinsics: bool,
    num_images: int,
    previous_model: Path | None = None,
):
    """Runs the mapper (sfm.mapper; the incremental one when continuing
    `previous_model`) and returns the model with the most registered images
    and the number of models."""
    import pycolmap

    def log_step(step: str) -> None:
        get_logger().info("%s%s", step, " with fixed intrinsics" if fix_intrinsics else "")

    num_threads = options.resolved_mapping_threads(num_threads)

    if options.mapper == "global" and previous_model is None:
        log_step("global mapping")
        pipeline = pycolmap.GlobalPipelineOptions()
        pipeline.num_threads = num_threads
        pipeline.random_seed = options.seed
        mapper = pipeline.mapper
        mapper.global_positioning.use_gpu = False
        mapper.bundle_adjustment.ceres.use_gpu = False
        if fix_intrinsics:
            # The same as the incremental path: known cameras stay as given.
            mapper.bundle_adjustment.refine_focal_length = False
            mapper.bundle_adjustment.refine_principal_point = False
            mapper.bundle_adjustment.refine_extra_params = False
        models = pycolmap.global_mapping(database, image_dir, work_dir, options=pipeline)
    elif previous_model is not None and not options.add_global_bundle_adjustment:
        log_step("registering the new images into the previous model")
        models = {
            0: register_new_images(database, previous_model, incremental_options(options, num_threads, fix_intrinsics))
        }
    elif options.mapper in ("incremental", "global"):
        log_step(
            "incremental mapping from the previous model, then global bundle adjustment"
            if previous_model is not None
            else "incremental mapping"
        )
        pipeline = incremental_options(options, num_threads, fix_intrinsics)
        models = pycolmap.incremental_mapping(
            database, image_dir, work_dir, options=pipeline, input_path=previous_model or ""
        )
    else:
        raise StageError(f"sfm.mapper: unknown mapper {options.mapper!r}")
    if not models:
        raise StageError(
            f"scene {scene}: SfM produced no model from {num_images} images; likely cause: too few "
            "verified matches (images that do not overlap, lack texture, or are too small); see the log"
        )
    best = max(models.values(), key=lambda rec: rec.num_reg_images())
    return best, len(models)


def camera_centers(rec, names: list[str]) -> np.ndarray:
    by_name = {image.name: image for image in rec.images.values()}
    return np.array([by_name[name].projection_center() for name in names])


def camera_rotations(rec, names: list[str]) -> np.ndarray:
    """cam_from_world rotation matrices of the named images."""
    by_name = {image.name: image for image in rec.images.values()}
    return np.array([by_name[name].cam_from_world().rotation.matrix() for name in names])


def rotation_angles_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle of a_i b_i^T for stacks of rotation matrices, degrees."""
    cos = (np.einsum("nij,nij->n", a, b) - 1) / 2
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def sim3_from_poses(src_centers, tgt_centers, src_rotations=None, tgt_rotations=None, iterations=10):
    """tgt_from_src similarity (s, R, t) from camera centres, and from the
    cameras' orientations too when given: least squares over
    sum |s R x_i + t - y_i|^2 + w sum |Rsrc_i R^T - Rtgt_i|_F^2, with w half
    the mean squared distance of the target centres from their centroid, so
    that an orientation weighs about as much as a centre at that distance.
    Centres alone leave the rotation about near-collinear centres weakly
    determined; the orientations fix it. Closed form in R for a given s
    (Umeyama / Kabsch with the orientation term added to the correlation
    matrix), alternated with the closed-form scale."""
    x0, y0 = src_centers.mean(axis=0), tgt_centers.mean(axis=0)
    x, y = src_centers - x0, tgt_centers - y0
    orientation = np.zeros((3, 3))
    weight = 0.0
    if src_rotations is not None:
        weight = 0.5 * np.mean(np.sum(y**2, axis=1))
        orientation = np.einsum("nji,njk->ik", src_rotations, tgt_rotations)  # sum Rsrc_i^T Rtgt_i
    correlation = x.T @ y  # sum x_i y_i^T
    scale = np.sqrt(np.sum(y**2) / max(np.sum(x**2), 1e-300))
    for _ in range(iterations):
        u, _, vt = np.linalg.svd(scale * correlation + weight * orientation)
        d = np.sign(np.linalg.det(vt.T @ u.T))
        rotation = vt.T @ np.diag([1.0, 1.0, d]) @ u.T  # maximises tr(R H)
        scale = max(np.sum(y * (x @ rotation.T)) / max(np.sum(x**2), 1e-300), 1e-300)
    return scale, rotation, y0 - scale * rotation @ x0


def has_orientations(poses: list[Pose]) -> bool:
    """Reference poses with every rotation the identity give only positions
    (e.g. GPS), not orientations."""
    return any(not np.allclose(pose.qvec, [1.0, 0.0, 0.0, 0.0]) for pose in poses)


def align_to_reference(
    scene: str,
    rec,
    reference: dict[str, Pose],
    reference_path: Path,
    max_error: float | None = None,
    max_rotation_error: float | None = None,
) -> float:
    """Sim3-aligns `rec` to the reference poses (camera centres, and
    orientations when the file has them); returns the RMS centre residual.
    Fails the scene when the RMS centre residual exceeds `max_error` x the
    reference cameras' extent (largest distance between two of their
    centres) or the largest orientation residual exceeds `max_rotation_error`
    degrees: the model does not fit the reference (defaults: the schema's
    sfm.max_alignment_error and sfm.max_alignment_rotation_error)."""
    import pycolmap

    defaults = block_defaults("sfm")
    max_error = defaults["max_alignment_error"] if max_error is None else max_error
    max_rotation_error = defaults["max_alignment_rotation_error"] if max_rotation_error is None else max_rotation_error
    registered = {image.name for image in rec.images.values() if image.has_pose}
    common = sorted(registered & set(reference))
    if len(common) < 3:
        raise StageError(
            f"scene {scene}: only {len(common)} registered image(s) have a pose in {reference_path}; "
            "Sim3 alignment needs at least 3"
        )
    src = camera_centers(rec, common)
    tgt = np.array([reference[name].center() for name in common])
    extent = max(np.linalg.norm(a - b) for a in tgt for b in tgt)
    if not extent > 0 or pycolmap.estimate_sim3d(src, tgt) is None:
        raise StageError(f"scene {scene}: Sim3 alignment to {reference_path} failed (degenerate camera centres?)")
    oriented = has_orientations([reference[name] for name in common])
    tgt_rotations = np.array([reference[name].rotation() for name in common])
    scale, rotation, translation = sim3_from_poses(
        src, tgt, camera_rotations(rec, common) if oriented else None, tgt_rotations if oriented else None
    )
    rec.transform(pycolmap.Sim3d(scale, pycolmap.Rotation3d(rotation), translation))
    errors = np.linalg.norm(camera_centers(rec, common) - tgt, axis=1)
    angles = rotation_angles_deg(camera_rotations(rec, common), tgt_rotations)
    rms = float(np.sqrt(np.mean(errors**2)))
    logger = get_logger()
    logger.info(
        "Sim3-aligned %d images to %s (%s): RMS camera-centre residual %.6g (%.3g of the cameras' extent %.6g), "
        "orientation residual median %.3g deg, max %.3g deg",
        len(common),
        reference_path,
        "centres and orientations" if oriented else "centres only",
        rms,
        rms / extent,
        extent,
        float(np.median(angles)),
        float(np.max(angles)),
    )
    worst = ", ".join(f"{common[i]} {errors[i]:.3g}" for i in np.argsort(-errors)[:3])
    if rms > max_error * extent:
        raise StageError(
            f"scene {scene}: the model does not fit reference_poses {reference_path}: RMS camera-centre residual "
            f"{rms:.3g} after Sim3 alignment is {rms / extent:.3g} of the cameras' extent {extent:.3g} "
            f"(sfm.max_alignment_error = {max_error:g}); worst: {worst}"
        )
    if oriented and np.max(angles) > max_rotation_error:
        worst = ", ".join(f"{common[i]} {angles[i]:.3g} deg" for i in np.argsort(-angles)[:3])
        raise StageError(
            f"scene {scene}: the model does not fit reference_poses {reference_path}: orientation residual up to "
            f"{np.max(angles):.3g} deg after Sim3 alignment (sfm.max_alignment_rotation_error = "
            f"{max_rotation_error:g}); worst: {worst}"
        )
    return rms


STATE_FILE = "state.json"


def sfm_fingerprint(options: SfmOptions, intrinsics: Path | None) -> str:
    """Hash of everything that makes stored features or matches stale."""
    relevant = {
        key: getattr(options, key)
        for key in (
            "max_image_size",
            "max_num_features",
            "large_set_max_num_features",
            "matcher",
            "sequential_overlap",
            "vocab_tree_path",
        )
    }
    relevant["intrinsics"] = hashlib.sha256(intrinsics.read_bytes()).hexdigest() if intrinsics else None
    return hashlib.sha256(json.dumps(relevant, sort_keys=True).encode()).hexdigest()


def previous_state(
    state_dir: Path, fingerprint: str, digests: dict[str, str], full_rebuild: bool
) -> tuple[list[str] | None, str]:
    """The image names of a reusable previous run (or None) and why.
    `digests` are the SHA-256 of the current mapping photos by name: a photo
    replaced under the same name is a change, and (like a removed photo)
    makes the run rebuild from scratch, since COLMAP cannot swap an image's
    features and pose in place."""
    if full_rebuild:
        return None, "full rebuild requested (sfm.full_rebuild)"
    try:
        state = json.loads((state_dir / STATE_FILE).read_text())
    except (OSError, ValueError):
        return None, "no previous run"
    if not (state_dir / "database.db").is_file() or not (state_dir / "model" / "images.bin").is_file():
        return None, "previous run incomplete"
    if state.get("fingerprint") != fingerprint:
        return None, "feature or matching settings changed"
    previous = state.get("images")
    if not isinstance(previous, dict):
        return None, "previous run has no content hashes of its images"
    removed = sorted(set(previous) - set(digests))
    if removed:
        return None, f"{len(removed)} image(s) removed since the previous run"
    changed = sorted(name for name, digest in previous.items() if digests[name] != digest)
    if changed:
        return None, f"{len(changed)} image(s) changed content since the previous run: {_some(changed)}"
    return list(previous), "previous run reusable"


RETRIEVAL_FILE = "retrieval.npz"


def previous_mapper(state_dir: Path) -> str:
    """The mapper that built the stored model (runs before sfm.mapper: incremental)."""
    try:
        return json.loads((state_dir / STATE_FILE).read_text()).get("mapper", "incremental")
    except (OSError, ValueError):
        return "incremental"


def save_state(
    state_dir: Path,
    database: Path,
    model: Path,
    fingerprint: str,
    digests: dict[str, str],
    mapper: str,
    retrieval: tuple[RetrievalIndex, RetrievalOptions] | None,
) -> None:
    with atomic_output(state_dir, is_dir=True) as tmp:
        shutil.copyfile(database, tmp / "database.db")
        shutil.copytree(model, tmp / "model")
        if retrieval is not None:
            retrieval[0].save(tmp / RETRIEVAL_FILE, retrieval[1])
        state = {"fingerprint": fingerprint, "images": digests, "mapper": mapper}
        (tmp / STATE_FILE).write_text(json.dumps(state, indent=1))


def main(
    scene: str,
    images: Path,
    model_out: Path,
    database_out: Path,
    options: SfmOptions,
    queries: Path | None = None,
    intrinsics: Path | None = None,
    reference_poses: Path | None = None,
    num_threads: int = -1,
) -> None:
    import pycolmap

    logger = get_logger()
    start = time.time()
    state_dir = model_out.parent / "state"
    for output in (database_out, model_out, state_dir):
        for stale in remove_stale_temporaries(output):
            logger.info("removed %s left behind by an interrupted run", stale)
    pycolmap.set_random_seed(options.seed)
    all_names = check_image_folder(scene, images)
    held_out = set(held_out_names(scene, queries, all_names))
    if queries is not None and queries.is_dir():
        check_query_overlap(scene, images, all_names, queries, list_images(queries))
    names = readable_images(scene, images, [n for n in all_names if n not in held_out])
    if len(names) < 2:
        raise StageError(f"scene {scene}: {len(names)} readable mapping image(s) in {images}; SfM needs at least 2")
    logger.info("scene %s: %d mapping images (%d held out as queries)", scene, len(names), len(held_out))
    try:
        known = read_intrinsics(intrinsics) if intrinsics else {}
        reference = read_poses(reference_poses) if reference_poses else {}
    except FormatError as err:
        raise StageError(f"scene {scene}: {err}") from err
    if intrinsics:
        check_intrinsics_cover(scene, intrinsics, known, names)
    known = {name: cam for name, cam in known.items() if name in set(names)}
    if reference_poses:
        check_reference_poses(scene, reference_poses, reference, names)

    fingerprint = sfm_fingerprint(options, intrinsics)
    digests = file_digests(images, names)
    previous, reason = previous_state(state_dir, fingerprint, digests, options.full_rebuild)
    new_names = [n for n in names if previous is None or n not in set(previous)]
    if previous is None:
        logger.info("full reconstruction: %s", reason)
    else:
        logger.info(
            "continuing the previous model: %d new image(s): %s", len(new_names), ", ".join(new_names) or "none"
        )

    with atomic_output(database_out) as database_tmp:
        if previous is None:
            database_tmp.unlink()
        else:
            shutil.copyfile(state_dir / "database.db", database_tmp)
        if new_names:
            max_num_features = options.resolved_max_num_features(len(names))
            logger.info(
                "extracting SIFT features from %d images (max size %d px, at most %d features%s)",
                len(new_names),
                options.max_image_size,
                max_num_features,
                f"; {len(names)} photos > {options.exhaustive_max_images}: large_set_max_num_features"
                if max_num_features != options.max_num_features
                else "",
            )
            extract_features(
                database_tmp, images, new_names, options, num_threads, bool(known), max_num_features=max_num_features
            )
        if known:
            logger.info(
                "using known intrinsics for %d images from %s",
                apply_known_intrinsics(scene, database_tmp, known, intrinsics),
                intrinsics,
            )
        with pycolmap.Database.open(database_tmp) as db:
            pairs_before = db.num_matched_image_pairs()
        matcher = options.resolved_matcher(len(names))
        logger.info(
            "matching features (%s%s)",
            matcher,
            f"; auto: {len(names)} images, exhaustive up to {options.exhaustive_max_images}"
            if options.matcher == "auto"
            else "",
        )
        retrieval = None
        if matcher == "retrieval":
            index = (
                RetrievalIndex.load(state_dir / RETRIEVAL_FILE, options.retrieval()) if previous is not None else None
            )
            index = match_by_retrieval(
                scene,
                database_tmp,
                options,
                num_threads,
                index,
                new_names if previous is not None else None,
            )
            retrieval = (index, options.retrieval())
        else:
            if matcher == "spatial":
                check_gps(scene, database_tmp)
            match_features(database_tmp, matcher, options, num_threads)
        with pycolmap.Database.open(database_tmp) as db:
            logger.info(
                "matched %d new image pairs; %d verified pairs in all",
                db.num_matched_image_pairs() - pairs_before,
                db.num_verified_image_pairs(),
            )

        fix_intrinsics = bool(known) and len(known) == len(names) and not options.refine_known_intrinsics
        continue_model = previous is not None
        if continue_model and previous_mapper(state_dir) != options.mapper:
            logger.info(
                "the stored model was built by the %s mapper: mapping from scratch on the stored matches",
                previous_mapper(state_dir),
            )
            continue_model = False
        with atomic_output(model_out, is_dir=True) as model_tmp:
            mapping_dir = model_tmp / "mapping"
            mapping_dir.mkdir()
            mapping_start = time.time()
            rec, num_models = map_largest_model(
                scene,
                database_tmp,
                images,
                mapping_dir,
                options,
                num_threads,
                fix_intrinsics,
                len(names),
                previous_model=state_dir / "model" if continue_model else None,
            )
            logger.info("mapping took %.1f s", time.time() - mapping_start)
            fraction = rec.num_reg_images() / len(names)
            logger.info(
                "largest of %d model(s): %d/%d images registered, %d points, mean reprojection error %.3f px",
                num_models,
                rec.num_reg_images(),
                len(names),
                rec.num_points3D(),
                rec.compute_mean_reprojection_error(),
            )
            if fraction < options.min_registered_fraction:
                raise StageError(
                    f"scene {scene}: only {rec.num_reg_images()}/{len(names)} images registered "
                    f"(sfm.min_registered_fraction = {options.min_registered_fraction})"
                )
            if reference:
                align_to_reference(
                    scene,
                    rec,
                    reference,
                    reference_poses,
                    options.max_alignment_error,
                    options.max_alignment_rotation_error,
                )
            shutil.rmtree(mapping_dir)
            rec.write(model_tmp)
            save_state(state_dir, database_tmp, model_tmp, fingerprint, digests, options.mapper, retrieval)
    logger.info("scene %s: SfM done in %.1f s", scene, time.time() - start)


def _optional_path(value) -> Path | None:
    return Path(value) if value else None


def snakemake_entry(smk) -> None:
    setup_logging(smk.log[0], capture_native=True)
    sources = smk.params.sources
    run_stage(
        main,
        scene=smk.wildcards.scene,
        images=Path(sources["images"]),
        model_out=Path(smk.output.model),
        database_out=Path(smk.output.database),
        options=SfmOptions.from_config(smk.params.options),
        queries=_optional_path(sources.get("queries")),
        intrinsics=_optional_path(sources.get("intrinsics")),
        reference_poses=_optional_path(sources.get("reference_poses")),
        num_threads=smk.threads,
    )


def cli() -> None:
    defaults = block_defaults("sfm")
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("images", type=Path, help="folder of mapping photos")
    parser.add_argument("output", type=Path, help="output folder: writes model/ and database.db")
    parser.add_argument("--scene", default="scene", help="scene name used in messages")
    parser.add_argument("--queries", type=Path, help="query folder, or list of image names to hold out")
    parser.add_argument("--intrinsics", type=Path, help="known cameras: name MODEL width height params...")
    parser.add_argument("--reference-poses", type=Path, help="poses to Sim3-align the model to")
    parser.add_argument("--threads", type=int, default=os.cpu_count())
    for key, value in defaults.items():
        kind = {bool: lambda s: s.lower() in ("1", "true", "yes"), int: int, float: float}.get(type(value), str)
        parser.add_argument(f"--{key.replace('_', '-')}", dest=key, type=kind, default=value, help=f"default: {value}")
    args = parser.parse_args()
    setup_logging()
    options = SfmOptions(**{key: getattr(args, key) for key in defaults})
    run_stage(
        main,
        args.scene,
        args.images,
        args.output / "model",
        args.output / "database.db",
        options,
        queries=args.queries,
        intrinsics=args.intrinsics,
        reference_poses=args.reference_poses,
        num_threads=args.threads,
    )


if "snakemake" in globals():
    snakemake_entry(snakemake)  # noqa: F821
elif __name__ == "__main__":
    cli()
