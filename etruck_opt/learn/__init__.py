"""Learned policies: GraphPPO (graph_obs, graph_net, graphppo), the SB3 PPO / MaskablePPO baselines
(sb3_baselines), checkpoints with cards (checkpoint) and their Policy wrappers (policies).

Nothing is imported here, so that `import etruck_opt` stays light; import the submodules.
"""
