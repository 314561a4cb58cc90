# The floor row: returns the identity transform.
describe: {group: floor, order: 10}
