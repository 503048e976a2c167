"""Training and evaluation of PWOC-3D, one module per part; import what you use from its module.

`recipes` (the authors' training recipes), `sources` (a recipe's or a split's
dataset sequences), `pipeline` and `augmentation` (`tf.data`), `losses`,
`metrics`, `callbacks` and `backup` (the run folder), `staging`, `trainer`
(`train`, the fit driver), `evaluation` and `scoring` (tables of EPE and
outlier rates).

Nothing is imported here, so that the command line reads the recipes without
loading Keras.
"""
