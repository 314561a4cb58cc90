# @package _global_
# Issue 26 item 2: the teachers in the paper's regime on the paper's four sequences (00, 02, 04, 06; frames 0-9 of
# ../shared/data/semantickitti_paper, every scan labelled) with SGPR's semantic objects, beside the same scans'
# geometry-only objects, against the paper's Table I rows (bench report --experiment calibration_semantic: the
# calibration page, reports/calibration_semantic/). Both candidates take the chosen regime (frame_protocol: paper;
# the teachers plain, cut off at 2/4/6 m, and in the paper regime of bench/conf/protocol/), 64 nodes a scan, every
# pair a test pair (split all); these frames have pairs at 1.6 m and 11.3 m, none 24 m apart (that band is reported
# empty). One seed per run, the report pools the seeds found:
#   bench run experiment=calibration_semantic kitti_root=../shared/data/semantickitti_paper seed=0   # and seed=1, 2
#   bench report --experiment calibration_semantic --out reports/calibration_semantic
defaults:
  - override /preset: paper
  - _self_
name: calibration_semantic
tables:
  - experiment: calibration_kitti
    overrides: ["++data_overrides.kitti_objects.frame_protocol=paper", "++data_overrides.kitti_objects.geometry_only=true",
                "++data_overrides.kitti_objects.sequences=['00','02','04','06']"]
  - experiment: calibration_kitti
    overrides: ["++data_overrides.kitti_objects.frame_protocol=paper", "++data_overrides.kitti_objects.geometry_only=false",
                "++data_overrides.kitti_objects.sequences=['00','02','04','06']"]
