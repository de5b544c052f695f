# COLMAP structure-from-motion, or import of an existing COLMAP model.


rule sfm:
    input:
        unpack(sfm_inputs),
    output:
        model=directory("results/{scene}/sfm/model"),
        database="results/{scene}/sfm/database.db",
    params:
        sources=lambda wildcards: scene_sources(wildcards.scene),
        options=config["sfm"],
    log:
        "logs/sfm/{scene}.log",
    benchmark:
        "benchmarks/sfm/{scene}.tsv"
    wildcard_constraints:
        scene=SFM_SCENES,
    threads: workflow.cores
    resources:
        mem_mb=8000,
        runtime=240,
    script:
        "../scripts/run_sfm.py"


rule import_colmap_model:
    input:
        unpack(import_inputs),
    output:
        model=directory("results/{scene}/sfm/model"),
        database="results/{scene}/sfm/database.db",
    params:
        sources=lambda wildcards: scene_sources(wildcards.scene),
    log:
        "logs/import_colmap_model/{scene}.log",
    benchmark:
        "benchmarks/import_colmap_model/{scene}.tsv"
    wildcard_constraints:
        scene=IMPORTED_SCENES,
    threads: 1
    resources:
        mem_mb=4000,
        runtime=30,
    script:
        "../scripts/import_colmap_model.py"
