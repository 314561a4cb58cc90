"""Classical peers: Open3D's registration pipeline and KISS-ICP."""
