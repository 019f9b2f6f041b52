"""The GraphPPO actor at inference, in numpy: one decision at a time, the trained torch weights.

A decision's graph has tens of nodes, so the network's forward pass is a few hundred tiny
operations, and torch's fixed cost per operation (dispatch, autograd bookkeeping even in
inference mode) is most of its time; numpy's is several times smaller. This module evaluates the
actor's logits of `graph_net.GraphActorCritic` for one `StateGraph` (the B = 1 path of its
`forward`, without the critic) from a copy of the model's weights. Training keeps the torch
model; `tests/learn/test_numpy_actor.py` holds the two to the same logits and choices.
"""
from __future__ import annotations

import math

import numpy as np

from .graph_obs import CLIP, IN_SLOT, N_IN, NODE_TYPES, OUT_SLOT, RELATIONS, StateGraph, fan_in


def _relu(x: np.ndarray) -> np.ndarray:
    return np.maximum(x, 0.0)


class NumpyActor:
    """Logits over a StateGraph's feasible actions, from a GraphActorCritic's actor weights."""

    def __init__(self, model) -> None:
        def w(lin):
            return (lin.weight.detach().numpy().T.copy(),
                    None if lin.bias is None else lin.bias.detach().numpy().copy())

        cfg = model.cfg
        self.H, self.M = cfg.hidden, cfg.message
        self.enc = {t: w(model.enc[t]) for t in NODE_TYPES}
        self.layers = []
        for layer in model.layers:
            self.layers.append({
                "proj": {t: w(layer.proj[t]) for t in NODE_TYPES},
                "edge": [w(lin) for lin in layer.edge],
                "mix": {t: w(layer.mix[t])[0] for t in NODE_TYPES if N_IN[t]},
            })
        self.glob = w(model.glob)
        self.a_in, self.a_tgt, self.a_ctx = w(model.a_in), w(model.a_tgt)[0], w(model.a_ctx)[0]
        self.a_self = [w(lin) for lin in model.a_self]
        self.a_nb = [w(lin)[0] for lin in model.a_nb]
        self.query = w(model.query)

    def _block(self, P: np.ndarray, k: int) -> np.ndarray:
        """Block k of a node type's projection: W_0 (k = 0, H wide), then the M-wide A_r / B_r."""
        H, M = self.H, self.M
        lo = 0 if k == 0 else H + (k - 1) * M
        return P[:, lo:lo + (H if k == 0 else M)]

    def logits(self, g: StateGraph) -> np.ndarray:
        """One logit per action of `g` (its `actions` order)."""
        H, M = self.H, self.M
        h = {}
        for t in NODE_TYPES:
            W, b = self.enc[t]
            h[t] = _relu(np.clip(g.x[t], -CLIP, CLIP) @ W + b)
        edges = [(src, dst, np.clip(feat, -CLIP, CLIP), *fan_in(dst, g.x[d].shape[0]))
                 for (src, dst, feat), (_, _, d) in zip(g.edges, RELATIONS)]
        for lay in self.layers:
            P = {t: h[t] @ lay["proj"][t][0] + lay["proj"][t][1] for t in NODE_TYPES}
            msgs: dict[str, list] = {t: [] for t in NODE_TYPES}
            for r, (_, s, d) in enumerate(RELATIONS):
                src, dst, feat, inv, k = edges[r]
                recv = self._block(P[d], 1 + IN_SLOT[r])
                n_d = recv.shape[0]
                if len(src) == 0:
                    msgs[d].append(np.zeros((n_d, M), dtype=recv.dtype))
                    continue
                We, be = lay["edge"][r]
                pre = feat @ We + be + self._block(P[s], 1 + N_IN[s] + OUT_SLOT[r])[src]
                if k:  # every receiver has k senders, edges sorted by receiver
                    m = _relu(pre.reshape(n_d, k, M) + recv[:, None, :])
                    agg = m.sum(1) * (1.0 / k) if k > 1 else m[:, 0]  # sum · 1/k: np.mean costs more
                else:
                    m = _relu(pre + recv[dst])
                    agg = np.zeros((n_d, M), dtype=m.dtype)
                    np.add.at(agg, dst, m)
                    agg *= inv[:, None]
                msgs[d].append(agg)
            out = {}
            for t in NODE_TYPES:
                upd = self._block(P[t], 0)
                if N_IN[t]:
                    upd = upd + (np.concatenate(msgs[t], axis=1) @ lay["mix"][t]) * (1.0 / N_IN[t])
                out[t] = h[t] + _relu(upd)
            h = out
        pools = [h[t].sum(0) * (1.0 / h[t].shape[0]) if h[t].shape[0] else np.zeros(H, dtype=np.float32)
                 for t in NODE_TYPES]
        Wg, bg = self.glob
        pools.append(_relu(g.glob @ Wg + bg))
        s = np.concatenate(pools + [h["truck"][g.active]])
        nd, nc = h["delivery"].shape[0], h["charger"].shape[0]
        table = np.concatenate([h["delivery"], h["charger"], np.zeros((1, H), dtype=np.float32)])
        tg = np.where(g.a_type == 1, g.a_idx, np.where(g.a_type == 2, nd + g.a_idx, nd + nc))
        Wi, bi = self.a_in
        a = _relu(np.clip(g.a_feat, -CLIP, CLIP) @ Wi + bi + table[tg] @ self.a_tgt + s @ self.a_ctx)
        for (Ws, bs), Wn in zip(self.a_self, self.a_nb):
            a = a + _relu(a @ Ws + bs + (a.sum(0) * (1.0 / len(a))) @ Wn)
        Wq, bq = self.query
        return (a @ (s @ Wq + bq)) * (1.0 / math.sqrt(H))
