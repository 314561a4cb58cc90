"""Classical peers: Open3D's registration pipeline, KISS-ICP, and the identity floor."""
