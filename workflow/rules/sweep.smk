# Compression sweeps, reference rows, the hybrid ablation, the sweep table,
# plots and the Snakemake report (config block `sweep:`, schemas/config.schema.yaml).
#
# Layout (every scene with queries and ground truth, when sweep.methods is set):
#   results/{scene}/reference/map.h5                              method none (uncompressed)
#   results/{scene}/reference/{active_search,exhaustive}/         poses.txt, localization.csv, eval.json, eval.md
#   results/{scene}/sweep/{method}/{budget}/                      map.h5, compress.json, poses.txt,
#                                                                 localization.csv, localize.json, eval.json, eval.md
#   results/{scene}/ablation/{budget}/{grid,nogrid}/map.h5        hybrid, cells_per_image default / 1
#   results/{scene}/ablation/{budget}/{grid,nogrid}/{mr,nomr}/    localization.multi_matches true / false
#   results/sweep/{scene}/table.{csv,md,html}, {scene}/*.png     table and plots (in the report)
# A variant that fails (compress refusing a budget below the fixed bytes) has
# status `failed` in compress.json / localize.json / eval.json and 0-byte
# map / poses / csv placeholders; it shows as `failed` in the table.

SWEEP = config["sweep"]
SWEEP_SCRIPT = os.path.join(workflow.basedir, "workflow", "scripts", "sweep_variant.py")


report: "../report/workflow.rst"


wildcard_constraints:
    method="hybrid|kcover|kcd|random",
    budget=r"[0-9]*\.?[0-9]+(e-?[0-9]+)?",
    reference="active_search|exhaustive",
    grid="grid|nogrid",
    ransac="mr|nomr",


rule sweep:
    input:
        lambda wildcards: sweep_targets(),


rule sweep_compress:
    input:
        unpack(sweep_compress_inputs),
        binary=lambda wildcards: plugin("compress"),
    output:
        map="results/{scene}/sweep/{method}/{budget}/map.h5",
        status="results/{scene}/sweep/{method}/{budget}/compress.json",
    params:
        python=sys.executable,
        script=SWEEP_SCRIPT,
        flags=lambda wildcards: plugin_flags("compress", variant_overrides(wildcards)),
        basis=lambda wildcards, input: (
            quoted_option("--points-basis", input.reference) if "reference" in input.keys() else ""
        ),
    log:
        "logs/sweep_compress/{scene}/{method}/{budget}.log",
    benchmark:
        "benchmarks/sweep_compress/{scene}/{method}/{budget}.tsv"
    threads: 1
    resources:
        mem_mb=8000,
        runtime=60,
    shell:
        sweep_step_command("compress", "--output {output.map:q} {params.basis}")


rule sweep_localize:
    input:
        map="results/{scene}/sweep/{method}/{budget}/map.h5",
        upstream="results/{scene}/sweep/{method}/{budget}/compress.json",
        queries="results/{scene}/queries.h5",
        vocabulary=lambda wildcards: vocabulary_file(wildcards.scene),
        binary=lambda wildcards: plugin("localize"),
    output:
        poses="results/{scene}/sweep/{method}/{budget}/poses.txt",
        csv="results/{scene}/sweep/{method}/{budget}/localization.csv",
        status="results/{scene}/sweep/{method}/{budget}/localize.json",
    params:
        python=sys.executable,
        script=SWEEP_SCRIPT,
        flags=lambda wildcards: plugin_flags("localize", variant_overrides(wildcards)),
    log:
        "logs/sweep_localize/{scene}/{method}/{budget}.log",
    benchmark:
        "benchmarks/sweep_localize/{scene}/{method}/{budget}.tsv"
    threads: workflow.cores
    resources:
        mem_mb=4000,
        runtime=60,
    shell:
        sweep_step_command("localize", "--after {input.upstream:q} --output {output.poses:q} --output {output.csv:q}")


