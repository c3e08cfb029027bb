# PanoGen++ workflow. Targets:
#   world           the procedural Matterport3D-format world of the embedded default
#   all_views       the 36 views of every viewpoint of every scan
#   all_panoramas   stitched equirect panoramas of the original views
#   all_captions    captions of the views of the captioned splits, and captions.json
#   all_adapters    LoRA adapters of the text-to-image and inpainting models
#   all_generated   every generated environment set, stitched, and the comparison figure
#   results/r2r_table.csv   Table 1: DUET without augmentation vs each generated set (R2R val seen/unseen)
#   results/r4r_table.csv   the same on R4R
#   results/ablation_{replace,mask,panoramas,rank}.csv   Tables 3-5 and Figure 6
#   all_features    the HDF5 view features of the original and each configured generated set ({work}/features/{set}.hdf5)
#   fid_table       Table 6: FID (± bootstrap std), KID, colour FD, CLIP-score, seam score ({results}/fid_table.csv)
# Run: snakemake --cores 2 world    (config.yaml; another config with --configfile)
from snakemake.exceptions import WorkflowError
from snakemake.utils import validate

from panogenpp.config import check_config
from panogenpp.errors import PanogenError

# A --configfile is a complete config, not a patch on config.yaml. Not loading config.yaml then
# (rather than profiles/default's replace-workflow-config alone) also holds in the jobs a cluster
# executor spawns: they get --configfiles but not replace-workflow-config (issue 8).
if not workflow.overwrite_configfiles:
    configfile: "config.yaml"

try:  # one clear line naming the key; then snakemake's own validation (which sets defaults)
    check_config(config, " + ".join(map(str, reversed(workflow.configfiles))) or "config")
except PanogenError as exc:
    raise WorkflowError(str(exc)) from None
validate(config, "configs/schema.yaml")

report: "report/workflow.rst"  # `snakemake --report results/report.html`; report/ holds the captions

DATA = config["data_dir"]
RESULTS = config["results_dir"]
WORK = config["work_dir"]
LOGS = f"{RESULTS}/logs"

wildcard_constraints:
    scan="[A-Za-z0-9]+",

if "world" in config:  # the embedded default: scans and splits come from the world's plan
    include: "rules/world.smk"
    SPLIT_OF = {scan: e["split"] for scan, e in WORLD.items()}
else:  # real data: scans.txt and the R2R annotation files under data_dir
    from panogenpp.mp3d import split_scans
    try:
        SPLIT_OF = split_scans(DATA)
    except PanogenError as exc:
        raise WorkflowError(str(exc)) from None
SCANS = list(SPLIT_OF)

include: "rules/views.smk"
include: "rules/panoramas.smk"
include: "rules/captions.smk"
include: "rules/adapt.smk"
include: "rules/generate.smk"
include: "rules/features.smk"  # after generate.smk: it uses GEN_SETS and GEN_SCANS
include: "rules/quality.smk"
include: "rules/agent.smk"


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


rule all_features:
    input:
        expand(f"{WORK}/features/{{set}}.hdf5", set=["original", *MAIN_SETS]),
