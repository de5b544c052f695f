# Native stages: per-point mean descriptors, visual vocabulary, word assignment.


rule average_descriptors:
    input:
        unpack(descriptor_inputs),
        binary=lambda wildcards: plugin("average_descriptors"),
    output:
        descriptors="results/{scene}/descriptors.h5",
    params:
        flags=lambda wildcards: plugin_flags("average_descriptors"),
        vocabulary=lambda wildcards, input: (
            quoted_option("--vocabulary", input.vocabulary) if "vocabulary" in input.keys() else ""
        ),
    log:
        "logs/average_descriptors/{scene}.log",
    benchmark:
        "benchmarks/average_descriptors/{scene}.tsv"
    threads: workflow.cores
    resources:
        mem_mb=4000,
        runtime=30,
    shell:
        logged(plugin_command("average_descriptors"))


rule train_vocabulary:
    input:
        scenes="results/{scene}/scene.h5",
        binary=lambda wildcards: plugin("train_vocabulary"),
    output:
        vocabulary="results/{scene}/vocabulary.h5",
    params:
        flags=lambda wildcards: plugin_flags("train_vocabulary"),
        # Not an output: Snakemake removes outputs before a job runs, and this
        # copy is what the job may keep (vocabulary.retrain_growth).
        previous=lambda wildcards, output: previous_vocabulary(output.vocabulary),
    log:
        "logs/train_vocabulary/{scene}.log",
    benchmark:
        "benchmarks/train_vocabulary/{scene}.tsv"
    threads: workflow.cores
    resources:
        mem_mb=8000,
        runtime=120,
    shell:
        logged(plugin_command("train_vocabulary"))


use rule train_vocabulary as train_shared_vocabulary with:
    input:
        scenes=[f"results/{scene}/scene.h5" for scene in shared_vocabulary_scenes()],
        binary=lambda wildcards: plugin("train_vocabulary"),
    output:
        vocabulary=SHARED_VOCABULARY,
    log:
        "logs/train_vocabulary/_shared.log",
    benchmark:
        "benchmarks/train_vocabulary/_shared.tsv"


rule assign_words:
    input:
        descriptors="results/{scene}/descriptors.h5",
        vocabulary=lambda wildcards: vocabulary_file(wildcards.scene),
        binary=lambda wildcards: plugin("assign_words"),
    output:
        words="results/{scene}/words.h5",
    params:
        flags=lambda wildcards: plugin_flags("assign_words"),
    log:
        "logs/assign_words/{scene}.log",
    benchmark:
        "benchmarks/assign_words/{scene}.tsv"
    threads: workflow.cores
    resources:
        mem_mb=4000,
        runtime=30,
    shell:
        logged(plugin_command("assign_words"))