rule sweep_evaluate:
    input:
        unpack(ground_truth_input),
        poses="results/{scene}/sweep/{method}/{budget}/poses.txt",
        csv="results/{scene}/sweep/{method}/{budget}/localization.csv",
        status="results/{scene}/sweep/{method}/{budget}/localize.json",
        map="results/{scene}/sweep/{method}/{budget}/map.h5",
        queries="results/{scene}/queries.h5",
    output:
        json="results/{scene}/sweep/{method}/{budget}/eval.json",
        markdown="results/{scene}/sweep/{method}/{budget}/eval.md",
    params:
        thresholds=config["evaluation"]["thresholds"],
        ground_truth=ground_truth_path,
        vocabulary_scenes=lambda wildcards: vocabulary_users(wildcards.scene),
    log:
        "logs/sweep_evaluate/{scene}/{method}/{budget}.log",
    benchmark:
        "benchmarks/sweep_evaluate/{scene}/{method}/{budget}.tsv"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    script:
        "../scripts/sweep_variant.py"


# ---- hybrid ablation: grid cells on / off x multi-match RANSAC on / off ----


use rule sweep_compress as ablation_compress with:
    output:
        map="results/{scene}/ablation/{budget}/{grid}/map.h5",
        status="results/{scene}/ablation/{budget}/{grid}/compress.json",
    params:
        python=sys.executable,
        script=SWEEP_SCRIPT,
        flags=lambda wildcards: plugin_flags("compress", variant_overrides(wildcards)),
        basis=lambda wildcards, input: (
            quoted_option("--points-basis", input.reference) if "reference" in input.keys() else ""
        ),
    log:
        "logs/ablation_compress/{scene}/{budget}/{grid}.log",
    benchmark:
        "benchmarks/ablation_compress/{scene}/{budget}/{grid}.tsv"


use rule sweep_localize as ablation_localize with:
    input:
        map="results/{scene}/ablation/{budget}/{grid}/map.h5",
        upstream="results/{scene}/ablation/{budget}/{grid}/compress.json",
        queries="results/{scene}/queries.h5",
        vocabulary=lambda wildcards: vocabulary_file(wildcards.scene),
        binary=lambda wildcards: plugin("localize"),
    output:
        poses="results/{scene}/ablation/{budget}/{grid}/{ransac}/poses.txt",
        csv="results/{scene}/ablation/{budget}/{grid}/{ransac}/localization.csv",
        status="results/{scene}/ablation/{budget}/{grid}/{ransac}/localize.json",
    log:
        "logs/ablation_localize/{scene}/{budget}/{grid}/{ransac}.log",
    benchmark:
        "benchmarks/ablation_localize/{scene}/{budget}/{grid}/{ransac}.tsv"


use rule sweep_evaluate as ablation_evaluate with:
    input:
        unpack(ground_truth_input),
        poses="results/{scene}/ablation/{budget}/{grid}/{ransac}/poses.txt",
        csv="results/{scene}/ablation/{budget}/{grid}/{ransac}/localization.csv",
        status="results/{scene}/ablation/{budget}/{grid}/{ransac}/localize.json",
        map="results/{scene}/ablation/{budget}/{grid}/map.h5",
        queries="results/{scene}/queries.h5",
    output:
        json="results/{scene}/ablation/{budget}/{grid}/{ransac}/eval.json",
        markdown="results/{scene}/ablation/{budget}/{grid}/{ransac}/eval.md",
    log:
        "logs/ablation_evaluate/{scene}/{budget}/{grid}/{ransac}.log",
    benchmark:
        "benchmarks/ablation_evaluate/{scene}/{budget}/{grid}/{ransac}.tsv"


# ---- reference rows on the uncompressed map (these fail loudly) ------------


use rule compress as reference_compress with:
    output:
        map="results/{scene}/reference/map.h5",
    params:
        flags=lambda wildcards: uncompressed_map_flags(),
    log:
        "logs/reference_compress/{scene}.log",
    benchmark:
        "benchmarks/reference_compress/{scene}.tsv"


use rule localize as reference_localize with:
    input:
        map="results/{scene}/reference/map.h5",
        queries="results/{scene}/queries.h5",
        vocabulary=lambda wildcards: vocabulary_file(wildcards.scene),
        binary=lambda wildcards: plugin("localize"),
    output:
        poses="results/{scene}/reference/active_search/poses.txt",
        csv="results/{scene}/reference/active_search/localization.csv",
    params:
        flags=lambda wildcards: plugin_flags("localize", {("localization", "mode"): reference_mode()}),
    log:
        "logs/reference_localize/{scene}.log",
    benchmark:
        "benchmarks/reference_localize/{scene}.tsv"


