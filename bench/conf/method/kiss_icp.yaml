# KISS-ICP pairwise: target as the local map, source aligned to it from the identity.
describe: {group: peer, order: 530}
voxel_size: null          # null: max_range / 100, KISS-ICP's default
max_range: 100.0
min_range: 0.0
initial_threshold: 2.0    # sigma of the robust kernel; correspondences within 3 sigma
max_points_per_voxel: 20
max_num_iterations: 500
convergence_criterion: 1.0e-4
