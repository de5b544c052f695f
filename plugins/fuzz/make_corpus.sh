#!/usr/bin/env bash
# Generates the regression corpus OUT_DIR/<layout>/ of the fuzz targets (ctest
# runs it first, as the fixture of the fuzz_*_corpus tests; run_fuzz.sh
# starts from it): one tiny valid file per HDF5 layout (a 12-point scene
# through the native stages; queries.h5 with h5py, as
# extract_query_features.py writes it), about 95 KB in all (libFuzzer's
# mutations truncate and splice them), and the inputs that fuzzing found to
# crash a reader, once fixed, as regression-* files (written below: add each
# new finding here as the few lines that make it, not as a binary file).
#   make_corpus.sh OUT_DIR [BIN_DIR (plugins/build/bin)] [PYTHON (.venv/bin/python)]
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
out=${1:?usage: make_corpus.sh OUT_DIR [BIN_DIR] [PYTHON]}
bin=${2:-$here/../build/bin}
python=${3:-$here/../../.venv/bin/python}
if [[ ! -x $python ]] || ! "$python" -c 'import h5py' 2>/dev/null; then
  echo "make_corpus.sh: $python is not a Python with h5py (make setup installs the venv)" >&2
  exit 2
fi
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$bin/benchmark/generate_synthetic_scene" --output "$tmp/scene.h5" --num-points 12 --num-images 2 \
  --mean-track-length 2 --max-track-length 2 --num-appearance-clusters 4 --name fuzz --seed 1 >/dev/null
"$bin/average_descriptors" --input "$tmp/scene.h5" --output "$tmp/descriptors.h5" --threads 1 >/dev/null
"$bin/train_vocabulary" --input "$tmp/scene.h5" --output "$tmp/vocabulary.h5" --vocabulary.size=4 \
  --vocabulary.tree_levels=1 --vocabulary.tree_branching=4 --threads 1 >/dev/null
"$bin/assign_words" --input "$tmp/descriptors.h5" --vocabulary "$tmp/vocabulary.h5" --output "$tmp/words.h5" \
  --threads 1 >/dev/null
"$bin/compress" --scene "$tmp/scene.h5" --descriptors "$tmp/descriptors.h5" --words "$tmp/words.h5" \
  --vocabulary "$tmp/vocabulary.h5" --output "$tmp/map.h5" --compression.method=none >/dev/null
"$python" - "$tmp/queries.h5" "$tmp/regression-empty-mode.h5" <<'PY'
import sys

import h5py
import numpy as np

rng = np.random.default_rng(1)
offsets = np.array([0, 3, 5], dtype=np.int64)
with h5py.File(sys.argv[1], "w") as f:
    f.attrs.update(format_version=1, scene="fuzz", num_queries=np.int64(2), num_features=np.int64(5))
    text = h5py.string_dtype()
    f.create_dataset("queries/name", data=np.array(["q0.jpg", "q 1.jpg"], dtype=object), dtype=text)
    f.create_dataset("queries/width", data=np.array([64, 64], dtype=np.int32))
    f.create_dataset("queries/height", data=np.array([48, 48], dtype=np.int32))
    f.create_dataset("queries/camera_model", data=np.array(["SIMPLE_PINHOLE"] * 2, dtype=object), dtype=text)
    params = np.full((2, 12), np.nan)
    params[:, :3] = [60.0, 32.0, 24.0]
    f.create_dataset("queries/camera_params", data=params)
    f.create_dataset("queries/camera_num_params", data=np.array([3, 3], dtype=np.int32))
    f.create_dataset("queries/camera_source", data=np.array(["known", "guessed"], dtype=object), dtype=text)
    f.create_dataset("features/offsets", data=offsets)
    f.create_dataset("features/keypoint", data=rng.uniform(0, 48, (5, 2)).astype(np.float32))
    f.create_dataset("features/scale", data=np.ones(5, dtype=np.float32))
    f.create_dataset("features/orientation", data=np.zeros(5, dtype=np.float32))
    f.create_dataset("features/descriptor", data=rng.integers(0, 255, (5, 128), dtype=np.uint8))
# Found by fuzzing: an empty `mode` attribute escaped ReadDescriptorsFile as
# std::invalid_argument (abort) instead of InputError.
with h5py.File(sys.argv[2], "w") as f:
    f.attrs.update(format_version=1, scene="fuzz", mode="")
PY
for layout in scene queries descriptors vocabulary words map; do
  rm -rf "$out/$layout"
  mkdir -p "$out/$layout"
  cp "$tmp/$layout.h5" "$out/$layout/seed-valid.h5"
done
cp "$tmp/regression-empty-mode.h5" "$out/descriptors/"
echo "fuzz corpus in $out: $(cat "$out"/*/* | wc -c) bytes"
