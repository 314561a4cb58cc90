# The floor under every NAR-*ICP row: one point-to-point ICP iteration from the identity (the transform fitted to
# the initial nearest-neighbour correspondences). A NAR-*ICP model that does not beat it learned nothing beyond them.
max_iterations: 1
tolerance: 1.0e-10
direction: tgt_to_src
max_correspondence_distance: null
batch_size: 1024
