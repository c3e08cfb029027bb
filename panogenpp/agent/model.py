"""DUET ("Think Global, Act Local", Chen et al., CVPR 2022), sized by a DUETConfig.

    instruction ──► text encoder (BERT layers) ─────────────────────────────┐ (keys/values)
    36 views + angles + navigability ──► panorama encoder ──► view tokens    │
        │ mean over a visited node's views / candidate token of an observed node
        ▼                                                                    ▼
    global map: [stop] + map nodes + step emb + position emb ──► cross-modal layers with a
                graph-distance attention bias ──► one logit per node (stop at 0)
    local: [stop] + current view tokens + position emb ──► cross-modal layers ──► one logit per token
    dynamic fusion: w = sigmoid(f([g_stop; l_stop])); fused = w·global + (1−w)·local mapped onto
    the map (candidate → its node; nodes only reachable by going back get the summed logits of the
    visited candidates, DUET's backtracking logit; stop ← local stop)

REVERIE (cfg objects: true): each viewpoint's objects are tokens of the panorama encoder and the
local branch beside the views (the views' image projection, as DUET's when both features have one
width; nav type 2, DUET's object type; the angle of their box centre and the box's size, LOC_DIM),
never candidates and never part of a map node's mean; the object-grounding head scores them (one logit per object token,
DUET's og_head).

The stop token (row 0 of both branches) has no image and no type of its own: zeros plus the
branch's position embedding (and the global branch's step 0), as DUET's vilmodel.py builds it.
The global and local logits are the heads' outputs scaled by w and 1 - w (DUET's navigation and
SAP heads), so the fused logits are their mapped sum.

Heads for pre-training: MLM (the text tokens attend to the map through the global branch's
cross-attention weights and to the current views through the local branch's, LXMERT-style; the two
are summed, as DUET's forward_mlm; the decoder tied to the word embeddings, as BERT's), MRM (masked
view tokens of the local branch), SAP (the logits above).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from ..errors import PanogenError

# DUET's position features (walk.position_feats): a map node's 7 (sin/cos relative heading and
# elevation, straight distance, shortest known path's length and steps); a local token's 14 (the
# start's 7, then the candidate's own 7, zeros on the other views)
GLOBAL_POS_DIM, LOCAL_POS_DIM = 7, 14
# DUET's location features of a panorama token (its loc_linear, R2R and REVERIE alike): sin/cos of the
# relative heading and elevation, then the box's height / 480, width / 640 and their product; a view's box is 1, 1, 1
LOC_DIM = 7
OBJECT_TYPE = 2  # DUET's nav types: 0 other view, 1 candidate, 2 object


@dataclass(frozen=True)
class DUETConfig:
    """The model's sizes: config.yaml's agent.model and what the input files decide. No field has a
    default: the config holds every default, and from_config is the one place that builds it."""

    hidden: int  # width of every token and layer (DUET: bert-base's 768)
    heads: int  # attention heads of every layer
    ffn: int  # feed-forward width of the text, panorama and cross-modal layers (DUET: 4 x hidden)
    text_layers: int  # BERT layers of the text encoder (DUET: 9)
    pano_layers: int  # panorama encoder layers (DUET: 2)
    cross_layers: int  # cross-modal layers of each branch, global and local (DUET: 4)
    dropout: float  # hidden and attention dropout of every layer (DUET: 0.1)
    max_text: int  # instruction tokens: the text encoder's position embeddings (LXMERT's own when it gives them)
    max_steps: int  # navigation steps the global map's step embeddings cover (at least agent.finetune.max_steps)
    bert_init: str | None  # a BERT folder or id for the text encoder, or None: random weights
    lxmert_init: str | None  # an LXMERT folder or id for the text encoder and the cross-modal layers, or None
    vocab_size: int  # the tokenizer's vocabulary (the text encoder's word embeddings, the MLM head's outputs)
    feature_dim: int  # width of a view's feature vector, from the feature file
    logits_dim: int  # width of the file's class logits after each feature (MRM's targets); 0: MRM regresses features
    objects: bool  # REVERIE's object tokens and grounding head (an object feature file is given)

    @classmethod
    def from_config(cls, model: dict, *, vocab_size: int, feature_dim: int, logits_dim: int,
                    objects: bool) -> DUETConfig:
        """agent.model (every key of its schema) with the sizes the tokenizer and feature files decide."""
        return cls(**model, vocab_size=vocab_size, feature_dim=feature_dim, logits_dim=logits_dim, objects=objects)


def no_weight_decay(name: str) -> bool:
    """Whether DUET's pre-training exempts parameter `name` from weight decay: its build_optimizer
    (pretrain_src/optim/misc.py) exempts names holding "bias" or "LayerNorm.weight", i.e. every bias
    and the LayerNorms of its BERT-style layers (text encoder, cross-modal layers, MLM head), not those
    it names otherwise (image/location/position embeddings', the panorama encoder's, the heads')."""
    module, leaf = name.rsplit(".", 1)
    if leaf.endswith("bias"):  # also attention's in_proj_bias; dist_bias.weight is DUET's sprel_linear.weight
        return True
    parts = module.split(".")
    cross = parts[0] in ("global_layers", "local_layers") and parts[2] in ("norms", "lang_norms")
    return leaf == "weight" and ("LayerNorm" in parts or module == "mlm_head.2" or cross)


def mlp(d_in: int, hidden: int, d_out: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(d_in, hidden), nn.GELU(), nn.LayerNorm(hidden), nn.Linear(hidden, d_out))


def feed_forward(hidden: int, ffn: int, dropout: float) -> nn.Sequential:
    return nn.Sequential(nn.Linear(hidden, ffn), nn.GELU(), nn.Dropout(dropout), nn.Linear(ffn, hidden))


def query(attn: nn.MultiheadAttention, x):
    """attn's query projection of x (B, N, H) -> (B, heads, N, H / heads)."""
    b, n, h = x.shape
    return F.linear(x, attn.in_proj_weight[:h], attn.in_proj_bias[:h]).view(b, n, attn.num_heads, -1).transpose(1, 2)


def attend(attn: nn.MultiheadAttention, q, k, v, mask):
    """attn's attention of projected q, k, v (B, heads, ., H / heads) with an additive or boolean mask
    broadcast to (B, heads, N, S), then its output projection: the same kernel and dropout."""
    b, _, n, _ = q.shape
    out = F.scaled_dot_product_attention(q, k, v, attn_mask=mask, dropout_p=attn.dropout if attn.training else 0.0)
    return attn.out_proj(out.transpose(1, 2).reshape(b, n, -1))


def self_attention(attn: nn.MultiheadAttention, x, mask, source=None):
    """attn(x, source, source) (source: x itself unless given) with an additive float mask broadcast to
    (B, heads, N, S). On x alone the packed projection is split by one unbind; nn.MultiheadAttention
    takes q, k and v by three selects, and each select's backward writes a zero tensor of all three."""
    b, n, h = x.shape
    heads = attn.num_heads
    if source is None:
        q, k, v = F.linear(x, attn.in_proj_weight, attn.in_proj_bias).view(b, n, 3, heads, -1).permute(
            2, 0, 3, 1, 4).unbind(0)
    else:
        q = query(attn, x)
        kv = F.linear(source, attn.in_proj_weight[h:], attn.in_proj_bias[h:]).view(b, -1, 2, heads, h // heads)
        k, v = kv.permute(2, 0, 3, 1, 4).unbind(0)
    return attend(attn, q, k, v, mask)


def padding_mask(pad):
    """(B, 1, 1, N) additive mask of padded keys (True in `pad`) at -inf."""
    return torch.zeros(pad.shape, dtype=torch.float32, device=pad.device).masked_fill(pad, float("-inf"))[:, None, None]


def pano_layer(layer: nn.TransformerEncoderLayer, x, mask):
    """A pre-norm nn.TransformerEncoderLayer (GELU) through self_attention: x + attention(norm1(x)), then
    x + feed-forward(norm2(x)), with the layer's own modules."""
    x = x + layer.dropout1(self_attention(layer.self_attn, layer.norm1(x), mask))
    return x + layer.dropout2(layer.linear2(layer.dropout(F.gelu(layer.linear1(layer.norm2(x))))))


class CrossLayer(nn.Module):
    """Visual tokens attend to the text, then to each other (optionally with an additive bias).
    The language side (pre-training's MLM) attends to the visual tokens through the same
    cross-attention, then has self-attention and a feed-forward block of its own, as DUET's
    lang2visn direction; fine-tuning never runs it."""

    def __init__(self, hidden: int, heads: int, ffn: int, dropout: float):
        super().__init__()
        self.heads = heads
        self.cross = nn.MultiheadAttention(hidden, heads, dropout=dropout, batch_first=True)
        self.self_attn = nn.MultiheadAttention(hidden, heads, dropout=dropout, batch_first=True)
        self.ffn = feed_forward(hidden, ffn, dropout)
        self.norms = nn.ModuleList(nn.LayerNorm(hidden) for _ in range(3))
        self.lang_self = nn.MultiheadAttention(hidden, heads, dropout=dropout, batch_first=True)
        self.lang_ffn = feed_forward(hidden, ffn, dropout)
        self.lang_norms = nn.ModuleList(nn.LayerNorm(hidden) for _ in range(2))
        self.drop = nn.Dropout(dropout)

    def text_keys(self, txt):
        """The cross-attention's keys and values of the text, (2, B, heads, L, H / heads): a rollout's
        text is fixed, so they are projected once for all its steps instead of at every step."""
        b, n, h = txt.shape
        kv = F.linear(txt, self.cross.in_proj_weight[h:], self.cross.in_proj_bias[h:])
        return kv.view(b, n, 2, self.heads, h // self.heads).permute(2, 0, 3, 1, 4)

    def attend_text(self, x, keys):
        """nn.MultiheadAttention's cross(x, txt, txt) from text_keys (the same weights and dropout)."""
        k, v, mask = keys
        return attend(self.cross, query(self.cross, x), k, v, mask)

    def forward(self, x, x_pad, txt, txt_pad, bias=None, keys=None, queries=None):
        """keys: (k, v, the mask of the text tokens to attend (B, 1, 1, L)) from text_keys, when the
        caller has them (then txt is not read). queries: the outputs of the first `queries` tokens
        alone (each still attends to every token), or None: every token's."""
        keys = (*self.text_keys(txt), ~txt_pad[:, None, None, :]) if keys is None else keys
        x = self.norms[0](x + self.drop(self.attend_text(x, keys)))
        if bias is not None:  # (B, N, N) -> (B, 1, N, N), padded keys at -inf
            mask = bias.masked_fill(x_pad[:, None, :], float("-inf"))[:, None]
        else:
            mask = padding_mask(x_pad)
        if queries is None:
            x = x + self.drop(self_attention(self.self_attn, x, mask))
        else:
            x = x[:, :queries] + self.drop(self_attention(self.self_attn, x[:, :queries], mask[:, :, :queries], x))
        x = self.norms[1](x)
        return self.norms[2](x + self.drop(self.ffn(x)))

    def language(self, txt, txt_pad, vis, vis_pad):
        """MLM direction: the text attends to the visual tokens (the cross-attention and its LayerNorm
        shared, as LXMERT's), then to itself."""
        txt = self.norms[0](txt + self.drop(self.cross(txt, vis, vis, key_padding_mask=vis_pad, need_weights=False)[0]))
        n = self.lang_norms
        txt = n[0](txt + self.drop(self.lang_self(txt, txt, txt, key_padding_mask=txt_pad, need_weights=False)[0]))
        return n[1](txt + self.drop(self.lang_ffn(txt)))


class DUET(nn.Module):
    """DUET sized by `cfg`; at most one of cfg.bert_init and cfg.lxmert_init (LXMERT gives the text
    encoder and the cross-modal layers, BERT the text encoder)."""

    def __init__(self, cfg: DUETConfig):
        super().__init__()
        from transformers import BertConfig, BertModel

        self.cfg = cfg
        h, heads, drop, ffn = cfg.hidden, cfg.heads, cfg.dropout, cfg.ffn
        if cfg.bert_init and cfg.lxmert_init:
            raise PanogenError("agent.model: bert_init and lxmert_init both given; set one of them to null "
                               "(LXMERT initialises the text encoder too)")
        lxmert = load_lxmert(cfg) if cfg.lxmert_init else None
        if cfg.bert_init:
            try:
                self.text = BertModel.from_pretrained(cfg.bert_init, num_hidden_layers=cfg.text_layers,
                                                      add_pooling_layer=False)
            except (OSError, ValueError) as exc:
                raise PanogenError(f"agent.model.bert_init {cfg.bert_init!r}: cannot be loaded "
                                   f"({str(exc).splitlines()[0]}); give a local BERT folder") from None
            if self.text.config.hidden_size != h:
                raise PanogenError(f"agent.model.bert_init {cfg.bert_init}: hidden size "
                                   f"{self.text.config.hidden_size}, but agent.model.hidden is {h}; make them equal")
        else:  # random weights, at LXMERT's position and token-type counts when its weights are copied below
            lx = lxmert.config if lxmert is not None else None
            self.text = BertModel(BertConfig(
                vocab_size=cfg.vocab_size, hidden_size=h, num_hidden_layers=cfg.text_layers,
                num_attention_heads=heads, intermediate_size=ffn,
                max_position_embeddings=lx.max_position_embeddings if lx else cfg.max_text,
                type_vocab_size=lx.type_vocab_size if lx else 2,
                hidden_dropout_prob=drop, attention_probs_dropout_prob=drop), add_pooling_layer=False)
        self.img = nn.Sequential(nn.Linear(cfg.feature_dim, h), nn.LayerNorm(h))
        self.loc = nn.Sequential(nn.Linear(LOC_DIM, h), nn.LayerNorm(h))
        self.nav_type = nn.Embedding(3, h)  # 0 other view, 1 navigable candidate, 2 object
        self.img_norm = nn.LayerNorm(h)  # DUET's image embedding ends in a LayerNorm and a dropout
        self.img_drop = nn.Dropout(drop)
        self.pano = nn.TransformerEncoder(  # DUET's: pre-norm layers and a final LayerNorm
            nn.TransformerEncoderLayer(h, heads, ffn, drop, activation="gelu", batch_first=True, norm_first=True),
            cfg.pano_layers, norm=nn.LayerNorm(h), enable_nested_tensor=False)
        self.step = nn.Embedding(cfg.max_steps + 2, h)
        self.gpos = nn.Sequential(nn.Linear(GLOBAL_POS_DIM, h), nn.LayerNorm(h))
        self.lpos = nn.Sequential(nn.Linear(LOCAL_POS_DIM, h), nn.LayerNorm(h))
        self.global_layers = nn.ModuleList(CrossLayer(h, heads, ffn, drop) for _ in range(cfg.cross_layers))
        self.local_layers = nn.ModuleList(CrossLayer(h, heads, ffn, drop) for _ in range(cfg.cross_layers))
        self.dist_bias = nn.Linear(1, 1)
        self.global_head, self.local_head = mlp(h, h, 1), mlp(h, h, 1)
        self.fuse = mlp(2 * h, h, 1)  # DUET's fusion MLP on the two stop tokens
        self.mlm_head = mlp(h, h, self.text.config.vocab_size)
        self.mlm_head[-1].weight = self.text.embeddings.word_embeddings.weight  # tied, as BERT's MLM head
        self.mrm_head = mlp(h, h, cfg.logits_dim or cfg.feature_dim)
        if lxmert is not None:
            copy_lxmert(self, lxmert, cfg.lxmert_init)
        if cfg.objects:  # created last: the other parameters draw the same initial values as without
            self.og_head = mlp(h, h, 1)

    # -- encoders
    def encode_text(self, ids, mask):
        return self.text(input_ids=ids, attention_mask=mask).last_hidden_state

    def encode_panorama(self, feats, loc, types, pad):
        """feats (N, V, F), loc (N, V, LOC_DIM), types (N, V) long (OBJECT_TYPE on object tokens),
        pad (N, V) bool -> (N, V, H)."""
        # the text's token-type embedding 1 marks the visual tokens, as DUET's shared one
        visual = self.text.embeddings.token_type_embeddings.weight[1]
        x = self.img_drop(self.img_norm(self.img(feats) + self.loc(loc) + self.nav_type(types) + visual))
        mask = padding_mask(pad)
        for layer in self.pano.layers:
            x = pano_layer(layer, x, mask)
        return self.pano.norm(x)

    # -- one navigation step (row 0 of both branches' inputs, the stop token, is zeros before its positions)
    def global_inputs(self, g):
        return g["nodes"] + self.step(g["steps"]) + self.gpos(g["pos"])

    def local_inputs(self, l):
        return l["tokens"] + self.lpos(l["pos"])

    def text_keys(self, txt, txt_pad) -> tuple:
        """forward's `keys`: every cross layer's text_keys stacked, global layers first (layers, 2, B,
        heads, L, H / heads), and the mask of the text tokens to attend (B, 1, 1, L); a step takes its
        walks' rows of both at once (dim 2 and 0)."""
        layers = (*self.global_layers, *self.local_layers)
        return torch.stack([layer.text_keys(txt) for layer in layers]), ~txt_pad[:, None, None, :]

    def forward(self, txt, txt_pad, g, l, keys=None, every_token=True):
        """txt (B, L, H), txt_pad (B, L) bool (True = padding); keys: text_keys(txt, txt_pad), or
        rows of it (then txt is not read). every_token False (a rollout, which reads the fused and
        grounding logits alone): the last local layer and the local head run for the stop and candidate
        tokens only (K below becomes the last candidate's column + 1; every token with objects).
        g: nodes (B, M, H) (row 0 = stop, zeros), steps (B, M), pos (B, M, 7), dists (B, M, M),
           pad (B, M), visited (B, M) bool.
        l: tokens (B, K, H) (row 0 = stop), pos (B, K, 14), pad (B, K), cand (B, K) bool (stop
           included), node (B, K) long: the map index of each candidate token (0 elsewhere);
           obj (B, K) bool, the object tokens (REVERIE).
        Returns global/local/fused logits (masked with -inf), fusion weight, local outputs, and
        with objects the grounding logits "og" (B, K), -inf off the object tokens."""
        x = self.global_inputs(g)
        bias = self.dist_bias(g["dists"].unsqueeze(-1)).squeeze(-1)
        kv, text_mask = self.text_keys(txt, txt_pad) if keys is None else keys
        n = len(self.global_layers)
        kv = kv.unbind(0)  # one backward node for all layers (a select's backward writes a zero tensor of all)
        for j, layer in enumerate(self.global_layers):
            x = layer(x, g["pad"], txt, txt_pad, bias, keys=(*kv[j], text_mask))
        y = self.local_inputs(l)
        queries = None
        if not every_token and "obj" not in l:  # the stop and candidates come first (walk.step_inputs)
            queries = int(l["cand"].any(0).nonzero().max()) + 1
            l = {**l, "cand": l["cand"][:, :queries], "node": l["node"][:, :queries]}
        for j, layer in enumerate(self.local_layers):
            y = layer(y, l["pad"], txt, txt_pad, keys=(*kv[n + j], text_mask),
                      queries=queries if j == len(self.local_layers) - 1 else None)
        g_valid = ~g["pad"] & ~g["visited"]
        g_valid[:, 0] = True
        w = torch.sigmoid(self.fuse(torch.cat([x[:, 0], y[:, 0]], -1)))  # (B, 1)
        g_raw = w * self.global_head(x).squeeze(-1)
        l_raw = (1 - w) * self.local_head(y).squeeze(-1)
        # local logits onto the map: unvisited candidates to their node, the rest of the
        # unvisited map gets the backtracking logit (sum over visited candidates), stop to stop
        node_visited = torch.gather(g["visited"], 1, l["node"])
        cand = l["cand"].clone()
        cand[:, 0] = False
        back = (l_raw * (cand & node_visited)).sum(1, keepdim=True)
        ahead = cand & ~node_visited
        mapped = back.expand_as(g_raw).clone()
        mapped = mapped.scatter(1, torch.where(ahead, l["node"], 0), torch.where(ahead, l_raw, back))
        mapped[:, 0] = l_raw[:, 0]
        neg = float("-inf")
        out = {
            "global": g_raw.masked_fill(~g_valid, neg),
            "local": l_raw.masked_fill(~l["cand"], neg),
            "fused": (g_raw + mapped).masked_fill(~g_valid, neg),
            "weight": w.squeeze(-1),
            "local_out": y,
        }
        if "obj" in l:
            out["og"] = self.og_head(y).squeeze(-1).masked_fill(~l["obj"], neg)
        return out

    def mlm(self, txt, txt_pad, g, l):
        """Masked-token logits: the text states attend to the map (global layers) and to the current
        views (local layers), layer by layer; the two branches' text states are summed."""
        vis, views = self.global_inputs(g), self.local_inputs(l)
        txt_g = txt_l = txt
        for layer in self.global_layers:
            txt_g = layer.language(txt_g, txt_pad, vis, g["pad"])
        for layer in self.local_layers:
            txt_l = layer.language(txt_l, txt_pad, views, l["pad"])
        return self.mlm_head(txt_g + txt_l)

    def mrm(self, local_out):
        return self.mrm_head(local_out)


# -- LXMERT initialisation, as DUET's pre-training does it (`init_pretrained: lxmert`): the language
# layers and embeddings to the text encoder, the first cross_layers cross-modality layers to both
# branches, the MLM head; LXMERT's object-relation (visual) layers and heads are not used.
def load_lxmert(cfg: DUETConfig):
    from transformers import LxmertForPreTraining

    name = cfg.lxmert_init
    try:
        lxmert = LxmertForPreTraining.from_pretrained(name)
    except (OSError, ValueError) as exc:
        raise PanogenError(f"agent.model.lxmert_init {name!r}: cannot be loaded ({str(exc).splitlines()[0]}); "
                           "give a local LXMERT folder (e.g. unc-nlp/lxmert-base-uncased downloaded)") from None
    lx = lxmert.config
    need = {"hidden": (cfg.hidden, lx.hidden_size), "heads": (cfg.heads, lx.num_attention_heads),
            "ffn": (cfg.ffn, lx.intermediate_size)}
    wrong = [f"agent.model.{k} {ours} against LXMERT's {theirs}"
             for k, (ours, theirs) in need.items() if ours != theirs]
    wrong += [f"agent.model.{k} {getattr(cfg, k)} above LXMERT's {n} layers" for k, n in
              (("text_layers", lx.l_layers), ("cross_layers", lx.x_layers)) if getattr(cfg, k) > n]
    if lx.vocab_size != cfg.vocab_size:
        wrong.append(f"its vocabulary {lx.vocab_size} against the tokenizer's {cfg.vocab_size}")
    if wrong:
        raise PanogenError(f"agent.model.lxmert_init {name}: does not fit the agent ({'; '.join(wrong)}); "
                           "size agent.model (and agent.tokenizer) as LXMERT is")
    return lxmert


def lxmert_names(text_layers: int, cross_layers: int) -> dict[str, list[str]]:
    """Each of our parameters initialised from LXMERT -> its LXMERT tensors (three, concatenated, for
    an attention's packed query/key/value)."""
    names = {f"text.embeddings.{n}": [f"lxmert.embeddings.{n}"] for n in
             ("word_embeddings.weight", "position_embeddings.weight", "token_type_embeddings.weight",
              "LayerNorm.weight", "LayerNorm.bias")}
    bert_layer = [f"{m}.{p}" for m in ("attention.self.query", "attention.self.key", "attention.self.value",
                                       "attention.output.dense", "attention.output.LayerNorm", "intermediate.dense",
                                       "output.dense", "output.LayerNorm") for p in ("weight", "bias")]
    for i in range(text_layers):  # BertLayer and LxmertLayer name their tensors alike
        names.update({f"text.encoder.layer.{i}.{n}": [f"lxmert.encoder.layer.{i}.{n}"] for n in bert_layer})

    def attention(ours, theirs, out):
        return {f"{ours}.in_proj_{p}": [f"{theirs}.{qkv}.{p}" for qkv in ("query", "key", "value")]
                for p in ("weight", "bias")} | {f"{ours}.out_proj.{p}": [f"{out}.{p}"] for p in ("weight", "bias")}

    def linear(ours, theirs):
        return {f"{ours}.{p}": [f"{theirs}.{p}"] for p in ("weight", "bias")}

    for branch in ("global_layers", "local_layers"):
        for j in range(cross_layers):
            o, x = f"{branch}.{j}", f"lxmert.encoder.x_layers.{j}"
            for ours, theirs, att in ((f"{o}.cross", f"{x}.visual_attention", "att"),
                                      (f"{o}.self_attn", f"{x}.visn_self_att", "self"),
                                      (f"{o}.lang_self", f"{x}.lang_self_att", "self")):
                names.update(attention(ours, f"{theirs}.{att}", f"{theirs}.output.dense"))
            for ours, theirs in ((f"{o}.norms.0", f"{x}.visual_attention.output.LayerNorm"),
                                 (f"{o}.norms.1", f"{x}.visn_self_att.output.LayerNorm"),
                                 (f"{o}.ffn.0", f"{x}.visn_inter.dense"), (f"{o}.ffn.3", f"{x}.visn_output.dense"),
                                 (f"{o}.norms.2", f"{x}.visn_output.LayerNorm"),
                                 (f"{o}.lang_norms.0", f"{x}.lang_self_att.output.LayerNorm"),
                                 (f"{o}.lang_ffn.0", f"{x}.lang_inter.dense"),
                                 (f"{o}.lang_ffn.3", f"{x}.lang_output.dense"),
                                 (f"{o}.lang_norms.1", f"{x}.lang_output.LayerNorm")):
                names.update(linear(ours, theirs))
    names.update(linear("mlm_head.0", "cls.predictions.transform.dense"))
    names.update(linear("mlm_head.2", "cls.predictions.transform.LayerNorm"))
    names["mlm_head.3.bias"] = ["cls.predictions.bias"]  # its weight is the (tied) word embeddings
    return names


def copy_lxmert(model: nn.Module, lxmert, name: str) -> None:
    theirs = lxmert.state_dict()
    ours = dict(model.named_parameters(remove_duplicate=False))
    with torch.no_grad():
        for target, sources in lxmert_names(model.cfg.text_layers, model.cfg.cross_layers).items():
            value = torch.cat([theirs[s] for s in sources])
            if value.shape != ours[target].shape:
                raise PanogenError(f"agent.model.lxmert_init {name}: {', '.join(sources)} has shape "
                                   f"{tuple(value.shape)}, the agent's {target} {tuple(ours[target].shape)}; "
                                   "give an LXMERT of the agent's sizes")
            ours[target].copy_(value)
