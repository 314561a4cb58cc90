# The teachers as every other table runs them: no correspondence cut-off (the method files' default, the paper's
# stated setting). A paper-regime experiment is switched back on the command line, one method at a time:
#   bench run experiment=sim_to_real_paper protocol/teacher@method_overrides.p2p_icp=realistic
max_correspondence_distance: null
