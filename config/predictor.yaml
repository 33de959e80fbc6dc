# Parameters of the predictor node, with their defaults:
#   ros2 run octnet_ros predictor --ros-args --params-file config/predictor.yaml
predictor:
  ros__parameters:
    model_path: ""                # model JSON/safetensors stem; "" = the model shipped in the package (read-only)
    symmetry_search: true         # each window drawn in whichever of its 8 symmetries is most like a reference, for
                                  # OCTNet and nearest-map models, where symmetry_average is 0 (read-only); false with
                                  # symmetry_average 0: 2-3x faster predictions
    map_durability: transient_local  # transient_local (nav2 map_server, slam_toolbox) or volatile (read-only)
    model_cell_size: 0.25         # metres per model cell (a 40-cell window is 10 m); 0.0 = matched per map: the cell size
                                  # that gives the map's free space the median clearance of the model's training maps
    min_cell_size: 0.1            # metres: a map on which no window gives a valid path at model_cell_size (free space
                                  # too small or narrow for people-sized windows: TurtleBot3's sandbox) is drawn again
                                  # at half the cell size, halved again while none does, down to this; 0 = never
    coarse_scale: 2.0             # also tile the map at this multiple of model_cell_size and pool those windows'
                                  # samples (an open hall wider than a window); 0 or 1 = one scale only (0..10)
    parallel_tilings: true        # sample the coarse tiling on a second thread beside the first (the same samples);
                                  # false = one after the other on one thread
    stable_windows: true          # beside a SLAM node: windows on a lattice fixed in the map frame, each drawing from
                                  # a random stream of its own (keyed by seed and its place), every prediction from
                                  # the same seed: a map update re-draws only the windows it changes, and keeps the
                                  # others' samples from the last map (every shipped model); false = one stream for
                                  # all windows on the map's own grid, each prediction from the next seed
    window_stride: 20             # step between overlapping 40x40-cell windows, model cells (1..40)
    min_free_fraction: 0.05       # windows with less free space are skipped (0..1)
    occupied_threshold: 65        # OccupancyGrid value at or above which a cell is occupied (nav2's); -1 is never free
    min_obstacle_area: 0.005      # m^2: occupied specks (8-connected groups of occupied cells) smaller than this read as
                                  # free, for the prediction, its heat map and the completions (a SLAM map's noise;
                                  # 0.005: single cells of a 0.05 m map, not nav2 depot's 2-4 cell pillars);
                                  # 0 = every occupied cell is an obstacle
    unknown_hole_area: 0.1        # m^2: holes of unknown in free space (8-connected groups of unknown cells with no
                                  # occupied neighbour, clear of the map's edge) smaller than this read as free, for the
                                  # prediction, its heat map and the completions (beams passed between them); 0 = every
                                  # unknown cell blocks
    trajectories_per_window: 20   # trajectories sampled in each window
    samples_by_free_area: false   # true: per window in proportion to its share of the free area (20 on average)
    body_radius: 0.25             # metres every path keeps from blocked and unknown cells (half a shoulder width); 0 = may touch
    refine_steps: 5               # nudge drawn paths off the walls in this many steps before they are checked; 0 = as drawn
    refine_clearance: 2.0         # model cells a nudged path's points should keep from walls (beyond body_radius)
    refine_reach: 0.0             # model cells a drawn path may reach into walls and still be nudged (0: only paths in
                                  # free space move, none is rescued; -1 = every path)
    points_per_trajectory: 50     # poses per published nav_msgs/Path
    seed: 0                       # seed of the predictions (-1: one drawn at start-up): with stable_windows every
                                  # prediction draws from it, plus one per ~/regenerate call; without, the first
                                  # prediction draws from it and each later one adds 1
    max_attempts: 2000            # candidates drawn per window at most
    temperature: 0.0              # sampling temperature; 0 = the model's own default
    rescue_components: false      # OCTNet: components whose pilot draws in a window are all invalid drawn hotter there,
                                  # up to the model's rescue_temperature (off: about 2x the time with symmetry_average 0)
    symmetry_average: 1.0         # each window drawn from all 8 of its symmetries at once (a real map's windows have no
                                  # canonical orientation): OCTNet weighs each version's mixture by its largest S_H to
                                  # this power, other models take the 8 equally; 0.0 = off (symmetry_search decides)
    unknown_as_open: true         # with symmetry_average: the prior also reads unknown cells as open space (where the
                                  # view or the map ended) and averages that with unknown-as-wall; paths never enter them
    cut_at_unknown: true          # a sampled path running on into unknown space or off the map is cut where it leaves the
                                  # known free space (at least a quarter of its curve kept), not rejected; never enters them
    align_to_walls: true          # cut windows along the map's dominant wall direction (buildings at any angle)
    route_join_distance: 0.5      # metres: where a path leaves its window, one of another window passing this close continues it
    max_route_length: 200.0       # metres a joined route grows to at most
    max_paths: 100                # Paths published per prediction at most: the most representative (heat map: all)
    consensus_power: 4.0          # heat map: each sample weighs (2 a)^this, a in [0, 1] its agreement in heading with the
                                  # other windows' samples near it (0.5: no direction there); 0.0 = every sample counts 1
    consensus_blur: 8.0           # metres (sigma): how far the other windows' samples reach that agreement
    clearance_power: 1.0          # heat map: the samples' density times each cell's distance to the nearest wall to this
                                  # power (people keep clear of walls; people seen are added as they are); 0.0 = off
    clearance_cap: 3.0            # metres: a cell's clearance counts at most this much there (a free exterior's tens of
                                  # metres do not draw the heat map out of the building); 0.0 = no cap
    blur_per_clearance: 0.25      # heat map: the samples' blur grows to this times a cell's clearance where that is more
                                  # than heatmap_blur, up to 2 m (lanes in open space); 0.0 = heatmap_blur everywhere
    observed_weight: 10.0         # finished tracks: the model's prior counts as this many observed people per window
    max_cells: 25000000           # maps with more cells are rejected with a warning
    heatmap_resolution: 0.25      # metres per cell of predicted_paths/heatmap; 0.0 = the map's own (slow on big maps)
    heatmap_blur: 0.5             # Gaussian blur (sigma, metres) of the paths' density in the heat map (grown in open
                                  # space by blur_per_clearance)
    filter_type: 1                # CostmapFilterInfo for the heat map, when nav2_msgs is importable: 1 = speed limit (%)
    filter_base: 100.0            # ... speed limit = base + multiplier x heat value (0..100)
    filter_multiplier: -0.5       # ... -0.5: half speed where the prior is densest
    max_observed_tracks: 1000     # finished tracks (observed_tracks/complete) kept for the current building at most
    relearn_every: 10             # predict again after this many new finished tracks
    # completions of observed_tracks (one person's track so far) on predicted_paths/conditioned
    conditioned_per_track: 20     # completions per observed track
    conditioned_horizon_s: 4.8    # seconds a completion reaches beyond the last observed pose
    conditioned_step_s: 0.4       # seconds between a completion's poses
    conditioned_history_s: 3.2    # seconds of the observed track conditioned on (its latest, at most 8 points)
    observation_noise: 0.25       # metres: spread of observed positions about the person's smooth path
    kinematic_share: 0.9          # share of candidates from the person's own motion (straight on), the rest OCTNet's posterior
    heading_sd: 0.25              # radians: heading spread of those, about the last observed step's
    log_speed_sd: 0.25            # spread of every candidate's speed (sd of its log) about the observed speed
    speed_steps: 1                # the observed speed: mean over the track's last this many steps
    obstacle_tolerance: 0.0       # metres a completion may reach into blocked cells (imprecise maps); 0 = free space only
    history_weight: 10.0          # finished tracks passing a person (within history_radius, same way): n / (this + n) of
                                  # the candidates follow them on
    history_radius: 1.0           # metres
    completion_rounds: 4          # rounds of candidates before completions meeting an obstacle are cut there
    walk_on: true                 # one completion walks straight on at the person's heading and speed, turning
                                  # only round obstacles
    conditioned_symmetry_search: false  # also search the person's window's 8 symmetries (8x the features, ~2x the time)
