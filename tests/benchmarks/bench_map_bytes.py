"""Bytes of map.h5 and vocabulary.h5 on real scenes, before and after the
tight layouts (map format_version 1 -> 2, vocabulary 1 -> 2).

For each scene of a results folder (scene.h5, descriptors.h5, words.h5,
vocabulary.h5 written by the workflow with the old binaries), compresses the
scene with the old `compress` (--old-bin, format 1 inputs as they are) and with
the new one (--new-bin: a new vocabulary.h5 trained with the same settings as
the old one, words re-assigned with it) for the uncompressed map (`none`) and
hybrid at each budget, and prints per map: file size, bytes_used, fixed bytes,
bytes per full point (with its image list) and per compressed point, number
of points; then the vocabulary file sizes. The last line is machine-readable.

    .venv/bin/python tests/benchmarks/bench_map_bytes.py \
        --results /work/cache/op/results --old-bin /work/main/plugins/build/bin
"""

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import h5py

ROOT = Path(__file__).resolve().parents[2]


def attrs_of(path: Path) -> dict:
    with h5py.File(path, "r") as f:
        return {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}


def run(cmd: list, log: Path) -> None:
    with open(log, "a") as out:
        out.write(" ".join(map(str, cmd)) + "\n")
        out.flush()
        subprocess.run([str(c) for c in cmd], check=True, stdout=out, stderr=out)


def map_row(path: Path) -> dict:
    a = attrs_of(path)
    full, comp = int(a["num_full_points"]), int(a["num_compressed_points"])
    return {
        "format": int(a["format_version"]),
        "file": path.stat().st_size,
        "bytes_used": int(a["bytes_used"]),
        "budget_bytes": int(a["budget_bytes"]),
        "uncompressed": int(a["uncompressed_bytes"]),
        "fixed": int(a["fixed_bytes"]),
        "full_points": full,
        "compressed_points": comp,
        "per_full": int(a["full_bytes"]) / full if full else None,
        "per_compressed": int(a["compressed_bytes"]) / comp if comp else None,
        "images": int(a["num_images"]),
    }


def new_vocabulary(scene_dir: Path, out: Path, new_bin: Path, log: Path) -> None:
    """Trains the new-format vocabulary with the old one's settings and
    re-assigns the words (integer_mean descriptors do not depend on it)."""
    old = attrs_of(scene_dir / "vocabulary.h5")
    run(
        [
            new_bin / "train_vocabulary",
            "--input",
            scene_dir / "scene.h5",
            "--output",
            out / "vocabulary.h5",
            f"--vocabulary.size={old['num_words']}",
            f"--vocabulary.max_training_descriptors={old['max_training_descriptors']}",
            f"--vocabulary.iterations={old['iterations']}",
            f"--vocabulary.init={old['init']}",
            f"--vocabulary.seed={old['seed']}",
            f"--vocabulary.trees={old['trees']}",
            f"--vocabulary.training_checks={old['training_checks']}",
            f"--vocabulary.tree_branching={old['tree_branching']}",
            f"--vocabulary.tree_levels={old['tree_levels']}",
            "--threads",
            1,
        ],
        log,
    )
    run(
        [
            new_bin / "assign_words",
            "--input",
            scene_dir / "descriptors.h5",
            "--vocabulary",
            out / "vocabulary.h5",
            "--output",
            out / "words.h5",
        ],
        log,
    )


def compress(
    bin_dir: Path,
    scene_dir: Path,
    words: Path,
    vocabulary: Path,
    out: Path,
    method: str,
    budget: str,
    log: Path,
    keyed: bool = True,
) -> dict:
    """`keyed`: flags named by their config key (--compression.budget, this
    tree's binaries); False: the old binaries' plain names (--budget)."""
    prefix = "--compression." if keyed else "--"
    cmd = [
        bin_dir / "compress",
        "--scene",
        scene_dir / "scene.h5",
        "--descriptors",
        scene_dir / "descriptors.h5",
        "--words",
        words,
        "--vocabulary",
        vocabulary,
        "--output",
        out,
        f"{prefix}method",
        method,
    ]
    if method != "none":
        cmd += [f"{prefix}budget", budget]
    try:
        run(cmd, log)
    except subprocess.CalledProcessError:
        return {"failed": True}
    return map_row(out)


