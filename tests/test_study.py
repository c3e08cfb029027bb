"""configs/study.yaml: an overlay that validates, is sized as its comments say, and plans the study."""
import math

import pytest
import yaml
from conftest import ROOT, job_counts

from panogenpp.config import check_config, load_config
from panogenpp.experiments import table_rows


@pytest.fixture(scope="module")
def study():
    return load_config("configs/study.yaml")


def test_study_config_validates_and_is_sized_for_its_question(study):
    check_config(study, "config.yaml + configs/study.yaml")
    seeds = study["experiments"]["seeds"]
    assert len(seeds) >= 3
    # val_unseen: every held-out house gives paths x 3 instructions; the episode part of a 95 %
    # half-width of an SR difference (per-episode sd ~0.63, see the config's comment) stays under 5 points
    episodes = study["world"]["houses"]["val_unseen"] * study["world"]["episodes"]["val_unseen"] * 3
    assert episodes == 540
    assert 1.96 * 63 / math.sqrt(episodes * len(seeds)) < 5 / math.sqrt(2)
    assert study["generate"]["max_per_scan"] is None  # every training viewpoint: the replaced share is p
    assert study["generate"]["splits"] == ["train"] and study["world"]["houses"]["train"] > 0
    # a curve to read: the pre-trained agent, then its middle and its end on val_unseen
    assert study["agent"]["finetune"]["iterations"] >= 2 * study["agent"]["finetune"]["eval_every"]
    assert "val_unseen" in study["agent"]["finetune"]["val_splits"]
    # the embedded world and models: only sizes differ from the default
    default = load_config()
    for key in ("world", "views", "diffusion", "features", "captions"):
        assert {k: v for k, v in study[key].items() if k not in ("houses", "episodes", "r4r")} == \
            {k: v for k, v in default[key].items() if k not in ("houses", "episodes", "r4r")}


@pytest.mark.workflow  # runs snakemake -n: the slow tier
def test_study_plans_tables_1_to_3_and_6(study, tmp_path):
    paths = tmp_path / "paths.yaml"  # plan into an empty folder, whatever this checkout has built
    paths.write_text(yaml.safe_dump({"data_dir": str(tmp_path / "data"), "results_dir": str(tmp_path / "results"),
                                     "work_dir": str(tmp_path / "work")}))
    counts = job_counts("study", "--configfile", str(ROOT / "configs" / "study.yaml"), str(paths))
    houses = sum(study["world"]["houses"].values())
    n_seeds = len(study["experiments"]["seeds"])
    r2r = {e for _, e in table_rows(study, "r2r")}  # DUET, the three sets and the two controls
    replace = {e for _, e in table_rows(study, "replace")}  # p = 0, 0.3, 0.5 on the outpainting set
    assert len(r2r) == 6 and len(replace) == 3 and len(r2r & replace) == 1
    # issue 44's budget cut: R4R is not in the study (its tables are R2R's, Table 3's and FID's)
    assert study["experiments"]["study_tables"] == ["r2r_table", "ablation_replace", "fid_table"]
    assert counts["world_scan"] == houses and counts["views"] == houses
    assert counts["generate"] == 3 and counts["controls"] == 2 and counts["adapt"] == 2 and counts["fid_table"] == 1
    assert counts["agent_pretrain"] == 6 * n_seeds  # none, each set and each control (replace's p share the set's)
    finetunes = (len(r2r) + len(replace - r2r)) * n_seeds  # R2R's rows and the ablation's other p
    assert counts["agent_finetune"] == counts["agent_eval"] == finetunes
    assert counts["table"] == 2 and counts["sanity_eval"] == 2 * n_seeds  # random and oracle on R2R per seed


def test_the_dropout_follow_up_changes_the_study_by_duets_dropouts_alone(study):
    """configs/study_dropout.yaml: the study with DUET's model dropout 0.1 and feature dropout 0.4, every
    other key the study's (so its agents are comparable with the study's, episode by episode)."""
    import copy

    follow_up = load_config("configs/study.yaml", "configs/study_dropout.yaml")
    check_config(follow_up, "config.yaml + configs/study.yaml + configs/study_dropout.yaml")
    assert follow_up["agent"]["model"]["dropout"] == 0.1 and follow_up["agent"]["finetune"]["feat_dropout"] == 0.4
    assert study["agent"]["model"]["dropout"] == 0.0 and study["agent"]["finetune"]["feat_dropout"] == 0.0
    back = copy.deepcopy(follow_up)
    back["agent"]["model"]["dropout"], back["agent"]["finetune"]["feat_dropout"] = 0.0, 0.0
    assert back == study
