"""NAR-*ICP: an encode-process-decode Triplet-MPNN that learns to execute ICP
(``model.NARModel``), its processors, losses and the bench methods (``method``)."""
