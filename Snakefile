# Photos -> COLMAP SfM -> compressed localization map (hybrid scene compression)
# -> localization of query photos. See README.md; config in config.yaml,
# validated against schemas/config.schema.yaml.
import os

from snakemake.utils import min_version

min_version("9.0")


# Without --configfile, the embedded default (a rendered synthetic scene).
# Not a plain `configfile:` line, which would merge its scenes into a user's.
if not config:

    configfile: os.path.join(workflow.basedir, "config.yaml")


include: "workflow/rules/common.smk"
include: "workflow/rules/synthetic.smk"
include: "workflow/rules/sfm.smk"
include: "workflow/rules/export.smk"
include: "workflow/rules/queries.smk"
include: "workflow/rules/descriptors.smk"
include: "workflow/rules/compression.smk"
include: "workflow/rules/localization.smk"
include: "workflow/rules/evaluation.smk"
include: "workflow/rules/sweep.smk"


rule all:
    input:
        all_targets(),
    default_target: True
