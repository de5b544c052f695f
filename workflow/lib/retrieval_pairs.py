"""Image pairs for SfM matching by image retrieval (matcher `retrieval`).

SfM runs before the project's vocabulary stage, so the vocabulary comes from
the SIFT descriptors already in the COLMAP database: a k-means tree trained on
a seeded sample of them (`build_vocabulary`). Each image becomes a tf-idf
vector over its words (Sivic & Zisserman, "Video Google", ICCV 2003: word
counts weighted by log(N / images containing the word), L2-normalised), and
the `k` images with the largest cosine similarity to an image are its
partners (`ranked_neighbours`). The pair list is the union of every query
image's k partners, each unordered pair once (`retrieval_pairs`), so there
are at most N k pairs against N (N - 1) / 2 for exhaustive matching.

The vocabulary is a two-level k-means tree (`Vocabulary`), so that training
and word assignment cost 2 sqrt(words) distances per descriptor instead of
`words` (measured in README "SfM matching and mapping").

The vocabulary and the word counts of every image are kept with the SfM
state (`RetrievalIndex.save`) so that adding photos assigns words to the new
photos only and ranks them against all.

Why not the existing k-means: the native `train_vocabulary` samples the
observations of SfM points from scene.h5 files, which do not exist before SfM,
and has no Python binding; pycolmap 4.2.1's `VisualIndex` builds a
vocabulary, but its Python `query` fills a copy of the result list, so the
ranking cannot be read back. scikit-learn / faiss are not installed; a
two-level Lloyd k-means in numpy is about 30 lines.
"""

from dataclasses import dataclass
from pathlib import Path

import numpy as np

# Enough descriptors for the default 64 x 64 tree (~1.5K per top cell, ~24
# per word), few enough that training takes seconds.
TRAINING_DESCRIPTORS = 100_000
KMEANS_ITERATIONS = 10
# Rows of the descriptor x centre products at a time (bounds memory).
ASSIGN_BLOCK = 8192


@dataclass(frozen=True)
class RetrievalOptions:
    """sfm.retrieval_neighbours, sfm.retrieval_vocabulary_size, sfm.seed
    (schemas/config.schema.yaml, defaults there)."""

    neighbours: int
    vocabulary_size: int
    seed: int


def database_descriptors(db, image_id: int) -> np.ndarray:
    """The image's SIFT descriptors from an open pycolmap.Database, float32 (n, 128)."""
    return np.asarray(db.read_descriptors(image_id).data, dtype=np.float32)


def assign_words(descriptors: np.ndarray, centres: np.ndarray, centre_norms: np.ndarray) -> np.ndarray:
    """Index of the nearest centre (L2) of each descriptor row:
    argmin |c|^2 - 2 x.c, in blocks of ASSIGN_BLOCK rows."""
    words = np.empty(len(descriptors), dtype=np.int32)
    for start in range(0, len(descriptors), ASSIGN_BLOCK):
        block = descriptors[start : start + ASSIGN_BLOCK]
        words[start : start + len(block)] = np.argmin(centre_norms - 2.0 * (block @ centres.T), axis=1)
    return words


def kmeans(data: np.ndarray, k: int, seed: int, iterations: int = KMEANS_ITERATIONS) -> np.ndarray:
    """Lloyd's k-means from k distinct seeded rows; an emptied centre is
    moved to a random row. Returns float32 (k, dim) centres."""
    rng = np.random.default_rng(seed)
    k = min(k, len(data))
    centres = data[rng.choice(len(data), size=k, replace=False)].copy()
    rows = np.arange(len(data))
    for _ in range(iterations):
        words = assign_words(data, centres, np.sum(centres**2, axis=1))
        counts = np.bincount(words, minlength=k)
        # Sums by word as one product with the one-hot assignment matrix
        # (np.add.at and reduceat were 10x slower).
        one_hot = np.zeros((len(data), k), dtype=np.float32)
        one_hot[rows, words] = 1.0
        sums = one_hot.T @ data
        filled = counts > 0
        centres[filled] = (sums[filled] / counts[filled, None]).astype(np.float32)
        empty = np.flatnonzero(~filled)
        if len(empty):
            centres[empty] = data[rng.choice(len(data), size=len(empty), replace=False)]
    return centres


