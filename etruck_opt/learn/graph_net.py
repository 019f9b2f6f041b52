"""The graph actor-critic of paper §4.2, in pure torch.

Why not PyG: it is not installed here, and on CPU its scatter kernels are the same index_add_ /
scatter_add_ that we call; what we measured to matter is the number of per-edge passes. So each
node type gets one projection matmul for all its roles, relations whose receivers all have the
same number of senders (a delivery's one truck, the nearest stations) aggregate by a reshape
instead of a scatter, and messages are M = 16 wide while node embeddings are H wide.

State encoder: a linear+ReLU encoder per node type, then L hetero-interaction layers. In layer l the
message of relation r from u to v is an MLP on [h_v ‖ h_u ‖ x_uv]:

    μ_uv,r = ReLU(A_r h_v + B_r h_u + C_r x_uv + b_r)

(the weight on the concatenation, split by blocks, so that A_r h and B_r h are computed once per
node and only an addition and a ReLU run per edge), averaged over the neighbours N_r(v), mixed by
W'_r and averaged over the relations entering v's type, plus a self term (and a residual):

    h_v ← h_v + ReLU(W_0 h_v + 1/|R_v| Σ_r W'_r mean_{u ∈ N_r(v)} μ_uv,r)

Per-type mean pooling gives z = z_truck ‖ z_delivery ‖ z_charger ‖ g (g: global features); the
decision context is s = z ‖ h_active. Critic: MLP(s) → V. Actor: each feasible action is a node
of a complete graph, initialised from its features, the embedding of the state-graph node it
targets and s; L_A layers h_a ← h_a + ReLU(W_s h_a + W_n mean_b h_b) (a GCN on the complete graph
with self-loops alone would give every action the same embedding, hence the separate self term);
logits l(a) = ⟨h_a, W_q s⟩ / √H, softmax over the feasible actions only. Mean aggregations
everywhere make the output invariant to the order of the nodes of each type.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import torch
from torch import nn

from .graph_obs import (
    CHARGER_FEATURES,
    DELIVERY_FEATURES,
    EDGE_FEATURES,
    GLOBAL_FEATURES,
    IN_SLOT,
    N_IN,
    N_OUT,
    NODE_TYPES,
    OUT_SLOT,
    RELATIONS,
    TRUCK_FEATURES,
    GraphBatch,
    action_width,
)

FEATURES = {"truck": TRUCK_FEATURES, "delivery": DELIVERY_FEATURES, "charger": CHARGER_FEATURES}


@dataclass(frozen=True)
class NetConfig:
    """Sizes of the graph actor-critic."""

    hidden: int = 48        # node embedding size H
    message: int = 16       # message size M (per-edge work scales with M, node work with H)
    layers: int = 2
    action_layers: int = 2
    critic_hidden: int = 256
    need_charges: int = 0   # charge-to-need candidates on the action menu (`charge_menu`); 0 = the paper's
    station_features: bool = False  # a station action's detour and expected wait (`graph_obs`)
    tour_features: bool = False  # a flexible truck's delivery action's tour regret (`graph_obs`)
    view_trucks: int = 0  # trucks in the state graph: the active one and its nearest; 0 = all (`graph_obs`)

    def to_dict(self) -> dict:
        """The sizes as a plain dict (stored in checkpoints)."""
        return asdict(self)


class HeteroLayer(nn.Module):
    """One edge-conditioned hetero message-passing layer over all RELATIONS."""

    def __init__(self, H: int, M: int):
        super().__init__()
        self.H, self.M = H, M
        # per type one projection: [W_0 (H) | A_r (M) for relations into t | B_r (M) for relations out of t]
        self.proj = nn.ModuleDict({t: nn.Linear(H, H + M * (N_IN[t] + N_OUT[t])) for t in NODE_TYPES})
        self.edge = nn.ModuleList([nn.Linear(EDGE_FEATURES, M) for _ in RELATIONS])
        # W'_r of all relations into t, as one matrix on the concatenated neighbour means
        self.mix = nn.ModuleDict({t: nn.Linear(M * N_IN[t], H, bias=False) for t in NODE_TYPES if N_IN[t]})
        self.sizes = {t: [H] + [M] * (N_IN[t] + N_OUT[t]) for t in NODE_TYPES}
        self.recv_block = [1 + IN_SLOT[r] for r in range(len(RELATIONS))]
        self.send_block = [1 + N_IN[s] + OUT_SLOT[r] for r, (_, s, _) in enumerate(RELATIONS)]

    def forward(self, h: dict, batch: GraphBatch) -> dict:
        M = self.M
        # one matmul per node type, then views per block (one gradient buffer per type, not per block)
        P = {t: self.proj[t](h[t]).split(self.sizes[t], dim=1) for t in NODE_TYPES}
        msgs: dict[str, list] = {t: [] for t in NODE_TYPES}
        for r, (_, s, d) in enumerate(RELATIONS):
            src, dst, feat, inv, k = batch.edges[r]
            recv = P[d][self.recv_block[r]]
            n_d = recv.shape[0]
            if len(src) == 0:
                msgs[d].append(recv.new_zeros(n_d, M))
                continue
            lin = self.edge[r]
            pre = torch.addmm(lin.bias, feat, lin.weight.t()) + P[s][self.send_block[r]].index_select(0, src)
            if k:  # every receiver has exactly k senders and the edges are sorted by receiver: no scatter
                m = torch.relu(pre.view(n_d, k, M) + recv.unsqueeze(1))
                agg = m.mean(1) if k > 1 else m.squeeze(1)
            else:
                m = torch.relu(pre + recv.index_select(0, dst))
                agg = recv.new_zeros(n_d, M).index_add_(0, dst, m) * inv.unsqueeze(1)
            msgs[d].append(agg)
        out = {}
        for t in NODE_TYPES:
            upd = P[t][0]
            if N_IN[t]:
                upd = upd + self.mix[t](torch.cat(msgs[t], dim=1)) * (1.0 / N_IN[t])
            out[t] = h[t] + torch.relu(upd)
        return out


class GraphActorCritic(nn.Module):
    """Hetero message passing on the state graph, then the critic V(s) and one logit per feasible action."""

    def __init__(self, cfg: NetConfig = NetConfig()):
        super().__init__()
        self.cfg = cfg
        H = cfg.hidden
        self.enc = nn.ModuleDict({t: nn.Linear(FEATURES[t], H) for t in NODE_TYPES})
        self.layers = nn.ModuleList([HeteroLayer(H, cfg.message) for _ in range(cfg.layers)])
        self.glob = nn.Linear(GLOBAL_FEATURES, H)
        S = 5 * H
        self.critic = nn.Sequential(nn.Linear(S, cfg.critic_hidden), nn.ReLU(), nn.Linear(cfg.critic_hidden, 1))
        self.a_in = nn.Linear(action_width(cfg.need_charges, cfg.station_features, cfg.tour_features), H)
        self.a_tgt = nn.Linear(H, H, bias=False)
        self.a_ctx = nn.Linear(S, H, bias=False)
        self.a_self = nn.ModuleList([nn.Linear(H, H) for _ in range(cfg.action_layers)])
        self.a_nb = nn.ModuleList([nn.Linear(H, H, bias=False) for _ in range(cfg.action_layers)])
        self.query = nn.Linear(S, H)

    def forward(self, batch: GraphBatch, value: bool = True) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Masked logits [B, Amax] (−inf off the feasible actions) and values [B] (None if not `value`)."""
        H = self.cfg.hidden
        h = {t: torch.relu(self.enc[t](batch.x[t])) for t in NODE_TYPES}
        for layer in self.layers:
            h = layer(h, batch)
        B = batch.size
        pools = []
        for t in NODE_TYPES:
            if B == 1:  # the inference path: a plain mean
                pools.append(h[t].mean(0, keepdim=True) if h[t].shape[0] else h[t].new_zeros(1, H))
                continue
            p = h[t].new_zeros(B, H).index_add_(0, batch.graph_of[t], h[t])
            pools.append(p / batch.count[t].clamp(min=1.0).unsqueeze(1))
        pools.append(torch.relu(self.glob(batch.glob)))
        s = torch.cat(pools + [h["truck"].index_select(0, batch.active)], dim=1)
        v = self.critic(s).squeeze(1) if value else None
        table = torch.cat([h["delivery"], h["charger"], h["delivery"].new_zeros(1, H)], dim=0)
        tgt = table.index_select(0, batch.a_tgt.reshape(-1)).reshape(B, -1, H)
        mask = batch.a_mask
        mf = mask.unsqueeze(2).to(tgt.dtype)
        a = torch.relu(self.a_in(batch.a_feat) + self.a_tgt(tgt) + self.a_ctx(s).unsqueeze(1))
        n_act = mf.sum(1).clamp(min=1.0)
        for lin_s, lin_n in zip(self.a_self, self.a_nb):
            mean = (a * mf).sum(1) / n_act
            a = a + torch.relu(lin_s(a) + lin_n(mean).unsqueeze(1))
        logits = (a * self.query(s).unsqueeze(1)).sum(2) * (1.0 / math.sqrt(H))
        logits = logits.masked_fill(~mask, float("-inf"))
        return logits, v


def log_probs(logits: torch.Tensor) -> torch.Tensor:
    """log π over the padded action slots (−inf off the feasible ones)."""
    return torch.log_softmax(logits, dim=1)


def entropy(logp: torch.Tensor) -> torch.Tensor:
    """Entropy per graph of the masked distribution with log-probabilities `logp`."""
    p = logp.exp()
    return -(torch.where(p > 0, p * logp, torch.zeros_like(p))).sum(1)


def choose(logits: torch.Tensor, greedy: bool, generator: torch.Generator | None = None) -> torch.Tensor:
    """Slot index per graph: argmax, or a sample from the masked softmax."""
    if greedy:
        return logits.argmax(dim=1)
    probs = torch.softmax(logits, dim=1)
    return torch.multinomial(probs, 1, generator=generator).squeeze(1)
