# @package _global_
# The teachers of the calibration sweep on object centroids (experiment=calibration_kitti, calibration_street_sim;
# reports/calibration.md): the three teachers as the registry builds them, point-to-plane also without its stability
# fallback (Open3D's estimator), and each with a correspondence cut-off of 2, 4 and 6 m, and in the paper regime
# (bench/conf/protocol/: 6 m, G-ICP epsilon 0.1). A row of the report is one of these sets: a variant's name is its
# base and the set's suffix (p2p_icp_cut2: set cut2), its settings are read off the logged configs.
defaults:
  - /protocol/teacher@method_variants.p2p_icp_paper: paper
  - /protocol/teacher@method_variants.p2l_icp_paper: paper
  - /protocol/g_icp@method_variants.g_icp_paper: paper
  - _self_
methods: [p2p_icp, p2l_icp, g_icp, p2l_icp_open3d, p2p_icp_cut2, p2l_icp_cut2, g_icp_cut2, p2p_icp_cut4, p2l_icp_cut4,
          g_icp_cut4, p2p_icp_cut6, p2l_icp_cut6, g_icp_cut6, p2p_icp_paper, p2l_icp_paper, g_icp_paper]
method_variants:
  p2l_icp_open3d: {base: p2l_icp, p2l_stability: null}
  p2p_icp_cut2: {base: p2p_icp, max_correspondence_distance: 2.0}
  p2l_icp_cut2: {base: p2l_icp, max_correspondence_distance: 2.0}
  g_icp_cut2: {base: g_icp, max_correspondence_distance: 2.0}
  p2p_icp_cut4: {base: p2p_icp, max_correspondence_distance: 4.0}
  p2l_icp_cut4: {base: p2l_icp, max_correspondence_distance: 4.0}
  g_icp_cut4: {base: g_icp, max_correspondence_distance: 4.0}
  p2p_icp_cut6: {base: p2p_icp, max_correspondence_distance: 6.0}
  p2l_icp_cut6: {base: p2l_icp, max_correspondence_distance: 6.0}
  g_icp_cut6: {base: g_icp, max_correspondence_distance: 6.0}
  p2p_icp_paper: {base: p2p_icp}
  p2l_icp_paper: {base: p2l_icp}
  g_icp_paper: {base: g_icp}
