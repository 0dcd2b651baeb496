"""Save and load a learned GP to one ``.npz`` file (warm starts, offline training from a bag).

The file holds plain arrays only (loaded with ``allow_pickle=False``): a format name and
version, the model kind and configuration (JSON), the hyperparameters, the model state and,
optionally, the normalisation and caller metadata (JSON). A residual model
(fl_learning.gp.residual) is stored as kind ``residual`` with its two models' arrays under the
prefixes ``base/`` and ``delta/`` (each again any kind). It is written to a temporary file beside
the target and renamed, so a crash never leaves a half-written model behind.
"""

import dataclasses
import json
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Union

import numpy as np

from .exact import ExactConfig, ExactGP
from .hyperparameters import Hyperparameters
from .normalization import Normalization
from .refit import Model
from .residual import ResidualModel
from .sparse import SparseConfig, SparseOnlineGP

FORMAT = 'fl_learning.gp'
FORMAT_VERSION = 1
_KINDS = {'sparse': (SparseOnlineGP, SparseConfig), 'exact': (ExactGP, ExactConfig)}
_STATE = 'state/'
_RESIDUAL = 'residual'
_PARTS = ('base', 'delta')


@dataclass(frozen=True)
class StoredModel:
    """Contents of a model file."""

    model: Model
    normalization: Optional[Normalization]
    metadata: dict


def save_model(path: Union[str, Path], model: Model, normalization: Optional[Normalization] = None,
               metadata: Optional[dict] = None) -> None:
    """Write ``model`` (and optionally its normalisation and JSON-able metadata) to ``path``."""
    arrays = {'format': np.array(FORMAT), 'format_version': np.array(FORMAT_VERSION),
              'metadata': np.array(json.dumps(metadata or {})), **_model_arrays(model)}
    if normalization is not None:
        arrays['input_scales'] = normalization.input_scales
        arrays['output_scales'] = normalization.output_scales
    path = Path(path)
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix='.tmp')
    try:
        with os.fdopen(handle, 'wb') as stream:
            np.savez(stream, **arrays)
        os.replace(temporary, path)
    except BaseException:
        os.unlink(temporary)
        raise


def read_model_file(path: Union[str, Path]) -> StoredModel:
    """Everything in a file written by :func:`save_model`; ValueError if it is not one."""
    with np.load(path, allow_pickle=False) as data:
        files = set(data.files)
        if 'format' not in files or str(data['format']) != FORMAT:
            raise ValueError(f'{path} is not a {FORMAT} model file')
        version = int(data['format_version'])
        if version != FORMAT_VERSION:
            raise ValueError(f'{path} has format version {version}, this code reads '
                             f'{FORMAT_VERSION}')
        model = _read_model(data, files, path)
        normalization = (Normalization(data['input_scales'], data['output_scales'])
                         if 'input_scales' in files else None)
        return StoredModel(model, normalization, json.loads(str(data['metadata'])))


def _model_arrays(model: Model, prefix: str = '') -> dict:
    """The arrays that describe ``model``, their names prefixed with ``prefix``."""
    if isinstance(model, ResidualModel):
        arrays = {prefix + 'kind': np.array(_RESIDUAL)}
        for part in _PARTS:
            arrays.update(_model_arrays(getattr(model, part), f'{prefix}{part}/'))
        return arrays
    kind = next((k for k, (cls, _) in _KINDS.items() if isinstance(model, cls)), None)
    if kind is None:
        raise TypeError(f'cannot save a {type(model).__name__}')
    hyperparameters = model.hyperparameters
    arrays = {'kind': np.array(kind), 'config': np.array(json.dumps(dataclasses.asdict(model.config))),
              'length_scales': hyperparameters.length_scales,
              'signal_variance': hyperparameters.signal_variance,
              'noise_variance': hyperparameters.noise_variance,
              **{_STATE + name: value for name, value in model.state().items()}}
    return {prefix + name: value for name, value in arrays.items()}


def _read_model(data, files: set, path, prefix: str = '') -> Model:
    """Inverse of :func:`_model_arrays`; ValueError for an unknown kind."""
    kind = str(data[prefix + 'kind'])
    if kind == _RESIDUAL:
        return ResidualModel(*(_read_model(data, files, path, f'{prefix}{part}/') for part in _PARTS))
    if kind not in _KINDS:
        raise ValueError(f'{path} holds an unknown model kind {kind!r}')
    cls, config_cls = _KINDS[kind]
    config = config_cls(**json.loads(str(data[prefix + 'config'])))
    hyperparameters = Hyperparameters(data[prefix + 'length_scales'],
                                      data[prefix + 'signal_variance'],
                                      data[prefix + 'noise_variance'])
    state_prefix = prefix + _STATE
    state = {name[len(state_prefix):]: data[name] for name in files if name.startswith(state_prefix)}
    return cls.from_state(hyperparameters, config, state)


def load_model(path: Union[str, Path]) -> Model:
    """The model saved by :func:`save_model` at ``path``."""
    return read_model_file(path).model
