# COLMAP model + database -> scene.h5 (schemas/scene_h5.md).


rule export_scene:
    input:
        model="results/{scene}/sfm/model",
        database="results/{scene}/sfm/database.db",
    output:
        scene="results/{scene}/scene.h5",
    log:
        "logs/export_scene/{scene}.log",
    benchmark:
        "benchmarks/export_scene/{scene}.tsv"
    threads: 1
    resources:
        mem_mb=4000,
        runtime=30,
    script:
        "../scripts/export_scene.py"
