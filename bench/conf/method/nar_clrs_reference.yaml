# CLRS's own learner (dm-clrs's BaselineModel) on P2P-ICP's trajectories: the reference learner.
# It is dm-clrs 2.0.3, triplet_mpnn, trained on the P2 trajectories NAR-*ICP trains on; the reference its learner is checked against (bench/methods/nar_clrs_reference; needs pip install -e '.[clrs]').
# Settings equal to NAR-*ICP's where both have them (hidden, steps, batch, lr, clipping, P_T); CLRS's defaults
# otherwise (hint_repred_mode soft, xavier_on_scalars, one message-passing step). No learned termination: each pair
# runs its teacher's trajectory length, as NAR-CLRS ("last").
describe: {label: 'CLRS learner (reference)', group: reference, order: 140, extra: clrs}
algorithm: p2p_icp
hints: P2
max_iterations: 10
tolerance: 1.0e-10
k_normals: 20
teacher_forcing: 0.1
hint_repred_mode: soft
encoder_init: xavier_on_scalars
nb_msg_passing_steps: 1
lr: 1.0e-3
batch_size: 8
grad_clip: 1.0
presets:
  quick:
    hidden: 32
    steps: 400
    max_iterations: 10
  paper:
    hidden: 256
    steps: 10000
    max_iterations: 30
