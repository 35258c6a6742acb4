"""Ray RLlib trainer for the graph MAPPO policy (optional extra ``rllib``); see docs/rllib.md."""
