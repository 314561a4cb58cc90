# Open3D's point-to-plane ICP (its registration pipeline, legacy API), pair by pair from the identity.
describe: {group: peer, order: 510}
max_iterations: 30
relative_fitness: 1.0e-6
relative_rmse: 1.0e-6
normal_neighbours: 20           # k of the k-NN normals (point-to-plane) / covariances (GICP)
gicp_epsilon: 1.0e-3
max_correspondence_distance: null   # object-level clouds: no cut-off, as the paper runs ICP
# large clouds (over downsample_above points) are voxel-downsampled and matched within a cut-off
voxel_size: 0.5
downsample_above: 5000
large_max_correspondence_distance: 2.0