rule exhaustive_localize:
    input:
        map="results/{scene}/reference/map.h5",
        queries="results/{scene}/queries.h5",
    output:
        poses="results/{scene}/reference/exhaustive/poses.txt",
        csv="results/{scene}/reference/exhaustive/localization.csv",
    params:
        options=SWEEP["exhaustive"],
    log:
        "logs/exhaustive_localize/{scene}.log",
    benchmark:
        "benchmarks/exhaustive_localize/{scene}.tsv"
    threads: 1
    resources:
        mem_mb=4000,
        runtime=60,
    script:
        "../scripts/localize_exhaustive.py"


use rule evaluate as reference_evaluate with:
    input:
        unpack(ground_truth_input),
        poses="results/{scene}/reference/{reference}/poses.txt",
        csv="results/{scene}/reference/{reference}/localization.csv",
        queries="results/{scene}/queries.h5",
        map="results/{scene}/reference/map.h5",
    output:
        json="results/{scene}/reference/{reference}/eval.json",
        markdown="results/{scene}/reference/{reference}/eval.md",
    log:
        "logs/reference_evaluate/{scene}/{reference}.log",
    benchmark:
        "benchmarks/reference_evaluate/{scene}/{reference}.tsv"


# ---- table, plots ----------------------------------------------------------


rule sweep_table:
    input:
        evals=lambda wildcards: sweep_eval_files(wildcards.scene),
    output:
        csv=report(
            "results/sweep/{scene}/table.csv",
            caption="../report/sweep_table.rst",
            category="Sweep tables",
            subcategory="{scene}",
        ),
        markdown="results/sweep/{scene}/table.md",
        html=report(
            "results/sweep/{scene}/table.html",
            caption="../report/sweep_table.rst",
            category="Sweep tables",
            subcategory="{scene}",
        ),
    params:
        reference_mode=lambda wildcards: reference_mode(),
        budget_basis=SWEEP["budget_basis"],
    log:
        "logs/sweep_table/{scene}.log",
    benchmark:
        "benchmarks/sweep_table/{scene}.tsv"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    script:
        "../scripts/sweep_table.py"


rule plot_sweep:
    input:
        table="results/sweep/{scene}/table.csv",
    output:
        registered=report(
            "results/sweep/{scene}/registered_vs_size.png",
            caption="../report/registered_vs_size.rst",
            category="Sweep plots",
            subcategory="{scene}",
        ),
        error=report(
            "results/sweep/{scene}/position_error_vs_size.png",
            caption="../report/position_error_vs_size.rst",
            category="Sweep plots",
            subcategory="{scene}",
        ),
    log:
        "logs/plot_sweep/{scene}.log",
    benchmark:
        "benchmarks/plot_sweep/{scene}.tsv"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    script:
        "../scripts/plot_sweep.py"


rule plot_ablation:
    input:
        table="results/sweep/{scene}/table.csv",
    output:
        ablation=report(
            "results/sweep/{scene}/ablation.png",
            caption="../report/ablation.rst",
            category="Ablation",
            subcategory="{scene}",
        ),
    log:
        "logs/plot_ablation/{scene}.log",
    benchmark:
        "benchmarks/plot_ablation/{scene}.tsv"
    threads: 1
    resources:
        mem_mb=1000,
        runtime=10,
    script:
        "../scripts/plot_sweep.py"


rule plot_map:
    input:
        scene="results/{scene}/scene.h5",
        map=lambda wildcards: f"results/{wildcards.scene}/sweep/hybrid/{budget_label(SWEEP['picture_budget'])}/map.h5",
        status=lambda wildcards: f"results/{wildcards.scene}/sweep/hybrid/{budget_label(SWEEP['picture_budget'])}/compress.json",
    output:
        picture=report(
            "results/sweep/{scene}/map.png",
            caption="../report/map_picture.rst",
            category="Map pictures",
            subcategory="{scene}",
        ),
    log:
        "logs/plot_map/{scene}.log",
    benchmark:
        "benchmarks/plot_map/{scene}.tsv"
    threads: 1
    resources:
        mem_mb=2000,
        runtime=10,
    script:
        "../scripts/plot_map.py"
