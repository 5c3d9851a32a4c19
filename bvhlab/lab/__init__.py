"""The lab tools on top of the stages: benchmarks, comparison, robustness, peers, plots, pictures."""
