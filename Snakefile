# PanoGen++ workflow. Targets:
#   all_built       the default: every table and figure built so far, brought up to date (on a fresh
#                   folder the main table); `snakemake --report results/report.html` reports them
#   world           the procedural Matterport3D-format world of the embedded default
#   all_views       the 36 views of every viewpoint of every scan
#   all_panoramas   stitched equirect panoramas of the original views
#   all_captions    captions of the views of the captioned splits, and captions.json
#   all_adapters    LoRA adapters of the text-to-image and inpainting models
#   all_generated   every generated environment set, stitched, and the comparison figure
#   results/r2r_table.csv   Table 1: DUET without augmentation vs each generated set (R2R val seen/unseen)
#   results/r4r_table.csv   the same on R4R
#   results/ablation_{replace,mask,panoramas,rank}.csv   Tables 3-5 and Figure 6
#                   (each table also writes {table}_differences.csv, its paired comparisons, and
#                   {table}_finetune.csv, its rows' fine-tuning curves; figures of both in figures/)
#   all_features    the HDF5 view features of the original and each configured generated set
#                   ({work}/features/{set}.hdf5)
#   fid_table       Table 6: FID (± bootstrap std), KID, colour FD, CLIP-score, seam score ({results}/fid_table.csv)
#   viewer          {results}/viewer/index.html: a static, offline viewer of the original and generated panoramas,
#                   the 36 views with their captions, the neighbours and R2R paths (open it in a browser)
#   schedule        the DUET row's fine-tuning curves alone (configs/study_schedule.yaml fixes the study's schedule)
#   study           experiments.study_tables (Tables 1-3 and 6: the ones that need no generated set of their own): with
#                   --configfile configs/study.yaml, the study sized to tell the methods apart
# Run: snakemake --cores 2 results/r2r_table.csv   (config.yaml; an overlay of it with --configfile)
import os

from snakemake.exceptions import WorkflowError

from panogenpp.config import check_config, check_models, dump_config, read_yaml
from panogenpp.errors import PanogenError

# config.yaml holds every key; a --configfile is an overlay of what differs, merged onto it by
# Snakemake (mappings key by key, lists and values replaced), in the cluster jobs as here.
configfile: "config.yaml"

try:  # one clear line naming the key; the schema requires every key, so nothing is filled in silently
    CONFIG_NAME = " + ".join(["config.yaml", *map(str, workflow.overwrite_configfiles)])
    for path in ["config.yaml", *workflow.overwrite_configfiles]:
        read_yaml(path)  # Snakemake's YAML reader keeps the last of a key written twice; ours stops on it
    check_config(config, CONFIG_NAME)
    check_models(config, CONFIG_NAME)  # before any job is planned: a mistyped model path loses no finished output
except PanogenError as exc:
    raise WorkflowError(str(exc)) from None
report: "report/workflow.rst"  # `snakemake --report results/report.html`; report/ holds the captions

DATA = config["data_dir"]
RESULTS = config["results_dir"]
WORK = config["work_dir"]
LOGS = f"{RESULTS}/logs"


onstart:  # the resolved config of every run that does something, beside its results
    from panogenpp.io import write_text

    write_text(f"{RESULTS}/config.yaml", dump_config(config))

wildcard_constraints:
    scan="[A-Za-z0-9]+",

if config["world"] is not None:  # the embedded default: scans and splits come from the world's plan
    from panogenpp.world import plan

    WORLD = {e["scan"]: e for e in plan(config["seed"], config["world"])}  # scan -> its plan entry
    SPLIT_OF = {scan: e["split"] for scan, e in WORLD.items()}
else:  # real data: scans.txt and the R2R annotation files under data_dir
    from panogenpp.mp3d import split_scans
    try:
        SPLIT_OF = split_scans(DATA)
    except PanogenError as exc:
        raise WorkflowError(str(exc)) from None
SCANS = list(SPLIT_OF)

include: "rules/common.smk"  # what several rule files share (the sets, scans, experiments, tables)
if config["world"] is not None:
    include: "rules/world.smk"
include: "rules/views.smk"
include: "rules/panoramas.smk"
include: "rules/captions.smk"
include: "rules/adapt.smk"
include: "rules/generate.smk"
include: "rules/controls.smk"
include: "rules/features.smk"
include: "rules/quality.smk"
include: "rules/agent.smk"
include: "rules/tables.smk"
include: "rules/viewer.smk"  # after generate.smk and captions.smk: MAIN_SETS, GEN_SCANS, CAPTION_SCANS


# The default target (`snakemake --cores 2`; `snakemake --report results/report.html` reports its
# DAG): every report() product that exists already (the result tables and their differences
# figures, the generation figure, the adapters' loss plots), so a plain run brings what was built up
# to date and the report shows all of it; on a fresh folder, the main job's table. Only existing
# ones are named: the report fails on a report() file of its DAG that is missing.

REPORT_PRODUCTS = [
    *[f"{RESULTS}/{table}.csv" for table in RESULT_TABLES],  # r2r, r4r and the ablation tables
    *[f"{RESULTS}/figures/{table}_{figure}.png" for table in RESULT_TABLES for figure in ("differences", "finetune")],
    f"{RESULTS}/fid_table.csv",
    f"{RESULTS}/figures/fid_table_differences.png",
    f"{RESULTS}/figures/generation_comparison.png",
    *[f"{WORK}/adapters/{variant}{kind}/loss.png" for variant in ["", *[f"{v}/" for v in ADAPTER_VARIANTS]]
      for kind in ["text2img", "inpaint"]],  # the main adapters and the ablations'
]


rule all_built:
    default_target: True
    input:
        [f for f in REPORT_PRODUCTS if os.path.exists(f)] or [f"{RESULTS}/r2r_table.csv"],


rule all_views:
    input:
        expand(f"{WORK}/views/{{scan}}", scan=SCANS),


rule all_panoramas:
    input:
        expand(f"{WORK}/panoramas/original/{{scan}}", scan=SCANS),


rule all_captions:
    input:
        rules.captions_json.output,


rule all_adapters:
    input:
        expand(f"{WORK}/adapters/{{kind}}/pytorch_lora_weights.safetensors", kind=["text2img", "inpaint"]),


rule all_generated:
    input:
        expand(f"{WORK}/panoramas/{{set}}/{{scan}}", set=MAIN_SETS, scan=GEN_SCANS),
        rules.generation_figure.output,


rule study:  # the tables configs/study.yaml is sized for (experiments.study_tables): Tables 1-3 and 6 by default
    input:
        expand(f"{RESULTS}/{{table}}.csv", table=config["experiments"]["study_tables"]),
        rules.generation_figure.output,


rule schedule:  # the DUET row's fine-tuning curves that fix the study's schedule (configs/study_schedule.yaml)
    input:
        expand(f"{WORK}/agent/R2R/none/seed{{seed}}/log.csv", seed=SEEDS),


rule all_features:
    input:
        expand(f"{WORK}/features/{{set}}.hdf5", set=["original", *MAIN_SETS]),
