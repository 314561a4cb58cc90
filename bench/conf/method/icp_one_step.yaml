# One point-to-point ICP iteration from the identity: the floor under every NAR-*ICP row.
# It is the transform fitted to the initial nearest-neighbour correspondences; a NAR-*ICP model that does not beat it
# learned nothing beyond them.
describe: {label: One ICP step, group: floor, order: 40}
max_iterations: 1
tolerance: 1.0e-10
direction: tgt_to_src
max_correspondence_distance: null
batch_size: 1024
