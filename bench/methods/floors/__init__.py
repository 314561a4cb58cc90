"""Floor rows, which every method must beat and which say what a dataset gives away for free:
the identity, the training split's mean motion (``constant_motion``) and a matcher of
rotation-invariant shape descriptors that learns nothing (``descriptor_match``)."""
