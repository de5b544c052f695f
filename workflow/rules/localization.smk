# Query localization against a map -> poses.txt + localization.csv.


rule localize:
    input:
        map="results/{scene}/map.h5",
        queries="results/{scene}/queries.h5",
        vocabulary=lambda wildcards: vocabulary_file(wildcards.scene),
        binary=lambda wildcards: plugin("localize"),
    output:
        poses="results/{scene}/poses.txt",
        csv="results/{scene}/localization.csv",
    params:
        flags=lambda wildcards: plugin_flags("localize"),
    log:
        "logs/localize/{scene}.log",
    benchmark:
        "benchmarks/localize/{scene}.tsv"
    threads: workflow.cores
    resources:
        mem_mb=4000,
        runtime=60,
    shell:
        logged(plugin_command("localize"))
