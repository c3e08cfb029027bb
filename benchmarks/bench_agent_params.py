"""The agent's parameter counts at real size (configs/real.yaml) against DUET's published model.

Builds panogenpp's DUET from the config's agent.model on torch's meta device (no memory, no
weights), with a bert-base-uncased text encoder's shape (30,522 words, 512 positions: what
`lxmert_init: unc-nlp/lxmert-base-uncased` or `bert_init: bert-base-uncased` loads) and the real features' widths
(CLIP ViT-B/16's 512, ImageNet's
1,000 logits), and prints each component's count beside DUET's. DUET's figures were counted by hand
from its public code (cshizhe/VLN-DUET 747cf05: map_nav_src/models/vilmodel.py for fine-tuning,
pretrain_src/model/vilmodel.py and pretrain_cmt.py for pre-training, R2R settings: 9 / 2 / 4 layers,
768-d ViT features, obj_feat_size 0, graph_sprels); its fine-tuned model drops the pre-training
parts (the language side of the cross-modal layers, the MLM and MRC heads).

Run: python benchmarks/bench_agent_params.py [--config configs/real.yaml]
(figures go to benchmarks/RESULTS.md by hand)
"""
import argparse

import torch

from panogenpp.agent.model import DUET, DUETConfig
from panogenpp.config import load_config

# component -> (DUET fine-tuning, DUET pre-training extra); None: DUET has no such part
DUET_COUNTS = {
    "text embeddings": 23_837_184,            # word 23,440,896 + 512 positions + 2 token types + LayerNorm
    "text layers": 63_790_848,                # 9 BertLayers
    "view embeddings": 603_648,               # 768 -> 768 + LN, 7 -> 768 + LN, 3 nav types, final LN
    "panorama encoder": 14_177_280,           # 2 pre-norm layers + final LN
    "global cross layers": 37_891_586,        # 4 GraphLXRTX layers + 7-d position, 100 steps, sprel 1 -> 1
    "local cross layers": 37_820_160,         # 4 GraphLXRTX layers + 14-d position
    "SAP heads": 2 * 592_897 + 1_182_721,     # global, local, fusion
    "language side of the cross layers": 56_702_976,   # pre-training only: 8 x (self-attention + FFN)
    "MLM head": 622_650,                      # transform + bias; decoder tied to the word embeddings
    "MRM head": 1_361_128,                    # 768 -> 768, LN, 768 -> 1,000
}
PRETRAIN_ONLY = ("language side of the cross layers", "MLM head", "MRM head")


def count(module_or_params) -> int:
    params = module_or_params.parameters() if hasattr(module_or_params, "parameters") else module_or_params
    return sum(p.numel() for p in params)


def components(net: DUET) -> dict[str, int]:
    lang = [p for layers in (net.global_layers, net.local_layers) for layer in layers
            for part in (layer.lang_self, layer.lang_ffn, layer.lang_norms) for p in part.parameters()]
    lang_ids = {id(p) for p in lang}
    word = net.text.embeddings.word_embeddings.weight
    out = {
        "text embeddings": count(net.text.embeddings),
        "text layers": count(net.text.encoder),
        "view embeddings": count([*net.img.parameters(), *net.loc.parameters(), *net.nav_type.parameters(),
                                  *net.img_norm.parameters()]),
        "panorama encoder": count(net.pano),
        "global cross layers": count([p for p in net.global_layers.parameters() if id(p) not in lang_ids])
        + count([*net.step.parameters(), *net.gpos.parameters(), *net.dist_bias.parameters()]),
        "local cross layers": count([p for p in net.local_layers.parameters() if id(p) not in lang_ids])
        + count(net.lpos),
        "SAP heads": count([*net.global_head.parameters(), *net.local_head.parameters(), *net.fuse.parameters()]),
        "language side of the cross layers": count(lang),
        "MLM head": count([p for p in net.mlm_head.parameters() if p is not word]),
        "MRM head": count(net.mrm_head),
    }
    assert sum(out.values()) == count(net), "a parameter outside the components"  # nothing left out, none twice
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--config", default="configs/real.yaml")
    args = ap.parse_args()
    cfg = load_config(args.config)["agent"]["model"]
    with torch.device("meta"):
        net = DUET(DUETConfig.from_config({**cfg, "bert_init": None, "lxmert_init": None, "max_text": 512},
                                          vocab_size=30522, feature_dim=512, logits_dim=1000, objects=False))
    ours = components(net)
    print(f"| component | panogenpp ({args.config}) | DUET |\n|---|---|---|")
    for name, n in ours.items():
        print(f"| {name}{' (pre-training only)' if name in PRETRAIN_ONLY else ''} | {n:,} | {DUET_COUNTS[name]:,} |")
    for label, keep in (("fine-tuned model", lambda k: k not in PRETRAIN_ONLY), ("pre-training model", lambda k: True)):
        print(f"| **{label}** | **{sum(v for k, v in ours.items() if keep(k)):,}** | "
              f"**{sum(v for k, v in DUET_COUNTS.items() if keep(k)):,}** |")


if __name__ == "__main__":
    main()
