"""Contrastive object embeddings: SimCLR (Chen et al. 2020) on each object's own points.

Two augmented views of an object's points (:mod:`.views`: a turn about the vertical axis, small tilts, jitter,
point dropout, scaling) pass a small point GNN (:mod:`.encoder`: EdgeConv, DCP's DGCNN layers) and a projection
head; the NT-Xent loss pulls the two views of an object together and pushes the other objects of the batch away.
:func:`.training.fit_encoder` trains it through the shared training loop (:func:`bench.train.train`);
:mod:`.retrieval` measures it (top-1 retrieval of an object's other view; the same physical object across the two
scans of a pair). NAR-*ICP reads the embeddings as its input node features in the ``*_contrastive`` methods
(:mod:`bench.methods.naricp.contrastive`).
"""
