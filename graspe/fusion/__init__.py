"""GrASPE's prediction model (Section IV-A to IV-F): reliability, encoders, feature graph, A-GNN.

Modules (import them directly; this package imports nothing, so that the data set format can be
used without torch):

- :mod:`~graspe.fusion.dataset`: the training data format (shards, manifest, writer, reader).
- :mod:`~graspe.fusion.reliability`: r_img and r_point (Eq. 1-6).
- :mod:`~graspe.fusion.trajectory_image`: I_t^traj of a candidate (v, w).
- :mod:`~graspe.fusion.preprocess`: Observation -> model inputs (shared by training and inference).
- :mod:`~graspe.fusion.encoders`, :mod:`~graspe.fusion.cbam`: ImgNet, PointNet, VelNet, TrajNet.
- :mod:`~graspe.fusion.graph`: the reliability-aware adjacency W (Eq. 7, 8) and its Laplacian.
- :mod:`~graspe.fusion.agnn`: the A-GNN and the ``no-agnn`` head.
- :mod:`~graspe.fusion.profiles`, :mod:`~graspe.fusion.model`: profiles, GraspeNet, GraspePredictor.
- :mod:`~graspe.fusion.checkpoint`, :mod:`~graspe.fusion.train`, :mod:`~graspe.fusion.evaluate`,
  :mod:`~graspe.fusion.bench`: checkpoints, training, FPR/FNR, the inference benchmark.
- :mod:`~graspe.fusion.synthetic`: synthetic scans, images, observations and data sets.
"""
