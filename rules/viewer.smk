# The environments viewer: a static, offline folder ({results}/viewer/index.html) of every scan's
# original panoramas beside those of each generated set built so far, with the 36 views, their
# captions, the navigation graph and the R2R paths of each split.

# Built: a set of generate.sets whose generated views are there for every scan (as all_built takes the
# products that exist), so the viewer never starts a generation; none built: the originals alone.
VIEWER_GENERATED = [s for s in MAIN_SETS
                    if GEN_SCANS and all(os.path.isdir(views_folder(s, scan)) for scan in GEN_SCANS)]
VIEWER_SETS = ["original", *VIEWER_GENERATED]
VIEWER_NONE = "no generated set built (snakemake --cores 2 all_generated builds generate.sets): the originals alone"
# each split's paths; on real data only the files there (splits.json may name a split without one)
R2R_FILES = [f for f in (f"{DATA}/annotations/R2R_{split}.json" for split in dict.fromkeys(SPLIT_OF.values()))
             if config["world"] is not None or os.path.exists(f)]


rule viewer:
    input:
        panoramas=[f"{WORK}/panoramas/original/{scan}" for scan in SCANS]
        + expand(f"{WORK}/panoramas/{{set}}/{{scan}}", set=VIEWER_GENERATED, scan=GEN_SCANS),
        views=[views_folder("original", scan) for scan in SCANS]
        + [views_folder(s, scan) for s in VIEWER_GENERATED for scan in GEN_SCANS],
        captions=expand(f"{WORK}/captions/{{scan}}.jsonl", scan=CAPTION_SCANS),
        connectivity=expand(f"{DATA}/connectivity/{{scan}}_connectivity.json", scan=SCANS),
        annotations=R2R_FILES,
    output:
        directory(f"{RESULTS}/viewer"),
    message:
        "viewer: the original panoramas and " + (", ".join(VIEWER_GENERATED) if VIEWER_GENERATED else
                                                 VIEWER_NONE)
    params:
        note="" if VIEWER_GENERATED else VIEWER_NONE,
        sets={s: "original" if s == "original" else GEN_SETS[s].label for s in VIEWER_SETS},
        scans={scan: SPLIT_OF[scan] for scan in SCANS},
        panoramas_dir=f"{WORK}/panoramas",
        views_dirs={s: {scan: views_folder(s, scan) for scan in (SCANS if s == "original" else GEN_SCANS)}
                    for s in VIEWER_SETS},
        views_format=config["views"]["format"],
        connectivity_dir=f"{DATA}/connectivity",
        caption_files={scan: f"{WORK}/captions/{scan}.jsonl" for scan in CAPTION_SCANS},
    log:
        log_file("viewer"),
    benchmark:
        benchmark_file("viewer")
    script:
        "../workflow_scripts/viewer.py"
