# Training recipe of the shipped default model (see README "Default model"); the CLI flags of
# `octnet train` override each of these. Kept for reference: `octnet train` does not read this file.
distribution: normal
components: 20
epochs: 40
augment: true        # the 8 symmetries of every training map
maps_per_batch: 16
lr: 0.001
bn_eps: 0.001
bn_momentum: 0.01
bn_recalibrate: true
