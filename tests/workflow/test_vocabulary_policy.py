"""The vocabulary policy (vocabulary.policy / train_scenes / path, decided in
workflow/rules/common.smk `vocabulary_file`), asserted from dry-run plans."""

import re
from pathlib import Path

from conftest import run_workflow

SCENES = {
    name: {"synthetic": {"num_mapping": 8, "num_queries": 3, "width": 400, "height": 300, "seed": seed}}
    for seed, name in enumerate(("a", "b"))
}


def planned(workdir: Path, config: dict) -> list[tuple[str, str]]:
    """(rule, job text) of every job of a dry run."""
    out = run_workflow(workdir, config, "-n", "-p").stdout
    jobs = []
    for block in re.split(r"\n(?=(?:local)?rule \w+:\n)", out):
        head = re.match(r"(?:local)?rule (\w+):\n", block)
        if head:
            jobs.append((head.group(1), block))
    return jobs


def rule_jobs(jobs, rule):
    return [text for name, text in jobs if name == rule]


def test_default_is_one_vocabulary_shared_by_every_scene(tmp_path):
    jobs = planned(tmp_path, {"scenes": SCENES})
    (shared,) = rule_jobs(jobs, "train_shared_vocabulary")
    assert "results/a/scene.h5" in shared and "results/b/scene.h5" in shared
    assert "results/_shared/vocabulary.h5" in shared
    assert not rule_jobs(jobs, "train_vocabulary")
    for text in rule_jobs(jobs, "assign_words") + rule_jobs(jobs, "localize"):
        assert "--vocabulary results/_shared/vocabulary.h5" in text
    # the size rule of the binary (vocabulary.size 0) unless a size is given
    assert "--vocabulary.size=0" in shared and "--vocabulary.points_per_word=100" in shared
    # the copy it may keep instead of retraining
    assert "--previous results/_shared/vocabulary.previous.h5" in shared
    assert "--vocabulary.retrain_growth=0.1" in shared


def test_train_scenes_choose_the_training_photos(tmp_path):
    jobs = planned(tmp_path, {"scenes": SCENES, "vocabulary": {"train_scenes": ["b"]}})
    (shared,) = rule_jobs(jobs, "train_shared_vocabulary")
    assert "results/b/scene.h5" in shared and "results/a/scene.h5" not in shared
    assert all("--vocabulary results/_shared/vocabulary.h5" in t for t in rule_jobs(jobs, "assign_words"))


def test_per_scene_policy_trains_one_vocabulary_per_scene(tmp_path):
    jobs = planned(tmp_path, {"scenes": SCENES, "vocabulary": {"policy": "per_scene", "size": 300}})
    trained = rule_jobs(jobs, "train_vocabulary")
    assert len(trained) == 2 and not rule_jobs(jobs, "train_shared_vocabulary")
    assert all("--vocabulary.size=300" in t for t in trained)
    for scene in ("a", "b"):
        assert any(f"--previous results/{scene}/vocabulary.previous.h5" in t for t in trained)
    for scene in ("a", "b"):
        assert any(f"--vocabulary results/{scene}/vocabulary.h5" in t for t in rule_jobs(jobs, "assign_words"))


def test_given_vocabulary_trains_nothing(tmp_path):
    given = tmp_path / "given.h5"
    given.write_bytes(b"")
    jobs = planned(tmp_path, {"scenes": SCENES, "vocabulary": {"path": str(given)}})
    assert not rule_jobs(jobs, "train_vocabulary") and not rule_jobs(jobs, "train_shared_vocabulary")
    assert all(f"--vocabulary {given}" in t for t in rule_jobs(jobs, "assign_words"))


def test_per_scene_with_train_scenes_is_a_config_error(tmp_path):
    config = {"scenes": SCENES, "vocabulary": {"policy": "per_scene", "train_scenes": ["a"]}}
    result = run_workflow(tmp_path, config, "-n", check=False)
    assert result.returncode != 0
    assert "config error at vocabulary.train_scenes: policy per_scene" in result.stdout + result.stderr
