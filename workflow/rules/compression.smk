# Hybrid scene compression and its baselines -> map.h5 (schemas/map_h5.md).


rule compress:
    input:
        scene="results/{scene}/scene.h5",
        descriptors="results/{scene}/descriptors.h5",
        words="results/{scene}/words.h5",
        vocabulary=lambda wildcards: vocabulary_file(wildcards.scene),
        binary=lambda wildcards: plugin("compress"),
    output:
        map="results/{scene}/map.h5",
    params:
        flags=lambda wildcards: plugin_flags("compress"),
    log:
        "logs/compress/{scene}.log",
    benchmark:
        "benchmarks/compress/{scene}.tsv"
    threads: 1
    resources:
        mem_mb=8000,
        runtime=60,
    shell:
        logged(plugin_command("compress"))
