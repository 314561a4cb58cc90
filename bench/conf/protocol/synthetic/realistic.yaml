# The synthetic set's keys as written in data/synthetic.yaml (no named protocol).
protocol: null
