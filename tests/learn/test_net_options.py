"""The network's observation options (`NetConfig.station_features`, `tour_features`,
`view_trucks`): each survives its checkpoint, its numpy actor gives torch's logits, and an earlier
checkpoint (without the key) loads with the option off."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from etruck_opt.generate import generate_instance
from etruck_opt.learn.checkpoint import save_checkpoint
from etruck_opt.learn.graph_net import GraphActorCritic, NetConfig
from etruck_opt.learn.graph_obs import GRAPH_LAYOUT, GraphBuilder, action_width, collate
from etruck_opt.learn.graphppo import load_model
from etruck_opt.learn.numpy_actor import NumpyActor
from etruck_opt.network import synthetic
from etruck_opt.sim.engine import Simulator

torch.set_num_threads(1)
NET = synthetic(0)


@pytest.mark.parametrize("option,value,mode", [("station_features", True, "sequential"),
                                               ("tour_features", True, "flexible"),
                                               ("view_trucks", 3, "sequential")])
def test_an_option_survives_its_checkpoint_and_the_numpy_actor_agrees(tmp_path, option, value, mode):
    net = NetConfig(need_charges=4, **{option: value})
    torch.manual_seed(0)
    model = GraphActorCritic(net).eval()
    assert model.a_in.in_features == action_width(4, net.station_features, net.tour_features)
    path = tmp_path / "net.pt"
    save_checkpoint(path, {"method": "graphppo", "layout": dict(GRAPH_LAYOUT), "net": net.to_dict(),
                           "model": model.state_dict()})
    loaded, _ = load_model(path)
    assert loaded.cfg == net
    actor = NumpyActor(loaded)
    sim = Simulator(generate_instance(NET, 8, 4, mode, 2, network_path="synthetic:0"), deterministic=True)
    sim.reset(2)
    rng = np.random.default_rng(2)
    builder = GraphBuilder.for_net(sim, loaded.cfg)
    for _ in range(30):
        if sim.done:
            break
        g = builder.build()
        with torch.inference_mode():
            theirs = model(collate([g]), value=False)[0][0, :len(g.actions)].numpy()
        np.testing.assert_allclose(actor.logits(g), theirs, rtol=1e-4, atol=5e-4)
        sim.step(sim.feasible[int(rng.integers(len(sim.feasible)))])
    default = NetConfig(**{k: v for k, v in net.to_dict().items() if k != option})
    assert getattr(default, option) == getattr(NetConfig(), option)
