"""Build a PWOC-3D model from any weights file our users have."""

import contextlib
import dataclasses
import os
import zipfile

import h5py
import keras

from pwoc3d_keras.errors import CheckpointError, FormatError, PWOC3DError
from pwoc3d_keras.models.checkpoint import (
    assign_checkpoint,
    checkpoint_variant,
    read_checkpoint,
    resolve_checkpoint,
)
from pwoc3d_keras.models.config import PWOC3DConfig
from pwoc3d_keras.models.convolutions import placeholder_kernels
from pwoc3d_keras.models.feature_pyramid import ENCODER
from pwoc3d_keras.models.pretrained import (
    PRETRAINED,
    is_pretrained_name,
    pretrained_config,
    pretrained_weights,
)
from pwoc3d_keras.models.pwoc3d import PWOC3D


def _array_shapes(path):
    """The shapes of the weight arrays in a Keras `.weights.h5` file, by their path in it."""
    shapes = {}

    def visit(name, item):
        if isinstance(item, h5py.Dataset):
            shapes[name] = item.shape

    with h5py.File(path, "r") as f:
        f.visititems(visit)
    return shapes


def weights_file_config(path, dtype_policy=None):
    """The `PWOC3DConfig` of the network whose weights the `.weights.h5` file `path` holds.

    Keras weight files address layers by class and position, not by name, so
    the variant and width are read off the kernels' shapes, which only some
    layers have:
    - (3, 3, 3, C): the tower's first convolution, C = 16 * width channels;
    - (1, 1, ., .): the top of the feature pyramid (variants "fpn" and "full");
    - (3, 3, ., 1): an occlusion estimator's mask (variant "full").
    (No hidden convolution has a single filter: `PWOC3DConfig.width` keeps
    two at least.) Widths whose first convolution rounds to another width's
    channels are not told apart; pass the config to `load_pwoc3d` for such a file.
    """
    shapes = _array_shapes(path)
    kernels = [shape for shape in shapes.values() if len(shape) == 4]
    first = [shape for shape in kernels if shape[:3] == (3, 3, 3)]
    if len(first) != 1:
        raise CheckpointError(
            f"weights file {path} holds {len(shapes)} arrays and {len(first)} 3x3 convolutions of an RGB "
            f"image, which matches no PWOC-3D network (its feature tower starts with one)"
        )
    if any(shape[:2] == (3, 3) and shape[3] == 1 for shape in kernels):
        variant = "full"
    elif any(shape[:2] == (1, 1) for shape in kernels):
        variant = "fpn"
    else:
        variant = "basic"
    width = first[0][3] / ENCODER[0][1]
    return PWOC3DConfig(variant=variant, width=width, dtype_policy=dtype_policy)


@contextlib.contextmanager
def unreadable_weights(path, kind):
    """Re-raise what the HDF5, zip and Keras readers raise on a damaged or foreign `kind` file as FormatError.

    A truncated, bit-flipped or foreign file surfaces as h5py's OSError
    without an errno, zipfile's BadZipFile, or whatever a Keras loader trips
    over (ValueError, TypeError, AttributeError, KeyError); the error names
    `path` and the reader's reason. OSErrors with an errno (no permission, an
    I/O error) are the storage's, not the file's, and pass unchanged.
    """
    try:
        yield
    except (PWOC3DError, FileNotFoundError):
        raise
    except OSError as error:
        if error.errno is not None:
            raise
        raise FormatError(f"{path} is not a readable {kind}: {error}; it is truncated, damaged or of "
                          f"another format") from error
    except Exception as error:  # noqa: BLE001 - the loaders' failures have no common type
        raise FormatError(f"{path} is not a readable {kind}: {type(error).__name__}: {error}") from error


def with_dtype_policy(model, dtype_policy):
    """`model` (a PWOC3D), or a copy with the same weights built under `dtype_policy`.

    None keeps the model's policy. The weights are float32 under every
    policy, so they copy across unchanged.
    """
    if dtype_policy is None or model.pwoc3d_config.dtype_policy == dtype_policy:
        return model
    return rebuilt(model, dataclasses.replace(model.pwoc3d_config, dtype_policy=dtype_policy))


