# Each source point to the target point nearest in shape-descriptor space, then one Procrustes: a floor that learns nothing.
# Descriptors: the centroid distance and the k nearest-neighbour distances (what the NAR descriptor options give
# with no learning).
describe: {group: floor, order: 30}
k: 8