def fmt(v, digits=1):
    if v is None:
        return "-"
    return f"{v:.{digits}f}" if isinstance(v, float) else str(v)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--results", type=Path, default=Path("/work/cache/op/results"))
    parser.add_argument("--scenes", nargs="+", default=["fountain", "entry", "temple", "dtu"])
    parser.add_argument("--old-bin", type=Path, required=True, help="plugins/build/bin of the old (format 1) build")
    parser.add_argument("--new-bin", type=Path, default=ROOT / "plugins" / "build" / "bin")
    parser.add_argument("--work", type=Path, default=Path("/tmp/bench_map_bytes"))
    parser.add_argument("--budgets", nargs="+", default=["0.01", "0.015", "0.03"])
    args = parser.parse_args()
    args.work.mkdir(parents=True, exist_ok=True)
    log = args.work / "commands.log"
    print(f"results={args.results} old_bin={args.old_bin} new_bin={args.new_bin} budgets={args.budgets}")
    print("budget = fraction of that format's own uncompressed map (`none`); per_full includes the image list")
    rows, vocab = [], []
    for scene in args.scenes:
        scene_dir = args.results / scene
        if not all((scene_dir / n).exists() for n in ("scene.h5", "descriptors.h5", "words.h5", "vocabulary.h5")):
            print(f"{scene}: inputs missing, skipped")
            continue
        out = args.work / scene
        out.mkdir(exist_ok=True)
        start = time.time()
        if not (out / "words.h5").exists():
            new_vocabulary(scene_dir, out, args.new_bin, log)
        vocab.append(
            {
                "scene": scene,
                "old": (scene_dir / "vocabulary.h5").stat().st_size,
                "new": (out / "vocabulary.h5").stat().st_size,
                "words": int(attrs_of(out / "vocabulary.h5")["num_words"]),
            }
        )
        with h5py.File(scene_dir / "scene.h5", "r") as f:
            points = int(f.attrs["num_points"])
        for method, budget in [("none", "")] + [("hybrid", b) for b in args.budgets]:
            label = method if method == "none" else f"hybrid@{float(budget) * 100:g}%"
            old = compress(
                args.old_bin,
                scene_dir,
                scene_dir / "words.h5",
                scene_dir / "vocabulary.h5",
                out / f"old_{method}_{budget}.h5",
                method,
                budget,
                log,
                keyed=False,
            )
            new = compress(
                args.new_bin,
                scene_dir,
                out / "words.h5",
                out / "vocabulary.h5",
                out / f"new_{method}_{budget}.h5",
                method,
                budget,
                log,
            )
            rows.append({"scene": scene, "points": points, "map": label, "old": old, "new": new})
        print(f"{scene}: {points} points, {time.time() - start:.0f} s")

    keys = ["file", "fixed", "per_full", "per_compressed", "full_points", "compressed_points"]
    print()
    print("| scene | map | " + " | ".join(f"{k} old / new" for k in keys) + " | file <= bytes_used |")
    print("|---|---|" + "---|" * (len(keys) + 1))
    for r in rows:
        cells = []
        for k in keys:
            o = "failed" if r["old"].get("failed") else fmt(r["old"].get(k))
            n = "failed" if r["new"].get("failed") else fmt(r["new"].get(k))
            cells.append(f"{o} / {n}")
        ok = (not r["new"].get("failed")) and r["new"]["file"] <= r["new"]["bytes_used"]
        print(f"| {r['scene']} | {r['map']} | " + " | ".join(cells) + f" | {ok} |")
    print()
    print("| scene | words | vocabulary.h5 old | new | ratio |")
    print("|---|---|---|---|---|")
    for v in vocab:
        print(f"| {v['scene']} | {v['words']} | {v['old']} | {v['new']} | {v['old'] / v['new']:.2f} |")
    (args.work / "rows.json").write_text(json.dumps({"maps": rows, "vocabularies": vocab}, indent=1))

    def worst(key, which):
        values = [r[which][key] for r in rows if not r[which].get("failed") and r[which].get(key) is not None]
        return max(values) if values else None

    new_ok = [r for r in rows if not r["new"].get("failed")]
    bound = all(r["new"]["file"] <= r["new"]["bytes_used"] for r in new_ok)
    per_image = [(r["new"]["fixed"] - 4096) / r["new"]["images"] for r in new_ok]
    print()
    print(
        f"scenes={len(vocab)} fixed_old_max={worst('fixed', 'old')} fixed_new_max={worst('fixed', 'new')} "
        f"fixed_new_minus_4096_per_image_max={max(per_image) if per_image else None:.1f} "
        f"per_compressed_old={worst('per_compressed', 'old')} per_compressed_new={worst('per_compressed', 'new')} "
        f"per_full_new_max={fmt(worst('per_full', 'new'))} file_le_bytes_used={bound} "
        f"vocabulary_old={max(v['old'] for v in vocab) if vocab else None} "
        f"vocabulary_new={max(v['new'] for v in vocab) if vocab else None}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
