# The training split's mean ground-truth motion for every pair (a floor: what the motion prior alone gives).
describe: {group: floor, order: 20}
