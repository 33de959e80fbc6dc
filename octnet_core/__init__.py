"""octnet_core: OCTNet trajectory priors from occupancy maps, without ROS.

Data flows one way: map -> windows -> features -> model -> samples -> prior.

- maps: OccupancyMap and its readers (Occ-Traj120, map_server YAML, OccupancyGrid arrays)
- datasets: Occ-Traj120 folders, splits by map, the 8 symmetries; synthetic: small test maps
- features: distance transforms and the Hausdorff similarities phi
- embedding: the RBF basis over tau and its batched ridge fit
- mdn: the mixture density network p(w | phi)
- interface: what every model is (Draws, TrajectoryModel, the one window-shape check)
- persistence: model files (safetensors + JSON) of every method, strictly validated
- training: the one gradient loop and batching by map
- octnet: OCTNet (config, target units, model); octnet_fit: its training (references, feature floor,
  image gate, whitening); conditional, gan, cvae, nearest: the baselines
- methods: the registry of methods, loading any model, sampling one map
- sampler: the one rejection loop and the one validity check
- windows: a real map to model windows and back; orientation: the map along its walls
- symmetry: a window's 8 symmetries (turns and mirrors): the search for the one most like a
  reference, the even average for any model, and draws turned back into the window's frame
- routes: window samples joined into routes, and the representative ones
- prediction: a whole map's trajectories and routes; heatmap: the prior's density per cell; consensus:
  each sample's weight in it, by how well the other windows' samples run with it
- streams: random numbers keyed by window (``stable_windows``); window_cache: the last prediction's
  windows, wall angle and path clusters, so a map update draws only the windows it changed
- tracks, scenes, track_eval: real tracks; real scenes as training windows; scores against people
- completion, completion_eval: observed tracks completed (the mixture conditioned on them);
  minADE/minFDE and the constant-velocity baselines
- metrics, evaluation: distances, MTD/coverage, the comparison protocol
- plotting, cli: pictures and the ``octnet`` command
"""
__version__ = "0.1.0"
