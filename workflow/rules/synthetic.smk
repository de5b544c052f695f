# The embedded default data: a rendered scene with exact ground truth.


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