def rebuilt(model, config=None):
    """A new PWOC3D of `config` (None: `model`'s) holding `model`'s weights, under `model`'s name.

    Built with zero kernels where the weights go (`placeholder_kernels`), so
    no random draw is paid for values that are overwritten.
    """
    with placeholder_kernels():
        copy = PWOC3D(config or model.pwoc3d_config, name=model.name)
    copy.set_weights(model.get_weights())
    return copy


def load_pwoc3d(path, config=None, dtype_policy=None):
    """Load PWOC-3D from `path`, whichever of our users' formats it is in.

    - a name of the authors' published weights (`"kitti"`, `"ft3d"`, see
      `pretrained.PRETRAINED`) that is not an existing path: downloaded and
      converted on first use, then read from the Keras cache offline;
    - `model.keras`: a saved Keras model (architecture and weights);
    - `model.weights.h5`: Keras weights; the variant and width are read off
      the file (`weights_file_config`);
    - the authors' TF2 checkpoint: its prefix (`.../pwoc3d-kitti`), its
      `.index` file, or the folder with its `checkpoint` file; the variant
      (with or without occlusion) and the mean pixel come from the checkpoint.

    Each builds one network, with zero kernels in place of random ones
    (`placeholder_kernels`) until the weights fill them. `config` (a PWOC3DConfig) overrides the variant
    read off the file, e.g. to set `rescale_output`. `dtype_policy` ("float32", "mixed_bfloat16",
    "mixed_float16") builds the model under that policy whatever the file's;
    None keeps a `.keras` file's and otherwise follows `config` or Keras'
    global policy. Raises FileNotFoundError naming a missing path,
    CheckpointError for weights of another network, and DownloadError when
    published weights cannot be fetched.
    """
    path = os.fspath(path)
    if config is not None and dtype_policy is not None:
        config = dataclasses.replace(config, dtype_policy=dtype_policy)
    if path.endswith(".keras"):
        # The file builds its own network; another policy needs a second one.
        return with_dtype_policy(_load_keras_file(path), dtype_policy)
    return _load(path, config, dtype_policy)


def _load_keras_file(path):
    if not os.path.isfile(path):
        raise FileNotFoundError(f"model file not found: {path}")
    # Keras reports a file that is no zip archive as "File not found".
    if not zipfile.is_zipfile(path):
        raise FormatError(f"{path} is not a readable Keras model (.keras): not a zip archive; it is "
                          f"truncated, damaged or of another format")
    with unreadable_weights(path, "Keras model (.keras)"), placeholder_kernels():
        model = keras.saving.load_model(path)
    if not isinstance(model, PWOC3D):
        raise CheckpointError(f"{path} holds a Keras model {model.name!r} ({type(model).__name__}, "
                              f"{len(model.layers)} layers), not PWOC-3D")
    return model


def _load(path, config, dtype_policy):
    """PWOC-3D from published weights, a `.weights.h5` file or an authors' checkpoint, built once.

    The network is `config` if given, else read off the file, under `dtype_policy`.
    """
    if is_pretrained_name(path):
        config = config or dataclasses.replace(pretrained_config(path), dtype_policy=dtype_policy)
        return _load(os.fspath(pretrained_weights(path)), config, dtype_policy)
    if path.endswith(".weights.h5"):
        if not os.path.isfile(path):
            raise FileNotFoundError(f"weights file not found: {path}")
        with unreadable_weights(path, "Keras weights file (.weights.h5)"):
            with placeholder_kernels():
                model = PWOC3D(config or weights_file_config(path, dtype_policy))
            model.load_weights(path)
        return model
    prefix = resolve_checkpoint(path)
    if not os.path.exists(prefix + ".index"):
        raise FileNotFoundError(
            f"no weights at {path}: expected a .keras or .weights.h5 file, an "
            f"authors' checkpoint ({prefix}.index), or a name of the published weights "
            f"({', '.join(PRETRAINED)})"
        )
    tensors = read_checkpoint(prefix)
    with placeholder_kernels():
        model = PWOC3D(config or PWOC3DConfig(variant=checkpoint_variant(tensors), dtype_policy=dtype_policy))
    assign_checkpoint(model, tensors, source=f"checkpoint {prefix}")
    return model
