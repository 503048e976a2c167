"""Evaluation of scene-flow estimates, one module per part; import what you use from its module.

`kitti` (the KITTI error components and outlier rule, in NumPy or
`keras.ops`), `scene_flow` (EPE and outlier rates of whole runs, and their
text table), `occlusion` (AUC and best F1 of the soft occlusion masks),
`opencv_baseline` (a classical estimate to score beside the network) and
`scoring` (a model and zero motion over a dataset split, frame by frame).

Nothing is imported here, so that `training.metrics` reads `kitti` without
loading OpenCV or the model.
"""
