"""Training of PWOC-3D, one module per part; import what you use from its module.

`recipes` (the authors' training recipes), `sources` (a recipe's or a split's
dataset sequences), `pipeline` and `augmentation` (`tf.data`), `losses`,
`metrics` (the Keras metrics of `compile`), `callbacks` and `backup` (the run
folder), `staging`, `distribution`, `threads`, `trainer` (`train`, the fit
driver). Scoring a trained model is `pwoc3d_keras.evaluation`'s.

Nothing is imported here, so that the command line reads the recipes without
loading Keras.
"""
