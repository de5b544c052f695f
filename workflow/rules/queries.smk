# Query photos -> SIFT features with the mapping settings (schemas/queries_h5.md).


rule extract_query_features:
    input:
        unpack(query_inputs),
    output:
        queries="results/{scene}/queries.h5",
    params:
        sources=lambda wildcards: scene_sources(wildcards.scene),
        options=config["sfm"],
    log:
        "logs/extract_query_features/{scene}.log",
    benchmark:
        "benchmarks/extract_query_features/{scene}.tsv"
    threads: workflow.cores
    resources:
        mem_mb=4000,
        runtime=60,
    script:
        "../scripts/extract_query_features.py"
