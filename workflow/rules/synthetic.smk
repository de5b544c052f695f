# The embedded default data: a rendered scene with exact ground truth.
from config_defaults import definition_defaults


def render_minutes(wildcards):
    """Run-time bound of render_synthetic: 10 min, plus 4 s per million rays
    (6x the measured 0.67 s of CPU, 1.4x the wall time measured at a load
    of 12 on 2 cores; README, Synthetic scenes), whatever the threads."""
    options = {**definition_defaults("synthetic"), **config["scenes"][wildcards.scene]["synthetic"]}
    photos = options["num_mapping"] + options["num_queries"]
    rays = photos * options["width"] * options["height"] * options["supersampling"] ** 2
    return 10 + int(4.0 * rays / 1e6 / 60)


rule render_synthetic:
    output:
        images=directory("results/{scene}/data/images"),
        queries=directory("results/{scene}/data/queries"),
        poses="results/{scene}/data/gt/poses.txt",
        intrinsics="results/{scene}/data/gt/intrinsics.txt",
        description="results/{scene}/data/gt/scene.json",
    params:
        options=lambda wildcards: config["scenes"][wildcards.scene]["synthetic"],
    log:
        "logs/render_synthetic/{scene}.log",
    benchmark:
        "benchmarks/render_synthetic/{scene}.tsv"
    wildcard_constraints:
        scene=SYNTHETIC_SCENES,
    threads: workflow.cores
    resources:
        mem_mb=2000,
        runtime=render_minutes,
    script:
        "../scripts/render_synthetic.py"
