# Nearest neighbour in shape-descriptor space (centroid distance + k nearest-neighbour distances), then one
# Procrustes: a floor that learns nothing (what the NAR descriptor options give with no learning).
describe: {group: floor, order: 30}
k: 8
