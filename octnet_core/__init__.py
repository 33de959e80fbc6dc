"""octnet_core: OCTNet trajectory priors from occupancy maps, without ROS.

Modules: maps, features, embedding, mdn, sampler, metrics, datasets, model, training, evaluation,
plotting, cli.
"""
__version__ = "0.1.0"