@dataclass
class Vocabulary:
    """A two-level vocabulary tree (Nister & Stewenius, CVPR 2006): `top`
    centres, each with up to `branching` child centres; a descriptor's word is
    top * branching + child, found with 2 x branching distances instead of
    branching^2 (16 times fewer at 1024 words). Unused child slots (a top cell
    with fewer descriptors than children) have infinite norm, never chosen."""

    top: np.ndarray  # (branching, 128) float32
    children: np.ndarray  # (branching, branching, 128) float32
    child_norms: np.ndarray  # (branching, branching) squared norms, inf for unused slots

    @property
    def branching(self) -> int:
        return len(self.top)

    @property
    def num_words(self) -> int:
        return self.branching**2

    def words(self, descriptors: np.ndarray) -> np.ndarray:
        top = assign_words(descriptors, self.top, np.sum(self.top**2, axis=1))
        words = np.empty(len(descriptors), dtype=np.int32)
        for cell in np.unique(top):
            members = np.flatnonzero(top == cell)
            child = assign_words(descriptors[members], self.children[cell], self.child_norms[cell])
            words[members] = cell * self.branching + child
        return words


def branching_for(size: int) -> int:
    """Children per node of the two-level tree of about `size` words."""
    return max(2, int(np.ceil(np.sqrt(size))))


