# @package _global_
# The knobs left after the paper regime, one at a time, on the real scans (reports/calibration.md, "The knobs left"):
# G-ICP's covariance regulariser (epsN: N / 1000) and point-to-plane without its stability fallback (k: neighbours of
# the normals), each with the paper regime's 6 m cut-off. experiment=calibration runs it on the paper protocol's
# data; the report puts its rows beside calibration_kitti's (the same pairs).
defaults:
  - calibration_kitti
  - /protocol/g_icp@method_variants.g_icp_paper_eps3: paper
  - /protocol/g_icp@method_variants.g_icp_paper_eps5: paper
  - /protocol/g_icp@method_variants.g_icp_paper_eps10: paper
  - /protocol/g_icp@method_variants.g_icp_paper_eps15: paper
  - /protocol/g_icp@method_variants.g_icp_paper_eps20: paper
  - /protocol/g_icp@method_variants.g_icp_paper_eps30: paper
  - /protocol/g_icp@method_variants.g_icp_paper_eps50: paper
  - /protocol/teacher@method_variants.p2l_icp_paper_open3d_k10: paper
  - /protocol/teacher@method_variants.p2l_icp_paper_open3d_k20: paper
  - /protocol/teacher@method_variants.p2l_icp_paper_open3d_k40: paper
  - _self_
name: calibration_kitti_knobs
methods: [g_icp_paper_eps3, g_icp_paper_eps5, g_icp_paper_eps10, g_icp_paper_eps15, g_icp_paper_eps20, g_icp_paper_eps30,
          g_icp_paper_eps50, p2l_icp_paper_open3d_k10, p2l_icp_paper_open3d_k20, p2l_icp_paper_open3d_k40]
method_variants:
  g_icp_paper_eps3: {base: g_icp, gicp_epsilon: 0.003}
  g_icp_paper_eps5: {base: g_icp, gicp_epsilon: 0.005}
  g_icp_paper_eps10: {base: g_icp, gicp_epsilon: 0.01}
  g_icp_paper_eps15: {base: g_icp, gicp_epsilon: 0.015}
  g_icp_paper_eps20: {base: g_icp, gicp_epsilon: 0.02}
  g_icp_paper_eps30: {base: g_icp, gicp_epsilon: 0.03}
  g_icp_paper_eps50: {base: g_icp, gicp_epsilon: 0.05}
  p2l_icp_paper_open3d_k10: {base: p2l_icp, p2l_stability: null, k_normals: 10}
  p2l_icp_paper_open3d_k20: {base: p2l_icp, p2l_stability: null, k_normals: 20}
  p2l_icp_paper_open3d_k40: {base: p2l_icp, p2l_stability: null, k_normals: 40}
