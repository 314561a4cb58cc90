# @package _global_
# Robustness on the synthetic set (two figures the paper lacks): registration recall against the initial rotation
# angle (0-180 deg, in bins) and against the point noise std.
#   bench run -m experiment=robustness            # one suite per noise level (the sweep below)
#   bench run experiment=robustness               # the noise-free suite only: the rotation figure
#   bench report --experiment robustness          # both figures, from the logged runs
# Rotation: each test pair's angle is uniform in [0, 180] deg about a random axis (rotation_max_deg: 180), and the
# report bins the pairs by their initial angle (the identity floor's per-pair RRE^GT is that angle), so one suite
# holds every bin and a learned method trains once per suite, on that suite's train split (the same 0-180 deg
# distribution; the runner has no "train on the default set, test on a variant of the same dataset" yet).
# Noise: noise_std_m is swept; the noise figure counts the pairs with an initial angle up to 45 deg (the default
# synthetic set's range), so that it shows noise and not the rotation failures.
name: robustness
methods: [identity, constant_motion, descriptor_match, p2p_icp, p2l_icp, g_icp, difficp]
datasets: [synthetic]
data_overrides:
  synthetic:
    rotation_max_deg: 180.0
    noise_std_m: 0.0
    sizes: {test: 384}
hydra:
  sweeper:
    params:
      data_overrides.synthetic.noise_std_m: 0.0,0.5,1.0,2.0,4.0