def build_vocabulary(db, image_ids: list[int], size: int, seed: int) -> Vocabulary:
    """A two-level k-means tree of branching_for(size)^2 words (fewer when
    there are fewer descriptors) trained on a seeded sample of at most TRAINING_DESCRIPTORS descriptors, an equal share
    from each image."""
    rng = np.random.default_rng(seed)
    share = max(1, -(-TRAINING_DESCRIPTORS // max(1, len(image_ids))))
    sample = []
    for image_id in image_ids:
        descriptors = database_descriptors(db, image_id)
        if len(descriptors) > share:
            descriptors = descriptors[np.sort(rng.choice(len(descriptors), size=share, replace=False))]
        sample.append(descriptors)
    data = np.concatenate(sample) if sample else np.zeros((0, 128), np.float32)
    # A scene with fewer descriptors than words gets a smaller tree (at
    # least 2 x 2 words), not a failure.
    branching = max(2, min(branching_for(size), int(np.sqrt(len(data)))))
    if len(data) < branching**2:
        raise ValueError(f"{len(data)} SIFT descriptors in the database: too few for a retrieval vocabulary")
    top = kmeans(data, branching, seed)
    cells = assign_words(data, top, np.sum(top**2, axis=1))
    children = np.zeros((branching, branching, data.shape[1]), dtype=np.float32)
    norms = np.full((branching, branching), np.inf, dtype=np.float32)
    for cell in range(branching):
        members = data[cells == cell]
        if len(members) == 0:
            continue
        centres = kmeans(members, branching, seed + 1 + cell)
        children[cell, : len(centres)] = centres
        norms[cell, : len(centres)] = np.sum(centres**2, axis=1)
    return Vocabulary(top, children, norms)


@dataclass
class RetrievalIndex:
    """A vocabulary and the word counts of the images it has seen, by name."""

    vocabulary: Vocabulary
    names: list[str]
    counts: np.ndarray  # (images, words) word occurrences per image

    @classmethod
    def empty(cls, vocabulary: Vocabulary) -> "RetrievalIndex":
        return cls(vocabulary, [], np.zeros((0, vocabulary.num_words), dtype=np.float32))

    def add_images(self, db, images: list[tuple[int, str]]) -> None:
        """Assigns words to the (image_id, name) images not indexed yet."""
        known = set(self.names)
        rows, names = [], []
        for image_id, name in images:
            if name in known:
                continue
            words = self.vocabulary.words(database_descriptors(db, image_id))
            rows.append(np.bincount(words, minlength=self.vocabulary.num_words).astype(np.float32))
            names.append(name)
        if rows:
            self.counts = np.concatenate([self.counts, np.stack(rows)])
            self.names += names

    def tfidf(self) -> np.ndarray:
        """L2-normalised tf-idf vectors of the images, (images, words)."""
        documents = np.count_nonzero(self.counts, axis=0)
        idf = np.log(len(self.names) / np.maximum(documents, 1)).astype(np.float32)
        vectors = self.counts * idf
        norms = np.linalg.norm(vectors, axis=1, keepdims=True)
        return vectors / np.maximum(norms, 1e-12)

    def save(self, path: Path, options: RetrievalOptions) -> None:
        with open(path, "wb") as handle:
            np.savez(
                handle,
                top=self.vocabulary.top,
                children=self.vocabulary.children,
                child_norms=self.vocabulary.child_norms,
                counts=self.counts,
                names=np.array(self.names, dtype=object),
                vocabulary_size=options.vocabulary_size,
                seed=options.seed,
            )

    @classmethod
    def load(cls, path: Path, options: RetrievalOptions) -> "RetrievalIndex | None":
        """The saved index, or None when missing, unreadable or trained with other settings."""
        try:
            with np.load(path, allow_pickle=True) as data:
                if int(data["vocabulary_size"]) != options.vocabulary_size or int(data["seed"]) != options.seed:
                    return None
                vocabulary = Vocabulary(data["top"], data["children"], data["child_norms"])
                return cls(vocabulary, [str(n) for n in data["names"]], data["counts"])
        except (OSError, ValueError, KeyError):
            return None


def ranked_neighbours(
    vectors: np.ndarray, queries: list[int], candidates: list[int], k: int, block: int = 1024
) -> dict[int, list[int]]:
    """For each query row, the at most `k` candidate rows (never itself) of
    highest cosine similarity, best first; ties go to the lower row."""
    candidates = np.asarray(sorted(candidates), dtype=np.int64)
    result = {}
    for start in range(0, len(queries), block):
        rows = np.asarray(queries[start : start + block], dtype=np.int64)
        scores = vectors[rows] @ vectors[candidates].T
        scores[rows[:, None] == candidates[None, :]] = -np.inf
        order = np.argsort(-scores, axis=1, kind="stable")[:, :k]
        for row, ranked, score in zip(rows, order, np.take_along_axis(scores, order, axis=1), strict=True):
            result[int(row)] = [int(candidates[i]) for i, s in zip(ranked, score, strict=True) if s > -np.inf]
    return result


def unordered_pairs(neighbours: dict[int, list[int]]) -> list[tuple[int, int]]:
    """Each (query, partner) once as (low, high), sorted."""
    return sorted({(min(a, b), max(a, b)) for a, partners in neighbours.items() for b in partners})


def retrieval_pairs(
    index: RetrievalIndex, k: int, new_names: list[str] | None = None, new_exhaustive_max: int = 0
) -> list[tuple[str, str]]:
    """Name pairs to match. Without `new_names`: every image with its k
    best-ranked others. With `new_names` (adding photos to a matched set):
    each new image with its k best-ranked old images, plus the new images
    among themselves (all their pairs while there are at most
    `new_exhaustive_max` of them, else each with its k best-ranked new ones);
    pairs among the old images are left alone (already matched)."""
    vectors = index.tfidf()
    rows = {name: row for row, name in enumerate(index.names)}
    if new_names is None:
        everyone = list(range(len(index.names)))
        pairs = unordered_pairs(ranked_neighbours(vectors, everyone, everyone, k))
    else:
        new = [rows[name] for name in new_names]
        old = sorted(set(rows.values()) - set(new))
        pairs = unordered_pairs(ranked_neighbours(vectors, new, old, k))
        if len(new) <= new_exhaustive_max:
            pairs += [(min(a, b), max(a, b)) for i, a in enumerate(new) for b in new[i + 1 :]]
        else:
            pairs += unordered_pairs(ranked_neighbours(vectors, new, new, k))
        pairs = sorted(set(pairs))
    return [(index.names[a], index.names[b]) for a, b in pairs]
