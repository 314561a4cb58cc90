# Our teacher: Generalised ICP (one Gauss-Newton step per iteration), the paper's G-ICP row.
# Same settings as the hints it generates for NAR-*ICP (bench.icp.TeacherConfig).
describe: {label: G-ICP, group: teacher, order: 300}
max_iterations: 30
tolerance: 1.0e-10        # stop once error <= tolerance (the paper's maximum tolerance)
direction: tgt_to_src     # the paper's: each target point takes its nearest moved source point
k_normals: 20             # neighbours for normals (p2l) / covariances (g_icp)
gicp_epsilon: 1.0e-3
max_correspondence_distance: null   # null: no cut-off (the paper's)
batch_size: 1024
# scans (over downsample_above points, not object clouds) are prepared as the Open3D peers prepare them:
# Open3D voxel-downsampling, correspondences within a cut-off, k-d tree searches
voxel_size: 0.5
downsample_above: 5000
large_max_correspondence_distance: 2.0
presets:
  quick:
    max_iterations: 10      # as the quick NAR-*ICP presets' hints (runner reruns a teacher with a model's own settings anyway)
  paper:
    max_iterations: 30
