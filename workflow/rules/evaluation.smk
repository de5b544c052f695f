# Scores a localization run against the scene's ground truth.


rule evaluate:
    input:
        unpack(ground_truth_input),
        poses="results/{scene}/poses.txt",
        csv="results/{scene}/localization.csv",
        queries="results/{scene}/queries.h5",
        map="results/{scene}/map.h5",
    output:
        json="results/{scene}/eval.json",
        markdown="results/{scene}/eval.md",
    params:
        thresholds=config["evaluation"]["thresholds"],
        ground_truth=ground_truth_path,
        vocabulary_scenes=lambda wildcards: vocabulary_users(wildcards.scene),
    log:
        "logs/evaluate/{scene}.log",
    benchmark:
        "benchmarks/evaluate/{scene}.tsv"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    script:
        "../scripts/evaluate.py"
